"""The Gymnasium bridge: the methods' env interface over any Gymnasium env, and the methods on it."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium import spaces

from aorbench.errors import AorError
from aorbench.gymnasium.gym_bridge import GymVecEnv
from aorbench.record import TrainingRecord
from methods import dql, td3_vtm
from methods.gymnasium import ppo


def test_declares_the_interface_of_pendulum():
    env = GymVecEnv("Pendulum-v1", num_envs=3, seed=0)
    assert (env.observation_dim, env.action_kind, env.action_dim, env.horizon) == (3, "continuous", 1, 200)
    assert (env.action_low, env.action_high) == (-2.0, 2.0)
    obs = env.reset()
    assert obs.shape == (3, 3) and obs.dtype == torch.float32


def test_ended_episodes_are_inactive_until_reset_and_their_returns_are_logged():
    env = GymVecEnv(lambda: gymnasium.make("Pendulum-v1", max_episode_steps=5), num_envs=2, seed=1)
    env.reset()
    rewards = []
    for _ in range(5):
        step = env.step(torch.zeros(2))
        assert bool(step.active.all())
        rewards.append(step.reward)
    assert bool(step.truncated.all()) and not bool(step.terminated.any())
    frozen = step.obs.clone()
    after = env.step(torch.zeros(2))
    assert not bool(after.active.any()) and bool((after.reward == 0).all())
    assert torch.equal(after.obs, frozen)
    np.testing.assert_allclose(env.episodes.returns(), torch.stack(rewards).sum(0).numpy(), rtol=1e-5)
    assert list(env.episodes.steps()) == [10, 10]
    obs = env.reset(mask=torch.tensor([True, False]))
    assert torch.equal(obs[1], frozen[1]) and not torch.equal(obs[0], frozen[0])
    assert env.step(torch.zeros(2)).active.tolist() == [True, False]


def test_same_seed_same_episodes():
    def run() -> torch.Tensor:
        env = GymVecEnv("Pendulum-v1", num_envs=2, seed=7)
        env.reset()
        return torch.stack([env.step(torch.ones(2)).obs for _ in range(3)])

    assert torch.equal(run(), run())


def test_discrete_terminations_and_bad_actions():
    env = GymVecEnv("CartPole-v1", num_envs=2, seed=0)
    assert env.action_kind == "discrete" and env.n_actions == 2 and env.horizon == 500
    env.reset()
    terminated = False
    for _ in range(200):
        step = env.step(torch.ones(2, dtype=torch.int64))
        terminated |= bool(step.terminated.any())
        if bool(env.done.all()):
            break
    assert terminated  # always pushing right drops the pole
    with pytest.raises(AorError, match=r"outside 0\.\.1"):
        env.step(torch.tensor([0, 2]))
    with pytest.raises(AorError, match="integer"):
        env.step(torch.tensor([0.0, 1.0]))


class _Asymmetric(gymnasium.Env):
    observation_space = spaces.Box(-1, 1, (2,))
    action_space = spaces.Box(0.0, 1.0, (1,))


def test_asymmetric_box_is_refused_with_the_fix_named():
    with pytest.raises(AorError, match="RescaleAction"):
        GymVecEnv(lambda: gymnasium.wrappers.TimeLimit(_Asymmetric(), 10))


def test_no_time_limit_is_refused():
    with pytest.raises(AorError, match="time limit"):
        GymVecEnv(lambda: gymnasium.make("Pendulum-v1", max_episode_steps=None).unwrapped)


def _td3_config(**overrides) -> td3_vtm.Config:
    fields = {
        **td3_vtm.VARIANTS[overrides.pop("variant", "uniform")],
        "hidden_sizes": (32, 32),
        "batch_size": 32,
        "gamma": 0.99,
        "horizon": 200,
        "threshold": None,
        "exploration_noise": 0.2,
        "policy_noise": 0.4,
        "noise_clip": 1.0,
        "bootstrap_at_horizon": True,
        "total_steps": 300,
        "learning_starts": 100,
        "log_every": 100,
    }
    return td3_vtm.Config(**{**fields, **overrides})


@pytest.mark.parametrize("variant", ["uniform", "ddpg"])
def test_td3_and_ddpg_train_unchanged_on_pendulum(variant):
    env = GymVecEnv("Pendulum-v1", num_envs=1, seed=0)
    policy = td3_vtm.train(env, _td3_config(variant=variant), 0, TrainingRecord())
    assert env.env_steps == 300 and len(env.episodes) == 1
    moves = policy.act(env.reset(), env, torch.Generator())
    assert moves.shape == (1,) and float(moves.abs().max()) <= 2.0


def test_td3_takes_several_action_dimensions(tmp_path):
    from aorbench.gymnasium.reacher import ReacherConfig, make_reacher
    from aorbench.policy import load_policy, save_policy

    env = GymVecEnv(lambda: make_reacher(ReacherConfig()), num_envs=2, seed=0)
    assert env.action_dim == 2 and env.observation_dim == 10 and env.horizon == 128
    policy = td3_vtm.train(env, _td3_config(horizon=128, total_steps=200), 0, TrainingRecord())
    obs = env.reset()
    assert policy.act(obs, env, torch.Generator()).shape == (2, 2)
    save_policy(policy, tmp_path / "p.pt")
    assert torch.equal(load_policy(tmp_path / "p.pt").act(obs, env, torch.Generator()), policy.act(obs, env, None))


def test_dql_trains_unchanged_on_cartpole():
    env = GymVecEnv("CartPole-v1", num_envs=4, seed=0)
    config = dql.Config(
        hidden_sizes=(32,), horizon=500, num_envs=4, iterations=200, learning_starts=64, batch_size=32, log_every=100
    )
    policy = dql.train(env, config, 0, TrainingRecord())
    assert env.env_steps >= 800 and policy.act(env.reset(), env, torch.Generator()).shape == (4,)


def test_ppo_learns_cartpole():
    """A learning check: 8k steps take CartPole's mean episode return far above random's ~22."""
    env = GymVecEnv("CartPole-v1", num_envs=4, seed=0)
    config = ppo.Config(num_envs=4, total_steps=8192, rollout_steps=256)
    ppo.train(env, config, 0, TrainingRecord())
    assert env.episodes.last_mean(10) > 60


def test_ppo_continuous_saves_and_reloads(tmp_path):
    from aorbench.policy import load_policy, save_policy

    env = GymVecEnv("Pendulum-v1", num_envs=2, seed=0)
    policy = ppo.train(env, ppo.Config(num_envs=2, total_steps=256, rollout_steps=64), 0, TrainingRecord())
    save_policy(policy, tmp_path / "p.pt")
    obs = env.reset()
    assert torch.equal(load_policy(tmp_path / "p.pt").act(obs, env, None), policy.act(obs, env, None))


# Determinism: a seed fixes a run on the bridge, whatever torch's global generator holds ------------
def _weights(policy) -> list[torch.Tensor]:
    return [t.clone() for net in policy.networks().values() for t in net.state_dict().values()]


def _short_pendulum() -> gymnasium.Env:
    return gymnasium.make("Pendulum-v1", max_episode_steps=50)


def _train_on_bridge(method: str, global_seed: int):
    """One short run with seed 0 after torch's global generator was set to ``global_seed``: a draw
    from the global generator would make two runs differ."""
    torch.manual_seed(global_seed)
    if method == "ppo":
        env = GymVecEnv(_short_pendulum, num_envs=2, seed=0)
        policy = ppo.train(env, ppo.Config(num_envs=2, total_steps=256, rollout_steps=64), 0, TrainingRecord())
    elif method == "dql":
        env = GymVecEnv("CartPole-v1", num_envs=2, seed=0)
        config = dql.Config(
            hidden_sizes=(32,), horizon=500, num_envs=2, iterations=150, learning_starts=64, batch_size=32
        )
        policy = dql.train(env, config, 0, TrainingRecord())
    else:
        env = GymVecEnv(_short_pendulum, num_envs=2, seed=0)
        policy = td3_vtm.train(env, _td3_config(variant=method, horizon=50, total_steps=300), 0, TrainingRecord())
    return env, policy


@pytest.mark.parametrize("method", ["ppo", "dql", "uniform", "ddpg"])
def test_same_seed_same_episode_returns_and_weights(method, tmp_path):
    from aorbench.policy import load_policy, save_policy

    env_a, policy_a = _train_on_bridge(method, global_seed=1)
    env_b, policy_b = _train_on_bridge(method, global_seed=2)
    assert len(env_a.episodes) >= 2
    np.testing.assert_array_equal(env_a.episodes.returns(), env_b.episodes.returns())
    np.testing.assert_array_equal(env_a.episodes.steps(), env_b.episodes.steps())
    weights_a, weights_b = _weights(policy_a), _weights(policy_b)
    assert weights_a and all(torch.equal(a, b) for a, b in zip(weights_a, weights_b, strict=True))
    # A saved and reloaded policy is the same network, acting the same.
    save_policy(policy_a, tmp_path / "p.pt")
    loaded = load_policy(tmp_path / "p.pt")
    assert all(torch.equal(a, b) for a, b in zip(weights_a, _weights(loaded), strict=True))
    obs = env_a.reset()
    assert torch.equal(loaded.act(obs, env_a, torch.Generator()), policy_a.act(obs, env_a, torch.Generator()))


def test_ppo_sampling_policy_draws_only_from_the_given_generator():
    env = GymVecEnv(_short_pendulum, num_envs=2, seed=0)
    config = ppo.Config(num_envs=2, total_steps=64, rollout_steps=64, eval_action="sample")
    policy = ppo.train(env, config, 0, TrainingRecord())
    obs = env.reset()
    torch.manual_seed(1)
    first = policy.act(obs, env, torch.Generator().manual_seed(5))
    torch.manual_seed(2)
    assert torch.equal(first, policy.act(obs, env, torch.Generator().manual_seed(5)))
    assert not torch.equal(first, policy.act(obs, env, torch.Generator().manual_seed(6)))
