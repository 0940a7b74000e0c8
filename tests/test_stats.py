"""Summaries over seeds, Welch intervals, their calibration and power, Holm and the verdict rules."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate
from scipy import stats as scipy_stats

from benchmarks.reporting import stats
from benchmarks.reporting.stats import Direction, Estimate, Verdict


def test_mean_ci_of_a_large_normal_sample_matches_the_normal_interval():
    values = np.random.default_rng(3).normal(loc=2.0, scale=1.0, size=500)
    low, high = stats.mean_ci(values)
    half_width = 1.959964 * values.std(ddof=1) / math.sqrt(values.size)
    assert low == pytest.approx(values.mean() - half_width, abs=0.01)
    assert high == pytest.approx(values.mean() + half_width, abs=0.01)


def test_mean_ci_is_students_interval_by_hand():
    # mean 0.633333, s 0.152753, se 0.0881917, t(0.975, 2) = 4.302653: -+ 0.379458.
    low, high = stats.mean_ci(np.array([0.5, 0.6, 0.8]))
    assert low == pytest.approx(0.253875, abs=1e-6) and high == pytest.approx(1.012792, abs=1e-6)
    assert stats.summarize([0.5, 0.6, 0.8]).ci_low == pytest.approx(0.253875, abs=1e-6)


@pytest.mark.parametrize("seeds", [3, 10])
def test_mean_ci_covers_the_true_mean_where_a_percentile_bootstrap_does_not(seeds):
    """Why the summaries left the bootstrap: at 3 seeds its "95%" interval of a mean covers the
    true mean in about 75% of normal samples (90% at 10); Student's interval covers 95%."""
    rng = np.random.default_rng(5)
    draws = 4_000
    samples = rng.normal(0.6, 0.1, size=(seeds, draws))
    low, high = stats.mean_ci(samples, axis=0)
    covered = float(((low <= 0.6) & (high >= 0.6)).mean())
    assert abs(covered - 0.95) < sampling_error(0.95, draws)
    pick = rng.integers(0, seeds, size=(1_000, seeds))
    resampled = samples[pick].mean(axis=1)  # (resamples, draws)
    boot_low, boot_high = np.percentile(resampled, [2.5, 97.5], axis=0)
    boot_covered = float(((boot_low <= 0.6) & (boot_high >= 0.6)).mean())
    assert boot_covered < (0.8 if seeds == 3 else 0.92)


def test_mean_ci_is_deterministic_vectorised_and_exact_for_constant_samples():
    seeds_by_k = np.column_stack([np.full(5, 0.25), np.linspace(0.0, 1.0, 5)])
    low, high = stats.mean_ci(seeds_by_k)
    assert (low[0], high[0]) == (0.25, 0.25)
    assert low[1] < 0.5 < high[1]
    again = stats.mean_ci(seeds_by_k)
    assert np.array_equal(low, again[0]) and np.array_equal(high, again[1])


def test_one_seed_has_no_interval_and_no_std():
    summary = stats.summarize([0.7])
    assert summary.n == 1 and summary.mean == 0.7 and summary.iqm == 0.7
    assert math.isnan(summary.std) and math.isnan(summary.ci_low) and math.isnan(summary.ci_high)


def test_iqm_drops_the_outer_quartiles():
    assert stats.iqm([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 100.0]) == pytest.approx(3.5)
    assert stats.summarize([1.0, 2.0, 3.0, 4.0]).std == pytest.approx(np.std([1, 2, 3, 4], ddof=1))


def test_contrast_of_clearly_separated_samples_excludes_zero():
    better = np.array([0.80, 0.82, 0.81, 0.83, 0.79])
    worse = np.array([0.60, 0.62, 0.61, 0.59, 0.63])
    estimate = stats.contrast([better, worse], [1.0, -1.0])
    assert estimate.value == pytest.approx(0.2)
    assert estimate.df == pytest.approx(8.0) and estimate.se == pytest.approx(0.01)
    half = scipy_stats.t.ppf(0.975, 8) * 0.01
    assert (estimate.ci_low, estimate.ci_high) == pytest.approx((0.2 - half, 0.2 + half))


