"""The protocol and state options against hand-computed cases: first-frame starts, no-evidence
revisits, the position and history state encoders, and every method training under each encoder."""

from __future__ import annotations

import dataclasses
import importlib

import pytest
import torch

import methods
from aorbench.config import replace_checked
from aorbench.env import EnvConfig, ViewpointPlanningVecEnv
from aorbench.evaluate import EvalConfig, evaluate, first_frames, start_frames
from aorbench.record import TrainingRecord
from aorbench.tracks import TrackSet
from baselines import RandomContinuous
from tests.conftest import make_dataset


def env_on(tracks: TrackSet, start: int, **config) -> ViewpointPlanningVecEnv:
    env = ViewpointPlanningVecEnv(tracks, EnvConfig(**config), num_envs=1)
    env.reset(start_frames=torch.tensor([start]))
    return env


def normalised(values):
    values = torch.tensor(values, dtype=torch.float64)
    return (values / values.sum()).to(torch.float32)


# Revisits ------------------------------------------------------------------------------------------
def test_fusing_a_revisited_frame_again_is_todays_rule(three_class_tracks):
    env = env_on(three_class_tracks, 0)  # [0.5, 0.3, 0.2]
    env.step(torch.tensor([100.0]))  # frame 1: [0.2, 0.7, 0.1] -> [0.10, 0.21, 0.02] / 0.33
    env.step(torch.tensor([-100.0]))  # back to frame 0: x [0.5, 0.3, 0.2] -> [0.05, 0.063, 0.004]
    assert torch.allclose(env.belief[0], normalised([0.05, 0.063, 0.004]), atol=1e-6)


def test_a_revisited_frame_adds_no_evidence(three_class_tracks):
    env = env_on(three_class_tracks, 0, revisits="no_evidence")
    env.step(torch.tensor([100.0]))
    after_two_views = normalised([0.10, 0.21, 0.02])
    assert torch.allclose(env.belief[0], after_two_views, atol=1e-6)
    step = env.step(torch.tensor([-100.0]))  # frame 0 again: nothing changes
    assert torch.allclose(env.belief[0], after_two_views, atol=1e-6)
    assert float(step.reward[0]) == -1.0  # argmax is object 1, the track is object 0
    step = env.step(torch.tensor([200.0]))  # frame 2, new: x [0.8, 0.1, 0.1] -> [0.08, 0.021, 0.002]
    assert torch.allclose(env.belief[0], normalised([0.08, 0.021, 0.002]), atol=1e-6)
    assert float(step.reward[0]) == 1.0


def test_pushing_against_a_track_end_adds_no_evidence_and_ties_on_entropy(three_class_tracks):
    # Start at frame 0 and push below the track: the nearest pose is frame 0 itself.
    for tie, reward in (("zero", 0.0), ("positive", 1.0)):
        env = env_on(three_class_tracks, 0, revisits="no_evidence", entropy_tie=tie)
        step = env.step(torch.tensor([-512.0]))
        assert torch.allclose(env.belief[0], torch.tensor([0.5, 0.3, 0.2]), atol=1e-6)
        assert float(step.reward[0]) == reward  # right (object 0), entropy unchanged
    fused = env_on(three_class_tracks, 0)
    fused.step(torch.tensor([-512.0]))  # today's rule squares the same evidence
    assert torch.allclose(fused.belief[0], normalised([0.25, 0.09, 0.04]), atol=1e-6)


def test_a_reset_forgets_the_frames_seen(three_class_tracks):
    env = ViewpointPlanningVecEnv(three_class_tracks, EnvConfig(revisits="no_evidence"), num_envs=2)
    env.reset(start_frames=torch.tensor([0, 4]))
    env.step(torch.tensor([100.0, 50.0]))  # episode 0 sees frame 1, episode 1 frame 5
    env.reset(mask=torch.tensor([True, False]), start_frames=torch.tensor([1]))
    env.step(torch.tensor([-100.0, -50.0]))  # frame 0 is new to the new episode 0; frame 4 was seen by episode 1
    assert torch.allclose(env.belief[0], normalised([0.10, 0.21, 0.02]), atol=1e-6)
    assert torch.allclose(env.belief[1], normalised([0.2 / 3, 0.3 / 3, 0.5 / 3]), atol=1e-6)


# State encoders --------------------------------------------------------------------------------------
def test_belief_alone_is_the_default_observation(three_class_tracks):
    env = env_on(three_class_tracks, 1)
    assert env.observation_dim == 3
    assert env.observation() is env.belief


def test_position_encoder_appends_the_normalised_position(three_class_tracks):
    env = ViewpointPlanningVecEnv(three_class_tracks, EnvConfig(state="belief+position"), num_envs=2)
    assert env.observation_dim == 4
    obs = env.reset(start_frames=torch.tensor([1, 5]))  # 100 in [0, 300]; 1050 in [1000, 1300]
    assert torch.allclose(obs[:, 3], torch.tensor([1 / 3, 1 / 6]))
    assert torch.allclose(obs[:, :3], env.belief)
    step = env.step(torch.tensor([512.0, -512.0]))  # to each track's end
    assert step.obs[:, 3].tolist() == [1.0, 0.0]


