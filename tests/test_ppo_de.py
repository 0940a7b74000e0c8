"""PPO-DE: each equation against a hand-computed case, the variants, determinism, and learning."""

from __future__ import annotations

import importlib
import math

import pytest
import torch

from aorbench.config import replace_checked
from aorbench.env import ViewpointPlanningVecEnv
from aorbench.errors import ConfigError
from aorbench.evaluate import EvalConfig, evaluate
from aorbench.policy import load_policy, save_policy
from aorbench.record import TrainingRecord
from aorbench.tracks import TrackSet
from benchmarks.definitions import catalog
from methods import ppo_de
from methods.ppo_de import (
    PPODE,
    Config,
    adaptive_coefficient,
    clipped_surrogate,
    gaussian_entropy,
    gaussian_log_prob,
    linear_decay_std,
    policy_loss,
    stage_bounds,
)
from tests.conftest import train_and_score

#: A run small enough for unit tests: 16 trajectories, 64 hidden units.
TINY = {"num_trajectories": 16, "hidden_size": 64, "minibatch_size": 32}


def make_run(tracks: TrackSet, seed: int = 0, **overrides) -> PPODE:
    config = Config(**{**TINY, **overrides})
    spec = ppo_de.training_env(config)
    env = ViewpointPlanningVecEnv(tracks, spec.env, spec.num_envs, seed=seed)
    return PPODE(env, config, seed)


# Gaussian policy, eq. 5 and the entropy under eq. 6 -------------------------------------------------
def test_log_prob_and_entropy_are_the_gaussian_ones():
    action, mean, std = torch.tensor([3.0, -1.0]), torch.tensor([1.0, 0.0]), torch.tensor([2.0, 0.5])
    normal = torch.distributions.Normal(mean, std)
    assert torch.allclose(gaussian_log_prob(action, mean, std), normal.log_prob(action))
    # 1/2 log(2 pi e sigma^2): sigma = 2 gives 1/2 log(8 pi e) = 2.1121 nats.
    assert gaussian_entropy(torch.tensor([2.0])).item() == pytest.approx(0.5 * math.log(8 * math.pi * math.e))
    assert torch.allclose(gaussian_entropy(std), normal.entropy())


# Clipped surrogate, eq. 3 and 10 -------------------------------------------------------------------
def test_clipped_objective_has_zero_gradient_where_the_ratio_is_clipped():
    # eps = 0.2. With A > 0 the objective is clipped above 1.2; with A < 0, below 0.8. Elsewhere
    # (inside the range, or on the pessimistic side) the gradient is A.
    ratio = torch.tensor([0.5, 1.0, 1.5, 0.5, 1.0, 1.5], requires_grad=True)
    advantages = torch.tensor([2.0, 2.0, 2.0, -3.0, -3.0, -3.0])
    clipped_surrogate(ratio, advantages, 0.2).sum().backward()
    assert ratio.grad.tolist() == [2.0, 2.0, 0.0, 0.0, -3.0, -3.0]


def test_clipped_objective_values():
    ratio = torch.tensor([1.5, 0.5, 1.1])
    advantages = torch.tensor([2.0, -3.0, 1.0])
    # min(1.5 * 2, 1.2 * 2) = 2.4; min(0.5 * -3, 0.8 * -3) = -2.4; inside: 1.1.
    assert torch.allclose(clipped_surrogate(ratio, advantages, 0.2), torch.tensor([2.4, -2.4, 1.1]))


def test_entropy_term_sign_and_size():
    # With A = 0 the loss is -c mean(H); dH/dsigma = 1/sigma, so dloss/dsigma = -c / (M sigma).
    std = torch.tensor([2.0, 4.0], requires_grad=True)
    ratio, zeros = torch.ones(2), torch.zeros(2)
    loss = policy_loss(ratio, zeros, gaussian_entropy(std), c=0.3, clip_eps=0.2)
    loss.backward()
    assert loss.item() == pytest.approx(-0.3 * gaussian_entropy(std).mean().item())
    assert std.grad.tolist() == pytest.approx([-0.3 / (2 * 2.0), -0.3 / (2 * 4.0)])
    # Descending the loss raises sigma for c > 0 and lowers it for c < 0.
    for c, direction in ((0.3, 1.0), (-0.3, -1.0)):
        std = torch.tensor([2.0], requires_grad=True)
        policy_loss(torch.ones(1), torch.zeros(1), gaussian_entropy(std), c, 0.2).backward()
        assert -std.grad.item() * direction > 0