def test_contrast_matches_scipy_welch_test():
    a, b = np.array([0.61, 0.70, 0.66]), np.array([0.55, 0.58, 0.66, 0.52, 0.60])
    estimate = stats.contrast([a, b], [1.0, -1.0])
    reference = scipy_stats.ttest_ind(a, b, equal_var=False)
    assert stats.p_value(estimate) == pytest.approx(reference.pvalue)
    interval = reference.confidence_interval(0.95)
    assert (estimate.ci_low, estimate.ci_high) == pytest.approx((interval.low, interval.high))


def test_contrast_of_differences_and_against_a_reference():
    gap = stats.contrast([np.full(3, 0.9), np.full(3, 0.5), np.full(3, 0.7), np.full(3, 0.6)], [1, -1, -1, 1])
    assert gap.value == pytest.approx(0.3) and gap.ci_low == pytest.approx(0.3) and gap.ci_high == pytest.approx(0.3)
    values = np.array([2.0, 2.2, 2.4])
    above = stats.contrast([values], [1.0], reference=1.0)
    one_sample = scipy_stats.ttest_1samp(values, 1.0)
    assert above.value == pytest.approx(1.2) and above.df == pytest.approx(2.0)
    assert stats.p_value(above) == pytest.approx(one_sample.pvalue)


def test_contrast_with_one_seed_has_no_interval():
    estimate = stats.contrast([np.array([0.5]), np.array([0.1, 0.2])], [1.0, -1.0])
    assert estimate.value == pytest.approx(0.35)
    assert math.isnan(estimate.ci_low) and math.isnan(estimate.ci_high)
    assert stats.verdict(Direction.GREATER, estimate) is Verdict.INCONCLUSIVE


# Calibration and power (vectorised simulations: well under a second each) ----------------------------
DRAWS = 20_000


def sampling_error(rate: float, draws: int = DRAWS) -> float:
    """Three binomial standard errors of a rate estimated from ``draws`` draws."""
    return 3.0 * math.sqrt(rate * (1.0 - rate) / draws)


def simulate(groups: list[np.ndarray], weights, reference: float = 0.0):
    """Welch's (value, se, df) of each draw: groups[i] is (draws, seeds) of configuration i."""
    means = np.stack([g.mean(axis=1) for g in groups], axis=-1)
    variances = np.stack([g.var(axis=1, ddof=1) for g in groups], axis=-1)
    counts = np.array([g.shape[1] for g in groups])
    value, se, df = stats.welch(means, variances, counts, weights)
    return value - reference, se, df


def exact_welch_size(seeds: int, alpha: float = 0.05) -> float:
    """Exact size of the two-sided Welch test for two normal samples of ``seeds`` values with
    equal variances: with B = s1^2 / (s1^2 + s2^2) ~ Beta((n-1)/2, (n-1)/2), Welch's statistic is
    Student's pooled t (t with 2n - 2 df, independent of B) and its df is (n - 1) / (B^2 + (1-B)^2)."""
    shape = (seeds - 1) / 2

    def rejected(b: float) -> float:
        df = (seeds - 1) / (b**2 + (1 - b) ** 2)
        return (
            2
            * scipy_stats.t.sf(scipy_stats.t.ppf(1 - alpha / 2, df), 2 * seeds - 2)
            * scipy_stats.beta.pdf(b, shape, shape)
        )

    return integrate.quad(rejected, 0, 1, limit=200)[0]


@pytest.mark.parametrize("seeds", [3, 5, 10])
def test_false_decisive_rate_under_the_null_is_calibrated(seeds):
    """No true difference: "A > B" must be decisive (holds or fails) in at most 5% of draws.

    Welch's test is exact for one configuration against a threshold, and for two configurations
    it is slightly conservative at very few seeds: its exact size (3.5% at 3 seeds, 4.4% at 5,
    4.85% at 10) is computed here independently and the simulated rate must match it, and must
    stay within sampling error of 5% or below (with variances 16x apart: 5.7% at 3 seeds).
    """
    rng = np.random.default_rng(seeds)
    a, b = rng.normal(0.6, 0.05, size=(DRAWS, seeds)), rng.normal(0.6, 0.05, size=(DRAWS, seeds))
    value, se, df = simulate([a, b], [1.0, -1.0])
    p = stats.t_p_value(value, se, df)
    rate = float((stats.decisions(Direction.GREATER, value, p) != 0).mean())
    exact = exact_welch_size(seeds)
    assert 0.03 < exact <= 0.05
    assert abs(rate - exact) < sampling_error(exact)
    assert rate < 0.05 + sampling_error(0.05)

    unequal = rng.normal(0.6, 0.05 * 4, size=(DRAWS, seeds))  # variances 16x apart
    value, se, df = simulate([unequal, b], [1.0, -1.0])
    rate = float((stats.decisions(Direction.GREATER, value, stats.t_p_value(value, se, df)) != 0).mean())
    assert rate < 0.05 + sampling_error(0.05) + 0.006  # 5.5% at 3 seeds: Welch's approximation

    one = rng.normal(0.3, 0.05, size=(DRAWS, seeds))  # one configuration at its threshold: exact 5%
    value, se, df = simulate([one], [1.0], reference=0.3)
    rate = float((stats.decisions(Direction.GREATER, value, stats.t_p_value(value, se, df)) != 0).mean())
    assert abs(rate - 0.05) < sampling_error(0.05)


