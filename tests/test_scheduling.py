"""The grid's scheduling: the longest-first simulation behind every wall-time estimate (one machine
and a cluster of N), and the check of a finished session against its floor."""

from __future__ import annotations

import pandas as pd
import pytest
import torch

import methods
from aorbench.errors import AorError
from benchmarks import replicate
from benchmarks.running import estimation
from benchmarks.running import session as grid_session
from benchmarks.running.executors import make_executor
from benchmarks.store import results
from methods.examples.cem_linear import LinearBeliefPolicy
from tests.conftest import SMALL_SYNTH


def test_longest_first_on_hand_made_durations():
    # 5 | 4 -> 5, 4; 3 -> 5, 7; 3 -> 8, 7; 1 -> 8, 8.
    assert estimation.makespan([5.0, 4.0, 3.0, 3.0, 1.0], workers=2) == 8.0
    # Longest first is not optimal: 3 | 3, then 2, 2, 2 -> 7 (3+2+2 | 3+2), where 6 (3+3 | 2+2+2) exists.
    assert estimation.makespan([2.0, 3.0, 2.0, 3.0, 2.0], workers=2) == 7.0
    # The order given does not matter; the longest run bounds the wall time from below.
    assert estimation.makespan([1.0, 10.0, 1.0], workers=4) == 10.0
    assert estimation.makespan([4.0, 4.0, 4.0], workers=1) == 12.0
    assert estimation.makespan([], workers=3) == 0.0


def test_a_cluster_is_the_same_simulation_over_nodes_x_workers_slots():
    estimates = {"a": 6.0, "b": 5.0, "c": 4.0, "d": 3.0, "e": 2.0, "f": 2.0}
    # One machine, 2 workers: 6 | 5; 4 -> 6, 9; 3 -> 9, 9; 2 -> 11, 9; 2 -> 11, 11.
    assert estimation.cluster_wall_s(estimates, workers=2, nodes=1) == 11.0
    # Two machines, 4 slots: 6 | 5 | 4 | 3; 2 -> 6, 5, 4, 5; 2 -> 6, 5, 6, 5.
    assert estimation.cluster_wall_s(estimates, workers=2, nodes=2) == 6.0
    # More slots than runs: the longest run.
    assert estimation.cluster_wall_s(estimates, workers=2, nodes=8) == 6.0


def test_longest_first_stays_within_the_goal_on_a_paper_like_mix():
    """Hundreds of runs of a few sizes (PPO-DE's long runs, TD3-VTM's, short baselines): the
    simulated wall time is within SCHEDULING_GOAL of max(compute / slots, longest run)."""
    durations = [5_600.0] * 220 + [1_900.0] * 180 + [600.0] * 120 + [5.0] * 60
    for slots in (2, 8, 32):
        floor = max(sum(durations) / slots, max(durations))
        assert estimation.makespan(durations, slots) / floor <= results.SCHEDULING_GOAL


def test_the_scheduling_ratio_of_a_session():
    session = {"wall_s": 12.0, "compute_s": 20.0, "longest_run_s": 4.0, "workers": 2}
    assert results.scheduling_floor(session) == 10.0  # compute / workers
    assert results.scheduling_ratio(session) == pytest.approx(1.2)
    serial_tail = {"wall_s": 6.6, "compute_s": 10.0, "longest_run_s": 6.0, "workers": 4}
    assert results.scheduling_floor(serial_tail) == 6.0  # the longest run
    assert results.scheduling_ratio(serial_tail) == pytest.approx(1.1)
    for workers in (None, 0, float("nan")):
        assert results.scheduling_ratio({**session, "workers": workers}) is None
    line = grid_session.scheduling_line({**session, "wall_s": 12.4})
    assert "1.24 x the floor max(compute / workers, longest run) = 0 min 10 s" in line and "on 2 workers" in line


