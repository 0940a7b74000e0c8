"""The GERMS reader on fixtures written exactly like the release: Python-2 pickles, bytes keys."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import torch

from aorbench.errors import DataError
from data.germs import read_germs
from data.registry import load_dataset

N_OBJECTS = 4


def write_release(folder, n_frames=6, mutate=None):
    """Six pickles (x, p, y, t, obj2label) in protocol 2, as the original Python 2 code wrote them."""
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    for arm in ("left", "right"):
        for split in ("train", "val", "test"):
            tracks = np.repeat([7, 3], n_frames)  # ids need not start at 0 nor be sorted
            labels = np.repeat([1, 2], n_frames)
            x = rng.dirichlet(np.ones(N_OBJECTS), size=tracks.size)
            p = np.tile(np.linspace(-1000, 1000, n_frames), 2)
            obj2label = {b"amoeba": 0, b"virus": 1, b"cell": 2, b"yeast": 3}
            content = [x, p, labels, tracks, obj2label]
            if mutate is not None:
                mutate(arm, split, content)
            with (folder / f"{split}-{arm}.pickle").open("wb") as handle:
                pickle.dump(tuple(content), handle, protocol=2)
    return folder


def test_reads_release_format(tmp_path):
    dataset = read_germs(write_release(tmp_path / "VGG-Beliefs"))
    frames = dataset.frames
    assert dataset.n_classes == N_OBJECTS
    assert frames["track"].nunique() == 12  # 2 tracks x 6 files, made unique
    assert set(frames["arm"]) == {"left", "right"} and set(frames["split"]) == {"train", "val", "test"}
    assert dataset.manifest["object_names"]["virus"] == 1
    first = frames[frames["track"] == frames["track"].min()]
    assert first["frame"].tolist() == list(range(6)) and first["label"].nunique() == 1


def test_cached_load_and_environment(tmp_path):
    from aorbench.env import EnvConfig, ViewpointPlanningVecEnv
    from aorbench.tracks import TrackSet

    folder = write_release(tmp_path / "release")
    dataset = load_dataset("germs", germs_dir=folder)
    assert load_dataset("germs", germs_dir=folder).hash == dataset.hash
    env = ViewpointPlanningVecEnv(TrackSet.from_dataset(dataset, "right", "test"), EnvConfig(), num_envs=4)
    assert env.step(torch.zeros(4)).obs.shape == (4, N_OBJECTS)


def test_missing_folder_and_file(tmp_path):
    with pytest.raises(DataError, match="does not exist"):
        load_dataset("germs", germs_dir=tmp_path / "absent")
    with pytest.raises(DataError, match="needs its folder"):
        load_dataset("germs")
    folder = write_release(tmp_path / "release")
    (folder / "val-right.pickle").unlink()
    with pytest.raises(DataError, match=r"val-right\.pickle is missing"):
        load_dataset("germs", germs_dir=folder)


def corrupt(arm_to_break, split_to_break, change):
    def mutate(arm, split, content):
        if (arm, split) == (arm_to_break, split_to_break):
            change(content)

    return mutate


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda c: c.__setitem__(0, c[0][:, :3]), "3 objects per belief row"),
        (lambda c: c.__setitem__(0, c[0].reshape(-1)), "x should be frames x objects"),
        (lambda c: c.__setitem__(1, c[1][:5]), "p has 5 entries for 12 belief rows"),
        (lambda c: c[0].__setitem__((0, 0), np.nan), "NaN"),
        (lambda c: c[0].__setitem__((0, 0), -1.0), "negative"),
        (lambda c: c[0].__setitem__(0, c[0][0] * 1.5), r"do not sum to 1 \(worst off by 0.5"),
        (lambda c: c.__setitem__(3, np.r_[[9], c[3][1:]]), "single frame"),
        (lambda c: c.__setitem__(4, ["not", "a", "dict"]), "obj2label should be a dict"),
    ],
)
def test_malformed_release(tmp_path, change, message):
    folder = write_release(tmp_path / "release", mutate=corrupt("left", "test", change))
    with pytest.raises(DataError, match=message):
        read_germs(folder)


def test_not_a_pickle(tmp_path):
    folder = write_release(tmp_path / "release")
    (folder / "train-left.pickle").write_bytes(b"garbage")
    with pytest.raises(DataError, match="not a readable pickle"):
        read_germs(folder)
