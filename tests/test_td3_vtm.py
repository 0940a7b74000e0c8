"""TD3-VTM (methods.td3_vtm): equations 10-14, Algorithm 1's update schedule, variants, learning."""

from __future__ import annotations

import copy
import dataclasses
import math

import pytest
import torch

from aorbench.config import replace_checked
from aorbench.env import Step, ViewpointPlanningVecEnv
from aorbench.errors import ConfigError
from aorbench.evaluate import EvalConfig, evaluate
from aorbench.nn import mlp
from aorbench.policy import Policy, load_policy, save_policy
from aorbench.record import TrainingRecord
from aorbench.replay import ReplaySample
from aorbench.tracks import TrackSet
from methods import td3_vtm
from methods.td3_vtm import TD3VTM, Config, corrected_td_target, td_error
from tests.conftest import train_and_score

TINY = {"hidden_sizes": (8,), "batch_size": 16, "learning_starts": 32, "log_every": 50}


def make_run(tracks: TrackSet, seed: int = 0, **overrides) -> TD3VTM:
    config = replace_checked(Config(), {**TINY, **overrides})
    setup = td3_vtm.training_env(config)
    env = ViewpointPlanningVecEnv(tracks, setup.env, num_envs=setup.num_envs, seed=seed)
    return TD3VTM(env, config, seed)


def filled(run: TD3VTM, transitions: int) -> TD3VTM:
    """Collect transitions without updates (they begin once ``learning_starts`` are stored)."""
    assert transitions < run.config.learning_starts
    while run.transitions < transitions:
        run.iteration()
    assert run.updates == 0
    return run


def grads(loss: torch.Tensor, params) -> list[torch.Tensor]:
    return list(torch.autograd.grad(loss, list(params)))


# Eq. 10 and 12 ---------------------------------------------------------------------------------------
def test_td_error_of_eq_10_by_hand():
    reward = torch.tensor([1.0, -1.0])
    next_qs = torch.tensor([[2.0, 0.5], [3.0, -0.5]])  # target critics 1 and 2
    terminal = torch.tensor([0.0, 1.0])
    y = corrected_td_target(reward, next_qs, terminal, gamma=0.5, rho=torch.ones(2))
    assert y.tolist() == [2.0, -1.0]  # 1 + 0.5 min(2, 3); terminal: no bootstrap
    qs = torch.tensor([[1.5, 0.0], [3.0, -3.0]])
    assert td_error(y, qs).tolist() == [0.5 + 1.0, 1.0 + 2.0]


def test_corrected_target_of_eq_12_scales_the_whole_target():
    y = corrected_td_target(
        torch.tensor([1.0]), torch.tensor([[2.0], [3.0]]), torch.tensor([0.0]), gamma=0.5, rho=torch.tensor([0.25])
    )
    assert y.tolist() == [0.5]  # 0.25 (1 + 0.5 * 2)
    assert td_error(y, torch.tensor([[1.5], [3.0]])).tolist() == [1.0 + 2.5]


# Bias correction reaches the TD target (eq. 12) and the actor gradient (eq. 13) -----------------
def weighted_sample(run: TD3VTM) -> ReplaySample:
    sample = run.replay.sample(run.config.batch_size, run.generator)
    rho = torch.linspace(0.2, 3.0, sample.weights.numel())  # distinct, far from 1
    return dataclasses.replace(sample, weights=rho)


def reference_critic_grads(run: TD3VTM, sample: ReplaySample) -> list[torch.Tensor]:
    """Eq. 14 with y^corr of eq. 12 written out afresh (no target smoothing in these tests)."""
    b, rho, gamma = sample.data, sample.weights, run.config.gamma
    with torch.no_grad():
        next_action = run.actor_target(b["next_obs"])
        next_q = torch.minimum(*(critic(b["next_obs"], next_action) for critic in run.critic_targets))
        y = rho * (b["reward"] + gamma * (1 - b["terminal"]) * next_q)
    loss = sum(((y - critic(b["obs"], b["action"])) ** 2).sum() / (2 * len(y)) for critic in run.critics)
    return grads(loss, run.critics.parameters())


