"""The claims of DESIGN.md section 6 evaluated on constructed results."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from benchmarks import catalog
from benchmarks.claims import CLAIMS, ETRPO_REWARD, ResultTables, evaluate_claims, resolve_variant
from benchmarks.stats import Verdict

HORIZON = 4
ETRPO = ("etrpo", resolve_variant("etrpo", None))


def runs_table(configs: dict[tuple[str, str], list[float]], arm: str = "left") -> pd.DataFrame:
    """load_runs-shaped rows: each (method, variant) gets one run per listed level; a run's
    accuracy at k >= 1 is its level (k = 0 is 0.3 for everyone)."""
    rows = []
    for (method, variant), levels in configs.items():
        for seed, level in enumerate(levels):
            for k in range(HORIZON + 1):
                rows.append(
                    {
                        "dataset": "synth",
                        "dataset_hash": "ab" * 32,
                        "profile": "quick",
                        "method": method,
                        "variant": variant,
                        "arm": arm,
                        "seed": seed,
                        "k": k,
                        "accuracy": 0.3 if k == 0 else level,
                        "entropy": 1.0,
                        "n_starts": 100,
                        "wall_time_s": 1.0,
                    }
                )
    return pd.DataFrame(rows)


def curves_table(method: str, variant: str, metrics: dict[str, list[list[float]]], arm: str = "left") -> pd.DataFrame:
    """load_curves-shaped (long) rows: metrics[name][seed] is that seed's curve over steps 0, 10, ..."""
    rows = []
    for metric, per_seed in metrics.items():
        for seed, values in enumerate(per_seed):
            for index, value in enumerate(values):
                rows.append(
                    {
                        "method": method,
                        "variant": variant,
                        "arm": arm,
                        "seed": seed,
                        "step": 10 * index,
                        "metric": metric,
                        "value": value,
                    }
                )
    return pd.DataFrame(rows)


def no_curves() -> pd.DataFrame:
    return pd.DataFrame(columns=["method", "variant", "arm", "seed", "step", "metric", "value"])


def claim(claim_id: str):
    return next(c for c in CLAIMS if c.id == claim_id)


def evaluate(claim_id: str, runs: pd.DataFrame, curves: pd.DataFrame | None = None):
    tables = ResultTables.from_long(runs, no_curves() if curves is None else curves)
    (result,) = evaluate_claims(tables, [claim(claim_id)])
    return result


SEEDS_HIGH = [0.80, 0.82, 0.81, 0.79, 0.80]
SEEDS_LOW = [0.70, 0.71, 0.69, 0.70, 0.72]
SEEDS_WIDE = [0.60, 0.95, 0.70, 0.90, 0.76]


def test_a_claim_that_holds():
    result = evaluate("td3-fig5-ours", runs_table({("td3_vtm", "ours"): SEEDS_HIGH, ETRPO: SEEDS_LOW}))
    assert result.verdict is Verdict.HOLDS
    primary = next(r for r in result.comparisons if r.primary)
    assert primary.statistic == "mean accuracy over k = 1..T" and primary.horizon == HORIZON
    assert primary.seeds == (5, 5)
    assert primary.estimate.value == pytest.approx(np.mean(SEEDS_HIGH) - np.mean(SEEDS_LOW))
    assert primary.estimate.ci_low > 0


def test_a_claim_that_fails():
    result = evaluate("td3-fig5-ours", runs_table({("td3_vtm", "ours"): SEEDS_LOW, ETRPO: SEEDS_HIGH}))
    assert result.verdict is Verdict.FAILS
    assert all(r.verdict is Verdict.FAILS for r in result.comparisons)


def test_a_claim_that_is_inconclusive():
    result = evaluate("td3-fig9", runs_table({("td3_vtm", "ours"): SEEDS_WIDE, ("td3_vtm", "uniform"): SEEDS_HIGH}))
    assert result.verdict is Verdict.INCONCLUSIVE


def test_a_chain_fails_if_one_link_fails():
    runs = runs_table(
        {("td3_vtm", "ours"): SEEDS_HIGH, ("td3_vtm", "woBC"): SEEDS_LOW, ("td3_vtm", "woVTM"): SEEDS_HIGH}
    )
    result = evaluate("td3-fig8-order", runs)
    verdicts = [r.verdict for r in result.comparisons if r.primary]
    assert verdicts == [Verdict.HOLDS, Verdict.FAILS]
    assert result.verdict is Verdict.FAILS


def test_a_claim_whose_runs_are_missing_is_not_run_and_names_them():
    result = evaluate("td3-fig8-order", runs_table({("td3_vtm", "ours"): SEEDS_HIGH}))
    assert result.verdict is Verdict.NOT_RUN
    assert result.missing == ("td3_vtm/woBC (left)", "td3_vtm/woVTM (left)")


def test_one_seed_is_inconclusive_not_a_verdict():
    result = evaluate("td3-fig5-ours", runs_table({("td3_vtm", "ours"): [0.9], ETRPO: [0.1]}))
    assert result.verdict is Verdict.INCONCLUSIVE


