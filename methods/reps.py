"""REPS: E-TRPO with its search module replaced by relative entropy policy search.

E-TRPO's comparison (Liu et al. 2018, sec. V-C item 4): "we replace the TRPO search module with
REPS policy search module and the other modules are kept unchanged". Everything but the update is
E-TRPO's (:mod:`methods.etrpo`): the ELM Gaussian policy N(theta^T h(s), sigma^2) with fixed sigma,
M passes of N training sequences with one update each, the path of pi_theta_old and its Q by the
recursion of Algorithm 1 line 6, acting with the mean at test time.

The search module is that of Peters, Muelling and Altun (2010), "Relative Entropy Policy Search"
(AAAI), in its sample-based form on one path:

- the new sample distribution q(i) ∝ p(i) exp(A_i / eta) maximises the expected advantage subject to
  KL(q || p) <= epsilon, with p the uniform distribution over the path's T state-action pairs and
  A_t = Q_t - b_t, b_t a value function of the move index only;
- eta minimises the REPS dual g(eta) = eta epsilon + eta log (1/T) sum_t exp(A_t / eta),
  whose derivative epsilon - KL(q_eta || p) is zero at the solution (a scalar root, Brent's method);
- theta is the weighted maximum-likelihood fit of the policy to the weighted samples (Peters et
  al.'s policy update from samples), argmax_theta sum_t q_t log pi_theta(a_t|s_t); with T << L
  samples the fit is regularised by a Gaussian prior centred on theta_old (``ml_ridge``).

Interpretations (fields; see :data:`INTERPRETATIONS`): epsilon, the value function (a running
mean of Q per move), the prior.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import torch
from scipy.optimize import brentq

from aorbench.elm import (
    ELMGaussianPolicy,
    ELMInit,
    Path,
    TimeBaseline,
    collect_path,
    fisher_trace,
    initial_policy,
    mean_kl,
    q_values,
    solve_low_rank,
)
from aorbench.record import TrainingRecord
from methods import TrainingEnv, etrpo

PAPER = "Peters, Muelling, Altun 2010, Relative Entropy Policy Search (AAAI), as E-TRPO's comparison (Liu et al. 2018)"


@dataclass(frozen=True)
class Config:
    """REPS hyper-parameters: E-TRPO's (Table I) for everything but the search module."""

    # E-TRPO's policy and sampling, unchanged (see methods.etrpo.Config) -----------------------------------
    n_hidden: int = 1000
    """L hidden ELM units (E-TRPO Table I)."""
    elm_init: ELMInit = "uniform"
    """ELM weight and bias distribution (as E-TRPO)."""
    elm_scale: float = 1.0
    """Range or std of the ELM weights and biases (as E-TRPO)."""
    sigma: float = 0.1
    """Policy std in ``action_unit`` (as E-TRPO: Table I's variance 0.01)."""
    action_unit: Literal["max_move", "joint"] = "max_move"
    """Unit of the policy's action (as E-TRPO)."""
    theta_init_std: float = 0.01
    """theta ~ N(0, std^2) at the start (as E-TRPO)."""
    test_mode: Literal["mean", "sample"] = "mean"
    """Act with the mean (E-TRPO sec. IV-D) or sample."""
    passes: int = 20
    """M passes over the training sequences (E-TRPO Table I)."""
    sequences_per_pass: int = 408
    """N sequences per pass, one update each (as E-TRPO)."""
    horizon: int = 10
    """T moves per sequence (E-TRPO sec. V-B)."""
    gamma: float = 1.0
    """Discount of Q (E-TRPO Table I)."""
    baseline: Literal["none", "running"] = "running"
    """A_t = Q_t - b_t with b_t the running mean of Q_t at move t (``running``; REPS's value
    function with the move index as its only feature), or A_t = Q_t - mean(Q) (``none``)."""
    baseline_rate: float = 0.05
    """Weight of the newest sequence in the running baseline (as E-TRPO)."""
    sequences_per_update: int = 1
    """Sequences per update: 1 (E-TRPO's Algorithm 1)."""

    # The REPS search module -----------------------------------------------------------------------------
    epsilon: float = 0.5
    """Unstated: the bound on KL(q || p) of the reweighted sample distribution (the REPS constraint)."""
    ml_ridge: float = 1.0
    """Unstated: precision of the Gaussian prior on theta - theta_old in the weighted ML fit, as a
    multiple of tr(F_q), the trace of the weighted Fisher matrix sum_t q_t h_t h_t^T / sigma^2."""
    log_every: int = 1
    """Passes between rows of the training record."""

    def __post_init__(self) -> None:
        for name in ("n_hidden", "passes", "sequences_per_pass", "horizon", "sequences_per_update", "log_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("elm_scale", "sigma", "epsilon", "ml_ridge"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if self.theta_init_std < 0:
            raise ValueError(f"theta_init_std must be >= 0, got {self.theta_init_std}")
        if not 0.0 < self.gamma <= 1.0:
            raise ValueError(f"gamma must lie in (0, 1], got {self.gamma}")
        if not 0.0 < self.baseline_rate <= 1.0:
            raise ValueError(f"baseline_rate must lie in (0, 1], got {self.baseline_rate}")

    def update_sizes(self) -> list[int]:
        """Sequences per update within one pass (as :meth:`methods.etrpo.Config.update_sizes`)."""
        full, rest = divmod(self.sequences_per_pass, self.sequences_per_update)
        return [self.sequences_per_update] * full + ([rest] if rest else [])


VARIANTS: dict[str, dict[str, Any]] = {"reps": {}}
DEFAULT_VARIANT = "reps"

PROFILE_BUDGETS: dict[str, dict[str, Any]] = dict(etrpo.PROFILE_BUDGETS)

INTERPRETATIONS: dict[str, str] = {
    "module": (
        "E-TRPO replaces only the search module (sec. V-C item 4), so the policy, sampling, Q (Algorithm 1 "
        "line 6), passes and sequences are E-TRPO's, including its interpretations (sigma, units, ELM "
        "init, training sequences)."
    ),
    "epsilon": (
        "The REPS bound is not given; epsilon = 0.5 on KL(q || p) over the path's T = 10 samples (the "
        "largest possible KL is log T = 2.3)."
    ),
    "baseline": (
        "Peters et al.'s dual fits a value function V(s) = v^T phi(s) with the weights; one path of T moves "
        "visits each state once, so state features would fit every sample exactly. The value function here "
        "has the move index as its only feature and is the running mean b_t of Q_t over past sequences "
        "(A_t = Q_t - b_t; E-TRPO's 'batched' baseline). baseline='none' takes A_t = Q_t - mean_t Q_t, which "
        "favours the early moves, whose Q sums more rewards."
    ),
    "ml_ridge": (
        "The weighted maximum-likelihood fit has T = 10 samples for L = 1000 parameters and would "
        "interpolate every sampled action (whatever the weights). It is regularised by a Gaussian prior "
        "on theta - theta_old of precision ml_ridge x tr(F_q); solved in O(T^2 L) like E-TRPO's Fisher."
    ),
}


def training_env(config: Config) -> TrainingEnv:
    """E-TRPO's training environment (one sequence at a time, T moves, <= tie rule)."""
    return etrpo.training_env(config)


# The REPS search module -------------------------------------------------------------------------------
def dual(eta: float, advantage: torch.Tensor, epsilon: float) -> float:
    """g(eta) = eta epsilon + eta log (1/T) sum_t exp(A_t / eta) (the REPS dual, no state features)."""
    scaled = advantage.to(torch.float64) / eta
    return eta * epsilon + eta * float(torch.logsumexp(scaled, dim=0) - math.log(scaled.numel()))


def sample_weights(advantage: torch.Tensor, eta: float) -> torch.Tensor:
    """q_t ∝ exp(A_t / eta), normalised (the REPS solution for a uniform p)."""
    return torch.softmax(advantage.to(torch.float64) / eta, dim=0)


def sample_kl(weights: torch.Tensor) -> float:
    """KL(q || p) = sum_t q_t log(T q_t) against the uniform p: the REPS constraint."""
    positive = weights[weights > 0]
    return float((positive * (positive * weights.numel()).log()).sum())


def dual_gradient(eta: float, advantage: torch.Tensor, epsilon: float) -> float:
    """dg/deta = epsilon - KL(q_eta || p): the constraint's slack."""
    return epsilon - sample_kl(sample_weights(advantage, eta))


def solve_eta(advantage: torch.Tensor, epsilon: float) -> float | None:
    """The minimiser eta* > 0 of the dual, where KL(q_eta || p) = epsilon.

    KL(q_eta || p) falls from log(T / #argmax A) as eta -> 0 to 0 as eta -> infinity. If epsilon
    is at least its supremum the bound cannot bind and the dual is minimised as eta -> 0 (q
    uniform on the best samples): returns None. Also None when all advantages are equal.
    """
    spread = float(advantage.max() - advantage.min())
    if not spread > 0:
        return None
    n_best = int((advantage == advantage.max()).sum())
    if epsilon >= math.log(advantage.numel() / n_best):
        return None
    high = spread
    while dual_gradient(high, advantage, epsilon) < 0:  # KL still above epsilon: larger eta
        high *= 10.0
    low = high / 10.0
    while dual_gradient(low, advantage, epsilon) > 0:  # KL below epsilon: smaller eta
        low /= 10.0

    def slack(log_eta: float) -> float:
        return dual_gradient(math.exp(log_eta), advantage, epsilon)

    return math.exp(brentq(slack, math.log(low), math.log(high), xtol=1e-12))


def reps_weights(advantage: torch.Tensor, epsilon: float) -> tuple[torch.Tensor, float | None]:
    """(q, eta*): the sample weights of the REPS solution (uniform on the best samples if unbound)."""
    eta = solve_eta(advantage, epsilon)
    if eta is None:
        best = (advantage == advantage.max()).to(torch.float64)
        return best / best.sum(), None
    return sample_weights(advantage, eta), eta


def weighted_ml(path: Path, theta_old: torch.Tensor, weights: torch.Tensor, sigma: float, ridge: float) -> torch.Tensor:
    """argmax_theta sum_t q_t log N(a_t; theta^T h_t, sigma^2) - lambda/2 ||theta - theta_old||^2,
    lambda = ridge x tr(F_q): (F_q + lambda I) d = sum_t q_t (a_t - mu_t) h_t / sigma^2, d = theta - theta_old."""
    coefficients = weights / sigma**2
    residual = path.actions - path.means
    damping = ridge * fisher_trace(path.features, coefficients)
    return theta_old + solve_low_rank(path.features, coefficients, coefficients * residual, damping)


@dataclass(frozen=True)
class Update:
    """The outcome of one REPS update."""

    theta: torch.Tensor
    eta: float | None
    """The dual's minimiser (None: the bound did not bind, or all advantages were equal)."""
    sample_kl: float
    """KL(q || p) of the reweighted samples (<= epsilon)."""
    policy_kl: float
    """Mean KL between pi_theta_old and the new policy on the path's states."""


def update(path: Path, advantage: torch.Tensor, theta_old: torch.Tensor, config: Config) -> Update:
    """The REPS search module on one path and its advantages: eta from the dual, the weights q
    under KL(q || p) <= epsilon, the weighted ML fit. No update when all advantages are equal."""
    if not bool(advantage.max() > advantage.min()):  # every sample equally good: nothing to prefer
        return Update(theta_old, None, 0.0, 0.0)
    weights, eta = reps_weights(advantage, config.epsilon)
    theta = weighted_ml(path, theta_old, weights, config.sigma, config.ml_ridge)
    new_means = path.features @ theta
    return Update(theta, eta, sample_kl(weights), float(mean_kl(path.means, new_means, config.sigma)))


# The loop (E-TRPO's Algorithm 1 with the REPS update) -------------------------------------------------------
def train(env: Any, config: Config, seed: int, record: TrainingRecord) -> ELMGaussianPolicy:
    """M passes of N sequences, one REPS update per ``sequences_per_update`` of them; logs the
    average reward per move of every pass."""
    if env.action_kind != "continuous":
        raise ValueError("REPS needs a continuous action space")
    generator = torch.Generator().manual_seed(seed)
    policy = initial_policy(env, config, generator)
    baseline = TimeBaseline(config.horizon, config.baseline_rate) if config.baseline == "running" else None
    rows: list[list[float]] = []
    for episode in range(1, config.passes + 1):
        for size in config.update_sizes():
            # E-TRPO's sampling: theta_old = theta, paths of pi_theta_old, Q by Algorithm 1 line 6.
            paths = [collect_path(env, policy, generator) for _ in range(size)]
            qs = [q_values(path.rewards, config.gamma) for path in paths]
            if baseline is None:
                advantages = [q - q.mean() for q in qs]
            else:
                advantages = [q - baseline(q.shape[0]) for q in qs]
                for q in qs:
                    baseline.update(q)
            result = update(Path.concatenate(paths), torch.cat(advantages), policy.theta, config)  # REPS
            policy.theta = result.theta
            for path in paths:
                rows.append([float(path.rewards.mean()), float(path.rewards.sum()), result.sample_kl, result.policy_kl])
            record.advance(len(paths))
        if episode % config.log_every == 0 or episode == config.passes:
            reward, episode_return, kl_q, kl_pi = torch.tensor(rows).mean(dim=0).tolist()
            record.log(
                episode,
                average_reward=reward,
                episode_return=episode_return,
                sample_kl=kl_q,
                policy_kl=kl_pi,
                theta_norm=float(policy.theta.norm()),
            )
            rows.clear()
    return policy