def test_rho_reaches_the_td_target(three_class_tracks):
    run = filled(make_run(three_class_tracks, target_smoothing=False, actor_lr=0.0, policy_delay=1), 31)
    sample = weighted_sample(run)
    expected = reference_critic_grads(copy.deepcopy(run), sample)
    unweighted = reference_critic_grads(copy.deepcopy(run), dataclasses.replace(sample, weights=torch.ones(16)))
    run.update(sample)  # grads stay on the parameters after the step; the actor step adds none
    got = [param.grad for param in run.critics.parameters()]
    for g, e in zip(got, expected, strict=True):
        torch.testing.assert_close(g, e, rtol=1e-5, atol=1e-7)
    assert not all(torch.allclose(e, u) for e, u in zip(expected, unweighted, strict=True))


def test_rho_reaches_the_actor_gradient(three_class_tracks):
    # actor_lr = 0: the actor does not move, so its gradient can be recomputed after the update.
    run = filled(make_run(three_class_tracks, target_smoothing=False, actor_lr=0.0, policy_delay=1), 31)
    sample = weighted_sample(run)
    run.update(sample)
    obs, rho = sample.data["obs"], sample.weights

    def eq_13(weights):  # minus (1/N) sum_i rho_i Q(s_i, u(s_i); omega_1), critics as updated
        return grads(-(weights * run.critics[0](obs, run.actor(obs))).mean(), run.actor.parameters())

    expected, unweighted = eq_13(rho), eq_13(torch.ones_like(rho))
    for param, e in zip(run.actor.parameters(), expected, strict=True):
        torch.testing.assert_close(param.grad, e, rtol=1e-5, atol=1e-7)
    assert not all(torch.allclose(e, u) for e, u in zip(expected, unweighted, strict=True))


def test_prioritized_run_stores_the_corrected_td_error_as_priority(three_class_tracks):
    run = filled(make_run(three_class_tracks, target_smoothing=False), 31)
    sample = run.replay.sample(16, run.generator)
    unique = torch.unique(sample.indices)
    with torch.no_grad():
        _, delta = copy.deepcopy(run).critic_loss(sample.data, sample.weights)
    run.replay.update_priorities(sample.indices, run.update(sample))
    leaves = torch.from_numpy(run.replay.tree.leaves(sample.indices.numpy()))
    torch.testing.assert_close(leaves, (delta.double() + 0.01) ** 0.6)  # eq. 8 from eq. 12
    untouched = torch.ones(len(run.replay), dtype=torch.bool)
    untouched[unique] = False
    stored = torch.from_numpy(run.replay.tree.leaves()[: len(run.replay)])
    assert untouched.any() and torch.all(stored[untouched] == 1.0)  # still at p_max = 1


# Delayed and soft target updates (Algorithm 1 lines 15-19) ------------------------------------------
def flat(module: torch.nn.Module) -> torch.Tensor:
    return torch.cat([p.detach().flatten() for p in module.parameters()])


def test_delayed_policy_and_soft_target_updates(three_class_tracks):
    run = filled(make_run(three_class_tracks, policy_delay=2, tau=0.25, replay="uniform", bias_correction="none"), 31)
    actor0, actor_target0 = flat(run.actor), flat(run.actor_target)
    critic_target0 = flat(run.critic_targets)
    assert torch.equal(actor0, actor_target0) and torch.equal(flat(run.critics), critic_target0)  # line 2

    run.update(run.replay.sample(16, run.generator))  # update 1: critics only
    assert torch.equal(flat(run.actor), actor0)
    assert torch.equal(flat(run.actor_target), actor_target0)
    assert torch.equal(flat(run.critic_targets), critic_target0)
    assert not torch.equal(flat(run.critics), critic_target0)

    run.update(run.replay.sample(16, run.generator))  # update 2: actor, then targets
    actor2, critics2 = flat(run.actor), flat(run.critics)
    assert not torch.equal(actor2, actor0)
    torch.testing.assert_close(flat(run.actor_target), 0.25 * actor2 + 0.75 * actor_target0)
    torch.testing.assert_close(flat(run.critic_targets), 0.25 * critics2 + 0.75 * critic_target0)


