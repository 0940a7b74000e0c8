"""The report's summary: findings computed from the runs, verdict counts, coloured and folded tables."""

from __future__ import annotations

import numpy as np
import pandas as pd

from benchmarks.reporting import document, stats, summary
from benchmarks.reporting.claims import evaluate_claims
from benchmarks.reporting.stats import Verdict
from benchmarks.reporting.tables import Table
from benchmarks.store.results import ResultTables

HORIZON = 3
LEVELS = {
    ("td3_vtm", "ours"): [0.80, 0.82, 0.81],
    ("dql", "original"): [0.60, 0.62, 0.61],
    ("random", "default"): [0.70, 0.71, 0.69],
    ("single_view", "default"): [0.40, 0.40, 0.40],
    ("oracle", "default"): [0.95, 0.96, 0.97],
}


def tables() -> ResultTables:
    """Runs whose accuracy is 0.4 at k = 0 and their level at k >= 1 (single view: 0.4 throughout)."""
    rows = [
        {"method": m, "variant": v, "arm": "left", "seed": seed, "k": k, "accuracy": 0.4 if k == 0 else level}
        for (m, v), levels in LEVELS.items()
        for seed, level in enumerate(levels)
        for k in range(HORIZON + 1)
    ]
    curves = pd.DataFrame(columns=["method", "variant", "arm", "seed", "step", "metric", "value"])
    return ResultTables.from_long(pd.DataFrame(rows), curves)


def test_findings_are_computed_from_the_runs():
    results = tables()
    lines = summary.findings(results, ["left"], evaluate_claims(results))
    assert 3 <= len(lines) <= 5
    difference = stats.contrast(
        [np.array(LEVELS[("td3_vtm", "ours")]), np.array(LEVELS[("random", "default")])], [1, -1], confidence=0.975
    )  # the best of 2 planners: an interval simultaneous over both
    assert lines[0].startswith(
        "left arm, mean accuracy over k = 1..3: 1 of 2 learned planners beat uniform random moves (Welch's test "
        "of the difference, Holm-adjusted across the 2 planners: TD3-VTM)"
    )
    ci = f"[{difference.ci_low:.3f}, {difference.ci_high:.3f}]"
    assert (
        f"{difference.value:+.3f} (95% CI {ci} simultaneous over the 2 it was picked from: Bonferroni, each at 97.5%)"
        in lines[0]
    )
    assert "biased upward by the pick" in lines[0]
    assert "the highest of 4 configurations is TD3-VTM with 0.810" in lines[1] and "oracle's 0.960" in lines[1]
    assert "3 random moves add +0.300" in lines[2]
    assert lines[-1].startswith("Claims (per claim and arm): ")


def test_findings_read_the_best_blind_policy_and_the_label_free_ceiling():
    """With the best blind policy and the label-free ceilings stored, the first finding counts the
    planners beating the best blind policy (the same Holm rule), and the k = T line measures the
    best policy against the better label-free ceiling (not the oracle, which reads the label)."""
    levels = {
        **LEVELS,
        ("best_blind", "default"): [0.75, 0.76, 0.74],
        ("every_frame", "default"): [0.85, 0.85, 0.85],
        ("even_sweep", "default"): [0.88, 0.90, 0.89],
    }
    rows = [
        {"method": m, "variant": v, "arm": "left", "seed": seed, "k": k, "accuracy": 0.4 if k == 0 else level}
        for (m, v), values in levels.items()
        for seed, level in enumerate(values)
        for k in range(HORIZON + 1)
    ]
    curves = pd.DataFrame(columns=["method", "variant", "arm", "seed", "step", "metric", "value"])
    results = ResultTables.from_long(pd.DataFrame(rows), curves)
    lines = summary.findings(results, ["left"], evaluate_claims(results))
    # TD3-VTM 0.81 against the best blind 0.75 (std 0.01 each, 3 seeds): t = 7.3 with 4 df, p < 0.01,
    # decisive after Holm over 2; DQL 0.61 is below it.
    assert "; 1 of 2 beat the best blind policy (picked on validation, 0.750; the same test: TD3-VTM)" in lines[0]
    # k = T: of the 5 policies (2 planners, random, single view, best blind) TD3-VTM is highest (0.810);
    # the better ceiling is the even sweep (0.890), 0.080 above it; the oracle is named beside, not used.
    gap = stats.contrast(
        [np.array(levels[("even_sweep", "default")]), np.array(levels[("td3_vtm", "ours")])], [1, -1], confidence=0.99
    )
    assert "the highest of 5 policies is TD3-VTM with 0.810" in lines[1]
    assert "the better label-free ceiling, Even sweep (label-free ceiling), reaches 0.890" in lines[1]
    assert f"{gap.value:+.3f} (95% CI [{gap.ci_low:.3f}, {gap.ci_high:.3f}]" in lines[1]
    assert "the oracle, which peeks at the true object, reaches 0.960" in lines[1]


def test_planners_beating_random_are_counted_after_holm():
    """Two planners each 0.027 above random with p 0.03 alone: Holm doubles the smaller p, so
    neither counts; one planner alone would."""
    from types import SimpleNamespace

    random = SimpleNamespace(values=np.array([0.70, 0.71, 0.69]))
    planner = SimpleNamespace(values=np.array([0.717, 0.737, 0.727]))
    alone = stats.contrast([planner.values, random.values], [1, -1])
    p = stats.p_value(alone)
    assert 0.025 < p < 0.05  # decisive alone, not after doubling
    assert summary.beating_random([planner], random) == [True]
    assert summary.beating_random([planner, planner], random) == [False, False]
    one_seed = SimpleNamespace(values=np.array([0.99]))
    assert summary.beating_random([one_seed], random) == [False]  # no test from one seed


def test_one_seed_numbers_are_labelled_descriptive():
    assert summary._difference(np.array([0.8]), np.array([0.7, 0.71])) == "+0.095 (descriptive, 1 seed)"


def test_verdict_counts_per_paper():
    results = evaluate_claims(tables())
    counts = summary.verdict_counts(results).display.set_index("paper")
    assert list(counts.index) == ["TD3-VTM", "PPO-DE", "E-TRPO"]
    assert counts["claims"].astype(int).sum() == len(results)
    assert counts.loc["PPO-DE", "not run"] == str(sum(r.claim.figure.startswith("PPO-DE") for r in results))


def test_tables_colour_their_verdicts_and_fold_when_long():
    short = Table("t", "A caption", pd.DataFrame({"verdict": ["holds", "budget too small", "holdsx"]}))
    page = document.table_html(short)
    assert '<td class="v-holds">holds</td>' in page and '<td class="v-budget-too-small">' in page
    assert "<td>holdsx</td>" in page and "<details>" not in page
    long = Table("t", "Long", pd.DataFrame({"verdict": ["fails"] * (document.FOLD_ROWS + 1)}))
    folded = document.table_html(long)
    assert folded.startswith("<details><summary") and f"({document.FOLD_ROWS + 1} rows" in folded
    for verdict in Verdict:
        assert f"td.{document.verdict_class(verdict)}" in document.verdict_style()


def test_methods_no_study_names_get_readable_labels():
    from benchmarks.definitions.studies import STUDIES, readable_label, resolve
    from benchmarks.reporting import figures

    assert readable_label("sb3", "td3") == "SB3 TD3" and readable_label("cem_linear", "default") == "cem_linear"
    for entries in (resolve(STUDIES["leaderboard"]), figures.study_entries(STUDIES["leaderboard"])):
        assert {entry.method: entry.label for entry in entries}["sb3"] == "SB3 TD3"
