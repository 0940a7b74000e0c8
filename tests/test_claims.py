"""The claims of the three papers evaluated on constructed results."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from benchmarks.definitions import catalog
from benchmarks.reporting.claims import CLAIMS, ETRPO_REWARD, evaluate_claims, resolve_variant
from benchmarks.reporting.stats import Verdict
from benchmarks.store.results import ResultTables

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


# Holm, power, P(improvement) ------------------------------------------------------------------------
def _purposeful(dql: list[float]) -> pd.DataFrame:
    return runs_table(
        {
            ("dql", resolve_variant("dql", None)): dql,
            ETRPO: [0.55, 0.75, 0.65],
            ("td3_vtm", "ours"): [0.60, 0.70, 0.75],
            ("random", "default"): [0.665, 0.675, 0.67],
            ("sequential", "default"): [0.60, 0.70, 0.65],
        }
    )


BORDERLINE = [0.700, 0.740, 0.720]
"""DQL's seeds 0.05 above random's, with p just under 0.05 alone."""


def test_holds_is_an_intersection_union_test():
    """td3-fig5-purposeful has six comparisons, all of which must hold: one that holds alone (p just
    under 0.05) holds inside the family too (no adjustment for "holds"), though its Holm-adjusted p
    is above 0.05; the claim is inconclusive because the others are."""
    result = evaluate("td3-fig5-purposeful", _purposeful(BORDERLINE))
    dql_random = next(r for r in result.comparisons if r.primary and r.comparison.label == "DQL > random")
    assert dql_random.family == 6
    assert dql_random.p_value < 0.05 <= dql_random.adjusted_p
    assert dql_random.estimate.ci_low > 0
    assert dql_random.verdict is Verdict.HOLDS
    assert dql_random.probability == pytest.approx(1.0)
    assert result.verdict is Verdict.INCONCLUSIVE  # e.g. E-TRPO > random is not shown


def test_fails_is_holm_adjusted_across_the_claim():
    """The mirror image: DQL 0.05 *below* random with the same spread fails alone, but in the
    six-comparison family its Holm-adjusted p is above 0.05: inconclusive, and so is the claim."""
    mirrored = [round(2 * 0.67 - level, 3) for level in BORDERLINE]
    runs = _purposeful(mirrored)
    result = evaluate("td3-fig5-purposeful", runs)
    dql_random = next(r for r in result.comparisons if r.primary and r.comparison.label == "DQL > random")
    assert dql_random.estimate.ci_high < 0 and dql_random.p_value < 0.05 <= dql_random.adjusted_p
    assert dql_random.verdict is Verdict.INCONCLUSIVE
    assert result.verdict is Verdict.INCONCLUSIVE
    alone = evaluate_claims(
        ResultTables.from_long(runs, no_curves()),
        [dataclasses.replace(claim("td3-fig5-purposeful"), comparisons=(dql_random.comparison,))],
    )[0]
    assert alone.verdict is Verdict.FAILS  # a family of one: its own 95% CI decides


def test_power_is_sized_prospectively_from_the_pooled_std():
    """Every judged comparison carries its design's MDE and the seeds for the declared effects 0.03
    and 0.05, from the pooled std of the claim's configurations: the same whatever the observed effect."""
    from benchmarks.reporting import stats
    from benchmarks.reporting.claims import DECLARED_EFFECTS

    ours, low = [0.70, 0.74, 0.72], [0.60, 0.61, 0.65]
    result = evaluate("td3-fig5-ours", runs_table({("td3_vtm", "ours"): ours, ETRPO: low}))
    primary = next(r for r in result.comparisons if r.primary)
    pooled = np.sqrt((np.var(ours, ddof=1) + np.var(low, ddof=1)) / 2)  # 2 + 2 degrees of freedom
    assert primary.pooled_std == pytest.approx(pooled)
    assert primary.detectable == pytest.approx(stats.minimum_detectable_effect([pooled] * 2, [3, 3], [1, -1]))
    expected = tuple((d, stats.seeds_to_detect(d, [pooled] * 2, [1, -1])) for d in DECLARED_EFFECTS)
    assert primary.seeds_needed == expected and all(n > 3 for _, n in expected)
    shifted = evaluate("td3-fig5-ours", runs_table({("td3_vtm", "ours"): [v - 0.1 for v in ours], ETRPO: low}))
    again = next(r for r in shifted.comparisons if r.primary)
    assert again.estimate.value < primary.estimate.value
    assert (again.detectable, again.seeds_needed) == (primary.detectable, primary.seeds_needed)