# Adaptive entropy coefficient, eq. 7-8 --------------------------------------------------------------
@pytest.mark.parametrize(
    ("t", "sigma_bar", "low", "high", "c"),
    [
        (0.0, 0.7, 106, 120, 0.3),  # the initial network's sigma: raise it
        (0.0, 110.0, 106, 120, 0.0),
        (0.0, 121.0, 106, 120, -0.3),
        (5.99, 100.0, 106, 120, 0.3),  # the first stage lasts T_M + T_W = 6
        (6.0, 100.0, 92, 106, 0.0),
        (8.99, 91.0, 92, 106, 0.3),
        (9.0, 91.0, 78, 92, 0.0),
        (12.0, 80.0, 64, 78, -0.3),
        (24.0, 106.0, 8, 22, -0.3),
        (27.0, 5.0, -6, 8, 0.0),  # sigma_L < 0 from t = 27: c_div can no longer trigger
        (27.0, 9.0, -6, 8, -0.3),
        (30.0, 0.01, -20, -6, -0.3),  # sigma_H < 0 from t = 30: sigma is always pushed down
        (42.0, 0.01, -76, -62, -0.3),  # the end of L = 4200 iterations
        (6.0, 92.0, 92, 106, 0.0),  # on a bound: neither strictly below nor above
        (6.0, 106.0, 92, 106, 0.0),
    ],
)
def test_adaptive_coefficient_table(t, sigma_bar, low, high, c):
    config = Config()
    assert stage_bounds(t, config) == (low, high)
    assert adaptive_coefficient(sigma_bar, low, high, config.c_div) == c


def test_stage_time_unit():
    assert Config().stage_unit == 100.0  # t in hundreds of iterations at L = 4200
    assert Config(iterations=420).stage_unit == pytest.approx(10.0)  # the same schedule, compressed
    assert Config(iterations=420, stage_time_unit=100.0).stage_unit == 100.0


def test_logged_coefficient_follows_eq_7_in_a_run(small_synth):
    tracks = TrackSet.from_dataset(small_synth, "left", "train")
    run = make_run(tracks, iterations=2, stage_time_unit=0.25)  # t = 0, 4: stages [106, 120], [92, 106]
    rows = [run.iteration() for _ in range(2)]
    for row, t in zip(rows, (0.0, 4.0), strict=True):
        assert row["stage_time"] == t
        assert (row["sigma_low"], row["sigma_high"]) == stage_bounds(t, run.config)
        assert row["entropy_coef"] == adaptive_coefficient(row["sigma_bar"], row["sigma_low"], row["sigma_high"], 0.3)
    assert rows[0]["entropy_coef"] == 0.3  # softplus of a fresh network is far below 106


# AERC's last stage: the whole schedule, compressed -------------------------------------------------
def test_the_whole_eq_8_schedule_stays_finite_and_ends_on_the_sigma_floor(small_synth):
    # stage_time_unit = 3 iterations: 126 iterations run eq. 8's t over 0..42 as L = 4200 does at the
    # paper's unit of 100, with every phase: the delayed first stage [106, 120], the descending stages,
    # sigma_L < 0 < sigma_H (t in [27, 30)) and sigma_H < 0 (t >= 30), where eq. 7 gives c = -c_div for
    # good. policy_lr = 3e-3 (30x the paper's) lets the 64-unit sigma network grow to ~8 by t = 27, so
    # the last stage really pulls sigma down onto the floor.
    tracks = TrackSet.from_dataset(small_synth, "left", "train")
    compressed = {"iterations": 126, "stage_time_unit": 3.0, "policy_lr": 3e-3}
    run = make_run(tracks, **compressed)
    rows = [run.iteration() for _ in range(126)]
    lows = [row["sigma_low"] for row in rows]
    highs = [row["sigma_high"] for row in rows]
    assert lows[0] == 106 and lows.count(106) == 18  # T_M + T_W = 6 units = 18 iterations
    assert any(0 < low < 106 for low in lows)
    assert any(low < 0 < high for low, high in zip(lows, highs, strict=True))
    assert sum(high < 0 for high in highs) == 36  # t = 30..42
    assert all(math.isfinite(value) for row in rows for value in row.values())

    floor = run.config.sigma_floor
    assert floor == 8.0
    last = [row for row in rows if row["sigma_high"] < floor]
    assert len(last) == 36 and all(row["sigma_floor"] == floor for row in last)
    assert all(row["entropy_coef"] == -0.3 for row in last)  # eq. 7 as written
    sigma = [row["sigma_bar"] for row in last]
    assert min(sigma) >= floor and min(sigma) < floor * 1.01  # pulled down onto the floor, not below
    # No KL explosion: the k3 approx-KL of every last-stage iteration stays below 0.2 (measured at most
    # 0.05 on an Intel Xeon, 0.07 on an AMD EPYC with AVX2 and 0.13 on one with AVX-512, whose float
    # rounding differs; the explosion the floor prevents reached 45 at the paper's budget).
    floored_kl = max(row["approx_kl"] for row in last)
    assert floored_kl < 0.2
    assert run.policy().min_std == floor

    # The literal reading (no floor) on the same run shrinks sigma below it (to 4-5 here, the CPU's
    # rounding decides where), the KL rising as it does: over the schedule's last 12 iterations
    # (t = 38..42, where the literal sigma sits furthest below the floor) its mean KL is above the
    # floored run's (0.037 against 0.013 on an AMD EPYC with AVX-512). Not the stage's maximum: one
    # iteration's spike decides that (the floored run's 0.133 there against the literal's 0.131).
    literal = make_run(tracks, sigma_floor=None, **compressed)
    literal_rows = [literal.iteration() for _ in range(126)]
    assert literal_rows[-1]["sigma_bar"] < floor
    end = slice(-12, None)
    assert sum(row["approx_kl"] for row in literal_rows[end]) > sum(row["approx_kl"] for row in rows[end])
    assert literal.policy().min_std is None