def test_history_encoder_keeps_the_last_moves_newest_first(three_class_tracks):
    env = ViewpointPlanningVecEnv(three_class_tracks, EnvConfig(state="belief+history", history_length=2), num_envs=1)
    assert env.observation_dim == 3 + 4
    obs = env.reset(start_frames=torch.tensor([0]))
    assert obs[0, 3:].tolist() == [0.5, 0.0, 0.5, 0.0]  # no move yet
    step = env.step(torch.tensor([256.0]))  # 0 -> 256: nearest is 300, the frame changed
    assert step.obs[0, 3:].tolist() == [0.75, 1.0, 0.5, 0.0]
    step = env.step(torch.tensor([512.0]))  # beyond the track: stays at 300
    assert step.obs[0, 3:].tolist() == [1.0, 0.0, 0.75, 1.0]
    step = env.step(torch.tensor([-128.0]))  # 172: nearest 200
    assert step.obs[0, 3:].tolist() == [0.375, 1.0, 1.0, 0.0]
    obs = env.reset()
    assert obs[0, 3:].tolist() == [0.5, 0.0, 0.5, 0.0]


def test_history_of_discrete_moves(three_class_tracks):
    config = EnvConfig(state="belief+history", history_length=1, actions="discrete")
    env = ViewpointPlanningVecEnv(three_class_tracks, config, num_envs=1)
    env.reset(start_frames=torch.tensor([2]))  # position 200
    step = env.step(torch.tensor([1]))  # -256: 200 -> -56, nearest 0
    assert step.obs[0, 3:].tolist() == [0.25, 1.0]


def test_a_stopped_episode_keeps_its_history(three_class_tracks):
    env = ViewpointPlanningVecEnv(three_class_tracks, EnvConfig(state="belief+history", horizon=1), num_envs=1)
    env.reset(start_frames=torch.tensor([0]))
    first = env.step(torch.tensor([100.0])).obs.clone()
    second = env.step(torch.tensor([200.0])).obs
    assert torch.equal(first, second)


# First-frame starts ----------------------------------------------------------------------------------
@pytest.fixture
def reversed_tracks() -> TrackSet:
    """Track 0 is recorded from position 300 down to 0, track 1 upwards: time order != position order."""
    dataset = make_dataset(
        [
            {"positions": [300, 200, 100, 0], "label": 0, "beliefs": [[0.4, 0.3, 0.3]] * 4},
            {"positions": [1000, 1050, 1300], "label": 2, "beliefs": [[0.2, 0.3, 0.5]] * 3},
        ],
        n_classes=3,
    )
    return TrackSet.from_dataset(dataset, "left", "test")


def test_first_frame_of_each_track_is_the_first_in_time(reversed_tracks):
    # Frames are sorted by position: track 0's first recorded frame (300) is flat index 3.
    assert first_frames(reversed_tracks).tolist() == [3, 4]
    assert start_frames(reversed_tracks, EvalConfig(starts="first_frame")).tolist() == [3, 4]
    assert start_frames(reversed_tracks, EvalConfig()).tolist() == list(range(7))
    assert start_frames(reversed_tracks, EvalConfig(starts="first_frame", max_starts=1)).numel() == 1


def test_evaluation_from_first_frames(reversed_tracks):
    result = evaluate(RandomContinuous(), reversed_tracks, EvalConfig(starts="first_frame", horizon=2))
    assert result.start_frames.tolist() == [3, 4]
    assert result.table["n_starts"].tolist() == [2, 2, 2]
    assert result.table["accuracy"].tolist() == [1.0, 1.0, 1.0]  # every frame's argmax is right


def test_training_episodes_start_at_track_first_frames(reversed_tracks):
    """EnvConfig.starts = "first_frame" (E-TRPO Algorithm 1): every reset, whole or masked, puts an
    episode at flat frame 3 (track 0's first recorded frame, position 300) or 4 (track 1's), both
    drawn; the default draws from all 7 frames."""
    assert reversed_tracks.first_frames().tolist() == first_frames(reversed_tracks).tolist() == [3, 4]
    env = ViewpointPlanningVecEnv(reversed_tracks, EnvConfig(starts="first_frame"), num_envs=64, seed=0)
    starts = [env.frame.clone()]
    for _ in range(20):
        env.step(torch.full((64,), 100.0))
        assert not set(env.frame.tolist()) <= {3, 4}  # the episodes moved away
        env.reset(mask=torch.arange(64) % 2 == 0)  # half of them restart
        starts.append(env.frame[0::2].clone())
        assert torch.equal(env.t[0::2], torch.zeros(32, dtype=torch.int64))
        env.reset()
        starts.append(env.frame.clone())
    seen = torch.cat(starts)
    assert set(seen.tolist()) == {3, 4}
    assert abs(float((seen == 3).float().mean()) - 0.5) < 0.1  # each track equally likely
    assert torch.allclose(env.belief, reversed_tracks.log_beliefs[env.frame].exp(), atol=1e-6)
    every = ViewpointPlanningVecEnv(reversed_tracks, EnvConfig(), num_envs=256, seed=0)
    assert set(every.frame.tolist()) == set(range(7))
    given = env.reset(start_frames=torch.zeros(64, dtype=torch.int64))  # explicit starts still win
    assert torch.equal(env.frame, torch.zeros(64, dtype=torch.int64)) and given.shape == (64, 3)