def test_one_seed_sizes_no_experiment():
    """With one seed per configuration there is no std: the comparison is inconclusive and the
    report names no number of seeds (not "> 10000", which would read as "no effect to find")."""
    from benchmarks.reporting import tables

    result = evaluate("td3-fig9", runs_table({("td3_vtm", "ours"): [0.61], ("td3_vtm", "uniform"): [0.60]}))
    assert all(r.verdict is Verdict.INCONCLUSIVE for r in result.comparisons)
    shown = tables.claims_details([result]).display
    assert set(shown["seeds"]) == {"1 vs 1"} and set(shown["seeds for declared effects"]) == {tables.MISSING}
    assert set(shown["MDE (80%)"]) == {tables.MISSING}
    assert all(text.endswith("(descriptive, 1 seed)") for text in shown["effect"])
    assert all(text.endswith("(descriptive, 1 seed)") for text in shown["P(improvement)"])
    summary = tables.claims_summary([result]).display
    assert "descriptive, 1 seed" in summary["why"].iloc[0]


def test_probability_of_improvement_beside_each_effect():
    result = evaluate("td3-fig9", runs_table({("td3_vtm", "ours"): SEEDS_WIDE, ("td3_vtm", "uniform"): SEEDS_HIGH}))
    primary = next(r for r in result.comparisons if r.primary)
    wins = sum(a > b for a in SEEDS_WIDE for b in SEEDS_HIGH) + 0.5 * sum(
        a == b for a in SEEDS_WIDE for b in SEEDS_HIGH
    )
    assert primary.probability == pytest.approx(wins / 25)


def test_non_inferiority_inside_the_margin_holds_even_below_zero():
    """E-TRPO 0.5 points under DQL on every seed, very consistently: inside the declared 0.03 margin."""
    from benchmarks.reporting.claims import NON_INFERIORITY_MARGIN, NON_INFERIORITY_WHY

    etrpo = [0.700, 0.701, 0.699, 0.700, 0.700]
    dql = [0.705, 0.706, 0.704, 0.705, 0.705]
    runs = runs_table({ETRPO: etrpo, ("dql", resolve_variant("dql", None)): dql})
    result = evaluate("etrpo-fig3-best", runs)
    first = next(r for r in result.comparisons if r.primary)
    assert first.estimate.ci_high < 0 and first.estimate.ci_low > -NON_INFERIORITY_MARGIN
    assert first.verdict is Verdict.HOLDS
    assert first.comparison.margin == 0.03 and first.comparison.margin_why == NON_INFERIORITY_WHY
    assert "0.033" in NON_INFERIORITY_WHY


def test_non_inferiority_beyond_the_margin_fails():
    """E-TRPO 5 points under every other planner, consistently: below -0.03 on each comparison."""
    others = [0.750, 0.751, 0.749]
    configs = {key: others for key in (("dql", resolve_variant("dql", None)), ("reps", "reps"), ("td3_vtm", "ddpg"))}
    configs |= {("random", "default"): others, ("sequential", "default"): others, ETRPO: [0.700, 0.701, 0.699]}
    result = evaluate("etrpo-fig3-best", runs_table(configs))
    assert all(r.verdict is Verdict.FAILS for r in result.comparisons if r.primary)
    assert result.verdict is Verdict.FAILS


# Consistency -------------------------------------------------------------------------------------------
def runs_to(configs: dict[tuple[str, str], list[list[float]]]) -> pd.DataFrame:
    """Runs whose accuracy per k = 0..len-1 is given per seed."""
    rows = []
    for (method, variant), per_seed in configs.items():
        for seed, curve in enumerate(per_seed):
            for k, accuracy in enumerate(curve):
                rows.append(
                    {"method": method, "variant": variant, "arm": "left", "seed": seed, "k": k, "accuracy": accuracy}
                )
    return pd.DataFrame(rows)


def test_etrpo_claims_are_judged_on_its_own_horizon():
    """Runs evaluated to k = 12: E-TRPO leads up to k = 10 (its T) and falls behind after."""
    lead = [[0.3] + [0.8] * 10 + [0.0, 0.0]]
    behind = [[0.3] + [0.7] * 12]
    runs = runs_to({ETRPO: lead * 3, ("sequential", "default"): [[0.3] + [0.6] * 12] * 3})
    runs = pd.concat([runs, runs_to({("dql", resolve_variant("dql", None)): behind * 3})])
    result = evaluate("etrpo-fig3-sequential", runs)
    etrpo = [r for r in result.comparisons if r.comparison.label == "E-TRPO > sequential"]
    assert {r.horizon for r in etrpo} == {10}
    assert all(r.verdict is Verdict.HOLDS for r in etrpo)
    td3 = evaluate("td3-fig5-purposeful", runs)
    assert {r.horizon for r in td3.comparisons if r.horizon is not None} == {12}


