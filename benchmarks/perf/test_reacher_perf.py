"""The thesis Reacher's costs: a step with its render (frames/s) per variant and frame size, and
one PPO update of each CNN trunk (updates/s) on a minibatch of 160 frames (the thesis's batch).

The pixel and detection variants render every step, so their frames/s bound a run's speed; the
CNN update bounds the learner's. ``extra_info`` holds frames (or updates) per second.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from aorbench.cnn import conv_trunk
from aorbench.reacher import ReacherConfig, make_reacher


@pytest.mark.parametrize(
    ("observation", "size"), [("feature", 0), ("detection", 256), ("pixels", 64), ("pixels", 256)]
)
def test_reacher_step_with_render(benchmark, observation, size):
    config = ReacherConfig(observation=observation, **({"frame_size": size} if observation == "pixels" else {}))
    env = make_reacher(config)
    env.reset(seed=0)
    action = np.array([0.1, -0.1])

    def step():
        *_, truncated, _ = env.step(action)
        if truncated:
            env.reset()

    benchmark(step)
    benchmark.extra_info["frames_per_second"] = 1.0 / benchmark.stats.stats.mean


@pytest.mark.parametrize(("kind", "size"), [("nature", 64), ("nature", 256), ("ddpg", 64), ("ddpg", 256)])
def test_cnn_update(benchmark, kind, size):
    torch.set_num_threads(1)
    trunk, width = conv_trunk((3, size, size), kind)
    net = torch.nn.Sequential(trunk, torch.nn.ReLU(), torch.nn.Linear(width, 1))
    optimizer = torch.optim.Adam(net.parameters(), lr=1e-4)
    frames = torch.rand(160, 3, size, size)

    def update():
        loss = net(frames).pow(2).mean()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()

    benchmark(update)
    benchmark.extra_info["updates_per_second"] = 1.0 / benchmark.stats.stats.mean
