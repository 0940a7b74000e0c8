"""The on-disk data set form: validation of bad input, hashing, atomic save/load, the cache."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from aorbench.dataset import BeliefDataset
from aorbench.errors import DataError
from data import store
from tests.conftest import make_dataset


def frames_and_beliefs():
    frames = pd.DataFrame(
        {
            "track": [0, 0, 1, 1],
            "frame": [0, 1, 0, 1],
            "position": [0.0, 10.0, 5.0, 20.0],
            "label": [0, 0, 1, 1],
            "arm": ["left"] * 4,
            "split": ["test"] * 4,
        }
    )
    beliefs = np.array([[0.9, 0.1], [0.6, 0.4], [0.3, 0.7], [0.5, 0.5]], dtype=np.float32)
    return frames, beliefs


def test_valid_dataset_has_stable_hash():
    frames, beliefs = frames_and_beliefs()
    first, second = BeliefDataset(frames, beliefs), BeliefDataset(frames.copy(), beliefs.copy())
    assert first.hash == second.hash and len(first.hash) == 64
    beliefs[0] = [0.8, 0.2]
    assert BeliefDataset(frames, beliefs).hash != first.hash


def test_rows_are_sorted_by_track_and_frame():
    frames, beliefs = frames_and_beliefs()
    shuffled = BeliefDataset(frames.iloc[[3, 1, 0, 2]], beliefs[[3, 1, 0, 2]])
    ordered = BeliefDataset(frames, beliefs)
    assert shuffled.hash == ordered.hash
    np.testing.assert_array_equal(shuffled.beliefs, beliefs)


@pytest.mark.parametrize(
    ("corrupt", "message"),
    [
        (lambda f, b: b.__setitem__((1, 0), np.nan), "NaN or infinite values in 1 row"),
        (lambda f, b: b.__setitem__((2, 0), -0.1), "negative values in 1 row"),
        (lambda f, b: b.__setitem__((3, 0), 0.6), r"do not sum to 1 \(worst: row 3 is off by 0.1"),
        (lambda f, b: f.__setitem__("arm", ["left", "left", "middle", "middle"]), "unknown arm"),
        (lambda f, b: f.__setitem__("split", ["test", "test", "dev", "dev"]), "unknown split"),
        (lambda f, b: f.__setitem__("track", [0, 0, 1, 2]), "single frame"),
        (lambda f, b: f.__setitem__("label", [0, 1, 1, 1]), "more than one label"),
        (lambda f, b: f.__setitem__("label", [0, 0, 2, 2]), "labels must lie in 0..1"),
        (lambda f, b: f.__setitem__("position", [0.0, np.inf, 5.0, 20.0]), "joint positions"),
    ],
)
def test_bad_input_is_refused(corrupt, message):
    frames, beliefs = frames_and_beliefs()
    corrupt(frames, beliefs)
    with pytest.raises(DataError, match=message):
        BeliefDataset(frames, beliefs)


def test_shape_mismatches_are_refused():
    frames, beliefs = frames_and_beliefs()
    with pytest.raises(DataError, match="4 frames but 3 belief rows"):
        BeliefDataset(frames, beliefs[:3])
    with pytest.raises(DataError, match="lacks column"):
        BeliefDataset(frames.drop(columns="arm"), beliefs)
    with pytest.raises(DataError, match="2-D"):
        BeliefDataset(frames, beliefs.reshape(-1))


def test_save_load_round_trip_and_corruption(tmp_path):
    frames, beliefs = frames_and_beliefs()
    dataset = BeliefDataset(frames, beliefs, {"note": "x"}, extras={"example.txt": b"hello"})
    store.save(dataset, tmp_path / "ds")
    loaded = store.load(tmp_path / "ds")
    assert loaded.hash == dataset.hash and loaded.manifest["note"] == "x"
    assert (tmp_path / "ds" / "example.txt").read_bytes() == b"hello"
    pd.testing.assert_frame_equal(loaded.frames, dataset.frames)
    corrupted = beliefs.copy()
    corrupted[0] = [0.1, 0.9]
    np.save(tmp_path / "ds" / "beliefs.npy", corrupted)
    with pytest.raises(DataError, match="corrupt"):
        store.load(tmp_path / "ds")
    with pytest.raises(DataError, match="not a data set folder"):
        store.load(tmp_path / "nothing")


def test_cached_build_hits_and_rebuilds_partial_entries(tmp_path, monkeypatch):
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class Config:
        size: int = 2

    monkeypatch.setenv(store.CACHE_ENV_VAR, str(tmp_path))
    calls = []

    def build(config):
        calls.append(config)
        frames, beliefs = frames_and_beliefs()
        return BeliefDataset(frames, beliefs)

    first = store.cached_build("toy", Config(), build)
    second = store.cached_build("toy", Config(), build)
    assert len(calls) == 1 and first.hash == second.hash and second.folder == first.folder
    store.cached_build("toy", Config(size=3), build)
    assert len(calls) == 2
    # A half-written entry (manifest without its arrays) is reported and rebuilt, not loaded.
    (first.folder / "beliefs.npy").unlink()
    rebuilt = store.cached_build("toy", Config(), build)
    assert len(calls) == 3 and rebuilt.hash == first.hash
    manifest = json.loads((rebuilt.folder / "manifest.json").read_text())
    assert manifest["source"] == "toy" and manifest["config"] == {"size": 2}


def test_unknown_arm_or_split_on_selection():
    dataset = make_dataset([{"positions": [0, 1], "label": 0, "beliefs": [[1, 0], [0, 1]]}], n_classes=2)
    with pytest.raises(DataError, match="unknown arm"):
        dataset.rows("middle", "test")
    with pytest.raises(DataError, match="unknown split"):
        dataset.rows("left", "dev")
    with pytest.raises(DataError, match="no frames for arm=right"):
        dataset.rows("right", "test")


@pytest.mark.parametrize(
    "bad",
    [{"n_objects": 1}, {"tracks_val": 0}, {"frames_per_track": 1}, {"frames_per_track_std": -1}, {"sweep_degrees": 0}],
)
def test_generated_sources_share_the_track_layout_checks(bad):
    from data.rendered import RenderedConfig
    from data.synth import SynthConfig

    for config_cls in (SynthConfig, RenderedConfig):
        with pytest.raises(ValueError):
            config_cls(**bad)


# --- the Gymnasium studies' run storage (benchmarks/running/gymnasium/storage.py) ---


def test_store_run_writes_the_row_atomically_and_returns_it(tmp_path):
    from benchmarks.running.gymnasium.storage import store_run

    path = tmp_path / "cell-seed0.json"
    row = store_run(path, lambda: {"cell": "cell", "seed": 0, "value": 1.5}, {"cell": "cell", "seed": 0})
    assert row == {"cell": "cell", "seed": 0, "value": 1.5}
    assert json.loads(path.read_text()) == row
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cell-seed0.json"]  # no staging file left


def test_store_run_turns_a_raising_run_into_a_failure_record_and_writes_nothing(tmp_path):
    from benchmarks.running.gymnasium.storage import store_run

    def boom():
        raise ValueError("the detector saw nothing\nsecond line")

    outcome = store_run(tmp_path / "cell-seed1.json", boom, {"cell": "cell", "seed": 1})
    assert outcome["cell"] == "cell" and outcome["seed"] == 1
    assert outcome["error"] == "ValueError: the detector saw nothing"
    assert "Traceback" in outcome["traceback"] and "boom" in outcome["traceback"]
    assert list(tmp_path.iterdir()) == []


def test_one_line_names_the_type_alone_for_an_empty_message():
    from aorbench.errors import one_line

    assert one_line(RuntimeError()) == "RuntimeError"
    assert one_line(RuntimeError("\n  first  \nsecond")) == "RuntimeError: first"


def test_a_grid_run_that_raises_is_recorded_with_the_same_one_line_rule(monkeypatch):
    import types

    from benchmarks.running import executors

    def boom(*args, **kwargs):
        raise RuntimeError("\n  the policy diverged  \nstep 812")

    monkeypatch.setattr(executors, "execute_run", boom)
    outcome = executors._guarded(types.SimpleNamespace(key=("td3_vtm", "ours", 0)), None, {})
    assert isinstance(outcome, executors.RunFailure)
    assert outcome.error == "RuntimeError: the policy diverged"  # not "RuntimeError: " (the blank first line)
    assert "Traceback" in outcome.traceback and "boom" in outcome.traceback


def test_worker_count_prefers_the_request_then_the_profile_then_the_cores(monkeypatch):
    from benchmarks.running.gymnasium import storage

    monkeypatch.setattr(storage.os, "cpu_count", lambda: 6)
    assert storage.worker_count(3, 2) == 3
    assert storage.worker_count(None, 2) == 2
    assert storage.worker_count(None) == 6
    assert storage.worker_count(None, smoke=True) == 1
    assert storage.worker_count(0) == 6
    monkeypatch.setattr(storage.os, "cpu_count", lambda: None)
    assert storage.worker_count(None) == 1