def test_running_a_figures_study_alone_runs_every_configuration_its_claims_need():
    from benchmarks.definitions.studies import STUDIES, resolve

    prefixes = {"TD3-VTM": "TD3-VTM", "PPO-DE": "PPO-DE", "E-TRPO": "E-TRPO"}
    for c in CLAIMS:
        paper, figure = c.figure.split(" ", 1)
        studies = [s for s in STUDIES.values() if s.paper.startswith(prefixes[paper]) and s.figure == figure]
        assert studies, c.id
        covered = {(e.method, e.variant) for s in studies for e in resolve(s)}
        for group in c.groups:
            resolved = group.resolved()
            assert (resolved.method, resolved.variant) in covered, (c.id, group.name)


def test_ppo_fig9_figure_and_claim_use_the_discrete_random_baseline():
    from benchmarks.definitions.studies import STUDIES

    methods_drawn = {entry.method for entry in STUDIES["ppo-comparison"].entries}
    assert "random_discrete" in methods_drawn and "random" not in methods_drawn
    assert "random_discrete" in {g.method for g in claim("ppo-fig9").groups}


# Budget honesty and failed runs ------------------------------------------------------------------------
def schedule_runs(sigma_reaches_the_stage: bool) -> tuple[pd.DataFrame, pd.DataFrame]:
    """PPO-DE c = 0 (BL+SSDN) with sigma-bar rising a little, adaptive c (full) whose sigma-bar does
    or does not reach the first stage's lower bound."""
    runs = runs_table({("ppo_de", "BL+SSDN"): [0.7] * 3, ("ppo_de", "full"): [0.7] * 3})
    rising = [[0.7, 0.80, 0.85, 0.8, 0.85, 0.9], [0.7, 0.81, 0.84, 0.8, 0.8, 0.9], [0.7, 0.79, 0.86, 0.79, 0.86, 0.9]]
    full_sigma = [[0.7, 0.8, 0.9, 1.0, 110.0 if sigma_reaches_the_stage else 1.1, 1.2]] * 3
    curves = pd.concat(
        [
            curves_table("ppo_de", "BL+SSDN", {"sigma_bar": rising}),
            curves_table(
                "ppo_de",
                "full",
                {"sigma_bar": full_sigma, "sigma_low": [[106.0] * 6] * 3, "sigma_high": [[120.0] * 6] * 3},
            ),
        ]
    )
    return runs, curves


def test_a_mechanism_that_did_not_show_at_a_small_budget_reads_budget_too_small():
    runs, curves = schedule_runs(sigma_reaches_the_stage=False)
    tables = ResultTables.from_long(runs, curves)
    small = {("ppo_de", "BL+SSDN"): 60 / 4200, ("ppo_de", "full"): 60 / 4200}
    (result,) = evaluate_claims(tables, [claim("ppo-fig3-shrink")], budgets=small)
    assert result.verdict is Verdict.BUDGET_TOO_SMALL
    assert result.budget_fraction == pytest.approx(60 / 4200)
    assert "sigma_L" in result.note and "1.4%" in result.note
    assert result.comparisons[0].verdict is Verdict.FAILS  # the comparison itself is shown as measured
    (paper,) = evaluate_claims(tables, [claim("ppo-fig3-shrink")], budgets=dict.fromkeys(small, 1.0))
    assert paper.verdict is Verdict.FAILS and paper.budget_fraction == 1.0
    runs, curves = schedule_runs(sigma_reaches_the_stage=True)
    (reached,) = evaluate_claims(ResultTables.from_long(runs, curves), [claim("ppo-fig3-shrink")], budgets=small)
    assert reached.verdict is Verdict.FAILS


