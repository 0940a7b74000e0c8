"""The reconstructed FrankaReacher: the thesis's Alg. 5 reward on gymnasium-robotics' Panda MJCF."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from aorbench.errors import AorError
from aorbench.gymnasium import franka_reacher
from aorbench.gymnasium.franka_reacher import FrankaReacherConfig, make_franka_reacher
from aorbench.gymnasium.gym_bridge import GymVecEnv


def test_reward_is_alg_5_and_the_episode_ends_at_its_time_limit():
    env = make_franka_reacher(FrankaReacherConfig(max_episode_steps=5))
    obs, _ = env.reset(seed=0)
    assert obs.shape == (20,) and env.action_space.shape == (7,)
    np.testing.assert_allclose(obs[14:17], FrankaReacherConfig().target)
    action = np.full(7, 0.3)
    for t in range(5):
        obs, reward, terminated, truncated, info = env.step(action * 5)  # clipped to [-1, 1]
        distance = np.linalg.norm(obs[17:20])  # end effector minus target
        assert info["distance"] == pytest.approx(distance)
        assert reward == pytest.approx(-1.8 * distance - 0.0025 * 7.0)
        assert not terminated and truncated == (t == 4)


def test_joint_angle_actions_move_the_arm_and_are_deterministic():
    def run(action):
        env = make_franka_reacher()
        env.reset(seed=0)
        for _ in range(30):
            obs, *_ = env.step(action)
        return obs

    still, moved = run(np.zeros(7)), run(np.array([0.5, 0, 0, 0, 0, 0, 0]))
    np.testing.assert_array_equal(still, run(np.zeros(7)))
    ranges = make_franka_reacher().unwrapped.model.actuator_ctrlrange[0]
    assert moved[0] > still[0] + 0.2 * 0.5 * (ranges[1] - ranges[0]) / 2  # joint 1 heads to its new set point


def test_the_methods_see_it_through_the_bridge():
    env = GymVecEnv(make_franka_reacher, num_envs=2, seed=0)
    assert (env.observation_dim, env.action_dim, env.horizon) == (20, 7, 128)
    env.reset()
    step = env.step(torch.zeros(2, 7))
    assert step.reward.shape == (2,) and bool((step.reward < 0).all())


def test_bad_input_and_a_missing_package_are_one_line(monkeypatch):
    with pytest.raises(AorError, match="7 joint angles"):
        FrankaReacherConfig(start_pose=(0.0, 0.0))
    monkeypatch.setattr(franka_reacher.importlib.util, "find_spec", lambda name: None)
    with pytest.raises(AorError, match="pip install gymnasium-robotics"):
        make_franka_reacher()
