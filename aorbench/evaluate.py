"""The one evaluator that scores every method the same way (DESIGN.md section 4).

On one arm's test split, from every frame as the starting view (or a seeded subsample), the
policy makes ``horizon`` moves; at every k = 0..T we record the accuracy of argmax(belief) and the
mean belief entropy. k = 0 is single-view recognition. The same classifier beliefs, starting
views and T apply to every method; a stopped episode keeps its frozen belief.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import pandas as pd
import torch

from aorbench.env import EnvConfig, ViewpointPlanningVecEnv
from aorbench.policy import Policy
from aorbench.tracks import TrackSet


@dataclass(frozen=True)
class EvalConfig:
    """The evaluation protocol shared by every method."""

    horizon: int = 12
    """T moves from each start (TD3 and PPO-DE figures go to 12)."""
    threshold: float | None = None
    """Stop an episode once its top belief reaches this; None keeps all methods at T moves."""
    boundary: Literal["clip", "wrap"] = "clip"
    """Targets beyond a track take the nearest available pose (E-TRPO IV-D), or wrap around the
    track's range as in the original code."""
    max_starts: int | None = None
    """Evaluate from a seeded subsample of this many starting frames; None: every frame."""
    seed: int = 0
    """Seeds the subsample and any stochastic policy."""
    batch_size: int = 8192
    """Episodes evaluated together."""
    repeats: int = 1
    """Passes over the same starting views, a stochastic policy drawing afresh in each (one
    generator throughout); the per-k table averages all passes, and ``n_starts`` counts them.
    E-TRPO (sec. V-C) averages its random strategy over 20 repeats: the harness evaluates the
    random baselines with 20. A deterministic policy gives the same numbers with any value."""
    validate_every: int = 0
    """During training, evaluate the current policy on the VALIDATION split every this many steps
    of the method's training record (its ``step`` column: transitions for TD3-VTM, iterations for
    PPO-DE; 0: never), with this protocol; logged as ``val_accuracy`` (k = T) and
    ``val_mean_accuracy`` (mean over k = 1..T) columns (:meth:`TrainingRecord.checkpoint`).
    Budgets and hyper-parameters are chosen on these curves, never on the test split."""

    def __post_init__(self) -> None:
        if self.horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {self.horizon}")
        if self.max_starts is not None and self.max_starts < 1:
            raise ValueError(f"max_starts must be >= 1, got {self.max_starts}")
        if self.batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {self.batch_size}")
        if self.repeats < 1:
            raise ValueError(f"repeats must be >= 1, got {self.repeats}")
        if self.boundary not in ("clip", "wrap"):
            raise ValueError(f"boundary must be 'clip' or 'wrap', got {self.boundary!r}")


@dataclass(frozen=True)
class Evaluation:
    """Per-start outcomes of one evaluation; ``table`` is the tidy per-k summary."""

    correct: np.ndarray
    """(n_starts, T+1) bool: argmax of the fused belief is the true object after k moves."""
    entropy: np.ndarray
    """(n_starts, T+1) float32: entropy (nats) of the fused belief after k moves."""
    start_frames: np.ndarray
    """(n_starts,) flat frame index of each start in the TrackSet."""

    @property
    def table(self) -> pd.DataFrame:
        """One row per k: ``k, accuracy, entropy, n_starts``."""
        horizon = self.correct.shape[1] - 1
        return pd.DataFrame(
            {
                "k": np.arange(horizon + 1),
                "accuracy": self.correct.mean(axis=0),
                "entropy": self.entropy.mean(axis=0).astype(np.float64),
                "n_starts": self.correct.shape[0],
            }
        )


def start_frames(tracks: TrackSet, config: EvalConfig) -> torch.Tensor:
    """Every frame of the split, or a seeded subsample of ``max_starts`` (sorted)."""
    if config.max_starts is None or config.max_starts >= tracks.n_frames:
        return torch.arange(tracks.n_frames)
    generator = torch.Generator().manual_seed(config.seed)
    return torch.randperm(tracks.n_frames, generator=generator)[: config.max_starts].sort().values


def env_config_for(policy: Policy, config: EvalConfig) -> EnvConfig:
    return EnvConfig(
        horizon=config.horizon, threshold=config.threshold, actions=policy.action_kind, boundary=config.boundary
    )


@torch.no_grad()
def evaluate(policy: Policy, tracks: TrackSet, config: EvalConfig = EvalConfig()) -> Evaluation:
    """Run ``policy`` from every starting view of ``tracks`` and record accuracy and entropy per k."""
    starts = start_frames(tracks, config).repeat(config.repeats)  # EvalConfig.repeats passes
    env_config = env_config_for(policy, config)
    generator = torch.Generator().manual_seed(config.seed)
    correct = np.zeros((starts.numel(), config.horizon + 1), dtype=bool)
    entropies = np.zeros((starts.numel(), config.horizon + 1), dtype=np.float32)
    for begin in range(0, starts.numel(), config.batch_size):
        batch = starts[begin : begin + config.batch_size]
        env = ViewpointPlanningVecEnv(tracks, env_config, num_envs=batch.numel(), seed=config.seed)
        obs = env.reset(start_frames=batch)
        rows = slice(begin, begin + batch.numel())
        correct[rows, 0] = (env.log_belief.argmax(-1) == env.label).numpy()
        entropies[rows, 0] = env.entropy.numpy()
        for k in range(1, config.horizon + 1):
            actions = policy.act(obs, env, generator)
            step = env.step(actions, stop=policy.wants_stop(obs, env))
            obs = step.obs
            correct[rows, k] = (env.log_belief.argmax(-1) == env.label).numpy()
            entropies[rows, k] = env.entropy.numpy()
    return Evaluation(correct=correct, entropy=entropies, start_frames=starts.numpy())