# Variants ---------------------------------------------------------------------------------------------
def test_variants_resolve_to_valid_configs():
    names = set(td3_vtm.VARIANTS)
    assert {"ours", "woVTM", "woBC", "uniform", "ddpg"} <= names
    assert {f"{v}-K1e{e}" for v in ("ours", "woBC") for e in (4, 5, 6)} <= names
    configs = {name: replace_checked(Config(), overrides) for name, overrides in td3_vtm.VARIANTS.items()}
    assert configs["ours"] == Config()
    assert configs["woBC-K1e4"].buffer_capacity == 10_000 and configs["woBC-K1e4"].bias_correction == "none"
    ddpg = configs["ddpg"]
    assert (ddpg.n_critics, ddpg.target_smoothing, ddpg.policy_delay, ddpg.replay) == (1, False, 1, "uniform")
    assert td3_vtm.DEFAULT_VARIANT in names
    # The harness sizes runs by their updates: woVTM makes one per N transitions.
    budget = {name: td3_vtm.training_budget(config) for name, config in configs.items()}
    assert budget["ours"] == budget["ddpg"] == 20_000 - 1_000 + 1 + 20_000 / 30 + 20_000 / 600
    assert budget["woVTM"] == 20_000 / 128 + 20_000 / 30 + 20_000 / 600
    # Figure 8's capacity sweep: 100 transitions per update from 100 parallel episodes, so that at the
    # paper's 20k updates K = 1e6 fills half-way; the quick profile's 1,000 updates fill K <= 1e5 only.
    quick = td3_vtm.PROFILE_BUDGETS["quick"]
    for prefix in ("ours", "woBC", "maxnorm"):
        for name, capacity in (("K1e4", 10_000), ("K1e5", 100_000), ("K1e6", 1_000_000)):
            config = configs[f"{prefix}-{name}"]
            assert (config.num_envs, config.transitions_per_update, config.buffer_capacity) == (100, 100, capacity)
            assert config.total_transitions == 2_000_000 >= 2 * capacity
            assert replace_checked(config, quick).total_transitions == 100_000
    assert budget["ours-K1e6"] == 20_000 - 10 + 1 + 20_000 / 30 + 2_000_000 / 600
    # The max-normalised reading of eq. 11 (Schaul et al.'s weights with beta = 1).
    assert (configs["ours-maxnorm"].bias_correction, configs["ours-maxnorm"].per_beta) == ("per_beta", 1.0)
    assert configs["maxnorm-K1e6"].bias_correction == "per_beta"


def test_transitions_per_update_pays_one_update_per_that_many_stored_transitions(three_class_tracks):
    record = TrainingRecord()
    overrides = {**TINY, "num_envs": 4, "transitions_per_update": 4, "total_steps": 30, "log_every": 10}
    config = replace_checked(Config(), overrides)
    spec = td3_vtm.training_env(config)
    env = ViewpointPlanningVecEnv(three_class_tracks, spec.env, num_envs=spec.num_envs, seed=0)
    counted = []
    original = TD3VTM.update
    TD3VTM.update = lambda self, sample: (counted.append(1), original(self, sample))[1]
    try:
        td3_vtm.train(env, config, 0, record)
    finally:
        TD3VTM.update = original
    frame = record.frame()
    # 4 episodes store 4 transitions a move: 120 transitions, updates from the 32nd on, one per 4.
    assert frame["step"].tolist() == [40, 80, 120]
    assert len(counted) == frame["updates"].iloc[-1] == (120 - 32) // 4 + 1
    assert frame["buffer_fill"].tolist() == [n / 1_000_000 for n in (40, 80, 120)]


@pytest.mark.parametrize("variant", ["ours", "woVTM", "woBC", "uniform", "ddpg", "ours-K1e4"])
def test_every_variant_trains(three_class_tracks, variant):
    overrides = {**td3_vtm.VARIANTS[variant], **TINY, "total_steps": 120}
    config = replace_checked(Config(), overrides)
    run = make_run(three_class_tracks, **overrides)
    assert len(run.critics) == config.n_critics
    while run.transitions < config.total_steps:
        run.iteration()
    assert run.updates > 0
    assert torch.isfinite(flat(run.actor)).all() and torch.isfinite(flat(run.critics)).all()


