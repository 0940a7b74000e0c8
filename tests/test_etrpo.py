"""E-TRPO (Liu et al. 2018): Remark 1's Fisher matrix, eq. 5, eq. 7, the line search, Algorithm 1."""

from __future__ import annotations

import math

import pytest
import torch

from aorbench.config import replace_checked
from aorbench.elm import (
    ELM,
    ELMGaussianPolicy,
    Path,
    TimeBaseline,
    collect_path,
    initial_policy,
    mean_kl,
    q_values,
    solve_low_rank,
)
from aorbench.env import ViewpointPlanningVecEnv
from aorbench.errors import ConfigError
from aorbench.evaluate import EvalConfig, evaluate
from aorbench.policy import load_policy, save_policy
from aorbench.record import TrainingRecord
from aorbench.tracks import TrackSet
from methods import etrpo
from tests.conftest import train_and_score

SIGMA = 0.1


def random_path(n_moves: int, n_hidden: int, obs_dim: int = 8, seed: int = 0) -> tuple[Path, torch.Tensor]:
    """A path through random beliefs with ELM features, actions from N(theta^T h, sigma^2), and theta."""
    generator = torch.Generator().manual_seed(seed)
    elm = ELM.random(obs_dim, n_hidden, "uniform", 1.0, generator)
    beliefs = torch.softmax(3.0 * torch.randn(n_moves, obs_dim, generator=generator), dim=1)
    features = elm(beliefs)
    theta = 0.01 * torch.randn(n_hidden, generator=generator, dtype=torch.float64)
    means = features @ theta
    actions = means + SIGMA * torch.randn(n_moves, generator=generator, dtype=torch.float64)
    rewards = torch.randint(-1, 2, (n_moves,), generator=generator).to(torch.float64)
    return Path(features, actions, means, rewards), theta


def dense_fisher(path: Path) -> torch.Tensor:
    return path.features.T @ (etrpo.fisher_coefficients(path, SIGMA)[:, None] * path.features)


# Line 6 and eq. 5 ----------------------------------------------------------------------------------------
def test_q_recursion_of_line_6_by_hand():
    q = q_values(torch.tensor([1.0, 0.0, -1.0], dtype=torch.float64), gamma=0.5)
    assert q.tolist() == [0.75, -0.5, -1.0]  # Q_2 = r_2; Q_1 = 0 + 0.5 Q_2; Q_0 = 1 + 0.5 Q_1
    assert q_values(torch.tensor([1.0, 1.0, 0.0, -1.0], dtype=torch.float64), 1.0).tolist() == [1.0, 0.0, -1.0, -1.0]


def test_gradient_of_eq_5_is_the_surrogate_gradient_at_theta_old():
    path, theta = random_path(n_moves=6, n_hidden=12)
    q = q_values(path.rewards, 1.0)
    theta_var = theta.clone().requires_grad_(True)
    log_ratio = ((path.actions - path.means).square() - (path.actions - path.features @ theta_var).square()) / (
        2 * SIGMA**2
    )
    (log_ratio.exp() * q).mean().backward()  # L_theta of eq. 3
    g = path.features.T @ etrpo.gradient_coefficients(path, q, SIGMA)
    torch.testing.assert_close(g, theta_var.grad, rtol=1e-10, atol=1e-12)


# Remark 1: the Fisher matrix ------------------------------------------------------------------------------
def test_fisher_of_remark_1_is_the_numerical_hessian_of_the_mean_kl():
    path, theta_old = random_path(n_moves=5, n_hidden=7)
    n = theta_old.numel()

    def kl(theta: torch.Tensor) -> float:  # D_theta of eq. 3 at theta, against pi_theta_old
        return float(mean_kl(path.means, path.features @ theta, SIGMA))

    step = 1e-3
    eye = torch.eye(n, dtype=torch.float64) * step
    numerical = torch.empty(n, n, dtype=torch.float64)
    for i in range(n):
        for j in range(n):
            numerical[i, j] = (
                kl(theta_old + eye[i] + eye[j])
                - kl(theta_old + eye[i] - eye[j])
                - kl(theta_old - eye[i] + eye[j])
                + kl(theta_old - eye[i] - eye[j])
            ) / (4 * step**2)
    torch.testing.assert_close(dense_fisher(path), numerical, rtol=1e-6, atol=1e-6)
    # and F has rank T << L: a sum of T outer products
    assert int(torch.linalg.matrix_rank(dense_fisher(random_path(4, 30)[0]))) == 4


