"""DQL (Malmir et al. 2015): TD targets, schedules, exploration, the training loop, the policy."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

from aorbench.config import replace_checked
from aorbench.env import ViewpointPlanningVecEnv
from aorbench.errors import ConfigError
from aorbench.evaluate import EvalConfig, evaluate
from aorbench.nn import mlp
from aorbench.policy import load_policy, save_policy
from aorbench.record import TrainingRecord
from aorbench.replay import Frames
from aorbench.tracks import TrackSet
from baselines import RandomDiscrete
from methods import dql


def test_td_targets_on_a_hand_made_batch():
    reward = torch.tensor([1.0, -10.0, 0.5, 3.0])
    next_q = torch.tensor([[0.0, 2.0, 1.0], [3.0, -1.0, 0.0], [5.0, 5.0, 5.0], [-4.0, -2.0, -3.0]])
    terminal = torch.tensor([0.0, 0.0, 1.0, 0.0])
    target = dql.td_targets(reward, next_q, terminal, gamma=0.9)
    # y = r + 0.9 max_a' Q(s', a'), and r alone where s' ends the return
    torch.testing.assert_close(target, torch.tensor([1.0 + 1.8, -10.0 + 2.7, 0.5, 3.0 - 1.8]))


def test_losses_by_hand():
    q, y = torch.tensor([1.0, 2.0, 4.0]), torch.tensor([1.0, 0.0, 0.0])  # errors 0, 2, 4
    assert math.isclose(float(dql.td_loss(q, y, "rmse")), math.sqrt(20 / 3), rel_tol=1e-6)  # the original's
    assert math.isclose(float(dql.td_loss(q, y, "mse")), 20 / 3, rel_tol=1e-6)
    assert math.isclose(float(dql.td_loss(q, y, "huber")), (0 + 1.5 + 3.5) / 3, rel_tol=1e-6)


def test_schedules_of_the_original():
    config = dql.Config()
    assert config.epsilon_anneal_iterations == 20_000 and config.lr_step_iterations == 5_000
    assert [config.epsilon(i) for i in (0, 10_000, 20_000, 30_000)] == pytest.approx([1.0, 0.55, 0.1, 0.1])
    # 1 to 0.1 over 20,000 iterations: 1 - 0.9 x 18,000 / 20,000 = 0.19 at 18,000 (not yet 0.1).
    assert config.epsilon(18_000) == pytest.approx(0.19) and config.epsilon(1) == pytest.approx(1 - 0.9 / 20_000)
    assert [config.learning_rate(i) for i in (1, 4_999, 5_000, 10_000, 19_999)] == pytest.approx(
        [0.01, 0.01, 0.001, 1e-4, 1e-4]  # x0.1 every 5,000, floored at 1e-4
    )
    short = dql.Config(iterations=400)  # a shorter budget keeps the shapes
    assert short.epsilon(400) == pytest.approx(0.1) and short.learning_rate(100) == pytest.approx(0.001)


def test_epsilon_greedy():
    q = torch.tensor([[0.0, 3.0, 1.0]]).repeat(2000, 1)
    generator = torch.Generator().manual_seed(0)
    assert torch.equal(dql.epsilon_greedy(q, 0.0, generator), torch.ones(2000, dtype=torch.int64))
    explored = dql.epsilon_greedy(q, 0.3, generator)
    # greedy with probability 0.7 + 0.3 / 3, each other action 0.3 / 3
    assert abs(float((explored == 1).float().mean()) - 0.8) < 0.03
    assert set(dql.epsilon_greedy(q, 1.0, generator).tolist()) == {0, 1, 2}


def test_training_env_is_the_originals():
    setup = dql.training_env(dql.Config())
    assert setup.num_envs == 128 and setup.env.horizon == 5 and setup.env.actions == "discrete"
    assert setup.env.reward == "margin" and setup.env.margin_scale == 10.0
    assert dql.training_env(replace_checked(dql.Config(), dql.VARIANTS["entropy-reward"])).env.reward == "entropy"


def test_the_adam_variant_changes_only_the_optimiser():
    """The diagnostic variant (the original's SGD learns no state-dependent Q at the paper's budget)
    keeps every other setting of the original, its step-size schedule included."""
    original, adam = dql.Config(), replace_checked(dql.Config(), dql.VARIANTS["adam"])
    changed = {
        field.name
        for field in dataclasses.fields(dql.Config)
        if getattr(adam, field.name) != getattr(original, field.name)
    }
    assert changed == {"optimizer_kind", "lr"} and (adam.optimizer_kind, adam.lr) == ("adam", 1e-3)


def short_train(tracks: TrackSet, seed: int = 0, **overrides) -> tuple[dql.EpsilonGreedyPolicy, TrainingRecord]:
    tiny = {"hidden_sizes": (32, 32), "num_envs": 16, "batch_size": 16, "iterations": 40, "learning_starts": 32}
    config = replace_checked(dql.Config(), {**tiny, "log_every": 20, "target_update_every": 10, **overrides})
    setup = dql.training_env(config)
    env = ViewpointPlanningVecEnv(tracks, setup.env, num_envs=setup.num_envs, seed=seed)
    record = TrainingRecord()
    return dql.train(env, config, seed, record), record


def test_one_seed_gives_identical_runs(three_class_tracks):
    first, first_record = short_train(three_class_tracks, seed=3)
    second, second_record = short_train(three_class_tracks, seed=3)
    other, _ = short_train(three_class_tracks, seed=4)
    assert first_record.rows == second_record.rows
    assert [row["step"] for row in first_record.rows] == [20, 40]
    assert {"epsilon", "lr", "episode_return", "loss"} <= set(first_record.rows[-1])
    for name, tensor in first.tensors().items():
        assert torch.equal(tensor, second.tensors()[name])
    assert not all(torch.equal(t, other.tensors()[n]) for n, t in first.tensors().items())


def test_no_update_before_learning_starts(three_class_tracks):
    untrained, record = short_train(three_class_tracks, learning_starts=10_000, buffer_capacity=10_000)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        initial = dql.make_q_network(3, (32, 32), 10)
    for name, tensor in initial.state_dict().items():
        assert torch.equal(tensor, untrained.q.state_dict()[name])
    assert "loss" not in record.rows[-1]


def test_policy_is_epsilon_greedy_on_q_and_round_trips_through_a_file(three_class_tracks, tmp_path):
    policy, _ = short_train(three_class_tracks, test_epsilon=0.0)
    obs = three_class_tracks.log_beliefs.exp()
    generator = torch.Generator().manual_seed(0)
    actions = policy.act(obs, None, generator)
    assert torch.equal(actions, policy.q(obs).argmax(dim=1))
    save_policy(policy, tmp_path / "policy.pt")
    loaded = load_policy(tmp_path / "policy.pt")
    assert loaded.epsilon == 0.0 and torch.equal(loaded.act(obs, None, generator), actions)
    assert dql.Config().test_epsilon == 0.1  # the original explores at test time too


def test_bad_config_values_are_named():
    with pytest.raises(ConfigError, match="gamma"):
        replace_checked(dql.Config(), {"gamma": 1.0})
    with pytest.raises(ConfigError, match="lr_floor"):
        replace_checked(dql.Config(), {"lr_floor": 0.1})
    with pytest.raises(ConfigError, match="buffer_capacity"):
        replace_checked(dql.Config(), {"buffer_capacity": 64})


def test_variants_and_budgets_resolve_to_valid_configs():
    for overrides in [*dql.VARIANTS.values(), *dql.PROFILE_BUDGETS.values()]:
        replace_checked(dql.Config(), overrides)
    assert dql.DEFAULT_VARIANT == "original"


def test_short_training_on_synth_beats_the_random_baseline(small_synth):
    """A real learning check at CI size (~25 s): 1,500 iterations of 64 episodes and minibatches of
    64 (the original: 20,000 of 128). At this budget the original's step-size schedule ends before
    the Q values have their scale, so the check keeps lr = 0.01 and ends the return at the fifth
    move; evaluated over its 5 moves with epsilon = 0.1 as in the original, against the random
    discrete baseline and the network before training."""
    train_tracks = TrackSet.from_dataset(small_synth, "left", "train")
    test_tracks = TrackSet.from_dataset(small_synth, "left", "test")
    ci = {"hidden_sizes": (512, 512), "num_envs": 64, "batch_size": 64, "learning_starts": 1280}
    policy, _ = short_train(
        train_tracks, **ci, iterations=1500, lr_step_fraction=1.0, bootstrap_at_horizon=False,
        target_update_every=200, log_every=500,
    )
    untrained, _ = short_train(train_tracks, **ci, iterations=1)
    protocol = EvalConfig(horizon=5)
    learned = evaluate(policy, test_tracks, protocol).table.accuracy.iloc[-1]
    before = evaluate(untrained, test_tracks, protocol).table.accuracy.iloc[-1]
    random = evaluate(RandomDiscrete(), test_tracks, protocol).table.accuracy.iloc[-1]
    assert learned > max(random, before) + 0.02, (learned, random, before)


# The image trunk ---------------------------------------------------------------------------------------
def test_the_default_mlp_trunk_builds_the_original_network():
    """trunk="mlp" (the default) is the 136-512-512-10 MLP, parameter for parameter as before."""
    assert dql.Config().trunk == "mlp"
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(7)
        default = dql.make_q_network(136, (512, 512), 10)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(7)
        original = mlp([136, 512, 512, 10])
    assert str(default) == str(original)
    assert list(default.state_dict()) == ["0.weight", "0.bias", "2.weight", "2.bias", "4.weight", "4.bias"]
    for name, tensor in original.state_dict().items():
        assert torch.equal(default.state_dict()[name], tensor)


def test_a_cnn_trunk_trains_on_frames_and_round_trips(tiny_image_env, tmp_path):
    env = tiny_image_env("discrete")
    config = dql.Config(trunk="nature", hidden_sizes=(16,), num_envs=2, batch_size=8, iterations=24,
                        learning_starts=16, buffer_capacity=64, horizon=8, log_every=12)  # fmt: skip
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        initial = dql.make_q_network(env.observation_dim, (16,), 3, "nature", env.observation_shape)
    policy = dql.train(env, config, 0, record := TrainingRecord())
    assert isinstance(policy.q[1], torch.nn.Conv2d) and policy.q[1].kernel_size == (8, 8)
    assert not torch.equal(policy.q[1].weight, initial[1].weight)  # the CNN learns
    assert math.isfinite(record.rows[-1]["loss"])
    obs = env.reset()
    save_policy(policy, tmp_path / "q.pt")
    loaded = load_policy(tmp_path / "q.pt")
    assert loaded.trunk == "nature" and loaded.obs_shape == (3, 36, 36)
    generator = torch.Generator().manual_seed(0)
    assert torch.equal(loaded.q(obs), policy.q(obs)) and policy.act(obs, env, generator).shape == (2,)


def test_image_replay_keeps_uint8_frames(tiny_image_env, three_class_tracks):
    field = dql.observation_field(tiny_image_env("discrete"))
    assert isinstance(field, Frames) and field.shape == (3 * 36 * 36,)
    setup = dql.training_env(dql.Config())
    beliefs = ViewpointPlanningVecEnv(three_class_tracks, setup.env, num_envs=2, seed=0)
    assert dql.observation_field(beliefs) == ((beliefs.observation_dim,), torch.float32)  # vectors stay float32


def test_a_cnn_trunk_needs_image_observations(three_class_tracks):
    with pytest.raises(ValueError, match="needs an env that declares \\(C, H, W\\) observations"):
        short_train(three_class_tracks, trunk="nature")
    with pytest.raises(ValueError, match="trunk must be"):
        dql.Config(trunk="resnet")
