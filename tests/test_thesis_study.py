"""The thesis-reacher and validation studies: CI smokes of both, and their summary rules."""

from __future__ import annotations

import json

import numpy as np
import pytest

from benchmarks import ablation, thesis, validation
from benchmarks.reporting import thesis_report


def test_both_studies_are_listed():
    listing = ablation.study_listing()
    assert "thesis-reacher" in listing and "validation" in listing


def test_thesis_reacher_smoke_builds_the_report(tmp_path):
    """One seed of a DQN, DDPG, discrete and continuous PPO cell, one detection and one pixel run."""
    code = ablation.main(["thesis-reacher", "--profile", "smoke", "--out", str(tmp_path / "r"),
                          "--report-dir", str(tmp_path / "p")])  # fmt: skip
    assert code == 0
    runs = thesis_report.load_runs(tmp_path / "r" / "smoke")
    assert set(runs) == set(thesis.PROFILES["smoke"].cells)
    detection = runs["dqn-detection-N5"][0]["detection"]
    assert detection["steps"] >= 256 and 0 <= detection["fallbacks"] <= detection["steps"]
    assert runs["ppo-pixels-continuous"][0]["frame_size"] == 40
    for rows in runs.values():
        assert len(rows[0]["episode_returns"]) == rows[0]["steps"] // 128
    report = (tmp_path / "p" / "smoke" / "report.md").read_text()
    for needle in ("Table 6.1", "Table 6.4", "-77.39", "not learned", "| C3 |", "| C11 |", "Detection over 20 resets"):
        assert needle in report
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
