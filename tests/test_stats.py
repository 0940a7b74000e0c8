"""Bootstrap intervals, summaries over seeds and the verdict rules."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks.reporting import stats
from benchmarks.reporting.stats import Direction, Estimate, Verdict


def test_mean_ci_of_a_large_normal_sample_matches_the_normal_interval():
    values = np.random.default_rng(3).normal(loc=2.0, scale=1.0, size=500)
    low, high = stats.mean_ci(values)
    half_width = 1.959964 * values.std(ddof=1) / math.sqrt(values.size)
    assert low == pytest.approx(values.mean() - half_width, abs=0.01)
    assert high == pytest.approx(values.mean() + half_width, abs=0.01)


def test_mean_ci_equals_a_direct_percentile_bootstrap_with_the_same_generator():
    values = np.array([0.1, 0.4, 0.35, 0.8, 0.5, 0.45])
    rng = np.random.default_rng(stats.BOOTSTRAP_SEED)
    means = values[rng.integers(0, values.size, size=(stats.N_RESAMPLES, values.size))].mean(axis=1)
    low, high = stats.mean_ci(values)
    assert low == pytest.approx(np.percentile(means, 2.5), abs=2e-3)
    assert high == pytest.approx(np.percentile(means, 97.5), abs=2e-3)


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
    assert 0.17 < estimate.ci_low < 0.2 < estimate.ci_high < 0.23


def test_contrast_of_differences_and_against_a_reference():
    gap = stats.contrast([np.full(3, 0.9), np.full(3, 0.5), np.full(3, 0.7), np.full(3, 0.6)], [1, -1, -1, 1])
    assert gap.value == pytest.approx(0.3) and gap.ci_low == pytest.approx(0.3) and gap.ci_high == pytest.approx(0.3)
    above = stats.contrast([np.array([2.0, 2.2, 2.4])], [1.0], reference=1.0)
    assert above.value == pytest.approx(1.2) and above.ci_low > 0.9


def test_contrast_with_one_seed_has_no_interval():
    estimate = stats.contrast([np.array([0.5]), np.array([0.1, 0.2])], [1.0, -1.0])
    assert estimate.value == pytest.approx(0.35)
    assert math.isnan(estimate.ci_low) and math.isnan(estimate.ci_high)


@pytest.mark.parametrize(
    ("direction", "low", "high", "expected"),
    [
        (Direction.GREATER, 0.01, 0.05, Verdict.HOLDS),
        (Direction.GREATER, -0.01, 0.05, Verdict.INCONCLUSIVE),
        (Direction.GREATER, -0.05, 0.0, Verdict.FAILS),
        (Direction.GREATER, 0.0, 0.0, Verdict.FAILS),
        (Direction.LESS, -0.05, -0.01, Verdict.HOLDS),
        (Direction.LESS, -0.05, 0.01, Verdict.INCONCLUSIVE),
        (Direction.LESS, 0.0, 0.02, Verdict.FAILS),
        (Direction.AT_LEAST, -0.005, 0.02, Verdict.HOLDS),
        (Direction.AT_LEAST, -0.03, 0.02, Verdict.INCONCLUSIVE),
        (Direction.AT_LEAST, -0.03, -0.001, Verdict.FAILS),
        (Direction.GREATER, math.nan, math.nan, Verdict.INCONCLUSIVE),
    ],
)
def test_verdict_rules(direction, low, high, expected):
    estimate = Estimate(value=(low + high) / 2, ci_low=low, ci_high=high)
    assert stats.verdict(direction, estimate, margin=0.01) is expected


def test_combined_verdict():
    H, F, I, N = Verdict.HOLDS, Verdict.FAILS, Verdict.INCONCLUSIVE, Verdict.NOT_RUN  # noqa: E741
    assert stats.combine([H, H]) is H
    assert stats.combine([H, I]) is I
    assert stats.combine([H, N, I]) is N
    assert stats.combine([N, F]) is F
    assert stats.combine([]) is N


def test_every_direction_has_a_stated_rule():
    assert set(stats.VERDICT_RULES) == set(Direction)
