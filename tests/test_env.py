"""The environment against hand-computed cases: fusion, entropy, reward, nearest frame, stopping."""

from __future__ import annotations

import math

import pytest
import torch

from aorbench.env import EnvConfig, ViewpointPlanningVecEnv, entropy, entropy_reward, fuse, margin_reward
from aorbench.tracks import TrackSet


def log(values):
    return torch.tensor(values, dtype=torch.float32).log()


def test_fusion_is_normalised_product():
    fused = fuse(log([[0.5, 0.3, 0.2]]), log([[0.2, 0.7, 0.1]]))[1]
    expected = torch.tensor([0.10, 0.21, 0.02]) / 0.33
    assert torch.allclose(fused, expected[None], atol=1e-6)


def test_fusion_with_a_zero_in_one_frame_stays_finite(three_class_tracks: TrackSet):
    # Frame 3 of track 0 has belief 0 for object 0: fusing it must not produce NaN, and the
    # object keeps a tiny but finite probability (the floor), so it can be recovered later.
    zero_frame = three_class_tracks.log_beliefs[3:4]
    assert torch.isfinite(zero_frame).all()
    fused_log, fused, _ = fuse(log([[0.5, 0.3, 0.2]]), zero_frame)
    assert torch.isfinite(fused_log).all()
    assert 0 < fused[0, 0] < 1e-17
    assert torch.allclose(fused[0, 1:], torch.tensor([0.6, 0.4]), atol=1e-6)
    assert torch.allclose(fused_log.exp(), fused)
    assert math.isclose(float(entropy(fused_log)), -(0.6 * math.log(0.6) + 0.4 * math.log(0.4)), rel_tol=1e-5)


def test_entropy_hand_values():
    assert math.isclose(float(entropy(log([[1 / 3, 1 / 3, 1 / 3]]))), math.log(3), rel_tol=1e-6)
    assert math.isclose(float(entropy(log([[0.5, 0.5, 1e-18]]))), math.log(2), rel_tol=1e-6)


def test_entropy_reward_both_tie_rules():
    correct = torch.tensor([False, True, True, True])
    before = torch.tensor([1.0, 1.0, 1.0, 1.0])
    after = torch.tensor([0.5, 0.5, 1.5, 1.0])
    assert entropy_reward(correct, before, after, "zero").tolist() == [-1.0, 1.0, 0.0, 0.0]
    assert entropy_reward(correct, before, after, "positive").tolist() == [-1.0, 1.0, 0.0, 1.0]


def test_margin_reward():
    belief = torch.tensor([[0.6, 0.3, 0.1], [0.2, 0.5, 0.3]])
    reward = margin_reward(torch.tensor([True, False]), belief, 10.0)
    assert torch.allclose(reward, torch.tensor([3.0, -10.0]))


def make_env(tracks: TrackSet, **kwargs) -> ViewpointPlanningVecEnv:
    return ViewpointPlanningVecEnv(tracks, EnvConfig(**kwargs), num_envs=1)


@pytest.mark.parametrize(
    ("start", "move", "boundary", "expected_position"),
    [
        (0, 40, "clip", 0),  # 40 is nearer to 0 than to 100
        (0, 60, "clip", 100),
        (0, 50, "clip", 0),  # a tie goes to the lower position, as argmin does
        (1, 512, "clip", 300),  # beyond the track: its last frame
        (1, -512, "clip", 0),
        (3, 100, "clip", 300),
        (3, 100, "wrap", 100),  # 400 wraps to 0 + (400 - 0) mod 300 = 100
        (0, -50, "wrap", 200),  # -50 wraps to 250, as far from 200 as from 300: the lower one
        (1, 200, "wrap", 300),  # 100 + 200 = 300, exactly the track's maximum: its last frame, not 0
        (2, 100, "wrap", 300),  # the same from 200
        (3, 0, "wrap", 300),  # no move at the maximum stays there
        (1, -100, "wrap", 0),  # exactly the minimum: the first frame
        (3, 1, "wrap", 0),  # 301 wraps to 0 + 301 mod 300 = 1: nearest frame 0
    ],
)
def test_nearest_frame_clip_and_wrap(three_class_tracks, start, move, boundary, expected_position):
    env = make_env(three_class_tracks, boundary=boundary)
    env.reset(start_frames=torch.tensor([start]))
    env.step(torch.tensor([float(move)]))
    assert float(env.position[0]) == expected_position
    assert int(env.track[0]) == 0


def test_moves_stay_in_their_track(three_class_tracks):
    env = make_env(three_class_tracks)
    env.reset(start_frames=torch.tensor([6]))  # track 1, position 1300
    env.step(torch.tensor([-512.0]))
    assert int(env.track[0]) == 1 and float(env.position[0]) == 1000


