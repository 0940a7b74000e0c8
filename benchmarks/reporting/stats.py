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
(:func:`probability_of_improvement`); their stratified bootstrap is for aggregates over many tasks,
which one data set's claims are not. Welch's test is exact for one configuration against a
threshold (it is then Student's one-sample t) and slightly conservative for two configurations with
equal variances and very few seeds (exact size 3.5% at 3 seeds per configuration, 4.4% at 5,
4.85% at 10), and near nominal when the variances differ (simulated 5.7%, 5.6% and 5.0% with
variances 16x apart): ``tests/test_stats.py`` simulates this. Student's pooled t would be exact at
equal variances but reached 8% at 3 seeds with variances 16x apart. A permutation test was rejected: with 3 seeds per
configuration it has 20 distinct relabellings, so its smallest two-sided p is 0.1 and it could
never be decisive at 5%.

**Verdicts** (:data:`VERDICT_RULES`). Each comparison tests its boundary (0, the threshold, or
-margin for non-inferiority) with a two-sided Welch test; the sign of the effect says whether a
decisive result is "holds" or "fails". A claim is a family of comparisons, so the p-values of one
claim's comparisons are adjusted by Holm's step-down method (:func:`holm`), which keeps the
probability of any wrong decisive comparison in the family at or below 5% (Holm 1979). With one
comparison the rule is exactly "the 95% CI excludes the boundary". For a comparison left
inconclusive the report gives the smallest effect the seeds at hand would detect with 80% power
(:func:`minimum_detectable_effect`) and the seeds per configuration that would detect the
observed effect (:func:`seeds_to_detect`), so "inconclusive" reads as "no effect" or as "too few
seeds". Power is computed from the noncentral t distribution with the observed standard
deviations taken as the true ones, at the Bonferroni level alpha / m of a family of m comparisons
(the first step of Holm's method: detectable whatever the other comparisons do).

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


def boundary(direction: Direction, margin: float = 0.0) -> float:
    """The effect a comparison tests against: -margin for non-inferiority, else 0."""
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
        "A > B holds if Welch's test rejects effect = 0 (Holm-adjusted p < 0.05) with a positive effect, fails if "
        "it rejects with a negative effect, and is inconclusive otherwise; alone in its claim: holds if the 95% CI "
        "lies above 0, fails if it lies below 0"
    ),
    Direction.LESS: (
        "A < B holds if Welch's test rejects effect = 0 (Holm-adjusted p < 0.05) with a negative effect, fails if "
        "it rejects with a positive effect, and is inconclusive otherwise"
    ),
    Direction.AT_LEAST: (
        "A >= B (non-inferiority within the margin) holds if Welch's test rejects effect = -margin "
        "(Holm-adjusted p < 0.05) with the effect above -margin, fails if it rejects with the effect below "
        "-margin, and is inconclusive otherwise; alone in its claim: holds if the 95% CI's lower end is above "
        "-margin, fails if its upper end is below -margin"
    ),
}
"""The rule behind each verdict, stated once in the report. Any direction is inconclusive when a
configuration has fewer than two seeds (no CI), and "not run" when its runs are missing."""

_CODES = {1: Verdict.HOLDS, -1: Verdict.FAILS, 0: Verdict.INCONCLUSIVE}


def decisions(
    direction: Direction, value: np.ndarray, adjusted_p: np.ndarray, margin: float = 0.0, alpha: float = ALPHA
) -> np.ndarray:
    """+1 (holds), -1 (fails) or 0 (inconclusive) per comparison, vectorised (:data:`VERDICT_RULES`)."""
    distance = np.asarray(value, dtype=np.float64) - boundary(direction, margin)
    claimed = -distance if direction is Direction.LESS else distance
    decisive = np.nan_to_num(np.asarray(adjusted_p, dtype=np.float64), nan=1.0) < alpha
    return np.where(decisive, np.where(claimed > 0, 1, -1), 0).astype(int)


def verdict(direction: Direction, estimate: Estimate, margin: float = 0.0, adjusted_p: float | None = None) -> Verdict:
    """Apply :data:`VERDICT_RULES` to ``estimate``; ``adjusted_p`` is its Holm-adjusted p in its
    claim's family (None: a family of one, its own p)."""
    if adjusted_p is None:
        adjusted_p = p_value(estimate, boundary(direction, margin))
    return _CODES[int(decisions(direction, estimate.value, adjusted_p, margin))]


def combine(verdicts: Sequence[Verdict]) -> Verdict:
    """A claim made of several (Holm-adjusted) comparisons: fails if any fails, else "failed run" if
    a run it needs failed, else not run if any is missing, holds if all hold, inconclusive otherwise."""
    if Verdict.FAILS in verdicts:
        return Verdict.FAILS
    if Verdict.FAILED_RUN in verdicts:
        return Verdict.FAILED_RUN
    if not verdicts or Verdict.NOT_RUN in verdicts:
        return Verdict.NOT_RUN
    if all(v is Verdict.HOLDS for v in verdicts):
        return Verdict.HOLDS
    return Verdict.INCONCLUSIVE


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
