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
        train_tracks,
        **ci,
        iterations=1500,
        lr_step_fraction=1.0,
        bootstrap_at_horizon=False,
        target_update_every=200,
        log_every=500,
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


# The variants: the original code, the hybrid, DQN -------------------------------------------------------
def variant(name: str, **overrides) -> dql.Config:
    return replace_checked(dql.Config(), {**dql.VARIANTS[name], **overrides})


def test_the_original_variant_is_the_authors_code():
    """DQL.py at 97ee9a7: online update, the annealed blend, its SGD, its initialisation, soft choice."""
    original = variant("original")
    assert dql.DEFAULT_VARIANT == "original"
    assert (original.update, original.td_blend, original.optimizer_kind) == ("online", "annealed", "original")
    assert (original.init, original.selection, original.schedules, original.loss) == (
        "original",
        "soft",
        "original",
        "rmse",
    )
    assert (original.gamma, original.horizon, original.num_envs, original.reward) == (0.9, 5, 128, "margin")
    assert (original.lr, original.momentum, original.momentum_dampening, original.weight_decay) == (
        0.01,
        0.9,
        0.9,
        5e-4,
    )
    assert original.test_epsilon == 0.1 and original.bootstrap_at_horizon


def test_the_hybrid_is_the_former_default_and_dqn_is_mnihs():
    hybrid, dqn = variant("hybrid"), variant("dqn")
    assert hybrid == dql.Config()  # the field defaults are the hybrid's
    assert (hybrid.update, hybrid.td_blend, hybrid.optimizer_kind, hybrid.init, hybrid.selection) == (
        "replay",
        "none",
        "sgd",
        "torch",
        "argmax",
    )
    assert (dqn.update, dqn.td_blend, dqn.optimizer_kind, dqn.loss, dqn.lr, dqn.lr_decay) == (
        "replay",
        "none",
        "adam",
        "huber",
        1e-4,
        1.0,
    )
    assert dqn.epsilon_anneal_iterations == 400 and dqn.epsilon(400) == pytest.approx(0.1)  # 2% of 20,000
    assert [dqn.learning_rate(i) for i in (1, 5_000, 19_999)] == [1e-4] * 3


def test_new_fields_at_their_defaults_leave_stored_configs_unchanged():
    """Runs stored before the variants existed (the hybrid, adam, entropy-reward) keep their config.json."""
    from aorbench.config import config_to_dict

    hybrid = config_to_dict(variant("hybrid"))
    assert not {"update", "td_blend", "blend_anneal_fraction", "init", "selection", "schedules"} & set(hybrid)
    original = config_to_dict(variant("original"))
    assert original["update"] == "online" and original["selection"] == "soft"
    assert dataclasses.replace(dql.Config(), **{k: v for k, v in original.items() if k in dql.ORIGINAL}) == variant(
        "original"
    )


def test_the_originals_schedules_follow_its_counter():
    """DQL.py:118, 244, 250-253: c = 1 before the first move and c += 1 before each move, so our
    iteration i (1, 2, ...) runs at c = i + 1; epsilon = max(0.1, 1 - c / 20000); lr x0.1 when
    c % 5000 == 4999 (before that move's step); alpha = max(0, 1 - c / 20000) at the episode's start."""
    original = variant("original")
    assert original.epsilon(1) == pytest.approx(1 - 2 / 20_000)
    assert original.epsilon(17_998) == pytest.approx(0.1 + 1 / 20_000) and original.epsilon(17_999) == pytest.approx(
        0.1
    )
    assert [original.learning_rate(i) for i in (1, 4_997, 4_998, 9_997, 9_998, 19_999)] == pytest.approx(
        [0.01, 0.01, 0.001, 0.001, 1e-4, 1e-4]
    )
    # The first episode starts at c = 1, the second (5 moves later) at c = 6.
    torch.testing.assert_close(
        original.blend(torch.tensor([1, 6, 20_000, 25_000])), torch.tensor([1 - 1 / 20_000, 1 - 6 / 20_000, 0.0, 0.0])
    )
    assert torch.equal(variant("hybrid").blend(torch.tensor([1, 19_000])), torch.ones(2))


