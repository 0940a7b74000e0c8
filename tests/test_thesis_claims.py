"""The thesis's claims in the papers' claims machinery: statistics, verdicts, not run, failed run."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from benchmarks.reporting import summary, tables, thesis_claims, thesis_report
from benchmarks.reporting.stats import Verdict
from benchmarks.thesis_study import NOT_RUNNABLE, all_cells

EPISODES = 40


def _row(cell, seed: int, returns: np.ndarray, seconds_per_step: float = 0.002) -> dict:
    steps = 128 * returns.size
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
    }


def _runs(seeds=(1, 2, 4), feature_bonus=50.0, pixel_slowdown=18.0) -> dict[str, list[dict]]:
    """Synthetic runs in which every claim's ordering is built in: feature learns best, coarser N
    better, pixels learn nothing and are ``pixel_slowdown`` times slower per step."""
    rng = np.random.default_rng(0)
    runs: dict[str, list[dict]] = {}
    for cell in all_cells():
        if not cell.runnable:
            continue
        for seed in seeds:
            if cell.observation == "pixels":
                returns = -300 + rng.normal(0, 5, EPISODES)
                per_step = 0.002 * pixel_slowdown * rng.uniform(0.95, 1.05)
            else:
                start = -300 + (feature_bonus if cell.observation == "feature" else 0) - 3 * cell.bins
                returns = start + np.linspace(0, 150, EPISODES) + rng.normal(0, 5, EPISODES)
                per_step = 0.002 * rng.uniform(0.95, 1.05)
            runs.setdefault(cell.name, []).append(_row(cell, seed, returns, per_step))
    return runs


def _by_id(results):
    return {result.claim.id: result for result in results}


def test_every_thesis_claim_is_in_the_machinery_with_its_left_out_cells():
    claims, left_out = thesis_claims.thesis_claims()
    ids = [claim.id for claim in claims]
    assert ids[:3] == ["C1", "C2", "C3"] and {"C5", "C6", "C7", "C11"} <= set(ids)
    for claim in claims:
        for group in claim.groups:
            assert group.method == thesis_claims.METHOD and (group.variant in {c.name for c in all_cells()})
    if ("dqn", "pixels") in NOT_RUNNABLE:
        assert "dqn on pixels left out" in left_out["C2"] and not {c.id: c for c in claims}["C2"].comparisons


def test_verdicts_follow_the_built_in_orderings():
    results = _by_id(thesis_claims.evaluate(_runs()))
    for claim_id in ("C1", "C3-ppo", "C5", "C6", "C6-pixels", "C7", "C7-pixels", "C11"):
        assert results[claim_id].verdict is Verdict.HOLDS, claim_id
    c7 = results["C7"]
    assert sum(r.primary for r in c7.comparisons) == 2  # the area under the curve and the converged value decide
    assert all(r.estimate is not None and math.isfinite(r.estimate.ci_low) for r in c7.comparisons)
    assert 0 < results["C1"].budget_fraction < 1


def test_a_reversed_ordering_fails_and_a_wrong_speed_ratio_fails_c3():
    results = _by_id(thesis_claims.evaluate(_runs(feature_bonus=-80.0, pixel_slowdown=100.0)))
    assert results["C7"].verdict is Verdict.FAILS  # detection now learns better than feature
    assert results["C3-ppo"].verdict is Verdict.FAILS  # 100x is outside 9x..36x


def test_one_seed_is_inconclusive_and_missing_cells_are_not_run():
    results = _by_id(thesis_claims.evaluate(_runs(seeds=(1,))))
    assert results["C1"].verdict is Verdict.INCONCLUSIVE
    partial = {name: rows for name, rows in _runs().items() if not name.startswith("ppo-")}
    results = _by_id(thesis_claims.evaluate(partial))
    assert results["C7"].verdict is Verdict.NOT_RUN
    assert "thesis/ppo-feature-continuous (reacher)" in results["C7"].missing
    assert results["C1"].verdict is Verdict.HOLDS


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
