"""The evaluator over one arm's test split, and a data set build.

- ``evaluator``: :func:`aorbench.evaluate.evaluate` of the random baseline over every frame of the
  default synth data set's left test split (one episode per start, T = 12), beside its reference:
  the bare vectorised environment stepping the same episodes with the same random moves (reset,
  12 steps per batch of 8192). The ratio is the evaluator's own cost (policy call, per-k accuracy
  and entropy bookkeeping) on top of the environment.
- ``dataset-build``: a reduced synth build from scratch (24 objects, 60 frames per track; features,
  the classifier with its cross-fitted train beliefs, validation and hashing), without the cache.
  Its only reference is the machine unit (test_machine_unit_perf.py).
"""

from __future__ import annotations

import pytest
import torch

from aorbench.env import EnvConfig, ViewpointPlanningVecEnv
from aorbench.evaluate import EvalConfig, evaluate, start_frames
from aorbench.nn import set_threads
from aorbench.tracks import TrackSet
from baselines import RandomContinuous
from data import synth
from data.registry import load_dataset


@pytest.fixture(scope="module")
def test_tracks() -> TrackSet:
    set_threads(1)
    return TrackSet.from_dataset(load_dataset("synth"), "left", "test")


PROTOCOL = EvalConfig()


@pytest.mark.benchmark(group="evaluator")
def test_evaluator_over_one_arm(benchmark, test_tracks):
    set_threads(1)
    benchmark.extra_info["episodes"] = test_tracks.n_frames
    benchmark.pedantic(lambda: evaluate(RandomContinuous(), test_tracks, PROTOCOL), rounds=5, warmup_rounds=1)


@pytest.mark.benchmark(group="evaluator")
def test_bare_env_over_the_same_episodes(benchmark, test_tracks):
    set_threads(1)
    starts = start_frames(test_tracks, PROTOCOL)
    config = EnvConfig(horizon=PROTOCOL.horizon, threshold=None, actions="continuous", boundary=PROTOCOL.boundary)
    generator = torch.Generator().manual_seed(0)

    def episodes():
        for batch in starts.split(PROTOCOL.batch_size):
            env = ViewpointPlanningVecEnv(test_tracks, config, num_envs=len(batch), seed=0)
            env.reset(start_frames=batch)
            for _ in range(PROTOCOL.horizon):
                env.step((torch.rand(len(batch), generator=generator) * 2 - 1) * 512)

    benchmark.extra_info["role"] = "reference"
    benchmark.pedantic(episodes, rounds=5, warmup_rounds=1)


@pytest.mark.benchmark(group="dataset-build")
def test_reduced_synth_build(benchmark):
    set_threads(1)
    config = synth.SynthConfig(n_objects=24, frames_per_track=60, frames_per_track_std=5.0)
    benchmark.pedantic(lambda: synth.build(config), rounds=3, warmup_rounds=0)