def test_the_floor_bounds_the_trained_policy_and_is_stored(small_synth, tmp_path):
    tracks = TrackSet.from_dataset(small_synth, "left", "train")
    policy = make_run(tracks).policy()
    floored = ppo_de.GaussianPolicy(
        **{**policy.config_dict(), "min_std": 50.0}, mean_net=policy.mean_net, std_net=policy.std_net
    )
    obs = torch.softmax(torch.randn(4096, tracks.n_classes, generator=torch.Generator().manual_seed(0)), dim=1)
    noise = floored.act(obs, None, torch.Generator().manual_seed(1)) - floored.mean_net(obs).squeeze(-1)
    assert noise.std().item() == pytest.approx(50.0, rel=0.05)  # the fresh network's sigma is ~0.7
    save_policy(floored, tmp_path / "policy.pt")
    assert load_policy(tmp_path / "policy.pt").min_std == 50.0
    for variant in ("BL+SSDN", "c=0.3", "ILDDE"):  # the floor is AERC's only
        config = replace_checked(Config(**TINY), {**ppo_de.VARIANTS[variant], "iterations": 1, "stage_time_unit": 0.01})
        spec = ppo_de.training_env(config)
        run = PPODE(ViewpointPlanningVecEnv(tracks, spec.env, spec.num_envs), config, 0)
        assert run.std_floor() is None


# ILDDE, eq. 13 -------------------------------------------------------------------------------------
def test_linear_decay_schedule():
    config = Config(std="linear_decay")  # sigma_0 = 120, sigma_L = 0.1, T_L = L = 4200
    assert linear_decay_std(0, config) == pytest.approx(120.0)
    assert linear_decay_std(2100, config) == pytest.approx(60.05)
    assert linear_decay_std(4200, config) == pytest.approx(0.1)
    assert linear_decay_std(5000, config) == pytest.approx(0.1)  # held at sigma_L after T_L
    assert linear_decay_std(150, Config(std="linear_decay", iterations=300)) == pytest.approx(60.05)


def test_ildde_run_uses_the_schedule_and_has_no_sigma_network(small_synth):
    tracks = TrackSet.from_dataset(small_synth, "left", "train")
    config = replace_checked(Config(**TINY), {**ppo_de.VARIANTS["ILDDE"], "iterations": 4})
    spec = ppo_de.training_env(config)
    record = TrainingRecord()
    policy = ppo_de.train(ViewpointPlanningVecEnv(tracks, spec.env, spec.num_envs), config, 0, record)
    sigma = record.frame()["sigma_bar"].tolist()
    assert sigma == pytest.approx([120.0, 120.0 - 29.975, 120.0 - 2 * 29.975, 120.0 - 3 * 29.975], rel=1e-6)
    assert policy.std_net is None and policy.constant_std == pytest.approx(0.1)