def test_percentile_bootstrap_would_not_be_calibrated_at_three_seeds():
    """Why the verdicts left the bootstrap: its 95% interval excludes a true null far too often."""
    rng = np.random.default_rng(7)
    draws, seeds = 2_000, 3
    a, b = rng.normal(size=(draws, seeds)), rng.normal(size=(draws, seeds))
    pick = rng.integers(0, seeds, size=(2, 1_000, seeds))
    boot = a[:, pick[0]].mean(axis=2) - b[:, pick[1]].mean(axis=2)  # (draws, resamples)
    low, high = np.percentile(boot, [2.5, 97.5], axis=1)
    assert ((low > 0) | (high < 0)).mean() > 0.12


def test_holm_keeps_a_claims_family_wise_error():
    """A claim of six comparisons (3 methods x 2 baselines, sharing configurations), all null:
    Holm keeps P(any decisive) at or below 5%; unadjusted it would be well above."""
    rng = np.random.default_rng(11)
    seeds = 5
    groups = rng.normal(0.5, 0.05, size=(5, DRAWS, seeds))
    pairs = [(a, b) for a in range(3) for b in (3, 4)]
    p = np.stack([stats.t_p_value(*simulate([groups[a], groups[b]], [1.0, -1.0])) for a, b in pairs], axis=-1)
    adjusted = stats.holm(p)
    family_wise = float((adjusted < stats.ALPHA).any(axis=-1).mean())
    assert family_wise < 0.05 + sampling_error(0.05)
    assert (p < stats.ALPHA).any(axis=-1).mean() > 0.12


def test_holm_adjusted_p_values():
    adjusted = stats.holm(np.array([0.01, 0.04, 0.03, 0.5]))
    assert adjusted == pytest.approx([0.04, 0.09, 0.09, 0.5])
    assert stats.holm(np.array([0.2, np.nan]))[0] == pytest.approx(0.4)
    assert stats.holm(np.array([0.02])) == pytest.approx([0.02])


def test_power_to_detect_two_standard_deviations_at_ten_seeds():
    """A true difference of 2 std at 10 seeds per configuration: the noncentral t gives power
    0.988 (se = sqrt(2/10) std, df = 18); the simulated Welch test reaches it."""
    expected = float(stats.power(2.0, math.sqrt(2 / 10), 18.0))
    assert expected == pytest.approx(0.988, abs=0.001)
    rng = np.random.default_rng(5)
    a, b = rng.normal(2.0, 1.0, size=(DRAWS, 10)), rng.normal(0.0, 1.0, size=(DRAWS, 10))
    value, se, df = simulate([a, b], [1.0, -1.0])
    detected = float((stats.decisions(Direction.GREATER, value, stats.t_p_value(value, se, df)) == 1).mean())
    assert detected > 0.97
    assert abs(detected - expected) < sampling_error(expected) + 0.005  # Welch's df are <= 18


@pytest.mark.parametrize("seeds", [3, 10])
def test_minimum_detectable_effect_is_detected_with_80_percent_power(seeds):
    """Independent simulated experiments with the MDE as true effect are detected 80% of the time
    (the noncentral t with df = 2n - 2 would promise 80% at a smaller effect, reached only ~70% at 3 seeds)."""
    mde = stats.minimum_detectable_effect([1.0, 1.0], [seeds, seeds], [1.0, -1.0])
    assert mde > stats.minimum_detectable_effect([1.0, 1.0], [seeds + 1, seeds + 1], [1.0, -1.0])
    assert float(stats.power(mde, math.sqrt(2 / seeds), 2 * seeds - 2.0)) > 0.8
    rng = np.random.default_rng(seeds)
    a, b = rng.normal(mde, 1.0, size=(DRAWS, seeds)), rng.normal(0.0, 1.0, size=(DRAWS, seeds))
    value, se, df = simulate([a, b], [1.0, -1.0])
    detected = float((stats.t_p_value(value, se, df) < 0.05).mean())
    assert abs(detected - 0.8) < 2 * sampling_error(0.8)
    if seeds == 10:
        assert mde == pytest.approx(1.33, abs=0.02)  # in std units: 10 seeds detect 1.33 std