def test_low_rank_solve_matches_the_dense_damped_system():
    generator = torch.Generator().manual_seed(1)
    features = torch.rand(5, 40, generator=generator, dtype=torch.float64)
    coefficients = torch.rand(5, generator=generator, dtype=torch.float64)
    rhs = torch.randn(5, generator=generator, dtype=torch.float64)
    dense = features.T @ (coefficients[:, None] * features) + 0.3 * torch.eye(40, dtype=torch.float64)
    expected = torch.linalg.solve(dense, features.T @ rhs)
    torch.testing.assert_close(solve_low_rank(features, coefficients, rhs, 0.3), expected, rtol=1e-10, atol=1e-12)
    with pytest.raises(ValueError, match="damping"):
        solve_low_rank(features, coefficients, rhs, 0.0)


def test_natural_gradient_direction_solves_the_damped_fisher_system():
    path, _ = random_path(n_moves=10, n_hidden=1000)  # the paper's L and T
    q = q_values(path.rewards, 1.0)
    u = etrpo.gradient_coefficients(path, q, SIGMA)
    damping = 1e-3
    direction = etrpo.natural_direction(path, u, SIGMA, damping)
    fisher = dense_fisher(path)
    lam = damping * torch.trace(fisher)
    g = path.features.T @ u
    residual = fisher @ direction + lam * direction - g
    assert float(residual.norm()) < 1e-8 * float(g.norm())


def cosine(a: torch.Tensor, b: torch.Tensor) -> float:
    return float(a @ b / (a.norm() * b.norm()))


def test_step_direction_is_the_pseudo_inverse_natural_gradient(small_synth):
    # Paths of the paper's L = 1000 and T = 10: random beliefs, and E-TRPO's own paths on synth's
    # training tracks under the initial policy. The default direction (Config.fisher_solve = "pinv")
    # has cosine > 0.99 with F^+ g computed densely (L x L, the same relative cutoff); the damped
    # reading (lambda = 1e-3 tr(F)) does not.
    config = etrpo.Config()
    tracks = TrackSet.from_dataset(small_synth, "left", "train")
    env = ViewpointPlanningVecEnv(tracks, etrpo.training_env(config).env, num_envs=1, seed=0)
    generator = torch.Generator().manual_seed(0)
    policy = initial_policy(env, config, generator)
    paths = [random_path(n_moves=10, n_hidden=1000, seed=seed)[0] for seed in range(2)]
    paths += [collect_path(env, policy, generator) for _ in range(4)]
    damped = []
    for path in paths:
        q = q_values(path.rewards, 1.0)
        u = etrpo.gradient_coefficients(path, q, SIGMA)
        g = path.features.T @ u
        fisher = dense_fisher(path)
        reference = torch.linalg.pinv(fisher, rtol=config.fisher_rcond, hermitian=True) @ g
        direction = etrpo.step_direction(path, u, config)
        assert cosine(direction, reference) > 0.99
        assert float((fisher @ direction - g).norm()) < 1e-3 * float(g.norm())  # F s = g (g is in F's row space)
        damped_direction = etrpo.step_direction(path, u, replace_checked(config, {"fisher_solve": "damped"}))
        damped.append(cosine(damped_direction, reference))
    assert min(damped) < 0.9  # the damping, not F, set the old direction


def test_max_step_of_eq_7_meets_the_kl_bound_with_equality():
    path, theta_old = random_path(n_moves=10, n_hidden=200)
    q = q_values(path.rewards, 1.0)
    direction = etrpo.natural_direction(path, etrpo.gradient_coefficients(path, q, SIGMA), SIGMA, 1e-3)
    delta = 0.01
    beta_max = etrpo.max_step(path, direction, SIGMA, delta)
    quadratic = 0.5 * beta_max**2 * float(direction @ dense_fisher(path) @ direction)  # eq. 6
    assert math.isclose(quadratic, delta, rel_tol=1e-10)
    # for a linear-mean Gaussian the quadratic form is the exact mean KL
    exact = float(mean_kl(path.means, path.features @ (theta_old + beta_max * direction), SIGMA))
    assert math.isclose(exact, delta, rel_tol=1e-10)
    assert etrpo.max_step(path, torch.zeros_like(direction), SIGMA, delta) == 0.0


# Lines 9-16: the line search ----------------------------------------------------------------------------
class Surrogate:
    """A surrogate that returns the given values in turn and records the betas it was asked for."""

    def __init__(self, values: list[float]) -> None:
        self.values = values
        self.betas: list[float] = []

    def __call__(self, beta: float) -> float:
        self.betas.append(beta)
        return self.values[len(self.betas) - 1]


