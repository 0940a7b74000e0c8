"""The thesis-reacher and validation studies: CI smokes of both, and their summary rules."""

from __future__ import annotations

import json

import numpy as np
import pytest

from benchmarks import ablation, thesis, thesis_study, validation
from benchmarks.reporting import thesis_claims, thesis_report
from benchmarks.reporting.stats import Verdict


def test_both_studies_are_listed():
    listing = ablation.study_listing()
    assert "thesis-reacher" in listing and "validation" in listing


def test_thesis_reacher_smoke_builds_the_report(tmp_path):
    """One seed of a DQN, DDPG, discrete and continuous PPO cell, one detection and two pixel runs."""
    code = ablation.main(["thesis-reacher", "--profile", "smoke", "--out", str(tmp_path / "r"),
                          "--report-dir", str(tmp_path / "p")])  # fmt: skip
    assert code == 0
    runs = thesis_report.load_runs(tmp_path / "r" / "smoke")
    assert set(runs) == set(thesis.PROFILES["smoke"].cells)
    detection = runs["dqn-detection-N5"][0]["detection"]
    assert detection["steps"] >= 256 and 0 <= detection["fallbacks"] <= detection["steps"]
    assert runs["ppo-pixels-continuous"][0]["frame_size"] == 40
    assert runs["dqn-pixels-N5"][0]["frame_size"] == 40 and runs["dqn-pixels-N5"][0]["steps"] == 256
    for rows in runs.values():
        assert len(rows[0]["episode_returns"]) == rows[0]["steps"] // 128
    report = (tmp_path / "p" / "smoke" / "report.md").read_text()
    for needle in ("Table 6.1", "Table 6.4", "-77.39", "not learned", "| C3 |", "| C11 |", "Detection over 20 resets"):
        assert needle in report
    # The DQN pixel run gives C2's statistic (C2 and C3 compare every N, which smoke does not run).
    tables = thesis_claims.ThesisTables(runs)
    pixels = thesis_claims.cell_group(thesis_study.Cell("6.1", "pixels", 5))
    values, missing = thesis_claims.COMMON_AUC.per_seed(tables, pixels, "reacher", 0)
    assert missing is None and values.size == 1 and np.isfinite(values).all()
    results = {result.claim.id: result for result in thesis_claims.evaluate(runs)}
    assert results["C2"].verdict is Verdict.NOT_RUN and results["C1"].verdict is Verdict.NOT_RUN
    assert (tmp_path / "p" / "smoke" / "figure-6.4.png").exists()
    # Rebuilding from the stored runs alone gives the same report.
    thesis_report.build(tmp_path / "r" / "smoke", tmp_path / "again")
    assert (tmp_path / "again" / "report.md").read_text() == report


def test_validation_smoke_trains_both_sides(tmp_path):
    code = ablation.main(["validation", "--profile", "smoke", "--cases", "pendulum-td3,pendulum-ppo,pendulum-dqn",
                          "--seeds", "1", "--out", str(tmp_path)])  # fmt: skip
    assert code == 0
    summary = json.loads((tmp_path / "summary-smoke.json").read_text())
    assert [line["case"] for line in summary] == ["pendulum-td3", "pendulum-ppo", "pendulum-dqn"]
    assert all(line["verdict"] in ("ok", "worse") for line in summary)
    row = json.loads((tmp_path / "pendulum-td3-ours-smoke-seed0.json").read_text())
    assert row["steps"] == 400 and len(row["curve_returns"]) == 2


def _row(side: str, value: float, seed: int) -> dict:
    return {"case": "c", "side": side, "final_return": value, "wall_s": 1.0, "seed": seed}


def test_validation_verdict_is_within_sb3s_ci_or_better():
    sb3 = [_row("sb3", v, i) for i, v in enumerate([-150.0, -160.0, -170.0])]
    mean, low, high = validation.t_interval(np.array([-150.0, -160.0, -170.0]))
    assert mean == -160.0 and low == pytest.approx(-160 - 4.303 * 10 / np.sqrt(3), abs=0.01) and high > mean
    ok = validation.summarise([*sb3, *[_row("ours", v, i) for i, v in enumerate([-180.0, -185.0, -175.0])]])
    assert ok[0]["verdict"] == "ok"  # -180 lies inside SB3's interval (-184.8, -135.2)
    worse = validation.summarise([*sb3, *[_row("ours", v, i) for i, v in enumerate([-300.0, -310.0, -290.0])]])
    assert worse[0]["verdict"] == "worse"


