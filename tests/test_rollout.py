"""Rollout storage and GAE (PPO-DE eq. 11) against hand-computed trajectories."""

from __future__ import annotations

import pytest
import torch

from aorbench.env import EnvConfig, ViewpointPlanningVecEnv
from aorbench.rollout import Rollout, discounted_returns, gae, minibatches
from aorbench.tracks import TrackSet

GAMMA, LAM = 0.9, 0.8
REWARDS = [1.0, 0.0, -1.0]
VALUES = [0.5, 0.2, -0.1, 0.4]  # V(s_0) .. V(s_3)
# delta_0 = 1 + 0.9 * 0.2 - 0.5 = 0.68, delta_1 = 0 + 0.9 * (-0.1) - 0.2 = -0.29,
# delta_2 = -1 + 0.9 * 0.4 + 0.1 = -0.54 (truncated: bootstraps from V(s_3)) or -1 + 0.1 = -0.9 (terminal).
# A_t = delta_t + (gamma lambda = 0.72) A_{t+1}.
TRUNCATED_ADVANTAGES = [0.68 + 0.72 * (-0.29 + 0.72 * -0.54), -0.29 + 0.72 * -0.54, -0.54]
TERMINAL_ADVANTAGES = [0.68 + 0.72 * (-0.29 + 0.72 * -0.9), -0.29 + 0.72 * -0.9, -0.9]
# G_t = r_t + 0.9 G_{t+1}, G_3 = V(s_3) when truncated, 0 when terminal.
TRUNCATED_RETURNS = [1 + 0.9 * (0.9 * (-1 + 0.9 * 0.4)), 0.9 * (-1 + 0.9 * 0.4), -1 + 0.9 * 0.4]
TERMINAL_RETURNS = [1 + 0.9 * 0.9 * -1, 0.9 * -1, -1.0]


def column(values) -> torch.Tensor:
    return torch.tensor(values, dtype=torch.float32)[:, None]


def flags(*steps: int, length: int = 3) -> torch.Tensor:
    flag = torch.zeros(length, 1, dtype=torch.bool)
    flag[list(steps)] = True
    return flag


@pytest.mark.parametrize(
    ("terminal", "advantages", "returns"),
    [(False, TRUNCATED_ADVANTAGES, TRUNCATED_RETURNS), (True, TERMINAL_ADVANTAGES, TERMINAL_RETURNS)],
    ids=["truncated-end-bootstraps", "terminal-end"],
)
def test_gae_and_returns_match_hand_computation(terminal, advantages, returns):
    ended = flags(2)
    is_terminal = ended if terminal else flags()
    got = gae(column(REWARDS), column(VALUES), is_terminal, ended, GAMMA, LAM)
    assert torch.allclose(got, column(advantages), atol=1e-6)
    got_returns = discounted_returns(column(REWARDS), column(VALUES), is_terminal, ended, GAMMA)
    assert torch.allclose(got_returns, column(returns), atol=1e-6)


def test_gae_lambda_one_plus_values_is_the_return_and_lambda_zero_is_delta():
    rewards, values, ended = column(REWARDS), column(VALUES), flags(2)
    one = gae(rewards, values, flags(), ended, GAMMA, 1.0) + values[:-1]
    assert torch.allclose(one, column(TRUNCATED_RETURNS), atol=1e-6)
    zero = gae(rewards, values, flags(), ended, GAMMA, 0.0)
    assert torch.allclose(zero, column([0.68, -0.29, -0.54]), atol=1e-6)


def test_gae_stops_at_an_early_end_and_ignores_later_inactive_steps():
    # The episode terminates with step 0; steps 1-2 are inactive and hold garbage that must not
    # reach A_0 = r_0 - V(s_0) = 1 - 0.5.
    rewards = column([1.0, 7.0, -9.0])
    values = column([0.5, 3.0, 4.0, 5.0])
    got = gae(rewards, values, flags(0), flags(0), GAMMA, LAM)
    assert got[0, 0].item() == pytest.approx(0.5)


def test_gae_is_vectorised_over_episodes():
    generator = torch.Generator().manual_seed(0)
    rewards = torch.randn(5, 4, generator=generator)
    values = torch.randn(6, 4, generator=generator)
    ended = torch.zeros(5, 4, dtype=torch.bool)
    ended[4] = True
    ended[1, 2] = True  # episode 2 ends early (terminal)
    terminal = torch.zeros_like(ended)
    terminal[1, 2] = True
    together = gae(rewards, values, terminal, ended, GAMMA, LAM)
    for n in range(4):
        one = slice(n, n + 1)
        alone = gae(rewards[:, one], values[:, one], terminal[:, one], ended[:, one], GAMMA, LAM)
        assert torch.allclose(together[:, one], alone)


def test_gae_checks_the_number_of_values():
    with pytest.raises(ValueError, match="T \\+ 1"):
        gae(column(REWARDS), column(VALUES[:3]), flags(), flags(2), GAMMA, LAM)


def test_rollout_stores_steps_and_flattens_only_active_ones(three_class_tracks: TrackSet):
    # Threshold 0.75: the episode starting at frame 2 (belief 0.8) is done at once, the one at
    # frame 0 moves to frame 1 (+100), then to frame 2 ... and stops when confident.
    env = ViewpointPlanningVecEnv(three_class_tracks, EnvConfig(horizon=3, threshold=0.75), num_envs=2)
    obs = env.reset(start_frames=torch.tensor([0, 2]))
    rollout = Rollout.empty(3, 2, env.observation_dim)
    rollout.obs[0] = obs
    for t in range(3):
        action = torch.full((2,), 100.0)
        step = env.step(action)
        rollout.store(t, action, torch.full((2,), -float(t)), step)
    assert rollout.active[:, 1].tolist() == [False, False, False]
    assert rollout.active[0, 0].item()
    assert torch.equal(rollout.obs[-1], env.belief)
    batch = rollout.flat(extra=torch.arange(6.0).reshape(3, 2))
    n_active = int(rollout.active.sum())
    assert batch["obs"].shape == (n_active, 3) and batch["actions"].shape == (n_active,)
    assert torch.equal(batch["obs"][0], obs[0])
    assert batch["extra"].tolist() == torch.arange(6.0).reshape(3, 2)[rollout.active].tolist()
    terminal, ended = rollout.ends(bootstrap_truncated=True)
    assert torch.equal(terminal, rollout.terminated)
    assert torch.equal(ended, rollout.terminated | rollout.truncated)
    terminal, _ = rollout.ends(bootstrap_truncated=False)
    assert torch.equal(terminal, ended)
    assert rollout.episode_returns().shape == (2,)


def test_minibatches_cover_every_index_once():
    parts = list(minibatches(10, 4, torch.Generator().manual_seed(0)))
    assert [part.numel() for part in parts] == [4, 4, 2]
    assert sorted(torch.cat(parts).tolist()) == list(range(10))