def test_a_finished_grid_closes_with_its_scheduling_ratio(tmp_path, capsys, monkeypatch, small_synth):
    monkeypatch.setitem(methods.METHOD_MODULES, "cem_linear", "methods.examples.cem_linear")
    small = [item for name, value in SMALL_SYNTH.items() for item in ("--set", f"data.{name}={value}")]
    argv = ["--profile", "smoke", "--dataset", "synth", *small, "--results", str(tmp_path), "--no-report"]
    assert replicate.main([*argv, "--method", "cem_linear", "--seeds", "2", "--workers", "1"]) == 0
    (session,) = results.load_sessions(tmp_path).to_dict("records")
    assert grid_session.scheduling_line(session) in capsys.readouterr().err
    assert results.scheduling_ratio(session) >= 1.0  # a wall time never beats its own runs' seconds


def test_the_dry_run_estimates_one_machine_and_a_cluster(tmp_path, capsys, monkeypatch, small_synth):
    monkeypatch.setitem(methods.METHOD_MODULES, "cem_linear", "methods.examples.cem_linear")
    small = [item for name, value in SMALL_SYNTH.items() for item in ("--set", f"data.{name}={value}")]
    argv = ["--profile", "smoke", "--dataset", "synth", *small, "--results", str(tmp_path), "--no-report"]
    grid = ["--method", "cem_linear", "--method", "oracle", "--seeds", "3", "--workers", "2", "--dry-run"]
    assert replicate.main([*argv, *grid, "--nodes", "3"]) == 0
    out = capsys.readouterr().out
    (estimate,) = (tmp_path / "estimates").iterdir()
    per_run = list(results.estimated_runs(estimate).values())
    assert len(per_run) == 6
    one = estimation.duration(estimation.makespan(per_run, 2))
    three = estimation.duration(estimation.makespan(per_run, 6))
    assert f"estimated wall time: {one} on 2 workers" in out
    assert f"cluster of 3 such machines (--executor ray): {three} on 3 nodes x 2 workers" in out
    assert replicate.main([*argv, *grid, "--nodes", "0"]) == 2
    assert "--nodes must be >= 1, got 0" in capsys.readouterr().err


def test_workers_do_not_apply_to_a_cluster():
    pytest.importorskip("ray")
    with pytest.raises(AorError, match="--workers sets a local Ray instance's CPUs"):
        make_executor("ray", 2, "127.0.0.1:6379")
    assert make_executor("ray", None, "127.0.0.1:6379").slots is None  # known once connected


def test_finished_runs_estimate_by_their_cpu_time_else_their_wall_time(tmp_path):
    """A run's wall time on a shared machine measures the load; its CPU time is what a worker of an
    idle machine takes, so that is what the dry run reuses (a run stored before it was recorded
    falls back to its wall time)."""

    def stored(variant: str, seed: int, provenance: dict) -> None:
        results.write_run(
            tmp_path,
            results.RunKey("synth", "0" * 64, "paper", "td3_vtm", variant, "left", seed),
            config={},
            evaluation=pd.DataFrame({"k": [0], "accuracy": [1.0], "entropy": [0.0], "n_starts": [1]}),
            curves=pd.DataFrame(),
            policy=LinearBeliefPolicy(512.0, torch.zeros(4)),
            provenance=provenance,
        )

    stored("ours", 0, {"wall_time_s": {"train": 900.0, "eval": 10.0}, "cpu_time_s": {"train": 440.0, "eval": 10.0}})
    stored("ours", 1, {"wall_time_s": {"train": 500.0, "eval": 10.0}, "cpu_time_s": {"train": 480.0, "eval": 10.0}})
    stored("woBC", 0, {"wall_time_s": {"train": 300.0, "eval": 5.0}})
    measured = estimation._measured_seconds(tmp_path)
    assert measured == {("td3_vtm", "ours", "paper"): 470.0, ("td3_vtm", "woBC", "paper"): 305.0}


