"""The thesis's Reacher: variants, the detector and its calibration, pixels, bad input, the renderer."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from aorbench.cnn import conv_trunk, min_frame_size
from aorbench.errors import AorError
from aorbench.gymnasium.gym_bridge import GymVecEnv
from aorbench.gymnasium.reacher import (
    DetectedTarget,
    EpisodeQuality,
    ReacherConfig,
    check_renderer,
    detection_report,
    episode_quality,
    find_wrapper,
    make_reacher,
    quality_summary,
    to_world,
)
from aorbench.record import TrainingRecord


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"observation": "depth"}, "unknown observation variant 'depth'"),
        ({"actions": "hybrid"}, "unknown action variant 'hybrid'"),
        ({"actions": "discrete", "bins": 1}, "bins N >= 2"),
        ({"frame_size": 8}, "frame_size must lie in 16..1024"),
        ({"discrete_range": 0.0}, "discrete_range must be positive"),
    ],
)
def test_bad_input_is_one_line(fields, message):
    with pytest.raises(AorError, match=message) as error:
        ReacherConfig(**fields)
    assert "\n" not in str(error.value)


def test_a_frame_too_small_for_the_cnn_is_one_line():
    with pytest.raises(ValueError, match="too small for the nature CNN"):
        conv_trunk((3, 32, 32), "nature")
    assert min_frame_size("nature") == 36 and min_frame_size("ddpg") > 16
    assert conv_trunk((3, 36, 36), "nature")[1] == 512


def test_feature_episode_is_128_steps_of_minus_distance_minus_control():
    env = make_reacher(ReacherConfig())
    obs, _ = env.reset(seed=0)
    assert obs.shape == (10,) and obs.dtype == np.float32
    for t in range(128):
        action = np.array([0.5, -0.25])
        obs, reward, terminated, truncated, info = env.step(action)
        distance = np.linalg.norm(obs[8:10])
        assert reward == pytest.approx(-distance - 0.3125, rel=1e-5)
        assert info["reward_dist"] == pytest.approx(-distance, rel=1e-5)
        assert not terminated and truncated == (t == 127)


@pytest.mark.parametrize("bins", [5, 7, 11])
def test_discrete_values_are_the_envs_range_split_into_n_and_no_two_actions_share_a_torque(bins):
    env = make_reacher(ReacherConfig(actions="discrete", bins=bins))
    assert env.action_space.n == bins * bins
    # [-1, 1] (Reacher-v5's ctrlrange) split into N: -1 + 2j / (N - 1), worked by hand.
    expected = [-1.0 + 2.0 * j / (bins - 1) for j in range(bins)]
    np.testing.assert_allclose(env.values, expected)
    np.testing.assert_allclose(env.action(0), [-1.0, -1.0])
    np.testing.assert_allclose(env.action(bins * bins - 1), [1.0, 1.0])
    np.testing.assert_allclose(env.action(bins + 2), [expected[1], expected[2]])
    # MuJoCo clips the torque to ctrlrange: after clipping, every product action is a different torque.
    low, high = env.unwrapped.model.actuator_ctrlrange.T
    torques = {tuple(np.clip(env.action(i), low, high).round(9)) for i in range(bins * bins)}
    assert len(torques) == bins * bins
    env.reset(seed=0)
    *_, info = env.step(bins * bins - 1)
    assert info["reward_ctrl"] == pytest.approx(-2.0)  # (+1)^2 + (+1)^2


@pytest.mark.parametrize(("bins", "distinct"), [(5, 9), (7, 9), (11, 25)])
def test_the_thesis_codes_minus_3_to_3_is_a_variant_whose_actions_repeat_torques(bins, distinct):
    env = make_reacher(ReacherConfig(actions="discrete", bins=bins, discrete_range=3.0))
    np.testing.assert_allclose(env.values, np.linspace(-3, 3, bins))
    low, high = env.unwrapped.model.actuator_ctrlrange.T
    torques = {tuple(np.clip(env.action(i), low, high).round(9)) for i in range(bins * bins)}
    # N = 5, 7 act as {-1, 0, 1} per joint, N = 11 as {-1, -0.6, 0, 0.6, 1}: 16/25, 40/49, 96/121 repeat.
    assert len(torques) == distinct
    env.reset(seed=0)
    _, reward, *_ = env.step(bins * bins - 1)
    assert reward < -18.0  # the control penalty uses the raw value (3^2 per joint)


def test_policy_quality_of_a_hand_made_trajectory():
    # Three steps: distances 0.3, 0.2, 0.1; actions (1, 0), (0.5, 0.5), (0, 0); final distance 0.05.
    dist = np.array([-0.3, -0.2, -0.1])
    ctrl = np.array([-1.0, -0.5, 0.0])
    velocity = np.array([[2.0, -2.0], [1.0, 3.0], [0.0, -0.0]])
    quality = episode_quality(dist, ctrl, 0.05, velocity)
    assert quality["distance_return"] == pytest.approx(-0.6)
    assert quality["control_return"] == pytest.approx(-1.5)
    assert quality["final_distance"] == 0.05
    assert quality["joint_speed"] == pytest.approx((2 + 2 + 1 + 3 + 0 + 0) / 6)
    other = episode_quality(dist, ctrl, 0.01, velocity)
    summary = quality_summary([quality, other])
    assert summary["success"] == 0.5 and summary["success_thesis"] == 0.0  # 0.01 < 0.019, not < 1e-4
    assert summary["final_distance"] == pytest.approx(0.03)


def test_episode_quality_wrapper_records_what_the_env_reports():
    env = make_reacher(ReacherConfig(actions="discrete", bins=5, episode_steps=4))
    recorder = find_wrapper(env, EpisodeQuality)
    env.reset(seed=1)
    rewards, dists, speeds = [], [], []
    for action in (24, 12, 0, 12):
        _, reward, _, truncated, info = env.step(action)
        rewards.append(reward)
        dists.append(info["reward_dist"])
        speeds.append(np.abs(env.unwrapped.data.qvel[:2]).mean())
    assert truncated and len(recorder.episodes) == 1
    episode = recorder.episodes[0]
    assert episode["distance_return"] + episode["control_return"] == pytest.approx(sum(rewards))
    assert episode["control_return"] == pytest.approx(-(2.0 + 0.0 + 2.0 + 0.0))
    assert episode["final_distance"] == pytest.approx(-dists[-1])  # v5 measures the distance after the step
    assert episode["joint_speed"] == pytest.approx(np.mean(speeds))


def test_detection_finds_the_target_and_maps_it_to_the_workspace():
    report = detection_report(ReacherConfig(observation="detection"), resets=40)
    assert report["detection_rate"] >= 0.8
    assert report["mean_error_m"] < 0.005
    assert report["fallbacks"] == round(40 * (1 - report["detection_rate"]))


def test_detection_observation_replaces_the_target_and_recomputes_the_offset():
    env = make_reacher(ReacherConfig(observation="detection"))
    obs, _ = env.reset(seed=3)
    truth = env.unwrapped.data.qpos[-2:]
    tip = env.unwrapped.get_body_com("fingertip")[:2]
    assert env.stats.missed == 0  # seed 3's target is in view
    np.testing.assert_allclose(obs[4:6], truth, atol=0.005)
    np.testing.assert_allclose(obs[8:10], tip - obs[4:6], atol=1e-6)


def test_nothing_detected_falls_back_to_zero_and_is_counted():
    env = make_reacher(ReacherConfig(observation="detection"))
    env.reset(seed=0)
    assert isinstance(env, DetectedTarget)
    env.env.render = lambda: np.full((256, 256, 3), 255, np.uint8)  # an empty frame
    missed = env.stats.missed
    obs, *_ = env.step(np.zeros(2))
    assert env.stats.missed == missed + 1
    np.testing.assert_array_equal(obs[4:6], [0.0, 0.0])


def test_homography_is_projective():
    matrix = np.array([[2.0, 0.0, 1.0], [0.0, 2.0, -1.0], [0.0, 0.0, 2.0]])
    np.testing.assert_allclose(to_world(matrix, np.array([3.0, 5.0])), [3.5, 4.5])


def test_pixels_through_the_bridge_and_a_ppo_cnn():
    from methods.gymnasium import ppo

    config = ReacherConfig(observation="pixels", actions="discrete", bins=5, frame_size=40, episode_steps=16)
    env = GymVecEnv(lambda: make_reacher(config), num_envs=2, seed=0)
    assert env.observation_shape == (3, 40, 40) and env.observation_dim == 4800 and env.n_actions == 25
    obs = env.reset()
    assert float(obs.min()) >= 0.0 and float(obs.max()) <= 1.0 and float(obs.std()) > 0.01
    policy = ppo.train(
        env, ppo.Config(num_envs=2, total_steps=64, rollout_steps=32, minibatch_size=32, epochs=1), 0, TrainingRecord()
    )
    assert policy.act(env.reset(), env, torch.Generator()).shape == (2,)


def test_a_missing_renderer_is_one_line_naming_the_package(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "osmesa-missing")
    with pytest.raises(AorError, match="MUJOCO_GL=osmesa-missing") as error:
        check_renderer()
    assert "\n" not in str(error.value) and "install" in str(error.value)


def test_rendered_frames_survive_the_uint8_replay_bitwise():
    from aorbench.replay import Frames, UniformReplay

    env = GymVecEnv(lambda: make_reacher(ReacherConfig(observation="pixels", frame_size=40)), num_envs=2, seed=0)
    frames = [env.reset().clone()]
    for _ in range(3):
        frames.append(env.step(torch.zeros(2, 2)).obs.clone())
    env.close()
    given = torch.cat(frames)
    replay = UniformReplay(8, {"obs": Frames((env.observation_dim,)), "tag": ((), torch.int64)})
    replay.extend({"obs": given, "tag": torch.arange(8)})
    assert replay.storage.tensors["obs"].dtype == torch.uint8 and replay.storage.nbytes == 8 * (4800 + 8)
    sample = replay.sample(16, torch.Generator().manual_seed(0))
    assert torch.equal(sample.data["obs"], given[sample.data["tag"]])  # the env's float32 values, bitwise
