"""The results store, the grid and the studies, without running a grid."""

from __future__ import annotations

import dataclasses
import json
import os

import pandas as pd
import pytest
import torch

import methods
from aorbench.errors import AorError, ConfigError
from benchmarks.definitions import catalog
from benchmarks.definitions.profiles import PROFILES, get_profile
from benchmarks.definitions.studies import STUDIES, StudyUnavailable, get_study, resolve
from benchmarks.running.grid import DatasetRef, build_grid, split_overrides, training_work
from benchmarks.store import results
from benchmarks.store.results import RunKey
from methods.examples.cem_linear import LinearBeliefPolicy

EXAMPLE = ("cem_linear", "methods.examples.cem_linear")


@pytest.fixture
def example_registered(monkeypatch):
    monkeypatch.setitem(methods.METHOD_MODULES, *EXAMPLE)


def _key(**fields) -> RunKey:
    values = {
        "dataset": "synth",
        "dataset_hash": "ab" * 32,
        "profile": "smoke",
        "method": "cem_linear",
        "variant": "default",
        "arm": "left",
        "seed": 3,
    }
    values.update(fields)
    return RunKey(**values)


def _evaluation(offset: float = 0.0) -> pd.DataFrame:
    return pd.DataFrame(
        {"k": [0, 1, 2], "accuracy": [0.5 + offset, 0.6, 0.7], "entropy": [2.0, 1.5, 1.0], "n_starts": [10, 10, 10]}
    )


def _write(root, key, offset: float = 0.0, curves=None):
    return results.write_run(
        root,
        key,
        config={"method_config": {"iterations": 3}},
        evaluation=_evaluation(offset),
        curves=pd.DataFrame({"step": [1, 2], "episode_reward": [0.5, 0.75], "other": [1.0, None]})
        if curves is None
        else curves,
        policy=LinearBeliefPolicy(512.0, torch.tensor([1.0, -2.0, 0.5, 0.25])),
        provenance={"wall_time_s": {"train": 1.5, "eval": 0.25}},
    )


def test_load_runs_reads_the_cpu_time_beside_the_wall_time(tmp_path):
    results.write_run(
        tmp_path,
        _key(),
        config={"method_config": {"iterations": 3}},
        evaluation=_evaluation(),
        curves=pd.DataFrame({"step": [1], "episode_reward": [0.5]}),
        policy=LinearBeliefPolicy(512.0, torch.tensor([1.0, -2.0, 0.5, 0.25])),
        provenance={"wall_time_s": {"train": 3.0, "eval": 0.5}, "cpu_time_s": {"train": 1.25, "eval": 0.5}},
    )
    runs = results.load_runs(tmp_path)
    assert runs["train_time_s"].tolist() == [3.0] * 3
    assert runs["train_cpu_s"].tolist() == [1.25] * 3
    assert runs["eval_cpu_s"].tolist() == [0.5] * 3


def test_folder_names_are_safe_distinct_and_keep_the_true_name(tmp_path):
    names = ["ours", "BL+SSDN+ER(c=0.3)", "BL+SSDN+ER(c=0.03)", "BL(sigma=0.1)", "BL[sigma=0.1]", "c=0.5", "a__b"]
    folders = {_key(variant=name).folder_name for name in names}
    assert len(folders) == len(names)
    for folder in folders:
        assert all(c.isalnum() or c in "._=+-" for c in folder)
        assert len(folder.split("__")) == 6
    assert _key(variant="ours").folder_name == "synth-abababab__smoke__cem_linear__ours__left__s03"
    _write(tmp_path, _key(variant="BL+SSDN+ER(c=0.3)"))
    assert results.list_runs(tmp_path) == [_key(variant="BL+SSDN+ER(c=0.3)")]


def test_write_then_load_round_trips(tmp_path):
    key = _key()
    folder = _write(tmp_path, key)
    assert sorted(path.name for path in folder.iterdir()) == sorted([*results.RUN_FILES, results.CHECKSUMS_FILE])
    assert results.is_complete(tmp_path, key)
    runs = results.load_runs(tmp_path)
    assert list(runs.columns[:7]) == list(results.KEY_FIELDS)
    assert runs["accuracy"].tolist() == [0.5, 0.6, 0.7]
    assert runs["wall_time_s"].tolist() == [1.75] * 3
    assert runs["train_cpu_s"].isna().all()  # a run stored before CPU time was recorded
    curves = results.load_curves(tmp_path)
    assert set(curves["metric"]) == {"episode_reward", "other"}
    assert len(curves) == 3  # the missing "other" value at step 2 is dropped
    assert results.load_run_config(tmp_path, key)["key"]["seed"] == 3
    policy = results.load_run_policy(tmp_path, key)
    assert torch.equal(policy.weights, torch.tensor([1.0, -2.0, 0.5, 0.25]))
    training = results.load_run_training(tmp_path, key)
    assert training.config == results.load_run_config(tmp_path, key)
    assert training.policy == (folder / results.POLICY_FILE).read_bytes()
    assert training.provenance["wall_time_s"] == {"train": 1.5, "eval": 0.25}
    assert training.curves["step"].tolist() == [1, 2]
    assert results.load_run_training(tmp_path, _key(seed=9)) is None
    written = results.export_tables(tmp_path, tmp_path / "tables")
    assert {path.name for path in written} == {
        "all_runs.parquet",
        "all_runs.csv",
        "all_curves.parquet",
        "all_curves.csv",
    }
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "tables" / "all_runs.parquet"), runs)


