"""Statistics over seeds: summaries, confidence intervals, tests and the claims' verdict rules.

Pure functions on arrays (like rliable): nothing here knows how results are stored.

**Summaries of one configuration** (the leaderboard, the figures' bands): mean, std, the
interquartile mean (IQM, :func:`iqm`: the mean of the middle 50% of seeds,
:func:`scipy.stats.trim_mean` with 25% cut from each end, robust to one diverged seed) and
Student's t-interval of the mean (:func:`mean_ci`: mean -+ t_{0.975, n-1} s / sqrt(n)), the
one-configuration case of the verdicts' statistic below. A percentile bootstrap of the mean is
not used: at 3 seeds its "95%" interval covers the true mean in only about 75% of normal samples
(the resampled means of 3 values cannot show the spread of their mean), 90% at 10, where the
t-interval covers 95% (``tests/test_stats.py`` simulates both). These describe; they decide nothing.

**Comparisons** (the claims' verdicts) use Welch's t for a contrast of configuration means
(:func:`contrast`: A - B, a difference of differences, or one configuration against a
threshold): the estimate sum_i w_i mean_i - reference, its standard error
sqrt(sum_i w_i^2 s_i^2 / n_i) and the Welch-Satterthwaite degrees of freedom
(sum_i v_i)^2 / sum_i v_i^2 / (n_i - 1) with v_i = w_i^2 s_i^2 / n_i. Why Welch and not the
bootstrap: with 3-10 seeds a percentile bootstrap of a difference is far too narrow (measured on
null pairs drawn from one normal distribution, it was decisive in 19-21% of draws at 3 seeds, 12%
at 5 and 9% at 10, against the 5% a 95% interval promises), because resampling 3 values cannot
show the spread of their mean. Colas, Sigaud and Oudeyer (2018, "How many random seeds?
Statistical power analysis in deep reinforcement learning experiments") compare the t-test,
Welch's t-test and the bootstrap on RL returns and recommend Welch's test at small sample sizes:
it keeps its false-positive rate near the nominal level where the bootstrap does not, without
assuming equal variances (configurations of one method can differ a lot in spread, e.g. an
ablation with one diverged seed). Agarwal et al. (2021, "Deep reinforcement learning at the edge
of the statistical precipice", rliable) make the same point about few-run point estimates, and
contribute the probability of improvement P(A > B) reported beside each effect
(:func:`probability_of_improvement`) with its stratified-bootstrap interval
(:func:`probability_of_improvement_ci`: each configuration's seeds resampled on their own, as
rliable resamples runs within each task), shown only where every configuration has at least
:data:`MIN_SEEDS_FOR_INTERVAL` seeds. Welch's test is exact for one configuration against a
threshold (it is then Student's one-sample t) and slightly conservative for two configurations with
equal variances and very few seeds (exact size 3.5% at 3 seeds per configuration, 4.4% at 5,
4.85% at 10), and near nominal when the variances differ (simulated 5.7%, 5.6% and 5.0% with
variances 16x apart): ``tests/test_stats.py`` simulates this. Student's pooled t would be exact at
equal variances but reached 8% at 3 seeds with variances 16x apart. A permutation test was rejected: with 3 seeds per
configuration it has 20 distinct relabellings, so its smallest two-sided p is 0.1 and it could
never be decisive at 5%.

**Verdicts** (:data:`VERDICT_RULES`, :data:`CLAIM_RULE`). Each directional comparison tests its
boundary (0, the threshold, or -margin for non-inferiority) with a two-sided Welch test; the sign
of the effect says whether a decisive result is "holds" or "fails". An equivalence comparison
(:attr:`Direction.EQUIVALENT`) is Schuirmann's TOST at 90% (:func:`equivalence_decisions`). Every
claim of the report says that *all* its comparisons hold, so its two readings answer two different
null hypotheses and take two different rules (:func:`family_decisions`):

- "holds" (every comparison holds) is an intersection-union test (Berger 1982): its null is that
  at least one comparison's effect is on the wrong side of its boundary, and the claim can only
  read "holds" if that comparison, too, is decisive at its own unadjusted level 0.05, which happens
  at most 5% of the time whatever the others do. No multiplicity adjustment is needed (and Holm
  here would only cost power: it asks the weakest comparison for p < 0.05 / m instead of 0.05).
- "fails" (some comparison fails) is a union-intersection statement: any one of m comparisons may
  make it, so the comparisons' p-values are adjusted by Holm's step-down method (:func:`holm`)
  and a comparison fails only with a Holm-adjusted p below 0.05; the probability that a claim
  whose comparisons all truly go its way (or sit at their boundary) reads "fails" is then at most
  5% (Holm 1979).

With one comparison both rules are exactly "the 95% CI excludes the boundary". ``tests/test_calibration.py``
simulates every rule through these functions (:mod:`benchmarks.reporting.calibration` prints the table).

**Power is prospective.** The report never sizes seeds from an observed effect (power computed
from the effect one is trying to judge says nothing the p-value did not): the minimum detectable
effect (:func:`minimum_detectable_effect`) and the seeds needed (:func:`seeds_to_detect`) are
computed from the pooled seed-to-seed standard deviation of the configurations compared
(:func:`pooled_std`, a nuisance parameter, not the effect) and from *declared* effect sizes (for
accuracy statistics 0.03 and 0.05, the claims module's ``DECLARED_EFFECTS``), at the level of the
rule that would read "holds" (0.05: the intersection-union test needs no adjustment). They
describe what the design can see; an inconclusive comparison is never evidence of no effect (only
an equivalence test, :attr:`Direction.EQUIVALENT`, can show "no effect larger than the margin").
Power is computed by simulating Welch's test (:func:`welch_power`), whose df are estimated.

A configuration with fewer than two seeds has no standard deviation: its comparisons have no
interval (NaN) and are inconclusive.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats as scipy_stats

CONFIDENCE = 0.95
"""Level of every confidence interval in the report."""
ALPHA = 1.0 - CONFIDENCE
"""Family-wise error rate of a claim's decisive comparisons (two-sided)."""
POWER = 0.8
"""Power at which the minimum detectable effect and the seeds needed are computed."""
MAX_SEEDS = 10_000
"""Largest number of seeds :func:`seeds_to_detect` searches (beyond it: None)."""
IQM_CUT = 0.25
"""Fraction of seeds cut from each end for the interquartile mean."""