def test_seeds_to_detect():
    mde_10 = stats.minimum_detectable_effect([1.0, 1.0], [10, 10], [1.0, -1.0])
    assert stats.seeds_to_detect(mde_10 * 1.05, [1.0, 1.0], [1.0, -1.0]) in (9, 10)
    assert stats.seeds_to_detect(mde_10 * 0.95, [1.0, 1.0], [1.0, -1.0]) in (11, 12)
    assert stats.seeds_to_detect(0.0, [1.0, 1.0], [1.0, -1.0]) is None
    assert stats.seeds_to_detect(1e-3, [1.0, 1.0], [1.0, -1.0]) is None  # beyond MAX_SEEDS
    strict = stats.seeds_to_detect(1.0, [1.0, 1.0], [1.0, -1.0], alpha=0.05 / 6)
    assert strict > stats.seeds_to_detect(1.0, [1.0, 1.0], [1.0, -1.0])
    assert stats.seeds_to_detect(0.5, [0.0, 0.0], [1.0, -1.0]) == 2


def test_probability_of_improvement():
    a, b = np.array([1.0, 2.0, 3.0]), np.array([2.0, 2.0, 0.0])
    # pairs: 1>0; 2=2 twice (half each), 2>0; 3>all three: (1 + 1 + 1 + 3) / 9
    assert stats.probability_of_improvement([a, b], [1.0, -1.0]) == pytest.approx(6 / 9)
    mann_whitney = scipy_stats.mannwhitneyu(a, b).statistic / 9
    assert stats.probability_of_improvement([a, b], [1.0, -1.0]) == pytest.approx(mann_whitney)
    assert stats.probability_of_improvement([a], [1.0], reference=1.5) == pytest.approx(2 / 3)
    assert stats.probability_of_improvement([a], [1.0], 1.5, Direction.LESS) == pytest.approx(1 / 3)


# Verdicts ----------------------------------------------------------------------------------------------
def interval(low: float, high: float) -> Estimate:
    """An estimate whose 95% t-interval (df = 10) is [low, high]."""
    se = (high - low) / (2 * scipy_stats.t.ppf(0.975, 10))
    return Estimate(value=(low + high) / 2, ci_low=low, ci_high=high, se=se, df=10.0)


@pytest.mark.parametrize(
    ("direction", "low", "high", "expected"),
    [
        (Direction.GREATER, 0.01, 0.05, Verdict.HOLDS),
        (Direction.GREATER, -0.01, 0.05, Verdict.INCONCLUSIVE),
        (Direction.GREATER, -0.05, -0.001, Verdict.FAILS),
        (Direction.LESS, -0.05, -0.01, Verdict.HOLDS),
        (Direction.LESS, -0.05, 0.01, Verdict.INCONCLUSIVE),
        (Direction.LESS, 0.001, 0.02, Verdict.FAILS),
        (Direction.GREATER, math.nan, math.nan, Verdict.INCONCLUSIVE),
    ],
)
def test_verdict_rules(direction, low, high, expected):
    assert stats.verdict(direction, interval(low, high), margin=0.01) is expected


MARGIN = 0.01
EDGE = 1e-6


@pytest.mark.parametrize(
    ("low", "high", "expected"),
    [
        (-MARGIN + EDGE, 0.02, Verdict.HOLDS),  # lower end just above -margin
        (-MARGIN - EDGE, 0.02, Verdict.INCONCLUSIVE),  # just below
        (-0.005, -0.001, Verdict.HOLDS),  # the whole CI below 0 but inside the margin: still holds
        (-0.03, -MARGIN + EDGE, Verdict.INCONCLUSIVE),  # upper end just above -margin
        (-0.03, -MARGIN - EDGE, Verdict.FAILS),  # just below: worse beyond the margin
        (-0.03, 0.02, Verdict.INCONCLUSIVE),
    ],
)
def test_non_inferiority_at_its_edges(low, high, expected):
    estimate = interval(low, high)
    assert stats.verdict(Direction.AT_LEAST, estimate, margin=MARGIN) is expected
    adjusted = stats.p_value(estimate, -MARGIN)
    assert stats.verdict(Direction.AT_LEAST, estimate, MARGIN, adjusted) is expected


