"""The thesis Reacher's costs: a step with its render (frames/s) per variant and frame size, one
update of each CNN trunk (updates/s) on a minibatch of 160 frames (the thesis's PPO batch), and
one real update of each method's pixel networks (updates/s) as the thesis study trains them:
DQN's (Nature CNN, batch 32: Q and target), DDPG's (the thesis code's CNN in actor, critic and
both targets, batch 64: TD3-VTM's update) and PPO's (Nature CNN in actor and critic, batch 160),
on 64x64 (quick) and 256x256 (paper) frames.

The pixel and detection variants render every step, so their frames/s bound a run's speed; the
CNN update bounds the learner's. ``extra_info`` holds frames (or updates) per second.
"""

from __future__ import annotations

import copy
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from aorbench.cnn import conv_trunk
from aorbench.gymnasium.reacher import ReacherConfig, make_reacher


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


def _frames(n: int, size: int, generator: torch.Generator) -> torch.Tensor:
    """``n`` flattened random 8-bit RGB frames as float32 k/255 (what the Reacher's pixels are)."""
    return torch.randint(256, (n, 3 * size * size), generator=generator).float() / 255.0


def _dqn_update(size: int):
    from methods import dql

    shape = (3, size, size)
    q_net = dql.make_q_network(3 * size * size, (64, 32, 16), 25, "nature", shape)
    target_net = copy.deepcopy(q_net).requires_grad_(False)
    optimizer = torch.optim.Adam(q_net.parameters(), lr=1e-4)
    g = torch.Generator().manual_seed(0)
    obs, next_obs = _frames(32, size, g), _frames(32, size, g)
    action, reward, terminal = torch.randint(25, (32,), generator=g), torch.randn(32, generator=g), torch.zeros(32)

    def update():  # dql.train's learning step (Mnih et al. eq. 3)
        with torch.no_grad():
            target = dql.td_targets(reward, target_net(next_obs), terminal, 0.95)
        loss = dql.td_loss(q_net(obs).gather(1, action[:, None]).squeeze(1), target, "mse")
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()

    return update


def _ddpg_update(size: int):
    from methods import td3_vtm

    shape = (3, size, size)
    env = SimpleNamespace(
        action_kind="continuous", action_high=1.0, action_dim=2, num_envs=1, observation_dim=3 * size * size,
        observation_shape=shape, reset=lambda mask=None: _frames(1, size, torch.Generator()),
    )  # fmt: skip
    config = td3_vtm.Config(**td3_vtm.VARIANTS["ddpg"], trunk="ddpg", hidden_sizes=(400, 300), batch_size=64,
                            tau=1e-3, buffer_capacity=64, threshold=None, learning_starts=0)  # fmt: skip
    run = td3_vtm.TD3VTM(env, config, 0)
    g = torch.Generator().manual_seed(0)
    run.replay.extend({"obs": _frames(64, size, g), "action": torch.rand(64, 2, generator=g) * 2 - 1,
                       "reward": torch.randn(64, generator=g), "next_obs": _frames(64, size, g),
                       "terminal": torch.zeros(64)})  # fmt: skip

    def update():  # TD3-VTM's update: critic step, actor step, soft targets (uint8 frames decoded)
        run.update(run.replay.sample(64, g))

    return update


def _ppo_update(size: int):
    from methods.gymnasium import ppo

    shape = (3, size, size)
    net = ppo.ActorCritic(shape, "continuous", 2, 0, ppo.Config(cnn="nature"))
    optimizer = torch.optim.Adam(net.parameters(), lr=2.5e-4)
    g = torch.Generator().manual_seed(0)
    obs, actions, advantages = _frames(160, size, g), torch.randn(160, 2, generator=g), torch.randn(160, generator=g)

    def update():  # a minibatch of the clipped surrogate with value and entropy terms (pi_old = pi)
        dist = net.dist(obs)
        ratio = (net.log_prob(dist, actions) - net.log_prob(dist, actions).detach()).exp()
        loss = -(ratio * advantages).mean() + net.value(obs).square().mean() - 0.01 * net.entropy(dist).mean()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 5.0)
        optimizer.step()

    return update


@pytest.mark.parametrize("size", [64, 256])
@pytest.mark.parametrize("method", ["dqn", "ddpg", "ppo"])
def test_method_pixel_update(benchmark, method, size):
    """One update of a method's pixel networks, as the thesis study makes one per step (DQN,
    DDPG) or 40 per 640-step rollout (PPO)."""
    torch.set_num_threads(1)
    update = {"dqn": _dqn_update, "ddpg": _ddpg_update, "ppo": _ppo_update}[method](size)
    if size == 256:  # seconds per update on a CPU core: a few rounds only
        benchmark.pedantic(update, rounds=3, iterations=1, warmup_rounds=1)
    else:
        benchmark(update)
    benchmark.extra_info["updates_per_second"] = 1.0 / benchmark.stats.stats.mean
