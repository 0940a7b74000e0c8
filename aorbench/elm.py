"""Extreme-learning-machine Gaussian policies and their natural-gradient algebra (E-TRPO and REPS).

Shared by :mod:`methods.etrpo` (Liu et al. 2018, sec. IV-A, IV-B, Remark 1) and
:mod:`methods.reps`, which replaces only E-TRPO's search module (sec. V-C item 4):

- :class:`ELM`: the fixed random hidden layer h_l(s) = 1 / (1 + exp(-(w_l^T s + b_l))),
  l = 1..L (sec. IV-A); its weights are drawn once and never trained.
- :class:`ELMGaussianPolicy`: pi_theta(a|s) = N(theta^T h(s), sigma^2) with sigma fixed (sec. IV-A);
  at test time it acts with the mean a = theta^T h(s) (sec. IV-D) or, optionally, samples.
- :func:`collect_path` and :func:`q_values`: Algorithm 1 lines 5-6, one path from pi_theta_old and
  its Q by the backward recursion Q_t = r_t + gamma Q_{t+1}; :class:`TimeBaseline`, an optional
  running mean of Q_t per move (not in the paper; REPS's value function, E-TRPO's ``batched``).
- :func:`solve_low_rank`, :func:`fisher_trace`, :func:`fisher_quadratic`: the Fisher matrix of a
  fixed-sigma Gaussian with a linear mean is a sum of outer products of features,
  F = sum_t c_t h(s_t) h(s_t)^T (Remark 1: c_t = 1 / (T sigma^2)), of rank <= T << L. Damped
  systems (F + lambda I) x = H^T y are solved through the T x T matrix (lambda I + C H H^T)
  (Woodbury), never forming anything L x L: an update costs O(T^2 L). :func:`solve_low_rank_pinv`
  gives the undamped minimum-norm solution F^+ H^T y the same way (E-TRPO's natural gradient).

Policy units: the policy's action a is a move in units of ``action_scale`` joint units (E-TRPO
uses the largest move, so a in [-1, 1] is a move in [-45, 45] degrees); the env clips larger moves.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal, Protocol

import torch

from aorbench.policy import Policy, register_policy

ELMInit = Literal["uniform", "normal"]


class ELM:
    """The hidden layer of an extreme learning machine: L sigmoid units with fixed random weights.

    ``weights`` (L, d) and ``bias`` (L,) are float32 and never change after construction.
    """

    def __init__(self, weights: torch.Tensor, bias: torch.Tensor) -> None:
        if weights.ndim != 2 or bias.shape != weights.shape[:1]:
            raise ValueError(f"ELM weights {tuple(weights.shape)} and bias {tuple(bias.shape)} do not match")
        self.weights = weights.to(torch.float32)
        self.bias = bias.to(torch.float32)

    @classmethod
    def random(cls, obs_dim: int, n_hidden: int, init: ELMInit, scale: float, generator: torch.Generator) -> ELM:
        """w_l, b_l drawn i.i.d. from U[-scale, scale] (``uniform``, the classic ELM of Huang et al.
        2006 with scale 1) or N(0, scale^2) (``normal``); sec. IV-A leaves the distribution open."""
        shape = (n_hidden, obs_dim + 1)
        if init == "uniform":
            draws = (2.0 * torch.rand(shape, generator=generator, dtype=torch.float64) - 1.0) * scale
        elif init == "normal":
            draws = torch.randn(shape, generator=generator, dtype=torch.float64) * scale
        else:
            raise ValueError(f"unknown ELM init {init!r}")
        return cls(draws[:, :obs_dim], draws[:, obs_dim])

    @property
    def n_hidden(self) -> int:
        return self.weights.shape[0]

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        """h(s) (B, L) float64 for observations (B, d): sigmoid(W s + b) (sec. IV-A)."""
        return torch.sigmoid(torch.addmm(self.bias, obs.to(torch.float32), self.weights.T)).to(torch.float64)


@register_policy("elm_gaussian")
class ELMGaussianPolicy(Policy):
    """pi_theta(a|s) = N(theta^T h(s), sigma^2) over moves of ``action_scale`` joint units.

    ``mode="mean"`` acts with a = theta^T h(s) (E-TRPO sec. IV-D); ``mode="sample"`` draws from
    the Gaussian with the evaluation's generator. Moves are returned in joint units.
    """

    action_kind = "continuous"

    def __init__(
        self, elm: ELM, theta: torch.Tensor, sigma: float, action_scale: float, mode: Literal["mean", "sample"] = "mean"
    ) -> None:
        if theta.shape != (elm.n_hidden,):
            raise ValueError(f"theta has shape {tuple(theta.shape)}, expected ({elm.n_hidden},)")
        if sigma <= 0 or action_scale <= 0:
            raise ValueError("sigma and action_scale must be positive")
        if mode not in ("mean", "sample"):
            raise ValueError(f"mode must be 'mean' or 'sample', got {mode!r}")
        self.elm = elm
        self.theta = theta.to(torch.float64)
        self.sigma = float(sigma)
        self.action_scale = float(action_scale)
        self.mode = mode

    def mean(self, features: torch.Tensor) -> torch.Tensor:
        """theta^T h(s) (B,) in policy units, for features (B, L)."""
        return features @ self.theta

    @torch.no_grad()
    def act(self, obs: torch.Tensor, env: Any, generator: torch.Generator) -> torch.Tensor:
        action = self.mean(self.elm(obs))
        if self.mode == "sample":
            action = action + self.sigma * torch.randn(action.shape, generator=generator, dtype=torch.float64)
        return action * self.action_scale

    def config_dict(self) -> dict[str, Any]:
        return {"sigma": self.sigma, "action_scale": self.action_scale, "mode": self.mode}

    def tensors(self) -> dict[str, torch.Tensor]:
        return {"elm_weights": self.elm.weights, "elm_bias": self.elm.bias, "theta": self.theta}

    @classmethod
    def from_saved(cls, config: dict[str, Any], tensors: dict[str, torch.Tensor]) -> ELMGaussianPolicy:
        return cls(ELM(tensors["elm_weights"], tensors["elm_bias"]), tensors["theta"], **config)


class ELMPolicySettings(Protocol):
    """The config fields E-TRPO and REPS share for their policy (see :class:`methods.etrpo.Config`)."""

    n_hidden: int
    elm_init: ELMInit
    elm_scale: float
    sigma: float
    action_unit: Literal["max_move", "joint"]
    theta_init_std: float
    test_mode: Literal["mean", "sample"]


def initial_policy(env: Any, settings: ELMPolicySettings, generator: torch.Generator) -> ELMGaussianPolicy:
    """The fixed random ELM layer and theta ~ N(0, theta_init_std^2) (E-TRPO Algorithm 1 line 1).

    ``action_unit="max_move"`` makes a = 1 the env's largest move (``env.action_high``).
    """
    elm = ELM.random(env.observation_dim, settings.n_hidden, settings.elm_init, settings.elm_scale, generator)
    theta = torch.randn(settings.n_hidden, generator=generator, dtype=torch.float64) * settings.theta_init_std
    action_scale = float(env.action_high) if settings.action_unit == "max_move" else 1.0
    return ELMGaussianPolicy(elm, theta, settings.sigma, action_scale, mode=settings.test_mode)


# Gaussian pieces (fixed sigma, linear mean) ----------------------------------------------------------
def log_ratio(actions: torch.Tensor, mean_old: torch.Tensor, mean_new: torch.Tensor, sigma: float) -> torch.Tensor:
    """log pi_new(a|s) - log pi_old(a|s) for N(mean, sigma^2); the normalisers cancel."""
    return ((actions - mean_old).square() - (actions - mean_new).square()) / (2.0 * sigma**2)


def mean_kl(mean_old: torch.Tensor, mean_new: torch.Tensor, sigma: float) -> torch.Tensor:
    """D_theta of eq. 3: (1/T) sum_t KL(N(mu_old, sigma^2) || N(mu_new, sigma^2)) = mean (dmu)^2 / 2 sigma^2.

    Exactly quadratic in theta for a linear mean, so eq. 6 holds with equality here.
    """
    return (mean_new - mean_old).square().mean() / (2.0 * sigma**2)


# Low-rank Fisher algebra -------------------------------------------------------------------------------
def fisher_trace(features: torch.Tensor, coefficients: torch.Tensor) -> torch.Tensor:
    """tr(F) = sum_t c_t ||h_t||^2 for F = sum_t c_t h_t h_t^T (the sum of its <= T non-zero eigenvalues)."""
    return (coefficients * features.square().sum(dim=1)).sum()


def fisher_quadratic(features: torch.Tensor, coefficients: torch.Tensor, direction: torch.Tensor) -> torch.Tensor:
    """x^T F x = sum_t c_t (h_t^T x)^2, without forming F."""
    return (coefficients * (features @ direction).square()).sum()


def solve_low_rank(
    features: torch.Tensor, coefficients: torch.Tensor, rhs: torch.Tensor, damping: float | torch.Tensor
) -> torch.Tensor:
    """x = (lambda I + H^T C H)^-1 H^T y, for H = ``features`` (T, L), C = diag(``coefficients``) >= 0,
    y = ``rhs`` (T,) and lambda = ``damping`` > 0.

    Every right-hand side of E-TRPO and REPS lies in the row space of H (eq. 5's gradient is
    H^T u), so x = H^T v with (lambda I + C H H^T) v = y: one T x T solve, O(T^2 L) in all
    (the push-through form of the Woodbury identity). Float64 throughout.
    """
    if not float(damping) > 0:
        raise ValueError(f"damping must be positive, got {float(damping)}")
    gram = features @ features.T
    system = coefficients[:, None] * gram
    system.diagonal().add_(damping)
    return features.T @ torch.linalg.solve(system, rhs)


def solve_low_rank_pinv(
    features: torch.Tensor, coefficients: torch.Tensor, rhs: torch.Tensor, rcond: float
) -> torch.Tensor:
    """x = F^+ H^T y, the minimum-norm solution of F x = H^T y for F = H^T C H, H = ``features``
    (T, L), C = diag(``coefficients``) > 0, y = ``rhs`` (T,): the natural gradient F^+ g of a
    singular Fisher matrix (rank <= T << L), in the row space of H.

    With A = C^1/2 H, F^+ A^T = A^+ = A^T (A A^T)^+, so x = H^T C^1/2 K^+ C^-1/2 y with the T x T
    K = C^1/2 H H^T C^1/2 (same non-zero spectrum as F); eigenvalues of K below ``rcond`` x its
    largest are treated as zero (as numpy's pinv does). O(T^2 L), float64.
    """
    if not bool((coefficients > 0).all()):
        raise ValueError("the pseudo-inverse solve needs positive Fisher coefficients")
    root = coefficients.sqrt()
    kernel = root[:, None] * (features @ features.T) * root[None, :]
    inverse = torch.linalg.pinv(kernel, rtol=rcond, hermitian=True)
    return features.T @ (root * (inverse @ (rhs / root)))


# Algorithm 1 lines 5-6: sampling a path and its Q values -------------------------------------------------
@dataclass(frozen=True)
class Path:
    """One path of pi_theta_old through a training sequence (Algorithm 1 line 5), float64.

    ``features`` (T, L) are h(s_t) for the states where a move was made, ``actions`` a_t and
    ``means`` theta_old^T h(s_t) in policy units, ``rewards`` r_t the reward of move a_t (T,).
    """

    features: torch.Tensor
    actions: torch.Tensor
    means: torch.Tensor
    rewards: torch.Tensor

    @property
    def length(self) -> int:
        return self.rewards.shape[0]

    @classmethod
    def concatenate(cls, paths: list[Path]) -> Path:
        """The state-action pairs of several paths as one sample (sums over all of them)."""
        fields = ("features", "actions", "means", "rewards")
        return cls(*(torch.cat([getattr(path, name) for path in paths]) for name in fields))


@torch.no_grad()
def collect_path(env: Any, policy: ELMGaussianPolicy, generator: torch.Generator) -> Path:
    """Reset the (single-episode) env and roll out a_t ~ pi_theta_old(a | s_t) (eq. 4) to its horizon."""
    if env.num_envs != 1:
        raise ValueError(f"Algorithm 1 follows one training sequence at a time; the env has {env.num_envs}")
    obs = env.reset()
    features, actions, means, rewards = [], [], [], []
    for _ in range(env.horizon):
        h = policy.elm(obs)
        mean = policy.mean(h)
        action = mean + policy.sigma * torch.randn(mean.shape, generator=generator, dtype=torch.float64)  # eq. 4
        step = env.step(action * policy.action_scale)  # s_{t+1} ~ P(s_{t+1} | s_t, a_t)
        features.append(h)
        actions.append(action)
        means.append(mean)
        rewards.append(step.reward.to(torch.float64))
        obs = step.obs
        if bool(step.done.all()):
            break
    return Path(torch.cat(features), torch.cat(actions), torch.cat(means), torch.cat(rewards))


class TimeBaseline:
    """b_t: the running mean of Q_t at move t over the sequences seen so far (a state-independent
    baseline: subtracting it keeps the gradient unbiased). The mean is cumulative over the first
    1 / rate sequences, then exponential with weight ``rate``."""

    def __init__(self, horizon: int, rate: float) -> None:
        if not 0.0 < rate <= 1.0:
            raise ValueError(f"baseline rate must lie in (0, 1], got {rate}")
        self.rate = rate
        self.values = torch.zeros(horizon, dtype=torch.float64)
        self.counts = torch.zeros(horizon, dtype=torch.float64)

    def __call__(self, length: int) -> torch.Tensor:
        return self.values[:length].clone()

    def update(self, q: torch.Tensor) -> None:
        n = q.shape[0]
        self.counts[:n] += 1
        weight = torch.maximum(1.0 / self.counts[:n], torch.tensor(self.rate, dtype=torch.float64))
        self.values[:n] += weight * (q - self.values[:n])


def q_values(rewards: torch.Tensor, gamma: float) -> torch.Tensor:
    """Algorithm 1 line 6: Q_t = r_t at the last move, r_t + gamma Q_{t+1} before it."""
    q = torch.empty_like(rewards)
    running = 0.0
    for t in range(rewards.shape[0] - 1, -1, -1):
        running = float(rewards[t]) + gamma * running
        q[t] = running
    return q