def test_a_family_adjustment_can_leave_a_ci_excluding_zero_inconclusive():
    estimate = interval(0.001, 0.05)  # p just under 0.05 alone
    alone = stats.p_value(estimate)
    assert stats.verdict(Direction.GREATER, estimate) is Verdict.HOLDS
    (adjusted, _) = stats.holm(np.array([alone, 0.5]))
    assert stats.verdict(Direction.GREATER, estimate, adjusted_p=adjusted) is Verdict.INCONCLUSIVE


def test_a_claim_holds_by_intersection_union_and_fails_by_holm():
    """Three comparisons with p = 0.04, 0.04 and 0.001 (df large: p from the normal): holds needs
    each p < 0.05 on its own side, fails needs Holm's adjusted p (0.08, 0.08, 0.003) below 0.05."""
    df = np.full(3, 1e6)
    se = np.ones(3)
    z = scipy_stats.norm.isf(np.array([0.04, 0.04, 0.001]) / 2)
    codes, adjusted, claim = stats.family_decisions([Direction.GREATER] * 3, z, se, df)
    assert adjusted == pytest.approx([0.08, 0.08, 0.003], rel=1e-4)
    assert codes.tolist() == [1, 1, 1] and int(claim) == 1  # Holm would have left two inconclusive
    codes, _, claim = stats.family_decisions([Direction.GREATER] * 3, -z, se, df)
    assert codes.tolist() == [0, 0, -1] and int(claim) == -1  # only the Holm-decisive one fails
    mixed = np.array([z[0], -z[1], z[2]])
    codes, _, claim = stats.family_decisions([Direction.GREATER] * 3, mixed, se, df)
    assert codes.tolist() == [1, 0, 1] and int(claim) == 0
    # a NaN se (one seed) is inconclusive and stays in Holm's family with p = 1
    codes, adjusted, claim = stats.family_decisions(
        [Direction.GREATER, Direction.LESS], np.array([5.0, -1.0]), np.array([np.nan, 1.0]), np.full(2, 1e6)
    )
    assert codes[0] == 0 and adjusted[0] == 1.0 and int(claim) == 0
    assert codes[1] == 0  # LESS with p 0.317: inconclusive


def test_equivalence_p_values_by_hand():
    """value 0.01, se 0.01, df 10, margin 0.03: t = 4 against -margin, t = -2 against +margin.
    TOST's p is the larger one-sided p, max(P(T > 4), P(T < -2)) = P(T < -2); "fails" takes the
    smaller of the p's of lying beyond the margin, P(T > -2) (above +margin) and P(T < 4) (below -margin)."""
    hold, fail = stats.decision_p_values(Direction.EQUIVALENT, 0.01, 0.01, 10.0, 0.03)
    assert hold == pytest.approx(scipy_stats.t.cdf(-2.0, 10))
    assert fail == pytest.approx(min(scipy_stats.t.sf(-2.0, 10), scipy_stats.t.cdf(4.0, 10)))
    near = Estimate(0.01, math.nan, math.nan, se=0.01, df=10.0)
    assert stats.verdict(Direction.EQUIVALENT, near, 0.03) is Verdict.HOLDS  # P(T < -2) = 0.037 < 0.05
    codes, _, claim = stats.family_decisions([Direction.EQUIVALENT], np.array([0.01]), np.array([0.01]), [10.0], [0.03])
    assert codes.tolist() == [1] and int(claim) == 1
    far = stats.family_decisions([Direction.EQUIVALENT], np.array([0.1]), np.array([0.01]), [10.0], [0.05])
    assert far[0].tolist() == [-1]  # 90% CI [0.082, 0.118] wholly above +0.05
    p = stats.decision_p_values(Direction.GREATER, 0.02, 0.01, 10.0)
    assert p[0] == p[1] == pytest.approx(2 * scipy_stats.t.sf(2.0, 10))


