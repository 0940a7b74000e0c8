"""Bad input to each CLI: one line naming the problem, exit status 2, nothing written."""

from __future__ import annotations

import pandas as pd
import pytest
import torch

import methods
from benchmarks import ablation, replicate
from benchmarks.definitions.profiles import get_profile
from benchmarks.definitions.studies import STUDIES
from benchmarks.reporting import tables
from benchmarks.running import estimation, session
from benchmarks.running.grid import DatasetRef, build_grid, with_precision
from benchmarks.store import results
from methods.examples import cem_linear
from methods.examples.cem_linear import LinearBeliefPolicy
from tests.conftest import SMALL_SYNTH

pytestmark = pytest.mark.usefixtures("small_synth")  # built once; the CLIs load it from the cache

SMALL = [item for name, value in SMALL_SYNTH.items() for item in ("--set", f"data.{name}={value}")]


@pytest.fixture(autouse=True)
def example_registered(monkeypatch):
    monkeypatch.setitem(methods.METHOD_MODULES, "cem_linear", "methods.examples.cem_linear")


def _args(tmp_path, *extra: str) -> list[str]:
    return [
        "--profile",
        "smoke",
        "--dataset",
        "synth",
        *SMALL,
        "--results",
        str(tmp_path / "results"),
        "--report-dir",
        str(tmp_path / "report"),
        "--no-report",
        *extra,
    ]


def _expect_error(capsys, tmp_path, main, argv, message):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err, err
    assert message in err, err
    assert not (tmp_path / "results").exists() and not (tmp_path / "report").exists()


BAD_REPLICATE = [
    (["--only", "nope"], "unknown study 'nope'"),
    (["--method", "nope"], "unknown method 'nope'"),
    (["--method", "cem_linear:nope"], "has no variant 'nope'"),
    (["--profile", "huge"], "unknown profile 'huge'"),
    (["--dataset", "mnist"], "unknown data set 'mnist'"),
    (["--dataset", "germs"], "needs --germs-dir"),
    (["--dataset", "germs", "--germs-dir", "/nonexistent/germs"], "not a readable folder"),
    (["--germs-dir", "/tmp"], "applies to --dataset germs only"),
    (["--set", "cem_linear.iterations=many"], "expected an integer"),
    (["--set", "cem_linear.iterations=0"], "iterations must be >= 1"),
    (["--set", "cem_linear.speed=1"], "has no field 'speed'"),
    (["--set", "nope.iterations=1"], "unknown method 'nope'"),
    (["--set", "data.n_objects=lots"], "expected an integer"),
    (["--arms", "up"], "unknown arm up"),
    (["--seeds", "0", "--method", "random"], "--seeds must be >= 1"),
    (["--executor", "slurm"], "unknown executor 'slurm'"),
    (["--precision", "fp16"], "unknown precision 'fp16'"),
    (["--set", "td3_vtm.precision=fp8"], "precision: 'fp8' is not one of"),
    (["--bogus"], "unrecognized arguments: --bogus"),
]


@pytest.mark.parametrize(("extra", "message"), BAD_REPLICATE, ids=[m for _, m in BAD_REPLICATE])
def test_replicate_rejects_bad_input(capsys, tmp_path, extra, message):
    _expect_error(capsys, tmp_path, replicate.main, _args(tmp_path, *extra), message)


def test_ablation_rejects_bad_input(capsys, tmp_path):
    _expect_error(capsys, tmp_path, ablation.main, _args(tmp_path, "nope"), "unknown study 'nope'")
    _expect_error(capsys, tmp_path, ablation.main, _args(tmp_path), "name a study")
    _expect_error(capsys, tmp_path, ablation.main, _args(tmp_path, "vtm", "--profile", "huge"), "unknown profile")


def test_an_unavailable_study_named_explicitly_is_an_error(capsys, tmp_path, monkeypatch):
    monkeypatch.delitem(methods.METHOD_MODULES, "td3_vtm", raising=False)
    _expect_error(
        capsys,
        tmp_path,
        ablation.main,
        _args(tmp_path, "sampling"),
        "study sampling is unavailable: method td3_vtm is not registered",
    )


def test_results_of_another_data_set_are_refused(capsys, tmp_path):
    runs = tmp_path / "results" / "runs"
    key = results.RunKey("synth", "0" * 64, "smoke", "random", "default", "left", 0)
    results.write_run(
        runs,
        key,
        config={},
        evaluation=pd.DataFrame({"k": [0], "accuracy": [1.0], "entropy": [0.0], "n_starts": [1]}),
        curves=pd.DataFrame(),
        policy=LinearBeliefPolicy(512.0, torch.zeros(4)),
        provenance={"wall_time_s": {"train": 0.0, "eval": 0.0}},
    )
    before = sorted(path.name for path in runs.iterdir())
    assert replicate.main(_args(tmp_path, "--method", "random")) == 2
    err = capsys.readouterr().err.strip()
    assert "holds results of another data set (synth-00000000 (1 runs))" in err and "\n" not in err
    assert sorted(path.name for path in runs.iterdir()) == before


def test_a_changed_config_is_refused_on_stored_runs(capsys, tmp_path):
    assert replicate.main(_args(tmp_path, "--method", "cem_linear")) == 0
    capsys.readouterr()
    stored = sorted((tmp_path / "results" / "runs").iterdir())
    assert replicate.main(_args(tmp_path, "--method", "cem_linear", "--set", "cem_linear.initial_std=2.0")) == 2
    err = capsys.readouterr().err.strip()
    assert "different method config" in err and "initial_std: stored 1.0, now 2.0" in err and "\n" not in err
    assert sorted((tmp_path / "results" / "runs").iterdir()) == stored