def test_line_search_accepts_the_full_step_when_it_improves():
    surrogate = Surrogate([1.5])
    assert etrpo.line_search(surrogate, 1.0, 0.8, 10, "previous") == (0.8, 1)
    assert surrogate.betas == [0.8]


def test_line_search_returns_the_first_halving_that_improves_on_the_previous_trial():
    # L^(0) = 1; L^(1) = 0.5, L^(2) = 0.2 fall; L^(3) = 0.3 > L^(2): accepted as written (line 13)
    surrogate = Surrogate([0.5, 0.2, 0.3, 2.0])
    assert etrpo.line_search(surrogate, 1.0, 0.8, 10, "previous") == (0.2, 3)
    assert surrogate.betas == [0.8, 0.4, 0.2]
    # against L^(0) the third trial is not enough; the fourth is
    surrogate = Surrogate([0.5, 0.2, 0.3, 2.0])
    assert etrpo.line_search(surrogate, 1.0, 0.8, 10, "initial") == (0.1, 4)


def test_line_search_stops_after_its_bound_and_rejects_the_step():
    surrogate = Surrogate([1.0 - k for k in range(1, 20)])  # every trial worse than the last
    assert etrpo.line_search(surrogate, 1.0, 1.0, 6, "previous") == (0.0, 6)
    assert surrogate.betas == [0.5**k for k in range(6)]


def test_update_takes_the_full_step_on_a_real_path_and_improves_the_surrogate():
    path, theta_old = random_path(n_moves=10, n_hidden=1000)
    q = q_values(path.rewards, 1.0)
    result = etrpo.update(path, q, theta_old, etrpo.Config())
    assert result.halvings >= 1 and result.beta > 0 and result.gain > 0
    assert result.kl <= 0.01 * (1 + 1e-9)
    assert math.isclose(result.beta * 2 ** (result.halvings - 1), result.beta_max, rel_tol=1e-12)
    # a zero gradient (every Q = 0) makes no update
    unchanged = etrpo.update(path, torch.zeros_like(q), theta_old, etrpo.Config())
    assert torch.equal(unchanged.theta, theta_old) and unchanged.beta == 0.0


def test_time_baseline_is_a_running_mean_of_q_per_move():
    baseline = TimeBaseline(horizon=3, rate=0.5)
    baseline.update(torch.tensor([4.0, 2.0, 1.0], dtype=torch.float64))  # first: the values themselves
    assert baseline(3).tolist() == [4.0, 2.0, 1.0]
    baseline.update(torch.tensor([0.0, 0.0], dtype=torch.float64))  # a shorter path: only its moves
    assert baseline(3).tolist() == [2.0, 1.0, 1.0]
    baseline.update(torch.tensor([2.0, 1.0, 3.0], dtype=torch.float64))  # then rate 0.5
    assert baseline(3).tolist() == [2.0, 1.0, 2.0]


# Algorithm 1 ---------------------------------------------------------------------------------------------
def short_train(tracks: TrackSet, seed: int = 0, **overrides) -> tuple[ELMGaussianPolicy, TrainingRecord]:
    config = replace_checked(etrpo.Config(), {"n_hidden": 100, "passes": 2, "sequences_per_pass": 6, **overrides})
    setup = etrpo.training_env(config)
    env = ViewpointPlanningVecEnv(tracks, setup.env, num_envs=setup.num_envs, seed=seed)
    record = TrainingRecord()
    return etrpo.train(env, config, seed, record), record


def test_training_env_is_one_sequence_of_ten_moves_with_the_le_tie_rule():
    setup = etrpo.training_env(etrpo.Config())
    assert setup.num_envs == 1 and setup.env.horizon == 10 and setup.env.threshold is None
    assert setup.env.entropy_tie == "positive" and setup.env.actions == "continuous"


def test_collect_path_samples_the_old_policy_for_the_whole_horizon(three_class_tracks):
    config = etrpo.Config(n_hidden=20, horizon=4)
    env = ViewpointPlanningVecEnv(three_class_tracks, etrpo.training_env(config).env, num_envs=1, seed=0)
    policy = initial_policy(env, config, torch.Generator().manual_seed(0))
    path = collect_path(env, policy, torch.Generator().manual_seed(1))
    assert path.length == 4 and path.features.shape == (4, 20)
    torch.testing.assert_close(path.means, path.features @ policy.theta)
    assert not torch.equal(path.actions, path.means)