def test_a_run_without_curves_loads(tmp_path):
    _write(tmp_path, _key(method="random"), curves=pd.DataFrame())
    assert results.load_curves(tmp_path).empty
    assert len(results.load_runs(tmp_path)) == 3


@pytest.mark.parametrize("damage", ["edit", "drop_checksums", "drop_file", "wrong_key"])
def test_a_damaged_folder_is_detected_and_replaced(tmp_path, damage, caplog):
    key = _key()
    folder = _write(tmp_path, key)
    if damage == "edit":
        (folder / results.EVALUATION_FILE).write_text("k,accuracy,entropy,n_starts\n0,1.0,0.0,10\n")
    elif damage == "drop_checksums":
        (folder / results.CHECKSUMS_FILE).unlink()
    elif damage == "drop_file":
        (folder / results.POLICY_FILE).unlink()
    else:
        other = _write(tmp_path, _key(seed=4))
        config = json.loads((other / results.CONFIG_FILE).read_text())
        for name in (*results.RUN_FILES, results.CHECKSUMS_FILE):
            (folder / name).write_bytes((other / name).read_bytes())
        assert config["key"]["seed"] == 4
    assert not results.is_complete(tmp_path, key)
    assert "redone" in caplog.text
    assert key not in results.list_runs(tmp_path)
    with pytest.raises(AorError):
        results.load_run_config(tmp_path, key)
    assert results.load_run_training(tmp_path, key) is None
    _write(tmp_path, key, offset=0.25)
    assert results.is_complete(tmp_path, key)
    assert results.load_runs(tmp_path).query("seed == 3")["accuracy"].iloc[0] == 0.75
    assert not [path for path in tmp_path.iterdir() if path.name.startswith(".")]


def test_partial_folders_of_dead_writers_are_removed(tmp_path):
    stale = tmp_path / f"{results.TEMP_PREFIX}999999999-x.abc"
    stale.mkdir()
    live = tmp_path / f"{results.TEMP_PREFIX}{os.getpid()}-x.abc"
    live.mkdir()
    assert results.remove_stale_partials(tmp_path) == [stale]
    assert live.exists() and not stale.exists()
    assert results.run_folders(tmp_path) == []


def test_mixed_data_sets_are_refused(tmp_path):
    _write(tmp_path, _key())
    assert results.require_one_dataset(results.load_runs(tmp_path)) == ("synth", "ab" * 32)
    _write(tmp_path, _key(dataset_hash="cd" * 32))
    with pytest.raises(AorError, match="mix results of different data sets"):
        results.require_one_dataset(results.load_runs(tmp_path))


# Grid, profiles, studies -----------------------------------------------------------------------------
DATA = DatasetRef("synth", "ab" * 32)


def test_runs_shared_by_studies_appear_once(example_registered):
    profile = get_profile("smoke")
    grid = build_grid(
        [get_study("leaderboard")],
        profile,
        DATA,
        seeds=2,
        arms=("left", "right"),
        extra_runs=[("cem_linear", None), ("random", "default")],
    )
    keys = [spec.key for spec in grid.runs]
    assert len(keys) == len(set(keys))
    assert {(k.method, k.arm, k.seed) for k in keys} >= {("cem_linear", "right", 1), ("oracle", "left", 0)}
    assert sum(k.method == "random" for k in keys) == 4


