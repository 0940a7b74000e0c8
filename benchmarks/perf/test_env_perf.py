"""Environment step throughput: one vectorised step at B = 1, 128, 1024 and 4096.

Target (issue 2): at least 1 million episode-steps per second on one core at B >= 1024. The
per-step work is a gather of B belief rows, a log-space fusion (add, logsumexp), the entropy,
an argmax and a searchsorted over the flat (track, position) keys; at B = 1 the time is Python
and dispatch overhead (~30 small tensor ops). Each benchmark reports episode-steps per second in
``extra_info``; compare with SB3's DummyVecEnv at ~20 us per env step.
"""

from __future__ import annotations

import pytest
import torch

from aorbench.env import EnvConfig, ViewpointPlanningVecEnv
from aorbench.tracks import TrackSet
from data.registry import load_dataset


@pytest.fixture(scope="module")
def test_tracks():
    torch.set_num_threads(1)
    return TrackSet.from_dataset(load_dataset("synth"), "left", "test")


@pytest.mark.parametrize("batch", [1, 128, 1024, 4096])
def test_env_step(benchmark, test_tracks, batch):
    torch.set_num_threads(1)
    env = ViewpointPlanningVecEnv(test_tracks, EnvConfig(horizon=10**9), num_envs=batch, seed=0)
    generator = torch.Generator().manual_seed(0)
    actions = (torch.rand(64, batch, generator=generator) * 2 - 1) * 512
    counter = iter(range(10**9))

    def step():
        env.step(actions[next(counter) % 64])

    benchmark(step)
    benchmark.extra_info["episode_steps_per_second"] = batch / benchmark.stats.stats.mean
