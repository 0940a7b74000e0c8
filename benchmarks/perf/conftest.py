"""What the performance benchmarks share: one torch thread per process, the synth training
tracks, and TD3-VTM runs whose replay buffer already holds real transitions (so that a timed
step samples, updates and stores as it does mid-training, not while the buffer fills)."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from aorbench.config import replace_checked
from aorbench.env import ViewpointPlanningVecEnv
from aorbench.nn import set_threads
from aorbench.tracks import TrackSet
from data.registry import load_dataset
from methods import td3_vtm

STORED = 5_000
"""Real transitions in a filled TD3-VTM run's buffer when timing starts."""


@pytest.fixture(autouse=True)
def one_thread():
    set_threads(1)


@pytest.fixture(scope="module")
def synth_train() -> TrackSet:
    return TrackSet.from_dataset(load_dataset("synth"), "left", "train")


def filled_td3_vtm_run(tracks: TrackSet, variant: str = "ours", precision: str = "fp32") -> td3_vtm.TD3VTM:
    """A run of ``variant`` (paper networks, N = 128) whose buffer holds STORED real transitions
    and which has begun its updates."""
    overrides = {**td3_vtm.VARIANTS[variant], "learning_starts": STORED, "precision": precision}
    config = replace_checked(td3_vtm.Config(), overrides)
    setup = td3_vtm.training_env(config)
    run = td3_vtm.TD3VTM(ViewpointPlanningVecEnv(tracks, setup.env, setup.num_envs, seed=0), config, seed=0)
    while run.transitions < STORED - 1:  # no updates yet
        run.iteration()
    for _ in range(20):  # updates begin
        run.iteration()
    assert run.updates > 0
    return run


@pytest.fixture
def filled_td3_vtm(synth_train) -> Callable[..., td3_vtm.TD3VTM]:
    """``filled_td3_vtm(variant="ours", precision="fp32")``: a filled run on ``synth_train``."""
    return lambda variant="ours", precision="fp32": filled_td3_vtm_run(synth_train, variant, precision)