# PPO mechanics ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_ratio_is_one_before_the_first_update(small_synth, precision):
    tracks = TrackSet.from_dataset(small_synth, "left", "train")
    run = make_run(tracks, precision=precision)
    rollout, _ = run.collect()
    batch = rollout.flat()
    with torch.no_grad():
        mean, std = run.distribution(batch["obs"])
        ratio = (gaussian_log_prob(batch["actions"], mean, std) - batch["log_probs"]).exp()
    assert torch.allclose(ratio, torch.ones_like(ratio), atol=1e-5)


def test_minibatch_gathers_leave_the_updates_bitwise_as_before(small_synth):
    """The updates gather minibatches with index_select (faster on the CPU); the same iteration with
    plain indexing, batch[name][index] (the code before), must give bitwise the same networks."""
    tracks = TrackSet.from_dataset(small_synth, "left", "train")
    fast, plain = make_run(tracks, seed=5), make_run(tracks, seed=5)

    def plain_update_policy(batch, c):
        for index in ppo_de.minibatches(batch["obs"].shape[0], plain.config.minibatch_size, plain.generator):
            mean, std = plain.distribution(batch["obs"][index])
            ratio = (gaussian_log_prob(batch["actions"][index], mean, std) - batch["log_probs"][index]).exp()
            loss = policy_loss(ratio, batch["advantages"][index], gaussian_entropy(std), c, plain.config.clip_eps)
            plain.policy_optimizer.zero_grad(set_to_none=True)
            loss.backward()
            plain.policy_optimizer.step()
        return {}

    def plain_update_value(batch):
        for _ in range(plain.config.value_epochs):
            for index in ppo_de.minibatches(batch["obs"].shape[0], plain.config.minibatch_size, plain.generator):
                loss = (batch["targets"][index] - plain.value_net(batch["obs"][index]).squeeze(-1)).pow(2).mean()
                plain.value_optimizer.zero_grad(set_to_none=True)
                loss.backward()
                plain.value_optimizer.step()
        return 0.0

    plain.update_policy, plain.update_value = plain_update_policy, plain_update_value
    for _ in range(2):
        fast.iteration()
        plain.iteration()
    for name in ("mean_net", "std_net", "value_net"):
        fast_weights, plain_weights = getattr(fast, name).state_dict(), getattr(plain, name).state_dict()
        assert all(torch.equal(fast_weights[key], plain_weights[key]) for key in fast_weights)


@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_two_runs_with_one_seed_are_identical(small_synth, precision):
    tracks = TrackSet.from_dataset(small_synth, "left", "train")

    def run(seed: int):
        config = Config(**TINY, iterations=2, precision=precision)
        spec = ppo_de.training_env(config)
        record = TrainingRecord()
        env = ViewpointPlanningVecEnv(tracks, spec.env, spec.num_envs, seed=seed)
        policy = ppo_de.train(env, config, seed, record)
        return record.frame(), policy.tensors()

    (first, weights), (second, same_weights), (other, _) = run(3), run(3), run(4)
    assert first.equals(second)
    assert all(torch.equal(weights[name], same_weights[name]) for name in weights)
    assert not first.equals(other)
    logged = {"episode_reward", "sigma_bar", "entropy_coef", "policy_loss", "value_loss", "approx_kl", "clip_fraction"}
    assert logged <= set(first.columns)
    assert first["step"].tolist() == [1, 2]


def test_env_must_match_the_config(small_synth):
    tracks = TrackSet.from_dataset(small_synth, "left", "train")
    spec = ppo_de.training_env(Config(**TINY))
    with pytest.raises(ValueError, match="training_env"):
        PPODE(ViewpointPlanningVecEnv(tracks, spec.env, num_envs=8), Config(**TINY), 0)


# Variants, policy, contract ------------------------------------------------------------------------
def test_module_follows_the_method_contract():
    module = importlib.import_module(catalog.get_entry("ppo_de").module)
    assert module is ppo_de and module.DEFAULT_VARIANT == "full"
    assert set(module.PROFILE_BUDGETS) == {"smoke", "quick"}
    table2 = ("BL(sigma=0.1)", "BL(sigma=100)", "BL+SSDN", "BL+SSDN+ER(c=0.03)", "BL+SSDN+ER(c=0.3)", "full", "ILDDE")
    assert set(table2) <= set(module.VARIANTS)
    assert [f"c={c:g}" for c in (0, 0.03, 0.04, 0.05, 0.1, 0.3, 0.5)] == [v for v in module.VARIANTS if v[:2] == "c="]
    for field in ("stage_time_unit", "ildde_duration", "bootstrap_at_horizon", "eval_action"):
        assert field in module.INTERPRETATIONS
    assert set(module.INTERPRETATIONS) <= set(Config.__dataclass_fields__)
    with pytest.raises(ConfigError, match="clip_eps"):
        replace_checked(Config(), {"clip_eps": 1.5})
    with pytest.raises(ConfigError, match="std"):
        replace_checked(Config(), {"std": "learned"})