def iqm(values: Sequence[float] | np.ndarray) -> float:
    """Interquartile mean: ``trim_mean(values, 0.25)`` (the plain mean for fewer than 4 values)."""
    array = np.asarray(values, dtype=np.float64)
    return float(scipy_stats.trim_mean(array, IQM_CUT)) if array.size else math.nan


def std(values: Sequence[float] | np.ndarray) -> float:
    """Sample standard deviation (ddof = 1) as the papers' shaded bands; NaN for one value."""
    array = np.asarray(values, dtype=np.float64)
    return float(array.std(ddof=1)) if array.size > 1 else math.nan


def mean_ci(values: np.ndarray, axis: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Student's t-interval of the mean of ``values`` along ``axis`` (seeds): mean -+
    t_{(1+CONFIDENCE)/2, n-1} s / sqrt(n), s with ddof = 1; NaN with fewer than 2 seeds; a point for
    seeds without spread. Vectorised: a (seeds, points) array gives one interval per point."""
    array = np.moveaxis(np.asarray(values, dtype=np.float64), axis, 0)
    n = array.shape[0]
    if n < 2:
        return np.full(array.shape[1:], math.nan), np.full(array.shape[1:], math.nan)
    mean = array.mean(axis=0)
    se = array.std(axis=0, ddof=1) / math.sqrt(n)
    return t_interval(mean, se, np.full(mean.shape, n - 1.0))


@dataclass(frozen=True)
class SeedSummary:
    """One configuration's statistic over its seeds."""

    n: int
    """Number of seeds."""
    mean: float
    std: float
    """Sample standard deviation (ddof = 1); NaN for one seed."""
    ci_low: float
    """Lower end of the 95% t-interval of the mean; NaN for one seed."""
    ci_high: float
    iqm: float
    """Interquartile mean over seeds."""


def summarize(values: Sequence[float] | np.ndarray) -> SeedSummary:
    """Mean, std, t-interval of the mean and IQM of one statistic over seeds."""
    array = np.asarray(values, dtype=np.float64)
    if array.size == 0:
        raise ValueError("cannot summarise zero seeds")
    low, high = mean_ci(array)
    return SeedSummary(
        n=int(array.size),
        mean=float(array.mean()),
        std=std(array),
        ci_low=float(low),
        ci_high=float(high),
        iqm=iqm(array),
    )


@dataclass(frozen=True)
class Estimate:
    """A contrast of configuration means with its Welch t-interval."""

    value: float
    """sum_i w_i mean(sample_i) - reference."""
    ci_low: float
    """NaN when a sample has fewer than two seeds."""
    ci_high: float
    se: float = math.nan
    """Standard error of ``value``: sqrt(sum_i w_i^2 s_i^2 / n_i)."""
    df: float = math.nan
    """Welch-Satterthwaite degrees of freedom (inf when the standard error is 0)."""


def welch(
    means: np.ndarray, variances: np.ndarray, counts: np.ndarray, weights: Sequence[float] | np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(sum_i w_i mean_i, its standard error, Welch-Satterthwaite df), vectorised.

    ``means``, ``variances`` (ddof = 1) and ``counts`` have the groups on their last axis, any
    leading axes (e.g. simulated draws) are kept. A group with fewer than two seeds gives NaN
    standard error and df; a standard error of 0 gives df = inf.
    """
    w = np.asarray(weights, dtype=np.float64)
    means = np.asarray(means, dtype=np.float64)
    counts = np.asarray(counts, dtype=np.float64)
    parts = w**2 * np.asarray(variances, dtype=np.float64) / counts
    value = (w * means).sum(axis=-1)
    se2 = parts.sum(axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        denominator = (parts**2 / (counts - 1)).sum(axis=-1)
        df = np.where(se2 > 0, se2**2 / denominator, np.inf)
    few = (counts < 2).any(axis=-1)
    se = np.where(few, np.nan, np.sqrt(se2))
    return value, se, np.where(few, np.nan, df)


def t_interval(
    value: np.ndarray, se: np.ndarray, df: np.ndarray, confidence: float = CONFIDENCE
) -> tuple[np.ndarray, np.ndarray]:
    """The two-sided t-interval value -+ t_{(1+confidence)/2, df} se (NaN where se is NaN)."""
    with np.errstate(invalid="ignore"):
        half = np.where(np.asarray(se) == 0, 0.0, scipy_stats.t.ppf(0.5 + confidence / 2, df) * se)
    return np.asarray(value - half), np.asarray(value + half)


def t_p_value(value: np.ndarray, se: np.ndarray, df: np.ndarray, boundary: float | np.ndarray = 0.0) -> np.ndarray:
    """Two-sided p of Welch's test of "effect = boundary" (NaN where se is NaN; 0 where se is 0:
    seeds without spread decide, and an effect exactly at the boundary then fails a strict claim)."""
    distance = np.asarray(value, dtype=np.float64) - boundary
    se = np.asarray(se, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.abs(distance) / se
        p = 2.0 * scipy_stats.t.sf(t, df)
    p = np.where(se == 0, 0.0, p)
    return np.where(np.isnan(se), np.nan, p)


def holm(p_values: np.ndarray) -> np.ndarray:
    """Holm's step-down adjusted p-values along the last axis (vectorised).

    The i-th smallest of m p-values is multiplied by m - i + 1 (i from 1), made non-decreasing
    in that order and capped at 1; rejecting every adjusted p below alpha keeps the family-wise
    error at alpha. A NaN p (no test) counts as 1: it stays in the family and is never rejected.
    """
    p = np.nan_to_num(np.asarray(p_values, dtype=np.float64), nan=1.0)
    m = p.shape[-1]
    order = np.argsort(p, axis=-1, kind="stable")
    ranked = np.take_along_axis(p, order, axis=-1) * (m - np.arange(m))
    ranked = np.minimum(np.maximum.accumulate(ranked, axis=-1), 1.0)
    adjusted = np.empty_like(ranked)
    np.put_along_axis(adjusted, order, ranked, axis=-1)
    return adjusted


def contrast(
    samples: Sequence[np.ndarray], weights: Sequence[float], reference: float = 0.0, confidence: float = CONFIDENCE
) -> Estimate:
    """``sum_i weights[i] * mean(samples[i]) - reference`` and its Welch t-interval at ``confidence``.

    Two samples with weights (+1, -1) give the difference of means (A - B); four with
    (+1, -1, -1, +1) a difference of differences (does a gap grow?); one sample with weight 1 and
    a reference tests a single configuration against a threshold (Student's one-sample t).
    """
    if len(samples) != len(weights) or not samples:
        raise ValueError("contrast needs one weight per sample and at least one sample")
    arrays = [np.asarray(sample, dtype=np.float64) for sample in samples]
    if any(array.size == 0 for array in arrays):
        raise ValueError("contrast of an empty sample")
    means = np.array([array.mean() for array in arrays])
    variances = np.array([array.var(ddof=1) if array.size > 1 else math.nan for array in arrays])
    counts = np.array([array.size for array in arrays])
    value, se, df = welch(means, variances, counts, weights)
    low, high = t_interval(value - reference, se, df, confidence)
    return Estimate(float(value - reference), float(low), float(high), float(se), float(df))


def p_value(estimate: Estimate, boundary: float = 0.0) -> float:
    """Two-sided p of Welch's test of "effect = boundary" for one :class:`Estimate`."""
    return float(t_p_value(estimate.value, estimate.se, estimate.df, boundary))


class Direction(enum.StrEnum):
    """What a claim says about its contrast (effect = contrast - reference)."""

    GREATER = "greater"
    """The effect is positive (A > B)."""
    LESS = "less"
    """The effect is negative (A < B)."""
    AT_LEAST = "at_least"
    """A is not worse than B (A >= B): the effect is not negative beyond the margin."""
    EQUIVALENT = "equivalent"
    """A and B are equivalent: |effect| < margin, by TOST at 90% (:func:`equivalence_decisions`)."""


def boundary(direction: Direction, margin: float = 0.0) -> float:
    """The effect a directional comparison tests against: -margin for non-inferiority, else 0
    (an equivalence comparison tests both -margin and +margin: :func:`decision_p_values`)."""
    return -margin if direction is Direction.AT_LEAST else 0.0


class Verdict(enum.StrEnum):
    HOLDS = "holds"
    FAILS = "fails"
    INCONCLUSIVE = "inconclusive"
    BUDGET_TOO_SMALL = "budget too small"
    """The claim's mechanism could not show at the budget its runs had (see the claim's rule)."""
    FAILED_RUN = "failed run"
    """A run the comparison needs failed (its traceback is stored); nothing to judge."""
    NOT_RUN = "not run"


VERDICT_RULES: dict[Direction, str] = {
    Direction.GREATER: (
        "A > B holds if Welch's two-sided test rejects effect = 0 at its own level (p < 0.05, no adjustment) with a "
        "positive effect, fails if it rejects with a negative effect and its Holm-adjusted p (over the claim's "
        "comparisons) is below 0.05, and is inconclusive otherwise; alone in its claim: holds if the 95% CI lies "
        "above 0, fails if it lies below 0"
    ),
    Direction.LESS: (
        "A < B holds if Welch's two-sided test rejects effect = 0 (p < 0.05, no adjustment) with a negative effect, "
        "fails if it rejects with a positive effect and its Holm-adjusted p is below 0.05, and is inconclusive "
        "otherwise"
    ),
    Direction.AT_LEAST: (
        "A >= B (non-inferiority within the claim's declared margin) holds if Welch's test rejects effect = -margin "
        "(p < 0.05, no adjustment) with the effect above -margin, fails if it rejects with the effect below -margin "
        "and its Holm-adjusted p is below 0.05, and is inconclusive otherwise; alone in its claim: holds if the 95% "
        "CI's lower end is above -margin, fails if its upper end is below -margin"
    ),
    Direction.EQUIVALENT: (
        "A = B (equivalence within the claim's declared margin, Schuirmann's TOST) holds if the 90% Welch interval "
        "lies inside (-margin, +margin) (both one-sided tests at 0.05 reject, no adjustment), fails if that interval "
        "lies wholly beyond one end of the margin and the one-sided p of that side, Holm-adjusted, is below 0.05, "
        "and is inconclusive otherwise"
    ),
}
"""The rule behind each comparison's verdict, stated once in the report. Any direction is
inconclusive when a configuration has fewer than two seeds (no CI), and "not run" when its runs are
missing."""

CLAIM_RULE = (
    "A claim says that every one of its comparisons holds. It holds if every comparison holds, each at its "
    "own unadjusted level 0.05: an intersection-union test, which reads holds wrongly at most 5% of the time "
    "because the one comparison that is truly on the wrong side would itself have to be decisive, whatever the "
    "others do; no adjustment is needed. It fails if any comparison fails with a Holm-adjusted p below 0.05 "
    "(Holm over the claim's deciding comparisons), so a claim whose comparisons all truly go its way reads fails "
    "at most 5% of the time. Otherwise it is inconclusive."
)
"""How a claim's comparison verdicts combine (:func:`family_decisions`, :func:`combine`)."""

_CODES = {1: Verdict.HOLDS, -1: Verdict.FAILS, 0: Verdict.INCONCLUSIVE}


def _one_sided(t: np.ndarray, df: np.ndarray, se: np.ndarray, upper: bool) -> np.ndarray:
    """P(T > t) (upper) or P(T < t), with se = 0 deciding (p 0 or 1) and NaN se giving NaN."""
    with np.errstate(invalid="ignore"):
        p = scipy_stats.t.sf(t, df) if upper else scipy_stats.t.cdf(t, df)
    p = np.where(se == 0, np.where((t > 0) if upper else (t < 0), 0.0, 1.0), p)
    return np.where(np.isnan(se), np.nan, p)


def decision_p_values(
    direction: Direction, value: np.ndarray, se: np.ndarray, df: np.ndarray, margin: float | np.ndarray = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """(p of the test whose rejection reads "holds", p of the test whose rejection reads "fails"),
    vectorised.

    Directional comparisons: both are the two-sided p at the boundary (:func:`t_p_value`); the sign
    of the effect says which reading a rejection gives. Equivalence: "holds" takes TOST's p, the
    larger of the one-sided p's of "effect <= -margin" and "effect >= +margin"; "fails" the smaller of
    the one-sided p's of "effect <= +margin" (against "above") and "effect >= -margin" (against "below")."""
    value = np.asarray(value, dtype=np.float64)
    se = np.asarray(se, dtype=np.float64)
    if direction is not Direction.EQUIVALENT:
        p = t_p_value(value, se, df, boundary(direction, float(margin)))
        return p, p
    margin = np.asarray(margin, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        above_low = (value + margin) / se  # t of "effect > -margin"
        below_high = (value - margin) / se  # t of "effect < +margin"
    hold = np.maximum(_one_sided(above_low, df, se, True), _one_sided(below_high, df, se, False))
    fail = np.minimum(_one_sided(below_high, df, se, True), _one_sided(above_low, df, se, False))
    return hold, fail


def _claimed_sign(direction: Direction, value: np.ndarray, margin: float | np.ndarray) -> np.ndarray:
    """The sign of the distance from the boundary in the claimed direction (+1: the claimed side)."""
    value = np.asarray(value, dtype=np.float64)
    distance = value + np.asarray(margin, dtype=np.float64) if direction is Direction.AT_LEAST else value
    return np.sign(-distance if direction is Direction.LESS else distance)


def family_decisions(
    directions: Sequence[Direction],
    value: np.ndarray,
    se: np.ndarray,
    df: np.ndarray,
    margins: Sequence[float] | np.ndarray | None = None,
    alpha: float = ALPHA,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The comparisons of one all-must-hold claim, vectorised over leading axes: (codes +1 holds /
    -1 fails / 0 inconclusive per comparison, the Holm-adjusted "fails" p per comparison, the
    claim's code), by :data:`CLAIM_RULE`.

    ``value``, ``se`` and ``df`` have the m comparisons on their last axis (``directions`` and
    ``margins`` give one per comparison). A comparison holds when its own unadjusted test reads
    holds (intersection-union: no adjustment), fails when its "fails" p, Holm-adjusted over the m
    comparisons, is below ``alpha`` in the failing direction; the claim holds if every comparison
    holds, fails if any fails, and is inconclusive otherwise. A NaN se (fewer than two seeds) is
    inconclusive and stays in Holm's family with p = 1."""
    value = np.asarray(value, dtype=np.float64)
    se = np.asarray(se, dtype=np.float64)
    df = np.asarray(df, dtype=np.float64)
    m = value.shape[-1]
    if len(directions) != m:
        raise ValueError(f"family_decisions needs one direction per comparison ({m}), got {len(directions)}")
    margins = np.zeros(m) if margins is None else np.asarray(margins, dtype=np.float64)
    holds, fail_p, failing = [], [], []
    for i, direction in enumerate(directions):
        hold_p, p_fail = decision_p_values(direction, value[..., i], se[..., i], df[..., i], margins[i])
        hold_p = np.nan_to_num(hold_p, nan=1.0)
        if direction is Direction.EQUIVALENT:
            holds.append(hold_p < alpha)
            failing.append(np.ones(value.shape[:-1], dtype=bool))
        else:
            sign = _claimed_sign(direction, value[..., i], margins[i])
            holds.append((hold_p < alpha) & (sign > 0))
            failing.append(sign <= 0)  # seeds without spread exactly at the boundary fail a strict claim
        fail_p.append(p_fail)
    adjusted = holm(np.stack(fail_p, axis=-1))
    fails = (adjusted < alpha) & np.stack(failing, axis=-1)
    holding = np.stack(holds, axis=-1)
    codes = np.where(holding, 1, np.where(fails, -1, 0)).astype(int)
    claim = np.where(fails.any(axis=-1), -1, np.where(holding.all(axis=-1), 1, 0)).astype(int)
    return codes, adjusted, claim


def decisions(
    direction: Direction, value: np.ndarray, adjusted_p: np.ndarray, margin: float = 0.0, alpha: float = ALPHA
) -> np.ndarray:
    """+1 (holds), -1 (fails) or 0 (inconclusive) per directional comparison whose p (two-sided, at
    its boundary) is ``adjusted_p``, vectorised: decisive when that p is below ``alpha``, the sign
    of the effect saying which (the rule of a family of one)."""
    if direction is Direction.EQUIVALENT:
        raise ValueError("an equivalence comparison is decided by equivalence_decisions (TOST), not a two-sided p")
    sign = _claimed_sign(direction, np.asarray(value, dtype=np.float64), margin)
    decisive = np.nan_to_num(np.asarray(adjusted_p, dtype=np.float64), nan=1.0) < alpha
    return np.where(decisive, np.where(sign > 0, 1, -1), 0).astype(int)


def verdict(direction: Direction, estimate: Estimate, margin: float = 0.0, adjusted_p: float | None = None) -> Verdict:
    """Apply :data:`VERDICT_RULES` to ``estimate`` alone (a family of one; ``adjusted_p``: a p to
    use instead of its own, for a directional comparison)."""
    if direction is Direction.EQUIVALENT:
        return equivalence(estimate, margin)
    if adjusted_p is None:
        adjusted_p = p_value(estimate, boundary(direction, margin))
    return _CODES[int(decisions(direction, estimate.value, adjusted_p, margin))]


def combine(verdicts: Sequence[Verdict]) -> Verdict:
    """A claim made of several comparisons (each judged by :func:`family_decisions`): fails if any
    fails, else "failed run" if a run it needs failed, else not run if any is missing, holds if all
    hold, inconclusive otherwise (:data:`CLAIM_RULE`)."""
    if Verdict.FAILS in verdicts:
        return Verdict.FAILS
    if Verdict.FAILED_RUN in verdicts:
        return Verdict.FAILED_RUN
    if not verdicts or Verdict.NOT_RUN in verdicts:
        return Verdict.NOT_RUN
    if all(v is Verdict.HOLDS for v in verdicts):
        return Verdict.HOLDS
    return Verdict.INCONCLUSIVE


def change_decisions(
    value: np.ndarray, se: np.ndarray, df: np.ndarray, alpha: float = ALPHA
) -> tuple[np.ndarray, np.ndarray]:
    """``python -m benchmarks.compare``'s rule, vectorised: each configuration's change B - A (its
    Welch estimate, both samples' variances in ``se``) tested against 0 two-sided, the p-values
    Holm-adjusted across the configurations on the last axis: (+1 B higher / -1 B lower / 0 no
    detectable change per configuration, the Holm-adjusted p). The probability that any
    configuration reads changed when none changed is at most ``alpha``."""
    adjusted = holm(t_p_value(value, se, df))
    decisive = adjusted < alpha
    return np.where(decisive, np.sign(np.asarray(value, dtype=np.float64)), 0).astype(int), adjusted


# Equivalence (TOST) -------------------------------------------------------------------------------------
def equivalence_decisions(
    value: np.ndarray, se: np.ndarray, df: np.ndarray, margin: float | np.ndarray, alpha: float = ALPHA
) -> np.ndarray:
    """Schuirmann's two one-sided tests (TOST) of "|effect| < margin", vectorised: +1 (equivalent),
    -1 (not equivalent) or 0 (inconclusive) per estimate.

    Equivalent when both one-sided t-tests at level ``alpha`` reject, i.e. the two-sided
    (1 - 2 alpha) t-interval (90% at alpha = 0.05) lies inside (-margin, margin) (Schuirmann 1987);
    not equivalent when that interval lies wholly above +margin or wholly below -margin (a
    one-sided test at ``alpha`` that the effect is beyond the margin); inconclusive otherwise,
    and wherever the standard error is NaN (a configuration with fewer than two seeds). Each
    decisive reading is wrong at most ``alpha`` of the time at its own boundary.
    """
    value = np.asarray(value, dtype=np.float64)
    low, high = t_interval(value, np.asarray(se, dtype=np.float64), df, confidence=1.0 - 2.0 * alpha)
    margin = np.asarray(margin, dtype=np.float64)
    inside = (low > -margin) & (high < margin)
    outside = (low > margin) | (high < -margin)
    return np.where(inside, 1, np.where(outside, -1, 0)).astype(int)


def equivalence(estimate: Estimate, margin: float, alpha: float = ALPHA) -> Verdict:
    """:func:`equivalence_decisions` for one :class:`Estimate`: "holds" (equivalent within
    +-``margin``), "fails" (shown to differ by more than ``margin``) or "inconclusive"."""
    if not margin > 0:
        raise ValueError(f"an equivalence margin must be positive, got {margin}")
    code = int(equivalence_decisions(estimate.value, estimate.se, estimate.df, margin, alpha))
    return _CODES[code]


# Power -------------------------------------------------------------------------------------------------
def power(effect: np.ndarray, se: np.ndarray, df: np.ndarray, alpha: float = ALPHA) -> np.ndarray:
    """Probability that a two-sided t-test at level ``alpha`` rejects when the true effect (distance
    from the boundary) is ``effect`` and the estimate has standard error ``se`` with ``df`` degrees of
    freedom: P(|T'| > t_{1-alpha/2, df}) with T' noncentral t (noncentrality effect / se)."""
    critical = scipy_stats.t.ppf(1.0 - alpha / 2, df)
    noncentrality = np.asarray(effect, dtype=np.float64) / se
    with np.errstate(invalid="ignore"):
        exact = scipy_stats.nct.sf(critical, df, noncentrality) + scipy_stats.nct.cdf(-critical, df, noncentrality)
    normal = scipy_stats.norm.sf(critical - noncentrality) + scipy_stats.norm.cdf(-critical - noncentrality)
    return np.where(np.isnan(exact), normal, exact)  # scipy's nct gives NaN at thousands of df: normal there


POWER_DRAWS = 10_000
"""Simulated experiments behind :func:`welch_power` (a fixed generator: the same numbers each build)."""
POWER_SEED = 0


def _welch_draws(
    stds: Sequence[float], counts: Sequence[int], weights: Sequence[float], alpha: float, draws: int
) -> tuple[np.ndarray, np.ndarray]:
    """Simulated null experiments: (the contrast's estimation error, the Welch critical distance
    t_{1-alpha/2, df} se) per draw. Each configuration's mean and variance come from their exact
    normal and scaled chi-square laws, so the cost does not grow with the number of seeds."""
    rng = np.random.default_rng(POWER_SEED)
    sigma = np.asarray(stds, dtype=np.float64)
    n = np.asarray(counts, dtype=np.float64)
    means = rng.standard_normal((draws, sigma.size)) * sigma / np.sqrt(n)
    variances = sigma**2 * rng.chisquare(n - 1, size=(draws, sigma.size)) / (n - 1)
    noise, se, df = welch(means, variances, np.broadcast_to(n, means.shape), weights)
    return noise, _t_critical(1.0 - alpha / 2, df) * se


def _t_critical(quantile: float, df: np.ndarray) -> np.ndarray:
    """``scipy.stats.t.ppf(quantile, df)`` for many df at once: exact on 257 points evenly spaced in
    1 / df over the df present, linear in 1 / df between them (smooth there: relative errors below 1e-4)."""
    df = np.asarray(df, dtype=np.float64)
    finite = np.isfinite(df)
    if not finite.any():
        return np.full(df.shape, scipy_stats.norm.ppf(quantile))
    inverse = np.where(finite, 1.0 / np.where(finite, df, 1.0), 0.0)
    grid = np.linspace(inverse.min(), inverse.max(), 257)
    with np.errstate(divide="ignore"):
        values = np.where(grid > 0, scipy_stats.t.ppf(quantile, 1.0 / np.where(grid > 0, grid, 1.0)), 0.0)
    values = np.where(grid > 0, values, scipy_stats.norm.ppf(quantile))
    return np.interp(inverse, grid, values)


def welch_power(
    effect: float,
    stds: Sequence[float],
    counts: Sequence[int],
    weights: Sequence[float],
    alpha: float = ALPHA,
    draws: int = POWER_DRAWS,
) -> float:
    """Probability that the two-sided Welch test at ``alpha`` rejects when the contrast's true
    distance from its boundary is ``effect``, for normal seeds with standard deviations ``stds``
    and ``counts`` seeds per configuration (NaN below two seeds). Simulated: the noncentral t of
    :func:`power` ignores that Welch's df are estimated, which matters at 3 seeds."""
    if min(counts) < 2:
        return math.nan
    noise, critical = _welch_draws(stds, counts, weights, alpha, draws)
    return float((np.abs(effect + noise) > critical).mean())


def minimum_detectable_effect(
    stds: Sequence[float], counts: Sequence[int], weights: Sequence[float], alpha: float = ALPHA, target: float = POWER
) -> float:
    """The smallest |effect| (distance from the boundary) that the two-sided Welch test at ``alpha``
    detects with probability ``target`` (:func:`welch_power`), with ``counts`` seeds and standard
    deviations ``stds`` per configuration; NaN if a configuration has fewer than two seeds, 0 if
    every std is 0."""
    if min(counts) < 2 or not all(math.isfinite(s) for s in stds):
        return math.nan
    if not any(stds):
        return 0.0
    noise, critical = _welch_draws(stds, counts, weights, alpha, POWER_DRAWS)

    def detected(effect: float) -> float:
        return float((np.abs(effect + noise) > critical).mean())

    low, high = 0.0, float(np.median(critical))
    while detected(high) < target:
        low, high = high, 2 * high
    for _ in range(30):  # bisection to a relative precision far under the report's 3 digits
        middle = (low + high) / 2
        low, high = (middle, high) if detected(middle) < target else (low, middle)
    return high


def seeds_to_detect(
    effect: float, stds: Sequence[float], weights: Sequence[float], alpha: float = ALPHA, target: float = POWER
) -> int | None:
    """The smallest number of seeds per configuration (>= 2) at which the two-sided Welch test at
    ``alpha`` detects ``effect`` (distance from the boundary) with probability ``target``
    (:func:`welch_power`), the standard deviations being ``stds``; None beyond :data:`MAX_SEEDS`
    (or for a zero effect)."""
    if not math.isfinite(effect) or effect == 0 or not all(math.isfinite(s) for s in stds):
        return None
    if not any(stds):
        return 2

    def enough(seeds: int) -> bool:
        return welch_power(abs(effect), stds, [seeds] * len(stds), weights, alpha) >= target

    # The noncentral t with the population's Welch df overstates the power a little (it takes the
    # df as known), so its answer is a lower bound: find it by bisection, step up, then bisect.
    variances = np.asarray(stds, dtype=np.float64) ** 2

    def roughly_enough(seeds: int) -> bool:
        _, se, df = welch(np.zeros(variances.size), variances, np.full(variances.size, seeds), weights)
        return bool(power(abs(effect), se, df, alpha) >= target)

    if not roughly_enough(MAX_SEEDS):
        return None
    low, high = 1, MAX_SEEDS
    while high - low > 1:
        middle = (low + high) // 2
        low, high = (low, middle) if roughly_enough(middle) else (middle, high)
    low = high - 1
    step = 1
    while not enough(high):  # enough(high) and not enough(low) once the loop ends
        if high == MAX_SEEDS:
            return None
        low, high = high, min(high + step, MAX_SEEDS)
        step *= 2
    while high - low > 1:
        middle = (low + high) // 2
        low, high = (low, middle) if enough(middle) else (middle, high)
    return high


def probability_of_improvement(
    samples: Sequence[np.ndarray], weights: Sequence[float], reference: float = 0.0, direction: Direction | None = None
) -> float:
    """P(sum_i w_i X_i > reference) for one seed X_i drawn from each configuration, ties counting
    half (rliable's probability of improvement; for A - B it is the Mann-Whitney U / (n_A n_B)).
    Every combination of seeds is enumerated. For :attr:`Direction.LESS` it is P(... < reference):
    the probability that the claimed order shows on one draw of seeds."""
    grids = np.meshgrid(*[np.asarray(sample, dtype=np.float64) for sample in samples], indexing="ij")
    value = sum(w * grid for w, grid in zip(weights, grids, strict=True)) - reference
    if direction is Direction.LESS:
        value = -value
    return float(((value > 0) + 0.5 * (value == 0)).mean())


MIN_SEEDS_FOR_INTERVAL = 3
"""Fewest seeds per configuration for which P(improvement) gets a bootstrap interval (below it, the
resampled seeds of a configuration take too few distinct values to show anything)."""
BOOTSTRAP_REPS = 2000
"""Resamples of :func:`probability_of_improvement_ci` (a fixed generator: the same interval each build)."""
BOOTSTRAP_SEED = 0
_BOOTSTRAP_CELLS = 2_000_000
"""Largest number of (resample, seed combination) cells evaluated at once (memory bound)."""


def probability_of_improvement_ci(
    samples: Sequence[np.ndarray],
    weights: Sequence[float],
    reference: float = 0.0,
    direction: Direction | None = None,
    confidence: float = CONFIDENCE,
    reps: int = BOOTSTRAP_REPS,
    seed: int = BOOTSTRAP_SEED,
) -> tuple[float, float]:
    """Stratified-bootstrap percentile interval of :func:`probability_of_improvement` (rliable's
    interval for it, Agarwal et al. 2021): each configuration's seeds are resampled with
    replacement on their own (the strata), P(improvement) is recomputed on every resample, and the
    (1 -+ confidence) / 2 quantiles of those values are the interval. (NaN, NaN) when a
    configuration has fewer than :data:`MIN_SEEDS_FOR_INTERVAL` seeds. Like every percentile
    bootstrap at a handful of seeds the interval is narrower than its nominal level: it shows the
    spread of P(improvement), it decides nothing."""
    arrays = [np.asarray(sample, dtype=np.float64) for sample in samples]
    if not arrays or min(array.size for array in arrays) < MIN_SEEDS_FOR_INTERVAL:
        return math.nan, math.nan
    rng = np.random.default_rng(seed)
    picks = [array[rng.integers(0, array.size, size=(reps, array.size))] for array in arrays]
    k = len(arrays)
    cells = int(np.prod([array.size for array in arrays]))
    chunk = max(1, _BOOTSTRAP_CELLS // cells)
    values = np.empty(reps)
    for start in range(0, reps, chunk):
        stop = min(reps, start + chunk)
        total = np.zeros((stop - start, *(array.size for array in arrays)))
        for i, (weight, pick) in enumerate(zip(weights, picks, strict=True)):
            shape = (stop - start,) + (1,) * i + (arrays[i].size,) + (1,) * (k - i - 1)
            total = total + weight * pick[start:stop].reshape(shape)
        total = total - reference
        if direction is Direction.LESS:
            total = -total
        values[start:stop] = ((total > 0) + 0.5 * (total == 0)).reshape(stop - start, -1).mean(axis=1)
    low, high = np.quantile(values, [(1 - confidence) / 2, (1 + confidence) / 2])
    return float(low), float(high)


def pooled_std(samples: Sequence[np.ndarray]) -> float:
    """The pooled seed-to-seed standard deviation of several configurations:
    sqrt(sum_i (n_i - 1) s_i^2 / sum_i (n_i - 1)) over the configurations with at least two seeds;
    NaN if none has two. The nuisance parameter of prospective power: it says how noisy one seed is,
    not how large any effect is."""
    arrays = [np.asarray(sample, dtype=np.float64) for sample in samples if np.size(sample) > 1]
    dof = sum(array.size - 1 for array in arrays)
    if dof == 0:
        return math.nan
    return math.sqrt(sum((array.size - 1) * array.var(ddof=1) for array in arrays) / dof)