def test_bad_study_input_is_one_line(tmp_path, capsys):
    assert ablation.main(["thesis-reacher", "--profile", "huge", "--out", str(tmp_path)]) == 2
    assert ablation.main(["thesis-reacher", "--profile", "smoke", "--cells", "sac-*", "--out", str(tmp_path)]) == 2
    assert ablation.main(["validation", "--profile", "smoke", "--cases", "nope", "--out", str(tmp_path)]) == 2
    errors = capsys.readouterr().err.strip().splitlines()
    assert errors == [
        "error: unknown profile 'huge' (choose from smoke, quick, paper)",
        "error: --cells 'sac-*' matches no cell of profile 'smoke'",
        errors[2],
    ]
    assert errors[2].startswith("error: unknown validation case 'nope'")


def test_validation_smoke_on_reacher_v5_for_every_algorithm(tmp_path):
    """TD3, DDPG, PPO and the discretised DQN on Reacher-v5 (Gymnasium defaults), both sides."""
    cases = ["reacher-td3", "reacher-ddpg", "reacher-ppo", "reacher-dqn"]
    assert (
        validation.main(["--profile", "smoke", "--cases", ",".join(cases), "--seeds", "1", "--out", str(tmp_path)]) == 0
    )
    summary = json.loads((tmp_path / "summary-smoke.json").read_text())
    assert [line["case"] for line in summary] == cases
    for line in summary:
        assert (
            line["verdict"] in ("ok", "worse")
            and np.isfinite(line["ours"]["mean"])
            and np.isfinite(line["sb3"]["mean"])
        )
    dqn = json.loads((tmp_path / "reacher-dqn-ours-smoke-seed0.json").read_text())
    assert dqn["steps"] == 400 and len(dqn["curve_returns"]) == 400 // 50  # Reacher-v5's 50-step episodes


def test_every_cell_runs_and_quick_pixel_cells_share_their_tables_warm_up():
    assert all(cell.runnable for cell in thesis_study.all_cells()) and not thesis_study.NOT_RUNNABLE
    quick, paper = thesis.PROFILES["quick"], thesis.PROFILES["paper"]
    pixels, feature = thesis_study.Cell("6.1", "pixels", 7), thesis_study.Cell("6.1", "feature", 7)
    assert thesis_study.budget(pixels, quick) == 1_280 and thesis_study.budget(feature, quick) == 5_120
    assert thesis_study.warmup(pixels, quick) == thesis_study.warmup(feature, quick) == 320  # a quarter of 1,280
    ddpg = [thesis_study.Cell("6.2", o, 0) for o in thesis_study.OBSERVATIONS]
    assert {thesis_study.warmup(c, quick) for c in ddpg} == {160}
    assert thesis_study.budget(pixels, paper) == 100_000 and thesis_study.warmup(pixels, paper) == 1_000


def test_auc_over_the_steps_all_cells_reached():
    def run(seed, returns):
        return {"seed": seed, "steps": 128 * len(returns), "wall_s": 1.0, "episode_returns": returns,
                "episode_steps": [128 * (i + 1) for i in range(len(returns))]}  # fmt: skip

    short, long = "dqn-pixels-N5", "dqn-feature-N5"  # both of Table 6.1
    tables = thesis_claims.ThesisTables(
        {short: [run(1, [-9.0, -1.0]), run(2, [-7.0, -3.0])], long: [run(1, [-5.0, -5.0, 100.0, 100.0])] * 2}
    )
    assert tables.common_steps("6.1") == 256
    groups = {o: thesis_claims.cell_group(thesis_study.Cell("6.1", o, 5)) for o in ("pixels", "feature")}
    for group in groups.values():
        values, _ = thesis_claims.COMMON_AUC.per_seed(tables, group, "reacher", 0)
        assert values.tolist() == [-5.0, -5.0]  # the long cell's later episodes do not count
    whole, _ = thesis_claims.AUC.per_seed(tables, groups["feature"], "reacher", 0)
    assert whole.tolist() == [47.5, 47.5]


def test_parallel_workers_store_the_same_runs_as_one(tmp_path):
    cells = "ppo-feature-N5,ppo-feature-continuous"
    for workers in ("1", "2"):
        where = ["--out", str(tmp_path / workers), "--report-dir", str(tmp_path / f"p{workers}")]
        assert thesis.main(["--profile", "smoke", "--cells", cells, "--workers", workers, *where]) == 0
    one, two = (thesis_report.load_runs(tmp_path / w / "smoke") for w in ("1", "2"))
    assert set(one) == set(two) == set(cells.split(","))
    for name in one:
        assert one[name][0]["episode_returns"] == two[name][0]["episode_returns"]