@pytest.mark.parametrize("variant", list(ppo_de.VARIANTS))
def test_every_variant_trains_and_evaluates(variant, small_synth):
    config = replace_checked(Config(**TINY), {**ppo_de.VARIANTS[variant], **ppo_de.PROFILE_BUDGETS["smoke"]})
    tracks = TrackSet.from_dataset(small_synth, "left", "train")
    spec = ppo_de.training_env(config)
    record = TrainingRecord()
    policy = ppo_de.train(ViewpointPlanningVecEnv(tracks, spec.env, spec.num_envs), config, 0, record)
    assert len(record.frame()) == config.iterations
    if config.std == "fixed":
        assert record.frame()["sigma_bar"].tolist() == pytest.approx([config.fixed_std] * config.iterations)
    if config.entropy_schedule == "constant":
        assert record.frame()["entropy_coef"].tolist() == [config.entropy_coef] * config.iterations
    table = evaluate(policy, TrackSet.from_dataset(small_synth, "left", "test"), EvalConfig(max_starts=64)).table
    assert table["accuracy"].between(0, 1).all()


def test_policy_samples_by_default_and_plays_the_mean_on_request(small_synth, tmp_path):
    tracks = TrackSet.from_dataset(small_synth, "left", "train")
    sampling = make_run(tracks).policy()
    assert sampling.action == "sample"
    mean_run = make_run(tracks, std="fixed", fixed_std=100.0, eval_action="mean")
    playing_mean = mean_run.policy()
    obs = torch.softmax(torch.randn(4096, tracks.n_classes, generator=torch.Generator().manual_seed(0)), dim=1)
    mean = playing_mean.mean_net(obs).squeeze(-1)
    assert torch.equal(playing_mean.act(obs, None, torch.Generator()), mean)
    sample_config = {**playing_mean.config_dict(), "action": "sample"}
    fixed_sampling = ppo_de.GaussianPolicy(**sample_config, mean_net=playing_mean.mean_net)
    noise = fixed_sampling.act(obs, None, torch.Generator().manual_seed(1)) - mean
    assert noise.std().item() == pytest.approx(100.0, rel=0.05)
    # Save and load: the same actions from the same generator.
    for policy in (sampling, fixed_sampling):
        save_policy(policy, tmp_path / "policy.pt")
        loaded = load_policy(tmp_path / "policy.pt")
        actions = [p.act(obs, None, torch.Generator().manual_seed(2)) for p in (loaded, policy)]
        assert torch.equal(*actions)


# Learning ------------------------------------------------------------------------------------------
def test_a_ci_sized_run_beats_the_random_baseline():
    """The full method (SSDN + AERC), the paper's networks, 300 iterations with a 10x policy
    learning rate (1e-3), trained on the train split of the default synth data set and scored at
    k = T on its test split, sampling actions as the paper does, against random moves.

    Both under ``boundary="wrap"`` (the original code's mechanics): under the nearest-pose rule no
    belief-only policy beats random on synth (see TD3-VTM's learning check and the ``boundary``
    interpretation). Measured on an AMX Xeon at 150 iterations: seeds 0-2 score 0.762 / 0.765 /
    0.770 against random's 0.734 (at 100: 0.773 / 0.776 / 0.703; BL(sigma=100) 0.736). On an AMD
    EPYC (AVX2, other float rounding) 150 iterations were not enough on any seed (0.661 / 0.696 /
    0.624), 300 are: seeds 0 and 1 score 0.778 and 0.779.
    """
    from data.registry import load_dataset

    dataset = load_dataset("synth")
    train_tracks, test_tracks = (TrackSet.from_dataset(dataset, "left", split) for split in ("train", "test"))
    overrides = {**ppo_de.VARIANTS["full"], "iterations": 300, "policy_lr": 1e-3, "boundary": "wrap"}
    config = replace_checked(Config(), overrides)
    protocol = EvalConfig(horizon=12, boundary="wrap", seed=0)
    check = train_and_score(ppo_de, config, train_tracks, test_tracks, protocol)
    assert check.learned > check.baseline + 0.02, (check.learned, check.baseline)
    rewards = check.record.frame()["episode_reward"]
    assert rewards.tail(20).mean() > rewards.head(20).mean()