def test_budget_too_small_questions_a_hold_too():
    """c = 0's sigma-bar shrinks (the comparison holds) but adaptive c never reached its stage: at
    1.4% of the budget the claim reads budget too small, the hold kept beside it; at the paper's
    budget, or once the mechanism showed, the hold stands."""
    runs, curves = schedule_runs(sigma_reaches_the_stage=False)
    shrinking = [[0.7, 0.6, 0.5, 0.45, 0.4, 0.4], [0.7, 0.61, 0.52, 0.45, 0.41, 0.4], [0.7, 0.59, 0.5, 0.46, 0.4, 0.4]]
    curves = pd.concat(
        [curves[curves["variant"] != "BL+SSDN"], curves_table("ppo_de", "BL+SSDN", {"sigma_bar": shrinking})]
    )
    small = {("ppo_de", "BL+SSDN"): 60 / 4200, ("ppo_de", "full"): 60 / 4200}
    (result,) = evaluate_claims(ResultTables.from_long(runs, curves), [claim("ppo-fig3-shrink")], budgets=small)
    assert result.comparisons[0].verdict is Verdict.HOLDS
    assert result.verdict is Verdict.BUDGET_TOO_SMALL and result.comparisons_verdict is Verdict.HOLDS
    assert "the comparisons alone read holds" in result.note
    (paper,) = evaluate_claims(
        ResultTables.from_long(runs, curves), [claim("ppo-fig3-shrink")], budgets=dict.fromkeys(small, 1.0)
    )
    assert paper.verdict is Verdict.HOLDS and paper.comparisons_verdict is None


def test_claims_resting_on_a_failed_run_read_failed_run():
    runs = runs_table({("td3_vtm", "ours"): SEEDS_HIGH, ("td3_vtm", "woBC"): SEEDS_LOW})  # woVTM failed
    failed = {("td3_vtm", "woVTM", "left"): "FloatingPointError: loss is NaN"}
    (result,) = evaluate_claims(ResultTables.from_long(runs, no_curves()), [claim("td3-fig8-order")], failed=failed)
    assert result.verdict is Verdict.FAILED_RUN
    assert "FloatingPointError: loss is NaN" in result.note
    verdicts = [r.verdict for r in result.comparisons if r.primary]
    assert verdicts == [Verdict.HOLDS, Verdict.FAILED_RUN]
    # one seed failed and two are stored: the comparison is not judged on the survivors
    runs = runs_table({("td3_vtm", "ours"): SEEDS_HIGH, ETRPO: SEEDS_LOW})
    failed = {("td3_vtm", "ours", "left"): "RuntimeError: boom"}
    (result,) = evaluate_claims(ResultTables.from_long(runs, no_curves()), [claim("td3-fig5-ours")], failed=failed)
    assert result.verdict is Verdict.FAILED_RUN


def test_budget_fraction_of_a_stored_run():
    from aorbench.config import config_to_dict, replace_checked
    from benchmarks.reporting.claims import budget_fraction
    from methods import ppo_de, td3_vtm

    quick = replace_checked(ppo_de.Config(), ppo_de.PROFILE_BUDGETS["quick"])
    stored = {"method": {"variant_overrides": {}}, "method_config": config_to_dict(quick)}
    assert budget_fraction("ppo_de", stored) == pytest.approx(60 / 4200)
    paper = {"method": {"variant_overrides": {}}, "method_config": config_to_dict(td3_vtm.Config())}
    assert budget_fraction("td3_vtm", paper) == pytest.approx(1.0)
    assert budget_fraction("random", paper) is None


def test_an_equivalence_claim_is_judged_by_tost():
    """A = B within a declared 0.03: seeds 0.005 apart with a spread of 0.01 are equivalent (90%
    interval inside +-0.03); seeds 0.1 apart are shown to differ (interval wholly beyond +0.03)."""
    from benchmarks.reporting.claims import TD3_VTM, UNIFORM, Claim, equivalent

    level = Claim(
        "level",
        "TD3-VTM Fig. 9",
        "uniform replay is level with TD3-VTM",
        (equivalent(TD3_VTM, UNIFORM, 0.03, "a test margin"),),
    )
    near = runs_table({("td3_vtm", "ours"): SEEDS_HIGH, ("td3_vtm", "uniform"): [v - 0.005 for v in SEEDS_HIGH[::-1]]})
    (result,) = evaluate_claims(ResultTables.from_long(near, no_curves()), [level])
    primary = next(r for r in result.comparisons if r.primary)
    assert primary.estimate.value == pytest.approx(0.005)
    assert result.verdict is Verdict.HOLDS and primary.comparison.margin_why == "a test margin"
    assert np.isnan(primary.detectable) and primary.seeds_needed == ()  # TOST's power is not Welch's
    far = runs_table({("td3_vtm", "ours"): SEEDS_HIGH, ("td3_vtm", "uniform"): SEEDS_LOW})
    (result,) = evaluate_claims(ResultTables.from_long(far, no_curves()), [level])
    assert result.verdict is Verdict.FAILS
    with pytest.raises(ValueError, match="positive"):
        equivalent(TD3_VTM, UNIFORM, 0.0, "")