def test_the_originals_sgd_by_hand():
    """DQL.py:151-152, both from the old values: theta1 = theta0 - m0 - 5e-4 theta0, m1 = 0.9 m0 + 0.1 lr g0."""
    theta = torch.nn.Parameter(torch.tensor([1.0]))
    sgd = dql.OriginalSGD([theta], momentum=0.9, dampening=0.9, weight_decay=5e-4)
    expected = [0.9995, 0.9995 - 0.002 - 5e-4 * 0.9995]  # m0 = 0: the first step only decays
    expected.append(expected[1] - 0.0008 - 5e-4 * expected[1])  # m2 = 0.9 x 0.002 + 0.1 x 0.01 x (-1)
    for grad, want in zip((2.0, -1.0, 0.0), expected, strict=True):
        theta.grad = torch.tensor([grad])
        sgd.step(lr=0.01)
        assert float(theta.detach()) == pytest.approx(want, abs=1e-7)


def test_the_originals_initialisation():
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        net = dql.make_q_network(136, (512, 512), 10)
        dql.original_init(net)
    for layer in (net[0], net[2], net[4]):
        assert torch.equal(layer.bias, torch.ones_like(layer.bias))
    assert abs(float(net[0].weight.std()) - 0.01) < 5e-4 and abs(float(net[0].weight.mean())) < 2e-4


def test_soft_selection_is_proportional_to_q_minus_the_blocks_minimum():
    """ActionSelection.py:36-42: P(a) = (Q(s, a) - min Q) / sum, the minimum over the whole block."""
    q = torch.tensor([[1.0, 2.0, 4.0], [3.0, 3.0, 3.0]]).repeat(64, 1)  # one block of 128 rows, min 1
    generator = torch.Generator().manual_seed(0)
    draws = torch.stack([dql.soft_select(q, generator) for _ in range(200)])
    first, second = draws[:, 0::2].flatten(), draws[:, 1::2].flatten()
    # row 1: (0, 1, 3) / 4; row 2: (2, 2, 2) / 6
    for rows, want in ((first, [0.0, 0.25, 0.75]), (second, [1 / 3, 1 / 3, 1 / 3])):
        share = torch.bincount(rows, minlength=3).float() / rows.numel()
        torch.testing.assert_close(share, torch.tensor(want), atol=0.01, rtol=0)
    flat = torch.full((2, 3), 5.0)  # every move at the minimum: uniform, not NaN
    assert set(torch.cat([dql.soft_select(flat, generator) for _ in range(50)]).tolist()) == {0, 1, 2}


class FixedEnv:
    """Two episodes of 2 moves whose states, rewards and next states do not depend on the move (one
    move, so the soft choice is always it): the update can be followed by hand."""

    action_kind, n_actions, num_envs, observation_dim, horizon = "discrete", 1, 2, 2, 2
    states = (
        torch.tensor([[1.0, 0.0], [0.0, 1.0]]),
        torch.tensor([[0.5, 0.5], [1.0, 1.0]]),
        torch.tensor([[0.0, 2.0], [2.0, 0.0]]),
    )
    rewards = (torch.tensor([1.0, -10.0]), torch.tensor([3.0, 0.5]))

    def __init__(self) -> None:
        self.t = 0

    def reset(self, mask=None):
        if mask is None or bool(mask.all()):  # both episodes end together
            self.t = 0
        return self.states[self.t]

    def step(self, actions):
        from aorbench.env import Step

        assert torch.equal(actions, torch.zeros(2, dtype=torch.int64))
        reward, self.t = self.rewards[self.t], self.t + 1
        done = torch.full((2,), self.t == 2)
        return Step(
            self.states[self.t], reward, torch.zeros(2, dtype=torch.bool), done, torch.ones(2, dtype=torch.bool)
        )


