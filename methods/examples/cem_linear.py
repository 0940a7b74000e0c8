"""Example method: the cross-entropy method over a linear policy of three belief features.

A complete method in one small module, following the contract of :mod:`methods`; it is the
README's "add your own method" example and the harness tests train it. The policy moves by
``a = max_move * tanh(w . f(s))`` where ``f(s) = (top-1 belief, top-1 minus top-2 belief,
entropy / log M, 1)``: it can learn, for instance, to move far while the belief is flat and little
once it is peaked. Training is the cross-entropy method (Rubinstein 1999): each iteration draws
``population`` weight vectors from a Gaussian, scores each by the mean return of
``episodes_per_candidate`` episodes (all candidates' episodes run as one batch of the vectorised
environment), and refits the Gaussian to the best ``elite_fraction``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import torch

from aorbench.env import EnvConfig
from aorbench.policy import Policy, register_policy
from aorbench.record import TrainingRecord
from methods import TrainingEnv

N_FEATURES = 4

PAPER = "example method: cross-entropy method (Rubinstein 1999) over a linear policy of belief features"
INTERPRETATIONS: dict[str, str] = {}


@dataclass(frozen=True)
class Config:
    """Cross-entropy method hyper-parameters (none come from a paper: this is an example)."""

    iterations: int = 30
    """Gaussian refits."""
    population: int = 16
    """Weight vectors scored per iteration."""
    episodes_per_candidate: int = 64
    """Episodes averaged into one candidate's score."""
    elite_fraction: float = 0.25
    """Share of the population the Gaussian is refitted to."""
    initial_std: float = 1.0
    """Initial standard deviation of every weight."""
    min_std: float = 0.05
    """Floor of the refitted standard deviation (keeps sampling alive)."""
    horizon: int = 12
    """Moves per training episode (T)."""
    entropy_tie: Literal["zero", "positive"] = "zero"
    """Reward of a right prediction whose entropy did not change (TD3 eq. 6: zero)."""

    def __post_init__(self) -> None:
        for name in ("iterations", "population", "episodes_per_candidate", "horizon"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not 0.0 < self.elite_fraction <= 1.0:
            raise ValueError(f"elite_fraction must lie in (0, 1], got {self.elite_fraction}")
        if self.initial_std <= 0 or self.min_std < 0:
            raise ValueError("initial_std must be positive and min_std non-negative")


VARIANTS: dict[str, dict[str, Any]] = {
    "default": {},
    "tie-positive": {"entropy_tie": "positive"},
}
DEFAULT_VARIANT = "default"

PROFILE_BUDGETS: dict[str, dict[str, Any]] = {
    "smoke": {"iterations": 3, "episodes_per_candidate": 16},
    "quick": {"iterations": 10},
}


def training_budget(config: Config) -> float:
    """Training work (optional in the method contract): episodes run, proportional to time."""
    return config.iterations * config.population * config.episodes_per_candidate


def training_env(config: Config) -> TrainingEnv:
    """Continuous moves, T moves per episode, no threshold; all candidates' episodes in one batch."""
    return TrainingEnv(
        env=EnvConfig(horizon=config.horizon, actions="continuous", entropy_tie=config.entropy_tie),
        num_envs=config.population * config.episodes_per_candidate,
    )


def belief_features(obs: torch.Tensor) -> torch.Tensor:
    """(B, M) beliefs -> (B, 4): top-1, top-1 minus top-2, normalised entropy, 1."""
    top2 = obs.topk(2, dim=-1).values
    entropy = -(obs * obs.clamp_min(1e-30).log()).sum(dim=-1) / math.log(obs.shape[-1])
    return torch.stack([top2[:, 0], top2[:, 0] - top2[:, 1], entropy, torch.ones_like(entropy)], dim=-1)


@register_policy("cem_linear")
class LinearBeliefPolicy(Policy):
    """a = max_move * tanh(w . f(s)), deterministic."""

    action_kind = "continuous"

    def __init__(self, max_move: float, weights: torch.Tensor | None = None) -> None:
        self.max_move = float(max_move)
        self.weights = torch.zeros(N_FEATURES) if weights is None else weights.detach().clone().float()

    def act(self, obs: torch.Tensor, env: Any, generator: torch.Generator) -> torch.Tensor:
        return self.max_move * torch.tanh(belief_features(obs) @ self.weights)

    def config_dict(self) -> dict[str, Any]:
        return {"max_move": self.max_move}

    def tensors(self) -> dict[str, torch.Tensor]:
        return {"weights": self.weights}

    @classmethod
    def from_saved(cls, config: dict[str, Any], tensors: dict[str, torch.Tensor]) -> LinearBeliefPolicy:
        return cls(config["max_move"], tensors["weights"])


@torch.no_grad()
def candidate_returns(env: Any, candidates: torch.Tensor, episodes: int) -> torch.Tensor:
    """Mean return of each weight vector over ``episodes`` episodes of one batched rollout."""
    if env.num_envs != candidates.shape[0] * episodes:
        raise ValueError(f"env has {env.num_envs} episodes, expected {candidates.shape[0]} x {episodes}")
    obs = env.reset()
    rows = candidates.repeat_interleave(episodes, dim=0)
    returns = torch.zeros(env.num_envs)
    for _ in range(env.horizon):
        actions = env.action_high * torch.tanh((belief_features(obs) * rows).sum(dim=-1))
        step = env.step(actions)
        returns += step.reward
        obs = step.obs
    return returns.view(candidates.shape[0], episodes).mean(dim=1)


def train(env: Any, config: Config, seed: int, record: TrainingRecord) -> LinearBeliefPolicy:
    """Cross-entropy method: sample, score, refit to the elites; return the final mean."""
    generator = torch.Generator().manual_seed(seed)
    mean = torch.zeros(N_FEATURES)
    std = torch.full((N_FEATURES,), config.initial_std)
    n_elite = max(1, round(config.elite_fraction * config.population))
    for iteration in range(config.iterations):
        candidates = mean + std * torch.randn(config.population, N_FEATURES, generator=generator)
        scores = candidate_returns(env, candidates, config.episodes_per_candidate)
        elite = candidates[scores.argsort(descending=True, stable=True)[:n_elite]]
        mean = elite.mean(dim=0)
        std = (elite.std(dim=0, correction=0) if n_elite > 1 else std).clamp_min(config.min_std)
        record.log(
            step=(iteration + 1) * config.population * config.episodes_per_candidate,
            episode_reward=scores.mean().item(),
            elite_reward=scores.sort(descending=True).values[:n_elite].mean().item(),
            weight_std=std.mean().item(),
        )
        record.advance()
    return LinearBeliefPolicy(env.action_high, mean)
