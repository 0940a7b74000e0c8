"""Shared fixtures: an isolated data cache, tiny hand-made data sets, a small synth build, and the
methods' learning check (:func:`train_and_score`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
import pytest
import torch

from aorbench.dataset import BeliefDataset
from aorbench.env import ViewpointPlanningVecEnv
from aorbench.evaluate import EvalConfig, evaluate
from aorbench.policy import Policy
from aorbench.record import TrainingRecord
from aorbench.tracks import TrackSet


@pytest.fixture(autouse=True, scope="session")
def isolated_cache(tmp_path_factory):
    """Builds in tests go to a temporary cache, never the user's data/cache."""
    cache = tmp_path_factory.mktemp("data-cache")
    patch = pytest.MonkeyPatch()
    patch.setenv("AORBENCH_DATA_CACHE", str(cache))
    yield cache
    patch.undo()


@pytest.fixture(autouse=True)
def one_thread():
    torch.set_num_threads(1)


def make_dataset(tracks: list[dict], n_classes: int) -> BeliefDataset:
    """A data set from hand-written tracks: each dict has positions, beliefs (frames x M), label,
    and optionally arm and split (default left/test)."""
    tables, beliefs = [], []
    for index, track in enumerate(tracks):
        positions = np.asarray(track["positions"], dtype=float)
        tables.append(
            pd.DataFrame(
                {
                    "track": index,
                    "frame": np.arange(len(positions)),
                    "position": positions,
                    "label": track["label"],
                    "arm": track.get("arm", "left"),
                    "split": track.get("split", "test"),
                }
            )
        )
        beliefs.append(np.asarray(track["beliefs"], dtype=np.float32).reshape(len(positions), n_classes))
    return BeliefDataset(pd.concat(tables, ignore_index=True), np.concatenate(beliefs))


@pytest.fixture
def three_class_tracks() -> TrackSet:
    """Two tracks over 3 objects with hand-chosen beliefs (see the tests for their use)."""
    dataset = make_dataset(
        [
            {
                "positions": [0, 100, 200, 300],
                "label": 0,
                "beliefs": [[0.5, 0.3, 0.2], [0.2, 0.7, 0.1], [0.8, 0.1, 0.1], [0.0, 0.5, 0.5]],
            },
            {
                "positions": [1000, 1050, 1300],
                "label": 2,
                "beliefs": [[0.2, 0.3, 0.5], [1 / 3, 1 / 3, 1 / 3], [0.1, 0.1, 0.8]],
            },
        ],
        n_classes=3,
    )
    return TrackSet.from_dataset(dataset, "left", "test")


SMALL_SYNTH = {"n_objects": 24, "frames_per_track": 60, "frames_per_track_std": 5.0}


@pytest.fixture(scope="session")
def small_synth():
    """A reduced synth data set (24 objects, 60 frames per track): builds in a few seconds."""
    from data.registry import load_dataset

    return load_dataset("synth", **SMALL_SYNTH)


@dataclass
class LearningCheck:
    """What :func:`train_and_score` measured: accuracy at k = T of the trained policy and of a baseline."""

    policy: Policy
    record: TrainingRecord
    env: ViewpointPlanningVecEnv
    """The training environment (after training)."""
    learned: float
    baseline: float


def train_and_score(
    module: Any,
    config: Any,
    train_tracks: TrackSet,
    test_tracks: TrackSet,
    protocol: EvalConfig,
    baseline: Policy | None = None,
    seed: int = 0,
) -> LearningCheck:
    """The learning check of a method: train ``module`` (a method module) with ``config`` on
    ``train_tracks`` through the method contract, as the harness does, then score the policy and
    ``baseline`` (random continuous moves by default) at k = T on ``test_tracks`` under ``protocol``."""
    from baselines import RandomContinuous

    setup = module.training_env(config)
    env = ViewpointPlanningVecEnv(train_tracks, setup.env, num_envs=setup.num_envs, seed=seed)
    record = TrainingRecord()
    policy = module.train(env, config, seed, record)
    learned = evaluate(policy, test_tracks, protocol).table["accuracy"].iloc[-1]
    reference = evaluate(baseline or RandomContinuous(), test_tracks, protocol).table["accuracy"].iloc[-1]
    return LearningCheck(policy, record, env, float(learned), float(reference))


class TinyImageEnv:
    """A Gymnasium env of 3x36x36 frames (the smallest the Nature CNN takes): one bright column
    at the state's position; discrete moves left/stay/right or a continuous 2-D push (its first
    component moves the column); reward -|position - centre| / 18; 8-step episodes. Cheap stand-in
    for the Reacher's pixels in the methods' image-trunk tests (no renderer needed)."""

    size = 36

    @staticmethod
    def make(actions: str = "discrete"):
        import gymnasium
        from gymnasium import spaces

        size = TinyImageEnv.size

        class _Env(gymnasium.Env):
            def __init__(self) -> None:
                self.observation_space = spaces.Box(0.0, 1.0, (3, size, size), np.float32)
                self.action_space = (
                    spaces.Discrete(3) if actions == "discrete" else spaces.Box(-1.0, 1.0, (2,), np.float32)
                )

            def _frame(self) -> np.ndarray:
                frame = np.zeros((3, size, size), dtype=np.uint8)
                frame[:, :, self.position] = 255
                frame[1] //= 2  # a second grey level, so that values other than 0 and 1 occur
                return frame.astype(np.float32) / 255.0

            def reset(self, *, seed=None, options=None):
                super().reset(seed=seed)
                self.position, self.t = int(self.np_random.integers(size)), 0
                return self._frame(), {}

            def step(self, action):
                move = int(action) - 1 if actions == "discrete" else int(np.sign(float(np.asarray(action)[0])))
                self.position = int(np.clip(self.position + move, 0, size - 1))
                self.t += 1
                return self._frame(), -abs(self.position - size // 2) / 18.0, False, self.t >= 8, {}

        return _Env()


@pytest.fixture
def tiny_image_env():
    """A GymVecEnv of 2 copies of :class:`TinyImageEnv` (``actions`` discrete or continuous)."""
    from aorbench.gymnasium.gym_bridge import GymVecEnv

    def build(actions: str = "discrete"):
        return GymVecEnv(lambda: TinyImageEnv.make(actions), num_envs=2, seed=0, horizon=8)

    return build
