"""Statistics over seeds: summaries, bootstrap confidence intervals and the claims' verdict rules.

Every interval is a percentile bootstrap from :func:`scipy.stats.bootstrap` with
:data:`N_RESAMPLES` resamples drawn from a generator seeded with :data:`BOOTSTRAP_SEED`, so a
report rebuilt from the same results has the same numbers. Seeds of different configurations are
independent training runs, so a difference between configurations is bootstrapped unpaired (each
configuration's seeds resampled on their own). A configuration with fewer than two seeds has no
interval (NaN), and a claim that needs it is inconclusive.

The interquartile mean (IQM, :func:`iqm`) is the mean of the middle 50% of seeds
(:func:`scipy.stats.trim_mean` with 25% cut from each end), robust to one diverged seed.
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
N_RESAMPLES = 10_000
"""Bootstrap resamples per interval."""
BOOTSTRAP_SEED = 0
"""Seed of the bootstrap's generator (fixed: rebuilding the report gives the same intervals)."""
IQM_CUT = 0.25
"""Fraction of seeds cut from each end for the interquartile mean."""


def _generator() -> np.random.Generator:
    return np.random.default_rng(BOOTSTRAP_SEED)


def iqm(values: Sequence[float] | np.ndarray) -> float:
    """Interquartile mean: ``trim_mean(values, 0.25)`` (the plain mean for fewer than 4 values)."""
    array = np.asarray(values, dtype=np.float64)
    return float(scipy_stats.trim_mean(array, IQM_CUT)) if array.size else math.nan


def std(values: Sequence[float] | np.ndarray) -> float:
    """Sample standard deviation (ddof = 1) as the papers' shaded bands; NaN for one value."""
    array = np.asarray(values, dtype=np.float64)
    return float(array.std(ddof=1)) if array.size > 1 else math.nan


