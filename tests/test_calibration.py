"""Every decision rule of the report, simulated through its own functions: under its null it is
decisive at most 5% of the time (plus three Monte Carlo standard errors) at 3, 5 and 10 seeds.

:mod:`benchmarks.reporting.calibration` holds the simulations (``python -m
benchmarks.reporting.calibration`` prints the table of error rates and power)."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.reporting import calibration, stats
from benchmarks.reporting.stats import Direction


@pytest.fixture(scope="module")
def cells() -> list[calibration.Cell]:
    return calibration.calibrate()


def test_every_rule_is_calibrated_under_its_null(cells):
    limit = calibration.monte_carlo_limit(calibration.DRAWS)
    assert limit == pytest.approx(0.05 + 3 * np.sqrt(0.05 * 0.95 / 20_000))
    assert {cell.rule for cell in cells} == {rule.name for rule in calibration.RULES}
    assert {cell.seeds for cell in cells} == {3, 5, 10}
    too_often = [(cell.rule, cell.seeds, cell.error) for cell in cells if not cell.error <= limit]
    assert not too_often


def test_power_grows_with_seeds_and_effect(cells):
    by_rule: dict[str, list[calibration.Cell]] = {}
    for cell in cells:
        by_rule.setdefault(cell.rule, []).append(cell)
    for rule, rows in by_rule.items():
        rows.sort(key=lambda cell: cell.seeds)
        small = [cell.power[0] for cell in rows]
        assert small == sorted(small), rule
        assert small[-1] > rows[-1].error, rule  # at 10 seeds +0.03 is seen more often than the null misreads
        large = [cell.power[1] for cell in rows]
        if not np.isnan(large).any():
            assert all(b >= a for a, b in zip(small, large, strict=True)), rule
    single = {cell.seeds: cell for cell in by_rule["single comparison (A > B)"]}
    assert single[10].power[1] > 0.9  # +0.06 at 10 seeds: the suite can see what it declares


def test_the_rule_is_not_vacuous():
    """The simulation can fail: the old compare rule, "B's mean outside A's 95% CI" (B's variance
    ignored), reads changed far more often than 5% with nothing changed."""
    rng = np.random.default_rng(0)
    draws, n = calibration.DRAWS, 3
    a = rng.standard_normal((draws, n))
    b = rng.standard_normal((draws, n))
    low, high = stats.mean_ci(a, axis=1)
    outside = (b.mean(axis=1) < low) | (b.mean(axis=1) > high)
    assert outside.mean() > calibration.monte_carlo_limit(draws)


def test_intersection_union_keeps_power_that_holm_would_lose():
    """Three true +0.06 comparisons at 5 seeds: "holds" at each comparison's own 0.05 confirms the
    claim more often than requiring Holm-adjusted p < 0.05 for every one."""
    rng = np.random.default_rng(1)
    centres, weights = calibration._planners([0.06] * 3)
    value, se, df = calibration._welch_family(rng, centres, weights, 5, calibration.DRAWS)
    claim = stats.family_decisions([Direction.GREATER] * 3, value, se, df)[2]
    holm_all = (stats.holm(stats.t_p_value(value, se, df)) < 0.05).all(axis=-1) & (value > 0).all(axis=-1)
    assert (claim == 1).mean() > holm_all.mean() + 0.02


def test_the_seed_plan_sizes_each_claim_before_any_run():
    """Planned from the pooled std alone (0.033 for every configuration), at 80% power: a single
    A > B needs 21 seeds for 0.03 and 9 for 0.05 (the numbers docs/statistics.md quotes); a claim
    whose 2 comparisons must all hold needs each at power 0.8^(1/2), one shown failed by Holm at
    0.05 / 2; claims on sigma or on the reward are not sized (their std is not accuracy's)."""
    from benchmarks.reporting import claims

    wanted = {"td3-fig5-ours", "td3-fig5-continuous", "ppo-fig3-shrink"}
    chosen = [claim for claim in claims.CLAIMS if claim.id in wanted]
    plan = claims.seed_plan(chosen).set_index("claim")
    single = stats.seeds_to_detect(0.03, [0.033, 0.033], [1.0, -1.0])
    assert single == 21 and plan.loc["td3-fig5-ours", "one comparison (0.03)"] == 21
    assert plan.loc["td3-fig5-ours", "one comparison (0.05)"] == 9
    assert plan.loc["td3-fig5-ours", "holds (0.03)"] == 21  # one comparison: no multiplicity
    both = stats.seeds_to_detect(0.03, [0.033, 0.033], [1.0, -1.0], 0.05, 0.8**0.5)
    assert plan.loc["td3-fig5-continuous", "holds (0.03)"] == both > 21
    assert plan.loc["td3-fig5-continuous", "fails (0.03)"] == stats.seeds_to_detect(
        0.03, [0.033, 0.033], [1.0, -1.0], 0.025, 0.8
    )
    assert plan.loc["ppo-fig3-shrink"].drop(["figure", "comparisons"]).isna().all()
    assert "| td3-fig5-ours | TD3-VTM Fig. 5 | 1 | 21 | 21 | 21 | 9 | 9 | 9 |" in calibration.seed_plan_text()
