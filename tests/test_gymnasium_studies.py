"""A full replicate plans the Gymnasium studies (thesis-reacher, validation) after the grid."""

from __future__ import annotations

import json

import pytest

from benchmarks import replicate
from benchmarks.definitions.gymnasium import validation_definition
from benchmarks.definitions.gymnasium.thesis_definition import PROFILES
from benchmarks.jobs import grid
from benchmarks.running.gymnasium import studies_runner


def _args(tmp_path, *extra):
    return grid.grid_options(
        replicate.make_parser().parse_args(["--profile", "smoke", "--results", str(tmp_path), *extra])
    )


def test_a_full_replicate_plans_both_studies_and_the_flag_leaves_them_out(tmp_path):
    plan = grid.gymnasium_plan(_args(tmp_path), full=True)
    assert plan.studies() == ["thesis-reacher", "validation"]
    thesis = [run for run in plan.runs if run.study == "thesis-reacher"]
    assert {run.name for run in thesis} == set(PROFILES["smoke"].cells)
    cases = {run.name.split("/")[0] for run in plan.runs if run.study == "validation"}
    assert cases == {"pendulum-td3", "pendulum-ppo"}  # smoke and quick: the default pair
    thesis_paper = {run.name for run in studies_runner.thesis_runs("paper", tmp_path)}
    assert thesis_paper and not any("-pixels-" in name for name in thesis_paper)  # days per run on a CPU
    assert any("-pixels-" in name for name in {run.name for run in thesis})  # smoke keeps them
    paper = studies_runner.validation_runs("paper", tmp_path)
    cases = {run.name.split("/")[0] for run in paper}
    assert cases == set(validation_definition.CASES)
    assert {"reacher-td3", "reacher-ppo", "reacher-ddpg", "reacher-dqn"} <= cases
    assert len(plan.to_do) == len(plan.runs) and all(run.seconds is None for run in plan.runs)
    assert grid.gymnasium_plan(_args(tmp_path, "--no-gymnasium"), full=True) is None
    assert grid.gymnasium_plan(_args(tmp_path), full=False) is None  # --only / --method: a partial grid


def test_finished_runs_are_done_and_time_the_rest(tmp_path):
    smoke = tmp_path / "thesis" / "smoke"
    smoke.mkdir(parents=True)
    (smoke / "ppo-feature-N5-seed1.json").write_text(json.dumps({"steps": 640, "wall_s": 3.2}))
    quick = tmp_path / "thesis" / "quick"
    quick.mkdir()  # a pixel run timed at 64x64 frames: the smoke profile's 40x40 costs (40/64)^2 as much per step
    (quick / "ppo-pixels-continuous-seed1.json").write_text(
        json.dumps({"steps": 1000, "wall_s": 100.0, "frame_size": 64})
    )
    plan = studies_runner.plan("smoke", tmp_path)
    by_name = {run.name: run for run in plan.runs if run.study == "thesis-reacher"}
    assert by_name["ppo-feature-N5"].done and not by_name["ppo-pixels-continuous"].done
    steps = by_name["ppo-pixels-continuous"].steps
    assert by_name["ppo-pixels-continuous"].seconds == pytest.approx(0.1 * (40 / 64) ** 2 * steps)
    line = plan.lines()[0]
    to_do = len(PROFILES["smoke"].cells) * len(PROFILES["smoke"].seeds) - 1
    assert line.startswith(f"thesis-reacher: 1 done, {to_do} to do (est. ") and "never timed here" in line


def test_an_unknown_profile_is_one_line():
    with pytest.raises(Exception, match="no profile 'huge'"):
        studies_runner.plan("huge", None)