def test_wovtm_uses_each_transition_in_exactly_one_update(three_class_tracks):
    run = make_run(three_class_tracks, replay="single_use", bias_correction="none", learning_starts=20)
    stored, used = [], []
    extend, update = run.replay.extend, run.update
    run.replay.extend = lambda rows: (stored.append(rows["action"].clone()), extend(rows))[1]
    run.update = lambda sample: (used.append(sample.data["action"].clone()), update(sample))[1]
    while run.transitions < 200:
        run.iteration()
    stored, used = torch.cat(stored).squeeze(-1), torch.cat(used).squeeze(-1)
    assert run.updates == len(used) // 16 == 200 // 16
    assert torch.equal(used, stored[: len(used)])  # every transition once, oldest first
    assert len(stored) - len(used) < 16


def test_bad_config_values_are_named():
    with pytest.raises(ConfigError, match="bias_correction"):
        replace_checked(Config(), {"replay": "uniform"})  # uniform replay with eq. 11 weights
    with pytest.raises(ConfigError, match="tau"):
        replace_checked(Config(), {"tau": 0.0})
    with pytest.raises(ConfigError, match="replay"):
        replace_checked(Config(), {"replay": "lifo"})


# Whole runs --------------------------------------------------------------------------------------------
def short_train(tracks: TrackSet, seed: int, **overrides) -> tuple[Policy, TrainingRecord]:
    config = replace_checked(Config(), {**TINY, **overrides})
    setup = td3_vtm.training_env(config)
    env = ViewpointPlanningVecEnv(tracks, setup.env, num_envs=setup.num_envs, seed=seed)
    record = TrainingRecord()
    return td3_vtm.train(env, config, seed, record), record


@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_one_seed_gives_identical_runs(three_class_tracks, precision):
    first, first_record = short_train(three_class_tracks, seed=3, total_steps=150, precision=precision)
    second, second_record = short_train(three_class_tracks, seed=3, total_steps=150, precision=precision)
    other, _ = short_train(three_class_tracks, seed=4, total_steps=150, precision=precision)
    assert first_record.rows == second_record.rows
    assert {"episode_reward", "critic_loss", "td_error", "rho", "priority_max"} <= set(first_record.rows[-1])
    for name, tensor in first.tensors().items():
        assert torch.equal(tensor, second.tensors()[name])
    assert not all(torch.equal(t, other.tensors()[n]) for n, t in first.tensors().items())


def test_bf16_updates_keep_fp32_weights_q_values_and_td_errors(three_class_tracks):
    fp32 = filled(make_run(three_class_tracks, hidden_sizes=(64, 64)), 24)
    bf16 = make_run(three_class_tracks, hidden_sizes=(64, 64), precision="bf16")
    bf16.critics.load_state_dict(fp32.critics.state_dict())
    bf16.critic_targets.load_state_dict(fp32.critic_targets.state_dict())
    bf16.actor_target.load_state_dict(fp32.actor_target.state_dict())
    batch = fp32.replay.sample(16, torch.Generator().manual_seed(0)).data
    rho = torch.ones(16)
    fp32.generator.manual_seed(5)
    _, delta = fp32.critic_loss(batch, rho)
    bf16.generator.manual_seed(5)
    loss_bf16, delta_bf16 = bf16.critic_loss(batch, rho)
    assert loss_bf16.dtype == delta_bf16.dtype == torch.float32
    assert torch.allclose(delta_bf16, delta, rtol=0.05, atol=0.02)  # bf16 keeps ~3 significant digits
    assert not torch.equal(delta_bf16, delta)  # the hidden layers did run in bf16
    loss_bf16.backward()
    assert all(param.grad.dtype == torch.float32 for param in bf16.critics.parameters())


def test_policy_round_trips_through_a_file(three_class_tracks, tmp_path):
    policy, _ = short_train(three_class_tracks, seed=0, total_steps=60)
    save_policy(policy, tmp_path / "policy.pt")
    loaded = load_policy(tmp_path / "policy.pt")
    obs = three_class_tracks.log_beliefs.exp()
    generator = torch.Generator().manual_seed(0)
    moves = loaded.act(obs, None, generator)
    assert moves.shape == (obs.shape[0],) and moves.abs().max() <= 512
    assert torch.equal(moves, policy.act(obs, None, generator))