def test_the_default_start_rule_draws_as_before(three_class_tracks):
    """starts="every_frame" is the former reset: the same draws from the same generator."""
    env = ViewpointPlanningVecEnv(three_class_tracks, EnvConfig(), num_envs=50, seed=7)
    generator = torch.Generator().manual_seed(7)
    assert torch.equal(env.frame, torch.randint(three_class_tracks.n_frames, (50,), generator=generator))
    env.reset(mask=torch.arange(50) < 10)
    assert torch.equal(env.frame[:10], torch.randint(three_class_tracks.n_frames, (10,), generator=generator))


def test_the_start_rule_is_left_out_of_stored_configs_at_its_default():
    """Stored runs (their training_env) stay as they were; the setting's runs record the rule."""
    from aorbench.config import config_from_dict, config_to_dict

    assert "starts" not in config_to_dict(EnvConfig())
    stored = config_to_dict(EnvConfig(starts="first_frame", horizon=5))
    assert stored["starts"] == "first_frame"
    assert config_from_dict(EnvConfig, stored) == EnvConfig(starts="first_frame", horizon=5)
    assert config_from_dict(EnvConfig, config_to_dict(EnvConfig())) == EnvConfig()


def test_the_first_frame_train_setting_trains_and_evaluates_from_first_frames():
    from benchmarks.definitions import catalog, settings
    from benchmarks.definitions.profiles import PROFILES
    from benchmarks.definitions.studies import PROTOCOL_SETTINGS
    from benchmarks.running.grid import DatasetRef, resolve_run

    assert PROTOCOL_SETTINGS.index("first-frame-train") == PROTOCOL_SETTINGS.index("first-frame") + 1
    setting = settings.get_setting("first-frame-train")
    assert not settings.evaluation_only(setting)  # it trains, unlike first-frame
    ref = DatasetRef("synth", "0" * 64, {})
    for name in catalog.learning_method_names():
        entry = catalog.get_entry(name)
        spec = resolve_run(entry, f"{entry.default_variant}@first-frame-train", PROFILES["smoke"], "left", 0, ref, {})
        assert spec.training_env["env"]["starts"] == "first_frame", name
        assert spec.eval_config["starts"] == "first_frame" and spec.trained_as is None
        common = resolve_run(entry, entry.default_variant, PROFILES["smoke"], "left", 0, ref, {})
        assert "starts" not in common.training_env["env"] and common.eval_config["starts"] == "every_frame"
    # A baseline trains nothing: its run is the evaluation-only first-frame run.
    assert catalog.get_entry("random").canonical_variant("default@first-frame-train") == "default@first-frame"


def test_evaluation_under_an_encoder_feeds_the_encoded_state(three_class_tracks):
    seen = []

    class Recorder(RandomContinuous):
        def act(self, obs, env, generator):
            seen.append(obs.shape[1])
            return super().act(obs, env, generator)

    config = EvalConfig(horizon=2, state="belief+history", history_length=3, revisits="no_evidence")
    evaluate(Recorder(), three_class_tracks, config)
    assert seen == [3 + 6, 3 + 6]


# Every method trains under each encoder -----------------------------------------------------------------
@pytest.mark.parametrize("state", ["belief+position", "belief+history"])
@pytest.mark.parametrize("name", sorted(methods.METHOD_MODULES))
def test_every_method_trains_and_acts_under_each_encoder(small_synth, name, state):
    module = importlib.import_module(methods.METHOD_MODULES[name])
    config = replace_checked(module.Config(), module.PROFILE_BUDGETS["smoke"])
    training = module.training_env(config)
    env_config = dataclasses.replace(training.env, state=state, revisits="no_evidence")
    tracks = TrackSet.from_dataset(small_synth, "left", "train")
    env = ViewpointPlanningVecEnv(tracks, env_config, num_envs=training.num_envs, seed=0)
    assert env.observation_dim == tracks.n_classes + env_config.extra_observation_dim
    policy = module.train(env, config, 0, TrainingRecord(show_progress=False))
    test = TrackSet.from_dataset(small_synth, "left", "test")
    protocol = EvalConfig(horizon=3, max_starts=32, state=state, revisits="no_evidence")
    table = evaluate(policy, test, protocol).table
    assert table["n_starts"].tolist() == [32] * 4