def test_a_variant_equal_to_another_is_trained_once_and_read_under_both_names():
    grid = build_grid([get_study("capacity"), get_study("vtm"), get_study("entropy")], get_profile("smoke"), DATA)
    td3 = {spec.key.variant for spec in grid.runs if spec.key.method == "td3_vtm"}
    # The capacity sweep collects 100 transitions per update (K = 1e6 fills), so its K = 1e6 runs are
    # their own configurations, not the vtm study's ours and woBC.
    assert {"ours", "woBC", "ours-K1e6", "woBC-K1e6"} <= td3
    labels = {entry.label: entry.variant for entry in grid.studies["entropy"]}
    assert labels["c = 0.3"] == "BL+SSDN+ER(c=0.3)" and labels["c = 0"] == "BL+SSDN"
    assert labels["c = 0.04"] == "c=0.04"
    signatures = [(spec.key.method, spec.key.arm, spec.key.seed, repr(spec.method_config)) for spec in grid.runs]
    assert len(signatures) == len(set(signatures))
    capacity_k1e6 = [entry.variant for entry in grid.studies["capacity"] if entry.group == "K = 1e6"]
    assert capacity_k1e6 == ["ours-K1e6", "maxnorm-K1e6", "woBC-K1e6", "woVTM"]


def test_a_profile_scales_budgets_only(example_registered):
    entry = catalog.get_entry("cem_linear")
    smoke = build_grid([], get_profile("smoke"), DATA, extra_runs=[("cem_linear", "tie-positive")]).runs[0]
    paper = build_grid([], get_profile("paper"), DATA, extra_runs=[("cem_linear", "tie-positive")]).runs[0]
    changed = {name for name in smoke.method_config if smoke.method_config[name] != paper.method_config[name]}
    assert changed == set(entry.profile_budgets["smoke"])
    assert smoke.method_config["entropy_tie"] == paper.method_config["entropy_tie"] == "positive"
    assert smoke.eval_config["horizon"] == paper.eval_config["horizon"]
    assert paper.budget_scale == pytest.approx(30 / 3 * 64 / 16) and smoke.budget_scale == 1.0
    assert paper.work == 30 * 16 * 64
    assert training_work(catalog.get_entry("oracle"), catalog.OracleConfig()) == 0.0
    # Without the optional training_budget hook: the product of the smoke budget fields.
    without_hook = dataclasses.replace(entry, training_budget=None)
    assert training_work(without_hook, entry.config_cls(iterations=5, episodes_per_candidate=7)) == 35
    assert [PROFILES[name].seeds for name in ("smoke", "quick", "paper")] == [1, 3, 10]


def test_overrides_are_checked(example_registered):
    per_method, data, evaluation = split_overrides(
        {"cem_linear.iterations": 5, "data.n_objects": 24, "eval.boundary": "wrap"}
    )
    assert per_method == {"cem_linear": {"iterations": 5}} and data == {"n_objects": 24}
    assert evaluation == {"boundary": "wrap"}
    spec = build_grid(
        [], get_profile("smoke"), DATA, extra_runs=[("random", None)], seeds=2, eval_overrides=evaluation
    ).runs[1]
    assert spec.eval_config["boundary"] == "wrap" and spec.eval_config["seed"] == 1
    for bad, message in [
        ({"cem_linear.iterations": "many"}, "expected an integer"),
        ({"cem_linear.iterations": 0}, "iterations must be >= 1"),
        ({"cem_linear.nope": 1}, "has no field"),
        ({"nope.iterations": 1}, "unknown method"),
        ({"iterations": 1}, "METHOD.FIELD"),
        ({"eval.boundary": "bounce"}, "boundary"),
        ({"eval.horizon": 0}, "horizon"),
        ({"eval.seed": 3}, "its own seed"),
    ]:
        with pytest.raises(ConfigError, match=message):
            split_overrides(bad)


def test_every_registered_method_has_the_variants_its_studies_name():
    for study in STUDIES.values():
        try:
            entries = resolve(study)
        except StudyUnavailable as reason:
            assert "not registered" in str(reason), reason
            continue
        for entry in entries:
            catalog.get_entry(entry.method).check_variant(entry.variant)


def test_a_registered_method_joins_the_open_studies(example_registered):
    assert ("cem_linear", "default") in {(e.method, e.variant) for e in resolve(get_study("leaderboard"))}
    oracle = [e for e in resolve(get_study("leaderboard")) if e.method == "oracle"]
    assert oracle[0].cheats
    for study in STUDIES.values():
        if not study.open_to_new_methods:
            assert "cem_linear" not in {entry.method for entry in study.entries}


def test_a_study_of_an_unregistered_method_is_unavailable(monkeypatch):
    monkeypatch.delitem(methods.METHOD_MODULES, "td3_vtm", raising=False)
    with pytest.raises(StudyUnavailable, match="study vtm is unavailable: method td3_vtm is not registered"):
        resolve(get_study("vtm"))
    grid = build_grid([get_study("vtm"), get_study("leaderboard")], get_profile("smoke"), DATA)
    assert "vtm" in grid.unavailable and "leaderboard" in grid.studies