def test_four_steps_of_the_originals_update_worked_by_hand():
    """DQL.py:280-296 and 148-152 on a 2-1-1 ReLU network, followed in numpy: Q(s') from the same
    network before the step, y = alpha (r + 0.9 Q(s')) + (1 - alpha) Q(s), the RMSE's gradient,
    then theta <- theta (1 - 5e-4) - m_old, m <- 0.9 m + 0.1 lr g."""
    import numpy as np

    config = variant("original", hidden_sizes=(1,), num_envs=2, batch_size=2, iterations=4, log_every=4,
                     lr_step_fraction=1.0, epsilon_start=0.0, epsilon_end=0.0)  # fmt: skip
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(5)
        net = dql.make_q_network(2, (1,), 1)
        dql.original_init(net)
    w1, b1, w2, b2 = (t.detach().double().numpy().copy() for t in net.state_dict().values())
    assert np.all(b1 == 1.0) and np.all(b2 == 1.0)
    momenta = [np.zeros_like(p) for p in (w1, b1, w2, b2)]
    env_states, rewards = [s.double().numpy() for s in FixedEnv.states], [r.double().numpy() for r in FixedEnv.rewards]
    t, started = 0, 1
    for iteration in (1, 2, 3, 4):
        s, s_next, r = env_states[t], env_states[t + 1], rewards[t]
        hidden = s @ w1.T + b1
        active = (hidden > 0).astype(float)
        q = (np.maximum(hidden, 0) @ w2.T + b2)[:, 0]
        q_next = (np.maximum(s_next @ w1.T + b1, 0) @ w2.T + b2)[:, 0]
        alpha = max(0.0, 1 - started / 4)  # blend over the 4 iterations: 3/4 in episode 1, 1/4 in episode 2
        y = alpha * (r + 0.9 * q_next) + (1 - alpha) * q
        rmse = np.sqrt(np.mean((q - y) ** 2))
        dq = (q - y) / (2 * rmse)  # d sqrt(mean e^2) / d q_i
        g_w2 = (dq[:, None] * np.maximum(hidden, 0)).sum(0, keepdims=True)
        g_b2 = np.array([dq.sum()])
        dh = dq[:, None] * w2 * active
        g_w1, g_b1 = dh.T @ s, dh.sum(0)
        lr = 0.01 if iteration < 2 else 0.001  # S = 4 iterations: x0.1 once c % 4 == 3, c = iteration + 1
        params = [w1, b1, w2, b2]
        for index, grad in enumerate((g_w1, g_b1, g_w2, g_b2)):
            params[index] = params[index] * (1 - 5e-4) - momenta[index]
            momenta[index] = 0.9 * momenta[index] + 0.1 * lr * grad
        w1, b1, w2, b2 = params
        t = (t + 1) % 2
        if t == 0:
            started = iteration + 1
    policy = dql.train(FixedEnv(), config, 5, TrainingRecord())
    for got, want in zip(policy.q.state_dict().values(), (w1, b1, w2, b2), strict=True):
        np.testing.assert_allclose(got.double().numpy(), want, rtol=1e-5, atol=1e-7)
    assert not np.allclose(w2, 0.0)


def test_under_the_rmse_a_uniform_blend_does_not_change_the_step():
    """sqrt(mean (alpha e)^2) has the gradient of sqrt(mean e^2) for any alpha > 0: the original's
    annealed blend leaves its steps as they are while alpha > 0 (see INTERPRETATIONS). At alpha = 0
    (the code's c >= 20,000) every error is 0: the gradient is taken as 0, not sqrt's 0 / 0."""
    q = torch.tensor([1.0, -2.0, 0.5], requires_grad=True)
    td = torch.tensor([3.0, 0.0, 0.0])
    grads = []
    for alpha in (1.0, 0.3, 0.01):
        target = alpha * td + (1 - alpha) * q.detach()
        (grad,) = torch.autograd.grad(dql.td_loss(q, target, "rmse"), q)
        grads.append(grad)
    torch.testing.assert_close(grads[1], grads[0])
    torch.testing.assert_close(grads[2], grads[0])
    (at_zero,) = torch.autograd.grad(dql.td_loss(q, q.detach(), "rmse"), q)
    assert torch.equal(at_zero, torch.zeros(3))


@pytest.mark.parametrize("name", ["original", "hybrid", "dqn"])
def test_each_variant_trains_and_its_policy_round_trips(three_class_tracks, tmp_path, name):
    policy, record = short_train(three_class_tracks, **dql.VARIANTS[name])
    assert math.isfinite(record.rows[-1]["loss"])
    assert policy.selection == ("soft" if name == "original" else "argmax")
    save_policy(policy, tmp_path / "q.pt")
    loaded = load_policy(tmp_path / "q.pt")
    assert loaded.selection == policy.selection
    assert ("selection" in loaded.config_dict()) == (name == "original")  # argmax policies store as before
    obs = three_class_tracks.log_beliefs.exp()
    assert torch.equal(loaded.q(obs), policy.q(obs))


def test_q_diagnostics_by_hand():
    net = torch.nn.Linear(2, 3)
    with torch.no_grad():
        net.weight.copy_(torch.tensor([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]))
        net.bias.zero_()
    obs = torch.tensor([[2.0, 1.0], [0.0, 3.0], [1.0, 1.0]])  # Q rows (2,1,0), (0,3,0), (1,1,0)
    got = dql.q_diagnostics(net, obs)
    assert got["q_spread"] == pytest.approx(2.0) and got["greedy_moves"] == 2  # greedy Q 2, 3, 1; moves 0, 1, 0
    assert got["q_std"] == pytest.approx(1.0) and got["action_gap"] == pytest.approx((1 + 3 + 0) / 3)