class SignBandit:
    """A contextual bandit behind the environment interface TD3-VTM sees: one move per episode,
    reward -|a - a*(s)| / 512 with the best move a*(s) = +256 if s_0 > s_1, else -256."""

    observation_dim, action_kind, action_low, action_high, horizon = 4, "continuous", -512.0, 512.0, 1

    def __init__(self, num_envs: int, seed: int) -> None:
        self.num_envs = num_envs
        self.generator = torch.Generator().manual_seed(seed)
        self.obs = torch.zeros(num_envs, 4)

    def reset(self, mask=None):
        new = torch.softmax(2 * torch.randn(self.num_envs, 4, generator=self.generator), dim=-1)
        self.obs = new if mask is None else torch.where(mask[:, None], new, self.obs)
        return self.obs

    def best(self, obs):
        return torch.where(obs[:, 0] > obs[:, 1], 256.0, -256.0)

    def step(self, actions):
        everyone = torch.ones(self.num_envs, dtype=torch.bool)
        reward = -(actions - self.best(self.obs)).abs() / 512
        return Step(obs=self.obs, reward=reward, terminated=everyone, truncated=~everyone, active=everyone)


def test_td3_vtm_learns_a_state_dependent_move():
    """The learning check of the algorithm: on a task where the best move depends on the state,
    the trained actor lands near it (measured: 103 units off on average; 256 untrained)."""
    config = replace_checked(
        Config(),
        {
            **TINY,
            "hidden_sizes": (64, 64),
            "batch_size": 64,
            "buffer_capacity": 1000,
            "total_steps": 3000,
            "learning_starts": 200,
            "log_every": 1000,
        },
    )
    untrained = TD3VTM(SignBandit(1, seed=0), config, seed=0).policy()
    record = TrainingRecord()
    policy = td3_vtm.train(SignBandit(1, seed=0), config, 0, record)
    test = SignBandit(2000, seed=9)
    obs = test.reset()
    generator = torch.Generator().manual_seed(0)
    error = (policy.act(obs, test, generator) - test.best(obs)).abs().mean()
    assert (untrained.act(obs, test, generator) - test.best(obs)).abs().mean() > 240
    assert error < 140, error
    rewards = [row["episode_reward"] for row in record.rows]
    assert rewards[-1] > rewards[0] + 0.1, rewards


def test_short_synth_run_trains_and_evaluates(small_synth):
    """A small run on the reduced synth data set, end to end through the shared evaluator (the
    learning check against random is the next test)."""
    train_tracks = TrackSet.from_dataset(small_synth, "left", "train")
    test_tracks = TrackSet.from_dataset(small_synth, "left", "test")
    policy, record = short_train(
        train_tracks,
        seed=0,
        hidden_sizes=(64, 64),
        batch_size=64,
        total_steps=1500,
        learning_starts=500,
        buffer_capacity=10_000,
    )
    table = evaluate(policy, test_tracks, EvalConfig(horizon=12)).table
    assert table.k.tolist() == list(range(13)) and table.accuracy.between(0, 1).all()
    assert table.entropy.iloc[-1] < table.entropy.iloc[0]
    moves = policy.act(test_tracks.log_beliefs.exp(), None, torch.Generator())
    assert moves.std() > 1.0 and moves.abs().max() <= 512
    last = record.rows[-1]
    assert last["updates"] == 1500 - 500 + 1 and all(  # one update per transition from the 500th
        math.isfinite(last[name]) for name in ("critic_loss", "td_error", "rho")
    )