def test_gap_growing_with_capacity():
    runs = runs_table(
        {
            ("td3_vtm", "ours-K1e4"): [0.70, 0.71, 0.70],
            ("td3_vtm", "woBC-K1e4"): [0.70, 0.69, 0.70],
            ("td3_vtm", "ours-K1e5"): [0.76, 0.75, 0.76],
            ("td3_vtm", "woBC-K1e5"): [0.70, 0.71, 0.70],
            # The sweep's K1e6 runs collect 100 transitions per update: their own runs, not ours / woBC.
            ("td3_vtm", "ours-K1e6"): [0.84, 0.85, 0.84],
            ("td3_vtm", "woBC-K1e6"): [0.70, 0.70, 0.71],
        }
    )
    result = evaluate("td3-fig8-gap", runs)
    assert result.verdict is Verdict.HOLDS
    first = next(r for r in result.comparisons if r.primary)
    assert first.estimate.value == pytest.approx((0.7567 - 0.7033) - (0.7033 - 0.6967), abs=1e-3)


def test_a_claim_on_an_alias_reads_the_runs_of_its_canonical_variant():
    shrinking = [[0.7, 0.5, 0.3, 0.2, 0.2, 0.1]] * 3
    runs = runs_table({("ppo_de", "BL+SSDN"): [0.7, 0.7, 0.7]})  # c = 0 is BL+SSDN; trained once under it
    result = evaluate("ppo-fig3-shrink", runs, curves_table("ppo_de", "BL+SSDN", {"sigma_bar": shrinking}))
    assert result.verdict is Verdict.HOLDS
    assert result.missing == ()


def test_accuracy_at_the_last_k_is_shown_beside_the_primary_statistic():
    runs = runs_table({("td3_vtm", "ours"): SEEDS_HIGH, ETRPO: SEEDS_LOW})
    runs.loc[(runs["method"] == "etrpo") & (runs["k"] == HORIZON), "accuracy"] = 0.99
    result = evaluate("td3-fig5-ours", runs)
    at_t = next(r for r in result.comparisons if not r.primary)
    assert at_t.statistic == "accuracy at k = T"
    assert at_t.verdict is Verdict.FAILS
    assert result.verdict is Verdict.HOLDS


def test_reward_rising_over_training():
    rising = [[0.1, 0.15, 0.2, 0.3, 0.35, 0.4], [0.12, 0.1, 0.25, 0.3, 0.38, 0.41], [0.1, 0.2, 0.2, 0.33, 0.4, 0.39]]
    runs = runs_table({ETRPO: [0.7, 0.7, 0.7]})
    result = evaluate("etrpo-fig2", runs, curves_table(*ETRPO, {ETRPO_REWARD: rising}))
    assert result.verdict is Verdict.HOLDS
    falling = [list(reversed(curve)) for curve in rising]
    result = evaluate("etrpo-fig2", runs, curves_table(*ETRPO, {ETRPO_REWARD: falling}))
    assert result.verdict is Verdict.FAILS


def test_sigma_inside_its_bounds_and_a_curve_column_that_is_missing():
    runs = runs_table({("ppo_de", "full"): [0.7, 0.7]})
    low = [[100.0] * 6, [100.0] * 6]
    high = [[120.0, 120.0, 120.0, 120.0, 120.0, -5.0]] * 2
    sigma = [[1.0, 110.0, 111.0, 115.0, 119.0, 50.0], [2.0, 105.0, 112.0, 118.0, 108.0, 50.0]]
    curves = curves_table("ppo_de", "full", {"sigma_bar": sigma, "sigma_low": low, "sigma_high": high})
    result = evaluate("ppo-fig3-adaptive", runs, curves)
    assert result.comparisons[0].means == (1.0,)
    lacking = curves[curves["metric"] != "sigma_high"]
    result = evaluate("ppo-fig3-adaptive", runs, lacking)
    assert result.verdict is Verdict.NOT_RUN
    assert result.missing == ("ppo_de/full (left) curves lack sigma_high",)


def test_claims_are_evaluated_on_every_arm_the_results_hold():
    runs = pd.concat(
        [
            runs_table({("td3_vtm", "ours"): SEEDS_HIGH, ETRPO: SEEDS_LOW}, arm="left"),
            runs_table({("td3_vtm", "ours"): SEEDS_HIGH}, arm="right"),
        ]
    )
    results = evaluate_claims(ResultTables.from_long(runs, no_curves()), [claim("td3-fig5-ours")])
    assert [(r.arm, r.verdict) for r in results] == [("left", Verdict.HOLDS), ("right", Verdict.NOT_RUN)]


def test_claim_ids_are_unique_and_cover_section_6():
    ids = [c.id for c in CLAIMS]
    assert len(ids) == len(set(ids))
    figures = {c.figure for c in CLAIMS}
    assert figures == {
        "TD3-VTM Fig. 5",
        "TD3-VTM Fig. 8",
        "TD3-VTM Fig. 9",
        "PPO-DE Fig. 3",
        "PPO-DE Fig. 7",
        "PPO-DE Fig. 8",
        "PPO-DE Fig. 9",
        "E-TRPO Fig. 2",
        "E-TRPO Fig. 3",
    }


def test_every_claimed_configuration_of_an_available_method_is_a_known_variant():
    for c in CLAIMS:
        for group in c.groups:
            if catalog.is_available(group.method):
                assert group.resolved().variant in catalog.get_entry(group.method).variants, group.name
