"""The one evaluator that scores every method the same way (docs/design.md, the evaluation protocol).

On one arm's test split, from every frame as the starting view (or a seeded subsample), the
policy makes ``horizon`` moves; at every k = 0..T we record the accuracy of argmax(belief) and the
mean belief entropy. k = 0 is single-view recognition. The same classifier beliefs, starting
views and T apply to every method; a stopped episode keeps its frozen belief.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
import pandas as pd
import torch

from aorbench.env import DEFAULT_LOG_FLOOR, EnvConfig, ViewpointPlanningVecEnv, entropy, fuse, nearest_frames
from aorbench.policy import Policy
from aorbench.tracks import TrackSet

BOUNDARY_INTERPRETATION = (
    "Unstated by TD3-VTM and PPO-DE. The common protocol takes the nearest available pose for a target beyond the "
    "track (E-TRPO IV-D), and the methods train under the same rule; boundary='wrap' is the original code's rule "
    "(a target wraps around the track's range). It matters on synth: a policy that sees only the belief cannot know "
    "where on the track it is, and under nearest-pose every constant move runs into the track's end (k = 12 on "
    "synth's left arm: constant moves of 64-512 units 0.50-0.63, random 0.68), so learned policies trail random "
    "there; under wrap constant moves of 128-400 units score 0.79 against random's 0.74."
)
"""Why :attr:`EvalConfig.boundary` is ``clip``: written once, here beside the protocol; the report's
protocol row and the ``INTERPRETATIONS["boundary"]`` of the methods that train under the protocol's
rule cite it."""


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
    starts: Literal["every_frame", "first_frame"] = "every_frame"
    """Starting views: every frame of the test split (TD3 and PPO-DE), or the first frame (in time)
    of each test track, as E-TRPO V-C describes ("k = 0 ... the first frame of the test video
    instance"); ``max_starts`` subsamples either."""
    revisits: Literal["fuse", "no_evidence"] = "fuse"
    """A frame already fused in the episode: fused again, or no evidence (``EnvConfig.revisits``)."""
    state: Literal["belief", "belief+position", "belief+history"] = "belief"
    """The observation the policy sees (``EnvConfig.state``); must be the one it was trained on."""
    history_length: int = 4
    """m of ``state="belief+history"`` (``EnvConfig.history_length``)."""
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
    Whatever this is, the harness scores every learned run's final policy on the validation split
    once (:meth:`TrainingRecord.validate_final`): the last row of the curve. Budgets,
    hyper-parameters and the why-studies' best planner are chosen on these scores, never on the
    test split."""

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


def first_frames(tracks: TrackSet) -> torch.Tensor:
    """(N,) flat index of each track's first frame in time (smallest frame id), in track order."""
    order = np.lexsort((tracks.frame_id, tracks.frame_track.numpy()))
    return torch.from_numpy(order[tracks.track_start.numpy()].astype(np.int64))


def start_frames(tracks: TrackSet, config: EvalConfig) -> torch.Tensor:
    """Every frame of the split (or each track's first frame), or a seeded subsample of ``max_starts`` (sorted)."""
    candidates = torch.arange(tracks.n_frames) if config.starts == "every_frame" else first_frames(tracks)
    if config.max_starts is None or config.max_starts >= candidates.numel():
        return candidates
    generator = torch.Generator().manual_seed(config.seed)
    return candidates[torch.randperm(candidates.numel(), generator=generator)[: config.max_starts]].sort().values


def env_config_for(policy: Policy, config: EvalConfig) -> EnvConfig:
    return EnvConfig(
        horizon=config.horizon,
        threshold=config.threshold,
        actions=policy.action_kind,
        boundary=config.boundary,
        revisits=config.revisits,
        state=config.state,
        history_length=config.history_length,
    )


class FusionCeiling(Policy):
    """A label-free reference level, not a planner: after k >= 1 moves it fuses a set of views of
    the start's track that no policy of the protocol could be sure to reach (every frame of the
    track, or k + 1 views spread evenly over it), chosen without reading the label.

    :func:`evaluate` scores it under the same starting views, per-k table and revisit rule as a
    policy: at k = 0 it recognises from the start view alone (every method's k = 0); from k = 1 on
    it fuses :meth:`views` of the start's track, from a uniform prior, in the order given. Under
    ``revisits="no_evidence"`` a frame that appears twice in the views is fused once. The protocol's
    ``threshold`` does not apply (nothing moves), nor do ``boundary`` or ``state`` (no move is
    made and no observation is read). It makes no moves: :meth:`act` raises.
    """

    ceiling: ClassVar[bool] = True

    def act(self, obs: torch.Tensor, env: Any, generator: torch.Generator) -> torch.Tensor:
        raise TypeError(f"{type(self).__name__} is a fusion ceiling: it makes no moves (evaluate() scores it)")

    @abc.abstractmethod
    def views(self, tracks: TrackSet, track: torch.Tensor, k: int) -> torch.Tensor:
        """(N, V) flat frame indices fused after k moves for each track index in ``track`` (N,);
        -1 pads rows with fewer views."""


def fuse_views(tracks: TrackSet, views: torch.Tensor, revisits: str, log_floor: float = DEFAULT_LOG_FLOOR):
    """Fuse (N, V) flat frame indices (-1: none) from a uniform prior, column by column as the
    environment fuses moves (:func:`aorbench.env.fuse`); ``revisits="no_evidence"`` fuses a frame
    repeated in a row once. Returns the fused (N, M) log belief and belief."""
    n = views.shape[0]
    log_belief = torch.zeros(n, tracks.n_classes)
    belief = torch.full((n, tracks.n_classes), 1.0 / tracks.n_classes)
    for column in range(views.shape[1]):
        frames = views[:, column]
        present = frames >= 0
        if revisits == "no_evidence" and column > 0:
            present = present & ~(views[:, :column] == frames[:, None]).any(dim=1)
        evidence = torch.where(present[:, None], tracks.log_beliefs[frames.clamp_min(0)], 0.0)
        fused_log, fused, _ = fuse(log_belief, evidence, log_floor)
        log_belief = torch.where(present[:, None], fused_log, log_belief)
        belief = torch.where(present[:, None], fused, belief)
    return log_belief, belief


def _evaluate_ceiling(ceiling: FusionCeiling, tracks: TrackSet, config: EvalConfig, starts: torch.Tensor) -> Evaluation:
    """The per-start outcomes of a fusion ceiling: the start view at k = 0, then its views."""
    env_config = env_config_for(ceiling, config)
    log_floor = math.log(env_config.belief_floor)
    start_track = tracks.frame_track[starts]
    labels = tracks.track_label[start_track]
    correct = np.zeros((starts.numel(), config.horizon + 1), dtype=bool)
    entropies = np.zeros((starts.numel(), config.horizon + 1), dtype=np.float32)
    log_belief, belief = fuse_views(tracks, starts[:, None], config.revisits, log_floor)
    correct[:, 0] = (log_belief.argmax(-1) == labels).numpy()
    entropies[:, 0] = entropy(log_belief, belief).numpy()
    every_track = torch.arange(tracks.n_tracks)
    previous = None
    for k in range(1, config.horizon + 1):
        # The views depend on the track alone: fuse once per track (once for all k where they do
        # not change with k), then read each start's.
        views = ceiling.views(tracks, every_track, k)
        if previous is None or not torch.equal(views, previous):
            log_belief, belief = fuse_views(tracks, views, config.revisits, log_floor)
            previous = views
        correct[:, k] = (log_belief.argmax(-1) == tracks.track_label).numpy()[start_track.numpy()]
        entropies[:, k] = entropy(log_belief, belief).numpy()[start_track.numpy()]
    return Evaluation(correct=correct, entropy=entropies, start_frames=starts.numpy())


def every_frame_views(tracks: TrackSet, track: torch.Tensor) -> torch.Tensor:
    """(N, L) every frame of each track, in position order; -1 pads shorter tracks (L: the longest)."""
    lengths = tracks.track_length[track]
    offsets = torch.arange(int(lengths.max()) if track.numel() else 0)
    frames = tracks.track_start[track][:, None] + offsets[None, :]
    return torch.where(offsets[None, :] < lengths[:, None], frames, -1)


def even_sweep_views(tracks: TrackSet, track: torch.Tensor, k: int) -> torch.Tensor:
    """(N, k + 1) the frames nearest to k + 1 positions spread evenly over each track's range,
    its lowest position to its highest: low + i (high - low) / k, i = 0..k."""
    low, high = tracks.track_min[track], tracks.track_max[track]
    share = torch.arange(k + 1, dtype=torch.float64) / k
    targets = low[:, None] + share[None, :] * (high - low)[:, None]
    rows = track[:, None].expand_as(targets)
    return nearest_frames(tracks, rows.reshape(-1), targets.reshape(-1)).reshape(targets.shape)


Observer = Callable[[int, ViewpointPlanningVecEnv, slice], None]
"""``observer(k, env, rows)``: called after the reset (k = 0) and after every move k = 1..T of each
batch, with the batch's environment and its rows among the starts (as SB3's
``evaluate_policy(callback=...)``); it reads the env (``belief``, ``position``, ...) and must not
step it."""


@torch.no_grad()
def evaluate(
    policy: Policy,
    tracks: TrackSet,
    config: EvalConfig = EvalConfig(),
    starts: torch.Tensor | None = None,
    observer: Observer | None = None,
) -> Evaluation:
    """Run ``policy`` from every starting view of ``tracks`` and record accuracy and entropy per k.

    ``starts`` (flat frame indices) replaces the protocol's starting views (:func:`start_frames`);
    ``observer`` sees every step (the figures' example tracks and the data set summary use it).
    """
    starts = (start_frames(tracks, config) if starts is None else starts).repeat(config.repeats)  # repeats passes
    if isinstance(policy, FusionCeiling):
        return _evaluate_ceiling(policy, tracks, config, starts)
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
        if observer is not None:
            observer(0, env, rows)
        for k in range(1, config.horizon + 1):
            actions = policy.act(obs, env, generator)
            step = env.step(actions, stop=policy.wants_stop(obs, env))
            obs = step.obs
            correct[rows, k] = (env.log_belief.argmax(-1) == env.label).numpy()
            entropies[rows, k] = env.entropy.numpy()
            if observer is not None:
                observer(k, env, rows)
    return Evaluation(correct=correct, entropy=entropies, start_frames=starts.numpy())