def test_probability_of_improvement_interval_is_a_stratified_bootstrap():
    a, b = np.array([0.7, 0.8, 0.75, 0.6]), np.array([0.65, 0.7, 0.72])
    low, high = stats.probability_of_improvement_ci([a, b], [1, -1], reps=500, seed=3)
    rng = np.random.default_rng(3)  # by hand: each configuration resampled on its own
    pa, pb = a[rng.integers(0, 4, (500, 4))], b[rng.integers(0, 3, (500, 3))]
    diff = pa[:, :, None] - pb[:, None, :]
    values = ((diff > 0) + 0.5 * (diff == 0)).mean(axis=(1, 2))
    assert (low, high) == pytest.approx(tuple(np.quantile(values, [0.025, 0.975])))
    assert low <= stats.probability_of_improvement([a, b], [1, -1]) <= high
    separated = stats.probability_of_improvement_ci([a + 1, b], [1, -1])
    assert separated == (1.0, 1.0)
    assert all(math.isnan(end) for end in stats.probability_of_improvement_ci([a, b[:2]], [1, -1]))


def test_pooled_std_by_hand():
    a, b, one = np.array([1.0, 2.0, 3.0]), np.array([0.0, 4.0]), np.array([9.0])
    # (2 * 1 + 1 * 8) / (2 + 1) = 10 / 3; the one-seed configuration adds nothing
    assert stats.pooled_std([a, b, one]) == pytest.approx(math.sqrt(10 / 3))
    assert math.isnan(stats.pooled_std([one]))


def test_seeds_without_spread_decide():
    same = stats.contrast([np.full(3, 0.5), np.full(3, 0.5)], [1.0, -1.0])
    assert stats.verdict(Direction.GREATER, same) is Verdict.FAILS
    above = stats.contrast([np.full(3, 0.6), np.full(3, 0.5)], [1.0, -1.0])
    assert stats.verdict(Direction.GREATER, above) is Verdict.HOLDS


def test_combined_verdict():
    H, F, I, N, R = Verdict.HOLDS, Verdict.FAILS, Verdict.INCONCLUSIVE, Verdict.NOT_RUN, Verdict.FAILED_RUN  # noqa: E741
    assert stats.combine([H, H]) is H
    assert stats.combine([H, I]) is I
    assert stats.combine([H, N, I]) is N
    assert stats.combine([N, F]) is F
    assert stats.combine([N, R, H]) is R
    assert stats.combine([R, F]) is F
    assert stats.combine([]) is N


def test_every_direction_has_a_stated_rule():
    assert set(stats.VERDICT_RULES) == set(Direction)


def test_equivalence_tost_by_hand():
    """TOST: equivalent iff the 90% t-interval lies inside (-margin, margin)."""
    from benchmarks.reporting.stats import Estimate, Verdict, equivalence

    # value 0.01, se 0.01, df 10: t_{0.95,10} = 1.8125, 90% CI [-0.0081, 0.0281].
    near = Estimate(0.01, math.nan, math.nan, se=0.01, df=10.0)
    assert equivalence(near, margin=0.03) is Verdict.HOLDS
    assert equivalence(near, margin=0.02) is Verdict.INCONCLUSIVE  # 0.0281 > 0.02
    far = Estimate(0.1, math.nan, math.nan, se=0.01, df=10.0)  # CI [0.0819, 0.1181]
    assert equivalence(far, margin=0.05) is Verdict.FAILS
    assert equivalence(Estimate(0.0, math.nan, math.nan), margin=0.05) is Verdict.INCONCLUSIVE


def test_equivalence_tost_size_at_margin():
    """At a true effect exactly at the margin TOST calls "equivalent" at most alpha of the time."""
    from benchmarks.reporting.stats import equivalence_decisions

    rng = np.random.default_rng(0)
    n, margin, draws = 5, 0.5, 20_000
    a = rng.normal(margin, 1.0, (draws, n))
    b = rng.normal(0.0, 1.0, (draws, n))
    value = a.mean(1) - b.mean(1)
    va, vb = a.var(1, ddof=1) / n, b.var(1, ddof=1) / n
    se = np.sqrt(va + vb)
    df = (va + vb) ** 2 / (va**2 / (n - 1) + vb**2 / (n - 1))
    rate = (equivalence_decisions(value, se, df, margin) == 1).mean()
    assert rate <= 0.05 + 3 * math.sqrt(0.05 * 0.95 / draws)