def test_a_ci_sized_run_beats_the_random_baseline_on_synth():
    """The paper's networks and hyper-parameters, 5,000 moves (20,000 by default) on the default synth
    data set, trained on the train split and scored at k = T on the test split against random.

    Both under ``boundary="wrap"`` (the original code's mechanics). Under the default nearest-pose
    rule no policy that sees only the belief can beat random on synth: it cannot know where on the
    track it is, and every constant move runs into the track's end (measured at k = 12: constant
    moves of 64-512 units score 0.50-0.63, random 0.68). With wrap a well-chosen constant move
    scores 0.74-0.79 and random 0.74, so beating random means TD3-VTM has learned a good move.
    Measured: 0.77-0.78 at 4,000-6,000 moves (seeds 0, 1, 3), random 0.73; the actor's moves
    settle on one large step (|mean| 340-450 units).
    """
    from data.registry import load_dataset

    dataset = load_dataset("synth")
    train_tracks = TrackSet.from_dataset(dataset, "left", "train")
    test_tracks = TrackSet.from_dataset(dataset, "left", "test")
    config = replace_checked(Config(), {"boundary": "wrap", "total_steps": 5000, "log_every": 1000})
    protocol = EvalConfig(boundary="wrap", max_starts=4000, seed=0)
    check = train_and_score(td3_vtm, config, train_tracks, test_tracks, protocol)
    assert check.learned > check.baseline + 0.01, (check.learned, check.baseline)
    rewards = [row["episode_reward"] for row in check.record.rows]
    assert rewards[-1] > rewards[0], rewards


# The image trunk ---------------------------------------------------------------------------------------
def test_the_default_mlp_trunk_builds_the_papers_networks():
    """trunk="mlp" (the default): the actor and critic are the MLPs of sec. 4.2.1, parameter for parameter."""
    assert Config().trunk == "mlp"
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(5)
        actor, critic = td3_vtm.make_actor(136, (512, 512)), td3_vtm.Critic(136, (512, 512), 1.0)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(5)
        original_actor, original_critic = mlp([136, 512, 512, 1], output=torch.nn.Tanh()), mlp([137, 512, 512, 1])
    assert critic.encoder is None and str(actor) == str(original_actor)
    assert list(critic.state_dict()) == [f"net.{i}.{p}" for i in (0, 2, 4) for p in ("weight", "bias")]
    for name, tensor in original_actor.state_dict().items():
        assert torch.equal(actor.state_dict()[name], tensor)
    for name, tensor in original_critic.state_dict().items():
        assert torch.equal(critic.net.state_dict()[name], tensor)


def test_ddpg_with_the_thesis_cnn_trains_on_uint8_frames(tiny_image_env, tmp_path):
    env = tiny_image_env("continuous")
    config = Config(**td3_vtm.VARIANTS["ddpg"], trunk="ddpg", hidden_sizes=(16,), batch_size=8, learning_starts=16,
                    buffer_capacity=64, horizon=8, threshold=None, exploration_noise=0.3, total_steps=48,
                    log_every=24)  # fmt: skip
    run = TD3VTM(env, config, 0)
    assert run.replay.storage.tensors["obs"].dtype == torch.uint8  # frames, not float32
    assert run.replay.storage.tensors["next_obs"].dtype == torch.uint8
    conv = [m for m in run.actor if isinstance(m, torch.nn.Conv2d)]
    assert [(c.out_channels, c.kernel_size[0], c.stride[0]) for c in conv] == [(32, 7, 3), (64, 3, 2), (64, 3, 1)]
    assert run.critics[0].encoder is not None and run.critics[0].net[0].in_features == 512 + 2
    initial = copy.deepcopy(run.critics[0].encoder.state_dict())
    while run.transitions < config.total_transitions:
        run.iteration()
    assert run.updates > 0
    assert not torch.equal(run.critics[0].encoder.state_dict()["1.weight"], initial["1.weight"])
    sample = run.replay.sample(4, torch.Generator().manual_seed(0))
    assert sample.data["obs"].dtype == torch.float32 and float(sample.data["obs"].max()) == 1.0
    policy = run.policy()
    save_policy(policy, tmp_path / "actor.pt")
    loaded = load_policy(tmp_path / "actor.pt")
    obs = env.reset()
    assert loaded.trunk == "ddpg" and torch.equal(loaded.act(obs, env, None), policy.act(obs, env, None))
    assert policy.act(obs, env, None).shape == (2, 2)


def test_a_cnn_trunk_needs_image_observations(three_class_tracks):
    with pytest.raises(ValueError, match="needs an env that declares \\(C, H, W\\) observations"):
        make_run(three_class_tracks, trunk="ddpg")
    with pytest.raises(ValueError, match="trunk must be"):
        Config(trunk="vit")