def mean_ci(values: np.ndarray, axis: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Bootstrap CI of the mean of ``values`` along ``axis`` (seeds); NaN with fewer than 2 seeds.

    Vectorised: a (seeds, points) array gives one interval per point in one call.
    """
    array = np.asarray(values, dtype=np.float64)
    shape = array.shape[:axis] + array.shape[axis + 1 :]
    if array.shape[axis] < 2:
        return np.full(shape, math.nan), np.full(shape, math.nan)
    result = scipy_stats.bootstrap(
        (array,),
        np.mean,
        axis=axis,
        n_resamples=N_RESAMPLES,
        confidence_level=CONFIDENCE,
        method="percentile",
        vectorized=True,
        rng=_generator(),
    )
    return np.asarray(result.confidence_interval.low), np.asarray(result.confidence_interval.high)


@dataclass(frozen=True)
class SeedSummary:
    """One configuration's statistic over its seeds."""

    n: int
    """Number of seeds."""
    mean: float
    std: float
    """Sample standard deviation (ddof = 1); NaN for one seed."""
    ci_low: float
    """Lower end of the 95% bootstrap CI of the mean; NaN for one seed."""
    ci_high: float
    iqm: float
    """Interquartile mean over seeds."""


def summarize(values: Sequence[float] | np.ndarray) -> SeedSummary:
    """Mean, std, bootstrap CI of the mean and IQM of one statistic over seeds."""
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
    """A contrast of configuration means with its bootstrap CI."""

    value: float
    """sum_i w_i mean(sample_i) - reference."""
    ci_low: float
    """NaN when a sample has fewer than two seeds."""
    ci_high: float


def contrast(samples: Sequence[np.ndarray], weights: Sequence[float], reference: float = 0.0) -> Estimate:
    """``sum_i weights[i] * mean(samples[i]) - reference`` and its unpaired bootstrap CI.

    Two samples with weights (+1, -1) give the difference of means (A - B); four with
    (+1, -1, -1, +1) a difference of differences (does a gap grow?); one sample with weight 1 and
    a reference tests a single configuration against a threshold.
    """
    if len(samples) != len(weights) or not samples:
        raise ValueError("contrast needs one weight per sample and at least one sample")
    arrays = [np.asarray(sample, dtype=np.float64) for sample in samples]
    if any(array.size == 0 for array in arrays):
        raise ValueError("contrast of an empty sample")
    coefficients = np.asarray(weights, dtype=np.float64)
    value = float(sum(w * array.mean() for w, array in zip(coefficients, arrays, strict=True)) - reference)
    if min(array.size for array in arrays) < 2:
        return Estimate(value=value, ci_low=math.nan, ci_high=math.nan)

    def statistic(*resampled: np.ndarray, axis: int) -> np.ndarray:
        return sum(w * sample.mean(axis=axis) for w, sample in zip(coefficients, resampled, strict=True)) - reference

    result = scipy_stats.bootstrap(
        tuple(arrays),
        statistic,
        n_resamples=N_RESAMPLES,
        confidence_level=CONFIDENCE,
        method="percentile",
        paired=False,
        vectorized=True,
        rng=_generator(),
    )
    return Estimate(
        value=value, ci_low=float(result.confidence_interval.low), ci_high=float(result.confidence_interval.high)
    )


class Direction(enum.StrEnum):
    """What a claim says about its contrast (effect = contrast - reference)."""

    GREATER = "greater"
    """The effect is positive (A > B)."""
    LESS = "less"
    """The effect is negative (A < B)."""
    AT_LEAST = "at_least"
    """A is not worse than B (A >= B): the effect is not negative beyond the margin."""


class Verdict(enum.StrEnum):
    HOLDS = "holds"
    FAILS = "fails"
    INCONCLUSIVE = "inconclusive"
    NOT_RUN = "not run"


VERDICT_RULES: dict[Direction, str] = {
    Direction.GREATER: (
        "A > B holds if the whole 95% CI of the effect lies above 0, fails if the whole CI lies at or below 0, "
        "and is inconclusive if the CI contains 0 with positive values"
    ),
    Direction.LESS: (
        "A < B holds if the whole 95% CI of the effect lies below 0, fails if the whole CI lies at or above 0, "
        "and is inconclusive if the CI contains 0 with negative values"
    ),
    Direction.AT_LEAST: (
        "A >= B fails if the whole 95% CI of the effect lies below 0 (A is worse), holds otherwise if the CI's "
        "lower end is above -margin (A is at most the margin worse), and is inconclusive otherwise"
    ),
}
"""The rule behind each verdict, stated once in the report. Any direction is inconclusive when a
configuration has fewer than two seeds (no CI), and "not run" when its runs are missing."""


def verdict(direction: Direction, estimate: Estimate, margin: float = 0.0) -> Verdict:
    """Apply :data:`VERDICT_RULES` to ``estimate``'s CI."""
    low, high = estimate.ci_low, estimate.ci_high
    if math.isnan(low) or math.isnan(high):
        return Verdict.INCONCLUSIVE
    if direction is Direction.GREATER:
        if low > 0:
            return Verdict.HOLDS
        return Verdict.FAILS if high <= 0 else Verdict.INCONCLUSIVE
    if direction is Direction.LESS:
        if high < 0:
            return Verdict.HOLDS
        return Verdict.FAILS if low >= 0 else Verdict.INCONCLUSIVE
    if high < 0:
        return Verdict.FAILS
    return Verdict.HOLDS if low > -margin else Verdict.INCONCLUSIVE


def combine(verdicts: Sequence[Verdict]) -> Verdict:
    """A claim made of several comparisons: fails if any fails, else not run if any is missing,
    holds if all hold, inconclusive otherwise."""
    if Verdict.FAILS in verdicts:
        return Verdict.FAILS
    if not verdicts or Verdict.NOT_RUN in verdicts:
        return Verdict.NOT_RUN
    if all(v is Verdict.HOLDS for v in verdicts):
        return Verdict.HOLDS
    return Verdict.INCONCLUSIVE