@pytest.mark.parametrize("own_budget", [True, False], ids=["training_budget", "budget-fields"])
def test_dry_run_lists_the_grid_and_trains_nothing(capsys, tmp_path, monkeypatch, own_budget):
    if not own_budget:  # calibrate through the budget fields, as for a method without the hook
        monkeypatch.delattr(cem_linear, "training_budget")
    argv = _args(tmp_path, "--method", "cem_linear", "--method", "oracle", "--seeds", "2", "--dry-run")
    assert replicate.main(argv) == 0
    out = capsys.readouterr().out
    assert "cem_linear / default" in out and "oracle / default" in out
    assert "4 runs" in out and "0 done, 4 to do" in out and "estimated wall time:" in out
    assert not (tmp_path / "results" / "runs").exists() and not (tmp_path / "results" / "sessions.jsonl").exists()
    (estimate,) = (tmp_path / "results" / "estimates").iterdir()
    per_run = results.estimated_runs(estimate)
    assert len(per_run) == 4 and all(seconds > 0 for seconds in per_run.values())


def test_a_session_records_its_cost_beside_the_dry_run_estimate(capsys, tmp_path):
    argv = _args(tmp_path, "--method", "cem_linear", "--method", "random", "--seeds", "2", "--workers", "1")
    assert replicate.main([*argv, "--dry-run"]) == 0
    assert replicate.main(argv) == 0
    assert replicate.main(argv) == 0  # nothing left to do: no session line
    (session,) = results.load_sessions(tmp_path / "results").itertuples(index=False)
    assert session.runs == 4 and session.failed == 0 and session.workers == 1 and session.profile == "smoke"
    assert 0 < session.longest_run_s <= session.compute_s <= session.wall_s * session.workers + 1e-9
    assert session.estimated_wall_s > 0
    table = tables.sessions_table(results.load_sessions(tmp_path / "results"))
    assert table.display.shape[0] == 1 and "wall / ideal" in table.display.columns


def test_a_grid_says_its_cost_and_how_to_resume_and_weights_its_bar_by_time(capsys, tmp_path):
    argv = _args(tmp_path, "--method", "cem_linear", "--method", "random", "--seeds", "2", "--workers", "1")
    assert replicate.main([*argv, "--dry-run"]) == 0
    (estimate,) = (tmp_path / "results" / "estimates").iterdir()
    per_run = results.estimated_runs(estimate)
    capsys.readouterr()
    assert replicate.main(argv) == 0
    err = capsys.readouterr().err
    expected = estimation.duration(estimation.makespan(list(per_run.values()), workers=1))
    assert f"estimated {expected} on 1 worker" in err and "the same command resumes where it stopped" in err
    assert "(ETA from the estimate)" in err  # the dry run covered every run: the bar is one of time


def test_run_weights_are_estimated_seconds_only_when_every_run_has_one():
    extra = [("random", None), ("sequential", None)]
    spec = build_grid([], get_profile("smoke"), DatasetRef("synth", "ab" * 32), extra_runs=extra).runs
    names = [s.key.folder_name for s in spec]
    assert len(names) >= 2
    weights, weighted = session.run_weights(spec, {name: 10.0 * (i + 1) for i, name in enumerate(names)})
    assert weighted and weights == [10.0 * (i + 1) for i in range(len(names))]
    partial = {names[0]: 5.0}
    assert session.run_weights(spec, partial) == ([1.0] * len(names), False)  # one run lacks an estimate
    assert session.run_weights(spec, {}) == ([1.0] * len(names), False)


def test_calibrated_estimates_scale_with_work_and_starts(example_registered):
    spec = build_grid([], get_profile("quick"), DatasetRef("synth", "ab" * 32), extra_runs=[("cem_linear", None)]).runs[
        0
    ]
    own = estimation.Calibration(fixed_s=1.0, per_work_s=0.001, eval_s=2.0, eval_starts=1000, work_fields=None)
    assert own.estimate(spec, candidates=10_000) == pytest.approx(1.0 + 0.001 * 10 * 16 * 64 + 2.0 * 2000 / 1000)
    fields = estimation.Calibration(
        fixed_s=1.0, per_work_s=0.5, eval_s=2.0, eval_starts=1000, work_fields=("iterations",)
    )
    assert fields.estimate(spec, candidates=500) == pytest.approx(1.0 + 0.5 * 10 + 2.0 * 500 / 1000)
    # A run that evaluates another run's policy (an evaluation-only setting) pays evaluation only.
    assert fields.estimate(spec, candidates=500, trains=False) == pytest.approx(2.0 * 500 / 1000)
    assert estimation.makespan([5.0, 4.0, 3.0, 3.0, 1.0], workers=2) == 8.0


def test_ablation_list_names_every_study_with_its_figure(capsys):
    assert ablation.main(["--list"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in out] == [*STUDIES, *ablation.GYM_STUDIES]
    assert any(line.startswith("vtm") and "Fig. 8" in line for line in out)
    assert any(line.startswith("exploration") and "PPO-DE" in line and "Fig. 7" in line for line in out)


def test_help_explains_resumption(capsys):
    with pytest.raises(SystemExit):
        replicate.main(["--help"])
    assert "resumes" in capsys.readouterr().out


def test_precision_sets_the_field_of_every_method_that_has_it():
    per_method = with_precision({"ppo_de": {"precision": "fp32", "iterations": 3}}, "bf16")
    assert per_method["td3_vtm"] == {"precision": "bf16"}
    assert per_method["ppo_de"] == {"precision": "fp32", "iterations": 3}  # an explicit --set wins
    assert "cem_linear" not in per_method and "random" not in per_method  # no precision field
    assert with_precision({"dql": {"episodes": 2}}, None) == {"dql": {"episodes": 2}}
