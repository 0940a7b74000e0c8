"""The thesis's claims in the papers' claims machinery: statistics, verdicts, not run, failed run."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from benchmarks.definitions.gymnasium.thesis_definition import NOT_RUNNABLE, all_cells
from benchmarks.reporting import summary, tables
from benchmarks.reporting.claims import judge_samples
from benchmarks.reporting.gymnasium import thesis_claims, thesis_report
from benchmarks.reporting.stats import Direction, Verdict

EPISODES = 40
SCALES = {"continuous": -108.0, "N5": -152.0, "N7": -140.0, "N11": -126.0}
"""Return scales of the kind scales.json holds (the random policy's return per action set)."""


def _row(
    cell,
    seed: int,
    returns: np.ndarray,
    seconds_per_step: float = 0.002,
    greedy: np.ndarray | None = None,
    early_distance: float = 0.2,
    greedy_distance: float = 0.05,
    rng: np.random.Generator | None = None,
) -> dict:
    """A stored run: its training episodes (returns, and final distances of ``early_distance`` in
    each), and greedy episodes (returns ``greedy``, final distances about ``greedy_distance``)."""
    rng = rng or np.random.default_rng(seed)
    steps = 128 * returns.size
    greedy = returns[-5:] if greedy is None else greedy
    quality = [{"distance_return": -20.0, "control_return": r + 20.0, "final_distance": early_distance,
                "joint_speed": 1.0} for r in returns]  # fmt: skip
    finals = greedy_distance * rng.uniform(0.98, 1.02, len(greedy))
    return {
        "cell": cell.name,
        "table": cell.table,
        "observation": cell.observation,
        "bins": cell.bins,
        "seed": seed,
        "steps": steps,
        "wall_s": seconds_per_step * steps,
        "steps_per_s": 1 / seconds_per_step,
        "frame_size": None,
        "episode_steps": [128 * (i + 1) for i in range(returns.size)],
        "episode_returns": [float(x) for x in returns],
        "episode_quality": quality,
        "greedy": {
            "returns": [float(x) for x in greedy],
            "quality": [
                {
                    "distance_return": -10.0,
                    "control_return": float(g) + 10.0,
                    "final_distance": float(f),
                    "joint_speed": 0.5,
                }
                for g, f in zip(greedy, finals, strict=True)
            ],
        },
    }


def _runs(seeds=(1, 2, 4), feature_bonus=50.0, pixel_slowdown=18.0) -> dict[str, list[dict]]:
    """Synthetic runs in which every ordering claim is built in: feature learns best, coarser N
    better, pixels learn nothing (their greedy policy ends where training began) and are
    ``pixel_slowdown`` times slower per step."""
    rng = np.random.default_rng(0)
    runs: dict[str, list[dict]] = {}
    for cell in all_cells():
        if not cell.runnable:
            continue
        for seed in seeds:
            if cell.observation == "pixels":
                returns = -300 + rng.normal(0, 5, EPISODES)
                per_step = 0.002 * pixel_slowdown * rng.uniform(0.95, 1.05)
                row = _row(cell, seed, returns, per_step, greedy_distance=0.2, rng=rng)
            else:
                start = -300 + (feature_bonus if cell.observation == "feature" else 0) - 3 * cell.bins
                returns = start + np.linspace(0, 150, EPISODES) + rng.normal(0, 5, EPISODES)
                per_step = 0.002 * rng.uniform(0.95, 1.05)
                row = _row(cell, seed, returns, per_step, rng=rng)
            runs.setdefault(cell.name, []).append(row)
    return runs


def _flat_runs(values: dict[str, list[float]], noise: float = 0.5) -> dict[str, list[dict]]:
    """Hand-made flat curves: cell name -> one converged value per seed (the run's every episode
    near it), for the equivalence and trend rules."""
    cells = {cell.name: cell for cell in all_cells()}
    rng = np.random.default_rng(1)
    runs: dict[str, list[dict]] = {}
    for name, per_seed in values.items():
        for seed, value in enumerate(per_seed, start=1):
            returns = value + rng.normal(0, noise, 4 * 100)
            runs.setdefault(name, []).append(_row(cells[name], seed, returns, greedy=returns[-5:], rng=rng))
    return runs


def _by_id(results):
    return {result.claim.id: result for result in results}


def test_every_thesis_claim_is_in_the_machinery_with_its_left_out_cells():
    claims, left_out = thesis_claims.thesis_claims()
    ids = [claim.id for claim in claims]
    assert ids[:4] == ["C1", "C1-detection", "C1-pixels", "C2"] and {"C3", "C5", "C7"} <= set(ids)
    for claim in claims:
        for group in claim.groups:
            assert group.method == thesis_claims.METHOD and (group.variant in {c.name for c in all_cells()})
    if ("dqn", "pixels") in NOT_RUNNABLE:
        assert "dqn on pixels left out" in left_out["C2"] and not {c.id: c for c in claims}["C2"].comparisons
    found = [r.claim.id for r in thesis_claims.evaluate(_runs(), scales=SCALES)]
    assert found[:10] == list(thesis_claims.CLAIM_ORDER) and {"C7", "C7-pixels", "C11"} <= set(found)


def test_verdicts_follow_the_built_in_orderings():
    results = _by_id(thesis_claims.evaluate(_runs(), scales=SCALES))
    for claim_id in ("C1", "C1-detection", "C3-ppo", "C5", "C6-pixels", "C7", "C7-pixels", "C11"):
        assert results[claim_id].verdict is Verdict.HOLDS, claim_id
    assert results["C1-pixels"].verdict is Verdict.INCONCLUSIVE  # flat pixel curves: no order of N
    c7 = results["C7"]
    assert sum(r.primary for r in c7.comparisons) == 2  # the area under the curve and the converged value decide
    assert all(r.estimate is not None and math.isfinite(r.estimate.ci_low) for r in c7.comparisons)
    # Budget shares against the stated budgets: DQN 40 episodes x 128 steps of 1.28e6 steps.
    assert results["C1"].budget_fraction == pytest.approx(40 * 128 / 1_280_000)
    assert results["C7"].budget_fraction == pytest.approx(40 * 128 / 1_000_000)


def test_a_reversed_ordering_fails_and_a_wrong_speed_ratio_fails_c3():
    results = _by_id(thesis_claims.evaluate(_runs(feature_bonus=-80.0, pixel_slowdown=100.0), scales=SCALES))
    assert results["C7"].verdict is Verdict.FAILS  # detection now learns better than feature
    assert results["C3-ppo"].verdict is Verdict.FAILS  # 100x is outside 9x..36x


def test_one_seed_is_inconclusive_and_missing_cells_are_not_run():
    results = _by_id(thesis_claims.evaluate(_runs(seeds=(1,)), scales=SCALES))
    assert results["C1"].verdict is Verdict.INCONCLUSIVE and results["C11"].verdict is Verdict.INCONCLUSIVE
    partial = {name: rows for name, rows in _runs().items() if not name.startswith("ppo-")}
    results = _by_id(thesis_claims.evaluate(partial, scales=SCALES))
    assert results["C7"].verdict is Verdict.NOT_RUN
    assert "thesis/ppo-feature-continuous (reacher)" in results["C7"].missing
    assert results["C1"].verdict is Verdict.HOLDS
    assert results["C6"].verdict is Verdict.NOT_RUN
    # Without stored scales the relative-margin claims cannot be judged.
    results = _by_id(thesis_claims.evaluate(_runs()))
    assert results["C6"].verdict is Verdict.NOT_RUN and results["C11"].verdict is Verdict.NOT_RUN


def test_c1_is_judged_on_every_row_of_fig_6_1():
    # Hand-made: N = 5 above 7 above 11 in the feature row, the detection row reversed.
    rows = {f"dqn-feature-N{b}": [-100.0 - 10 * b + d for d in (0, 1, 2)] for b in (5, 7, 11)}
    rows |= {f"dqn-detection-N{b}": [-200.0 + 10 * b + d for d in (0, 1, 2)] for b in (5, 7, 11)}
    results = _by_id(thesis_claims.evaluate(_flat_runs(rows), scales=SCALES))
    assert results["C1"].verdict is Verdict.HOLDS
    assert results["C1-detection"].verdict is Verdict.FAILS
    assert results["C1-pixels"].verdict is Verdict.NOT_RUN


def test_return_claims_size_seeds_for_a_tenth_of_their_cells_return_scale():
    from benchmarks.reporting import stats

    results = _by_id(thesis_claims.evaluate(_runs(), scales=SCALES))
    # C1 (feature): N = 5, 7, 11, scales 152, 140, 126 -> a tenth of their mean, 13.93.
    returns = {thesis_claims.AUC.describe(), thesis_claims.GREEDY.describe()}
    for comparison in results["C1"].comparisons:
        if comparison.statistic in returns:
            ((effect, seeds),) = comparison.seeds_needed
            assert effect == pytest.approx(0.1 * (152 + 140 + 126) / 3, abs=0.005)
            std = comparison.pooled_std
            assert seeds == stats.seeds_to_detect(effect, [std, std], [1.0, -1.0])
        else:  # the budget left at the threshold is a share, not a return: no effect declared
            assert comparison.statistic == thesis_claims.SPEED.describe() and not comparison.seeds_needed
    # C7: continuous cells only, a tenth of 108.
    c7 = [r for r in results["C7"].comparisons if r.statistic == thesis_claims.CONVERGED.describe()]
    assert [e for e, _ in c7[0].seeds_needed] == [pytest.approx(10.8)]
    # No scales stored: nothing declared, the design's MDE alone.
    bare = _by_id(thesis_claims.evaluate(_runs()))["C1"].comparisons
    assert all(not r.seeds_needed for r in bare) and all(math.isfinite(r.detectable) for r in bare)
    # The report's verdict rules name the thesis's margins and effects, not accuracy's.
    rules = " ".join(tables.verdict_rules_text(thesis_claims.MARGINS_RULE, thesis_claims.DECLARED_EFFECTS_RULE))
    assert "accuracy:" not in rules and "mean accuracy (" not in rules and "return scale" in rules


def test_c5_converged_and_c6_are_equivalence_within_a_tenth_of_the_return_scale():
    # DDPG: margin 0.1 x 108 = 10.8. Values 2 apart, little noise: the 90% CI lies inside +-10.8.
    close = {"ddpg-feature-continuous": [-20.0, -21.0, -19.0], "ddpg-detection-continuous": [-22.0, -23.0, -21.0],
             "ddpg-pixels-continuous": [-21.0, -20.0, -22.0]}  # fmt: skip
    assert _by_id(thesis_claims.evaluate(_flat_runs(close), scales=SCALES))["C5-converged"].verdict is Verdict.HOLDS
    # 30 apart: wholly outside the margin.
    far = {**close, "ddpg-pixels-continuous": [-51.0, -50.0, -52.0]}
    result = _by_id(thesis_claims.evaluate(_flat_runs(far), scales=SCALES))["C5-converged"]
    assert result.verdict is Verdict.FAILS
    margins = {r.comparison.margin for r in result.comparisons}
    assert len(margins) == 1 and margins.pop() == pytest.approx(10.8)
    # Two seeds 40 apart: the interval spans the margin, inconclusive.
    noisy = {name: [v[0] - 20, v[0] + 20] for name, v in close.items()}
    assert _by_id(thesis_claims.evaluate(_flat_runs(noisy), scales=SCALES))["C5-converged"].verdict is (
        Verdict.INCONCLUSIVE
    )
    # C6: PPO N = 5 / 7 / 11 within 0.1 x mean(152, 140) = 14.6 and 0.1 x mean(140, 126) = 13.3 ...
    ppo = {f"ppo-feature-N{b}": [-60.0 - 0.2 * b + d for d in (0.0, 0.5, -0.5)] for b in (5, 7, 11)}
    assert _by_id(thesis_claims.evaluate(_flat_runs(ppo), scales=SCALES))["C6"].verdict is Verdict.HOLDS
    # ... and a 60-point effect of N fails it.
    ppo["ppo-feature-N11"] = [-120.0, -120.5, -119.5]
    assert _by_id(thesis_claims.evaluate(_flat_runs(ppo), scales=SCALES))["C6"].verdict is Verdict.FAILS


def test_an_equivalence_pair_is_tost_on_the_90_percent_interval():
    # The thesis's equivalence pairs go through the papers' per-comparison judge (claims.judge_samples).
    def judge(a, b, margin):
        cells = all_cells()[:2]
        terms = ((thesis_claims.cell_group(cells[0]), 1.0), (thesis_claims.cell_group(cells[1]), -1.0))
        comparison = thesis_claims.Comparison("a ~ b", terms, Direction.EQUIVALENT, margin=margin)
        return judge_samples(comparison, "x", True, [a, b])

    a, b = np.array([1.0, 2.0, 3.0]), np.array([0.0, 1.0, 2.0])
    # Difference 1, se sqrt(1/3 + 1/3), df 4: the 90% interval 1 -+ 2.132 x 0.8165 = [-0.741, 2.741].
    inside, spanning = judge(a, b, 2.75), judge(a, b, 2.7)
    assert inside.verdict is Verdict.HOLDS and spanning.verdict is Verdict.INCONCLUSIVE
    assert judge(a + 10, b, 2.0).verdict is Verdict.FAILS
    assert inside.p_value < 0.05 < spanning.p_value


def test_c11_is_a_trend_over_rows_and_n_levels_not_every_inequality():
    # Feature above the others on average, though below detection in one row (the thesis's own tables
    # contradict 5 of its 18 inequalities); value falling with N on average, rising in one row.
    values = {}
    for b, feature, detection in ((5, -70.0, -80.0), (7, -75.0, -72.0), (11, -85.0, -100.0)):
        values[f"dqn-feature-N{b}"] = [feature + d for d in (0.0, 1.0, -1.0)]
        values[f"dqn-detection-N{b}"] = [detection + d for d in (0.0, 1.0, -1.0)]
    results = _by_id(thesis_claims.evaluate(_flat_runs(values), scales=SCALES))
    c11 = results["C11"]
    assert c11.verdict is Verdict.HOLDS, [(r.comparison.label, r.verdict) for r in c11.comparisons]
    assert "feature-best: 3 of 8 rows stored" in c11.note and "finer-worse: 2 of 6 rows stored" in c11.note
    # The trend's contrast by hand: per row (feature - detection) / scale, averaged over the 3 rows.
    feature_best = next(r for r in c11.comparisons if r.primary and "feature above" in r.comparison.label)
    expected = np.mean([10 / 152, -3 / 140, 15 / 126])
    assert feature_best.estimate.value == pytest.approx(expected, abs=2e-3)  # episode noise 0.5 / scale
    # Reversed: feature below everywhere fails.
    reversed_values = {k: [x - 40 if "feature" in k else x for x in v] for k, v in values.items()}
    assert _by_id(thesis_claims.evaluate(_flat_runs(reversed_values), scales=SCALES))["C11"].verdict is Verdict.FAILS


def test_trend_terms_are_the_least_squares_slope_over_n():
    present = {f"dqn-feature-N{b}" for b in (5, 7, 11)}
    terms, used, total = thesis_claims.trend_terms("finer-worse", present, SCALES)
    assert (used, total) == (1, 6)
    scale = np.mean([152, 140, 126])
    # N = 5, 7, 11: centred -8/3, -2/3, 10/3; sum of squares 56/3.
    expected = [(-8 / 3) / (56 / 3) / scale, (-2 / 3) / (56 / 3) / scale, (10 / 3) / (56 / 3) / scale]
    np.testing.assert_allclose([w for _, w in terms], expected)
    values = np.array([-70.0, -72.0, -80.0])  # slope by hand: least squares of value on N
    slope = np.polyfit([5, 7, 11], values, 1)[0] / scale
    assert sum(w * v for (_, w), v in zip(terms, values, strict=True)) == pytest.approx(slope)


def test_learns_nothing_reads_the_final_distance_not_the_control_penalty():
    # A policy that stops moving (control 0, return up from -300 to -25) but ends as far as it began.
    assert thesis_claims.reach_improvement([0.2] * 10, [0.2, 0.2]) == pytest.approx(0.0)
    # One that reaches: final distance 0.2 early (first fifth: 0.2, 0.2), 0.02 greedy.
    assert thesis_claims.reach_improvement([0.2, 0.2, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1], [0.02]) == (
        pytest.approx(0.9)
    )
    runs = _runs()
    for row in runs["ppo-pixels-continuous"]:  # returns rising a lot, the greedy policy still not reaching
        row["episode_returns"] = list(np.linspace(-600, -25, EPISODES))
    assert _by_id(thesis_claims.evaluate(runs, scales=SCALES))["C7-pixels"].verdict is Verdict.HOLDS
    for row in runs["ppo-pixels-continuous"]:  # now it reaches: greedy final distance 0.02 against 0.2
        row["greedy"]["quality"] = [{**q, "final_distance": 0.02 + 0.001 * i} for i, q in
                                    enumerate(row["greedy"]["quality"])]  # fmt: skip
    assert _by_id(thesis_claims.evaluate(runs, scales=SCALES))["C7-pixels"].verdict is Verdict.FAILS


def test_a_failed_run_reads_failed_run(tmp_path):
    runs = {name: rows for name, rows in _runs().items() if name != "ppo-detection-continuous"}
    folder = tmp_path / "thesis" / "quick"
    (folder / thesis_report.FAILED_SUBFOLDER).mkdir(parents=True)
    for rows in runs.values():
        for row in rows:
            (folder / f"{row['cell']}-seed{row['seed']}.json").write_text(json.dumps(row))
    failure = {"cell": "ppo-detection-continuous", "seed": 1, "error": "RuntimeError: boom"}
    (folder / thesis_report.FAILED_SUBFOLDER / "ppo-detection-continuous-seed1.json").write_text(json.dumps(failure))
    results = _by_id(thesis_report.claim_results(folder))
    assert results["C7"].verdict is Verdict.FAILED_RUN and "boom" in results["C7"].note
    assert thesis_report.find_runs(tmp_path, "paper") == folder
    report = (thesis_report.build(folder, tmp_path / "report")).read_text()
    assert "## Failed runs" in report and "RuntimeError: boom" in report
    assert "| C7 | Thesis Fig. 6.4 |" in report and "failed run" in report


def test_the_main_reports_tables_and_counts_take_thesis_by_id():
    found = thesis_claims.evaluate(_runs())
    counts = summary.verdict_counts(found).display
    assert list(counts["paper"]) == ["thesis (Reacher)"]
    assert int(counts["claims"][0]) == len(found)
    assert "C3-ppo" in set(tables.claims_details(found).display["claim"])


def test_statistics_are_the_documented_numbers():
    returns = np.arange(100, dtype=np.float64)
    assert thesis_claims.converged(returns, 25) == (float(np.mean(range(75, 100))), 25)
    assert thesis_claims.converged(returns, 50) == (float(np.mean(range(75, 100))), 25)  # fewer than 4K episodes
    np.testing.assert_allclose(thesis_claims.running_mean(np.arange(12.0), 10), [4.5, 5.5, 6.5])
    cell = next(c for c in all_cells() if c.name == "ppo-feature-N5")
    row = _row(cell, 1, np.linspace(-200, -100, 20))
    frame = thesis_claims.ThesisTables({cell.name: [row]})
    group = thesis_claims.cell_group(cell)
    # Threshold: midpoint of the first running mean and the best; reached at the episode whose window ends there.
    start, best = np.mean(row["episode_returns"][:10]), np.mean(row["episode_returns"][-10:])
    assert frame.threshold("6.3") == pytest.approx((start + best) / 2)
    left, _ = thesis_claims.BudgetLeftAtThreshold().per_seed(frame, group, thesis_claims.ARM, 0)
    reached = np.flatnonzero(thesis_claims.running_mean(np.asarray(row["episode_returns"])) >= frame.threshold("6.3"))
    assert left[0] == pytest.approx(1 - 128 * (reached[0] + 10) / row["steps"])
    ratio, _ = thesis_claims.LogSecondsPerStep().per_seed(frame, group, thesis_claims.ARM, 0)
    assert ratio[0] == pytest.approx(math.log(0.002))


def test_a_tables_not_run_cells_point_at_one_lettered_note_per_reason():
    from benchmarks.definitions.gymnasium.thesis_definition import PAPER_NOT_RUN

    text = thesis_report.table_markdown("6.1", {}, "paper")
    rows = [line for line in text.splitlines() if line.startswith("| feature") or line.startswith("| pixels")]
    assert rows[0].count("not run (a)") == 3  # the three N levels, one note
    assert rows[1].count("not run (c)") == 3
    notes = [line for line in text.splitlines() if line.startswith("Not run: ")]
    assert len(notes) == 1 and notes[0].count("(a)") == notes[0].count("(b)") == notes[0].count("(c)") == 1
    assert PAPER_NOT_RUN["pixels"] in notes[0] and "(d)" not in notes[0]
    assert thesis_report.table_markdown("6.1", {}, "quick").count("not in this profile") == 1


def test_a_variants_runs_folder_reports_under_its_profile(tmp_path):
    runs = tmp_path / "thesis" / "paper-range-3"
    runs.mkdir(parents=True)
    for rows in _runs(seeds=(1, 2)).values():
        for row in rows:
            if row["cell"].startswith("dqn-feature"):
                (runs / f"{row['cell']}-seed{row['seed']}.json").write_text(json.dumps(row))
    (runs / "scales.json").write_text(json.dumps(SCALES))
    report = thesis_report.build(runs, tmp_path / "out").read_text()
    assert report.splitlines()[0].endswith("(protocol variant range-3)")
    # The paper profile's reasons for the cells not run, and its validation, not a profile "paper-range-3".
    assert "not in this run" in report and "not in this profile" not in report
    assert "Not run for profile paper: python -m benchmarks.ablation validation --profile paper" in report