def test_elm_features_stay_fixed_while_theta_learns(three_class_tracks):
    config = etrpo.Config(n_hidden=100)
    env = ViewpointPlanningVecEnv(three_class_tracks, etrpo.training_env(config).env, num_envs=1, seed=0)
    initial = initial_policy(env, config, torch.Generator().manual_seed(0))  # train draws these first
    trained, _ = short_train(three_class_tracks, seed=0)
    assert torch.equal(trained.elm.weights, initial.elm.weights) and torch.equal(trained.elm.bias, initial.elm.bias)
    assert not torch.equal(trained.theta, initial.theta)


def test_one_seed_gives_identical_runs(three_class_tracks):
    first, first_record = short_train(three_class_tracks, seed=3)
    second, second_record = short_train(three_class_tracks, seed=3)
    other, _ = short_train(three_class_tracks, seed=4)
    assert first_record.rows == second_record.rows
    assert [row["step"] for row in first_record.rows] == [1, 2]
    assert {"average_reward", "episode_return", "accepted", "kl"} <= set(first_record.rows[-1])
    assert torch.equal(first.theta, second.theta) and not torch.equal(first.theta, other.theta)


def test_batched_updates_and_baseline_train(three_class_tracks):
    assert etrpo.Config().update_sizes() == [1] * 408  # Algorithm 1: one update per sequence
    assert etrpo.Config(sequences_per_pass=10, sequences_per_update=4).update_sizes() == [4, 4, 2]
    _, record = short_train(three_class_tracks, sequences_per_update=4, baseline="running")
    assert all(row["kl"] <= 0.01 * (1 + 1e-9) for row in record.rows)


def test_policy_acts_with_the_mean_and_round_trips_through_a_file(three_class_tracks, tmp_path):
    policy, _ = short_train(three_class_tracks)
    obs = three_class_tracks.log_beliefs.exp()
    generator = torch.Generator().manual_seed(0)
    moves = policy.act(obs, None, generator)
    torch.testing.assert_close(moves, policy.elm(obs) @ policy.theta * 512.0)  # sec. IV-D
    save_policy(policy, tmp_path / "policy.pt")
    loaded = load_policy(tmp_path / "policy.pt")
    assert torch.equal(loaded.act(obs, None, generator), moves)
    sampling = ELMGaussianPolicy(policy.elm, policy.theta, policy.sigma, policy.action_scale, mode="sample")
    assert not torch.equal(sampling.act(obs, None, generator), moves)


def test_bad_config_values_are_named():
    with pytest.raises(ConfigError, match="delta"):
        replace_checked(etrpo.Config(), {"delta": 0.0})
    with pytest.raises(ConfigError, match="sequences_per_update"):
        replace_checked(etrpo.Config(), {"sequences_per_update": 0})
    with pytest.raises(ConfigError, match="line_search_reference"):
        replace_checked(etrpo.Config(), {"line_search_reference": "best"})


def test_variants_and_budgets_resolve_to_valid_configs():
    for overrides in [*etrpo.VARIANTS.values(), *etrpo.PROFILE_BUDGETS.values()]:
        replace_checked(etrpo.Config(), overrides)
    assert etrpo.DEFAULT_VARIANT in etrpo.VARIANTS and set(etrpo.PROFILE_BUDGETS) == {"smoke", "quick"}


def test_short_training_on_synth_beats_the_random_baseline(small_synth):
    """A real learning check at CI size (~10 s): the paper's settings, 2,000 sequences of T = 5 moves,
    with the damped direction: the exact natural gradient F^+ g (the default) does not beat random
    here (0.594 against 0.627, see INTERPRETATIONS "fisher_solve")."""
    overrides = {"horizon": 5, "passes": 10, "sequences_per_pass": 200, **etrpo.VARIANTS["damped"]}
    config = replace_checked(etrpo.Config(), overrides)
    train_tracks, test_tracks = (TrackSet.from_dataset(small_synth, "left", split) for split in ("train", "test"))
    protocol = EvalConfig(horizon=5)
    check = train_and_score(etrpo, config, train_tracks, test_tracks, protocol)
    initial = initial_policy(check.env, config, torch.Generator().manual_seed(0))
    untrained = evaluate(initial, test_tracks, protocol).table.accuracy.iloc[-1]
    assert check.learned > max(check.baseline, untrained) + 0.02, (check.learned, check.baseline, untrained)
    assert check.record.rows[-1]["average_reward"] > check.record.rows[0]["average_reward"]  # fig. 2: the reward rises