def test_step_reward_and_belief(three_class_tracks):
    env = make_env(three_class_tracks)
    obs = env.reset(start_frames=torch.tensor([0]))  # [0.5, 0.3, 0.2], object 0
    assert torch.allclose(obs, torch.tensor([[0.5, 0.3, 0.2]]))
    step = env.step(torch.tensor([200.0]))  # to [0.8, 0.1, 0.1]
    expected = torch.tensor([0.40, 0.03, 0.02]) / 0.45
    assert torch.allclose(step.obs, expected[None], atol=1e-6)
    assert step.reward.tolist() == [1.0]  # right and entropy decreased
    # To [0.2, 0.7, 0.1]: fused [0.777, 0.204, 0.019] is still right but its entropy rose
    # from 0.424 to 0.597 nats: reward 0.
    step = env.step(torch.tensor([-100.0]))
    assert torch.allclose(step.obs, torch.tensor([[0.7767, 0.2039, 0.0194]]), atol=1e-4)
    assert step.reward.tolist() == [0.0]


def test_wrong_prediction_gets_minus_one(three_class_tracks):
    env = make_env(three_class_tracks)
    env.reset(start_frames=torch.tensor([1]))  # [0.2, 0.7, 0.1] for object 0
    step = env.step(torch.tensor([0.0]))  # same frame again: still wrong
    assert step.reward.tolist() == [-1.0]


def test_horizon_truncates_and_freezes(three_class_tracks):
    env = make_env(three_class_tracks, horizon=2)
    env.reset(start_frames=torch.tensor([0]))
    first, second = env.step(torch.tensor([100.0])), env.step(torch.tensor([100.0]))
    assert not first.truncated[0] and second.truncated[0] and second.active[0]
    frozen = env.log_belief.clone()
    third = env.step(torch.tensor([100.0]))
    assert not third.active[0] and third.reward[0] == 0 and not third.truncated[0]
    assert torch.equal(env.log_belief, frozen) and float(env.position[0]) == 200


def test_threshold_terminates_and_can_stop_at_reset(three_class_tracks):
    env = make_env(three_class_tracks, threshold=0.85)
    env.reset(start_frames=torch.tensor([0]))
    assert not env.done[0]
    step = env.step(torch.tensor([200.0]))  # belief 0.889 in object 0
    assert step.terminated[0] and not step.truncated[0]
    env = make_env(three_class_tracks, threshold=0.5)
    env.reset(start_frames=torch.tensor([0]))  # top belief 0.5 already
    assert env.done[0]
    assert not env.step(torch.tensor([100.0])).active[0]


def test_stop_request_ends_episode(three_class_tracks):
    env = make_env(three_class_tracks)
    env.reset(start_frames=torch.tensor([0]))
    step = env.step(torch.tensor([100.0]), stop=torch.tensor([True]))
    assert not step.active[0] and float(env.position[0]) == 0


def test_partial_reset_keeps_other_episodes(three_class_tracks):
    env = ViewpointPlanningVecEnv(three_class_tracks, EnvConfig(), num_envs=3, seed=1)
    env.reset(start_frames=torch.tensor([0, 4, 6]))
    env.step(torch.tensor([100.0, 50.0, -300.0]))
    before = env.log_belief.clone()
    env.reset(mask=torch.tensor([False, True, False]), start_frames=torch.tensor([2]))
    assert torch.equal(env.log_belief[[0, 2]], before[[0, 2]])
    assert int(env.frame[1]) == 2 and int(env.t[1]) == 0 and int(env.t[0]) == 1


def test_discrete_moves(three_class_tracks):
    env = make_env(three_class_tracks, actions="discrete")
    env.reset(start_frames=torch.tensor([0]))
    env.step(torch.tensor([7]))  # +128 -> position 128 -> nearest 100
    assert float(env.position[0]) == 100
    with pytest.raises(ValueError, match=r"outside 0\.\.9"):
        env.step(torch.tensor([10]))
    with pytest.raises(ValueError, match="integer"):
        env.step(torch.tensor([1.0]))


def test_continuous_action_range_clip_or_refuse(three_class_tracks):
    env = make_env(three_class_tracks)
    env.reset(start_frames=torch.tensor([0]))
    env.step(torch.tensor([5000.0]))  # clipped to 512 -> last frame
    assert float(env.position[0]) == 300
    strict = make_env(three_class_tracks, out_of_range="error")
    with pytest.raises(ValueError, match="outside"):
        strict.step(torch.tensor([600.0]))
    with pytest.raises(ValueError, match="NaN"):
        env.step(torch.tensor([float("nan")]))


def test_bad_config_values():
    with pytest.raises(ValueError, match="horizon"):
        EnvConfig(horizon=0)
    with pytest.raises(ValueError, match="threshold"):
        EnvConfig(threshold=1.5)


def test_random_resets_are_seeded(small_synth):
    tracks = TrackSet.from_dataset(small_synth, "left", "train")
    first = ViewpointPlanningVecEnv(tracks, EnvConfig(), num_envs=64, seed=5)
    second = ViewpointPlanningVecEnv(tracks, EnvConfig(), num_envs=64, seed=5)
    assert torch.equal(first.frame, second.frame)
    other = ViewpointPlanningVecEnv(tracks, EnvConfig(), num_envs=64, seed=6)
    assert not torch.equal(first.frame, other.frame)