def test_finished_runs_correct_the_extrapolation_of_the_runs_to_do():
    """A run to do is extrapolated from smoke timings, then scaled by measured / extrapolated
    seconds of its own variant's finished configurations (a setting such as ``@first-frame``
    trains as its variant does), else of its method's, else left as it is."""
    from types import SimpleNamespace

    def spec(method: str, variant: str, trained_as: results.RunKey | None = None) -> SimpleNamespace:
        key = results.RunKey("synth", "0" * 64, "paper", method, variant, "left", 0)
        return SimpleNamespace(key=key, trained_as=trained_as)

    finished = [spec("ppo_de", "ILDDE"), spec("ppo_de", "c=0.03"), spec("td3_vtm", "ours"), spec("td3_vtm", "woBC")]
    finished.append(spec("oracle", "default"))  # not calibrated (no runs to do): no ratio
    # Evaluated woBC's policy instead of training: says nothing of how fast TD3-VTM trains.
    finished.append(spec("td3_vtm", "woBC@first-frame", trained_as=finished[3].key))
    to_do = {
        "ppo": spec("ppo_de", "full"),
        "ours": spec("td3_vtm", "ours@first-frame"),
        "ddpg": spec("td3_vtm", "ddpg"),
        "dql": spec("dql", "original"),
    }
    plan = SimpleNamespace(
        grid=SimpleNamespace(runs=[*finished, *to_do.values()]), done=frozenset(s.key for s in finished)
    )
    measured = {("ppo_de", "ILDDE", "paper"): 1_800.0, ("ppo_de", "c=0.03", "paper"): 1_920.0}
    measured |= {("td3_vtm", "ours", "paper"): 500.0, ("td3_vtm", "woBC", "paper"): 300.0}
    measured[("oracle", "default", "paper")] = 90.0
    measured[("td3_vtm", "woBC@first-frame", "paper")] = 5.0
    guesses = {"ppo_de": 2_400.0, "td3_vtm": 400.0, "dql": 200.0, "oracle": 60.0}
    corrections = estimation.measured_corrections(
        plan, measured, lambda s: guesses[s.key.method], calibrated={"ppo_de", "td3_vtm", "dql"}
    )
    assert corrections[("ppo_de", None)] == (pytest.approx((0.75 + 0.8) / 2), 2)
    assert corrections[("td3_vtm", "ours")] == (pytest.approx(1.25), 1)
    assert corrections[("td3_vtm", None)] == (pytest.approx(1.0), 2)
    assert ("oracle", None) not in corrections and ("dql", None) not in corrections
    assert estimation.correction(corrections, to_do["ppo"]) == pytest.approx(0.775)  # the method's mean
    assert estimation.correction(corrections, to_do["ours"]) == pytest.approx(1.25)  # its own variant's
    assert estimation.correction(corrections, to_do["ddpg"]) == pytest.approx(1.0)
    assert estimation.correction(corrections, to_do["dql"]) == 1.0  # nothing finished: as extrapolated


def test_only_a_learned_method_under_an_evaluation_only_setting_reuses_a_policy():
    from benchmarks.definitions import catalog
    from benchmarks.definitions.profiles import get_profile
    from benchmarks.running.grid import DatasetRef, resolve_run

    smoke, data = get_profile("smoke"), DatasetRef("synth", "0" * 16)

    def spec(method: str, variant: str):
        return resolve_run(catalog.get_entry(method), variant, smoke, "left", 3, data, {})

    first_frame = spec("td3_vtm", "ours@first-frame")
    common = spec("td3_vtm", "ours")
    assert first_frame.trained_as == common.key
    assert (first_frame.method_config, first_frame.training_env) == (common.method_config, common.training_env)
    assert first_frame.eval_config != common.eval_config
    others = (("td3_vtm", "ours@no-revisit"), ("td3_vtm", "ours@budget-10"), ("random", "default@first-frame"))
    for method, variant in others:
        assert spec(method, variant).trained_as is None  # trains under another setting, or trains nothing
