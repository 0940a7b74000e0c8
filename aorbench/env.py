"""The viewpoint-planning problem as a vectorised torch environment (docs/design.md section 1).

B episodes advance together. An episode is one track of one object: the agent starts at a frame,
and each move ``a`` (joint units, 4096 per turn) takes it to the frame of the same track whose
position is nearest to ``p + a``. The state is the naive-Bayes fused belief over the M objects
(TD3 paper eq. 5), computed in log space so that a zero in one frame's belief cannot produce NaN.
The reward is TD3 paper eq. 6 (= PPO-DE eq. 9, E-TRPO section IV-C up to the tie rule, see
:class:`EnvConfig`); the original DQL baseline's margin reward is available too.

An episode stops after ``horizon`` moves (truncation), when its top belief reaches ``threshold``
(termination, TD3 section 2), or when the policy asks to stop; afterwards its belief is frozen,
its reward is 0, and it is no longer ``active``. Only active rows of a :class:`Step` are real
transitions. Episodes are reset explicitly: ``obs = env.reset(mask=done)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, NamedTuple

import torch

from aorbench.config import added_field
from aorbench.tracks import KEY_STRIDE, TrackSet

DISCRETE_MOVES = (-512.0, -256.0, -128.0, -64.0, -32.0, 32.0, 64.0, 128.0, 256.0, 512.0)


@dataclass(frozen=True)
class EnvConfig:
    """How episodes run. Defaults follow the TD3-VTM paper (section 2, 3.3, 4.2.3)."""

    horizon: int = 12
    """T: moves per episode (TD3 and PPO-DE: 12; E-TRPO: 10; original DQL: 5)."""
    threshold: float | None = None
    """Stop once the top fused belief reaches this (TD3 section 4.2.3 trains with 0.99); None: never."""
    actions: Literal["continuous", "discrete"] = "continuous"
    """Continuous moves in [-max_move, max_move], or an index into ``discrete_moves``."""
    max_move: float = 512.0
    """Largest continuous move: 512 units = 45 degrees (tanh x 512 in TD3 and PPO-DE)."""
    discrete_moves: tuple[float, ...] = DISCRETE_MOVES
    """The 10 moves of the original DQL code: +-{pi/64 .. pi/4}."""
    boundary: Literal["clip", "wrap"] = "clip"
    """A target beyond the track: nearest available pose (E-TRPO IV-D) or wrapped around the
    track's range as the original DQL code does."""
    reward: Literal["entropy", "margin"] = "entropy"
    """``entropy``: TD3 eq. 6; ``margin``: original DQL, +scale*(top1-top2) if right, -scale if wrong."""
    entropy_tie: Literal["zero", "positive"] = "zero"
    """Reward of a right prediction whose entropy did not change: TD3 eq. 6 and PPO eq. 9 give 0
    (strict decrease needed); E-TRPO section IV-C gives +1 (H_t <= H_{t-1})."""
    margin_scale: float = 10.0
    """Scale of the margin reward (original DQL: 10)."""
    out_of_range: Literal["clip", "error"] = "clip"
    """A continuous move outside [-max_move, max_move]: clipped (Gaussian policies sample past the
    bound), or an error."""
    belief_floor: float = 1e-18
    """Frame beliefs, and the fused belief after each update, are floored here: an exact zero
    stays finite in log space, and an object ruled out by many views stays recoverable. At 1e-18
    the fusion's exponentials stay clear of float32's denormal range (exp(-83) at worst), where
    exp() runs ~50x slower; argmax and the reward are unaffected unless every object is floored."""
    revisits: Literal["fuse", "no_evidence"] = "fuse"
    """A frame already fused in this episode (the start included): ``fuse`` multiplies its belief
    in again, as the papers' eq. 5 does at every step (its evidence counts twice, so a policy
    pushing against a track end grows confidently wrong); ``no_evidence`` leaves the fused belief
    unchanged (naive Bayes over the distinct views of the episode)."""
    state: Literal["belief", "belief+position", "belief+history"] = "belief"
    """The observation a method sees. ``belief``: the fused belief alone (the papers' state, M
    values); ``belief+position``: the belief and the normalised position within the track,
    (p - p_min) / (p_max - p_min) in [0, 1] (M + 1); ``belief+history``: the belief and the last
    ``history_length`` moves, newest first, each as (move / max_move + 1) / 2 in [0, 1] and
    whether it changed the frame (1) or not (0) (M + 2m; a slot before the first move reads as a
    zero move that changed nothing: 0.5, 0). The methods are unchanged: they only see a larger
    ``observation_dim``."""
    history_length: int = 4
    """m: the moves ``state="belief+history"`` remembers."""
    starts: Literal["every_frame", "first_frame"] = added_field("every_frame")
    """Where :meth:`ViewpointPlanningVecEnv.reset` starts an episode unless told: at a frame drawn
    uniformly from every frame of the split, or at the first frame (in time) of a track drawn
    uniformly (E-TRPO Algorithm 1 line 4: s_0 from the first frame of each training sequence).
    Evaluations pass their starts explicitly (``EvalConfig.starts``), so this is the training rule.
    Left out of stored configs at its default (:func:`aorbench.config.added_field`)."""

    def __post_init__(self) -> None:
        if self.horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {self.horizon}")
        if self.threshold is not None and not 0.0 < self.threshold <= 1.0:
            raise ValueError(f"threshold must lie in (0, 1], got {self.threshold}")
        if self.max_move <= 0:
            raise ValueError(f"max_move must be positive, got {self.max_move}")
        if len(self.discrete_moves) < 1:
            raise ValueError("discrete_moves must not be empty")
        if not 0.0 < self.belief_floor < 1e-3:
            raise ValueError(f"belief_floor must lie in (0, 1e-3), got {self.belief_floor}")
        if self.history_length < 1:
            raise ValueError(f"history_length must be >= 1, got {self.history_length}")

    @property
    def extra_observation_dim(self) -> int:
        """Observation values besides the M beliefs, by ``state``."""
        return {"belief": 0, "belief+position": 1, "belief+history": 2 * self.history_length}[self.state]


@dataclass(frozen=True)
class Step:
    """Result of one vectorised step; every field has leading dimension B."""

    obs: torch.Tensor
    """(B, D) observation after the move: the fused belief (D = M) or its encoding with
    ``EnvConfig.state`` (frozen for stopped episodes)."""
    reward: torch.Tensor
    """(B,) float32; 0 for inactive rows."""
    terminated: torch.Tensor
    """(B,) bool: the threshold was reached by this move."""
    truncated: torch.Tensor
    """(B,) bool: this move was the horizon-th."""
    active: torch.Tensor
    """(B,) bool: the episode was running when the step began (a real transition)."""

    @property
    def done(self) -> torch.Tensor:
        return self.terminated | self.truncated


#: log of EnvConfig.belief_floor's default; fused log beliefs are floored here too.
DEFAULT_LOG_FLOOR = math.log(1e-18)


class Fused(NamedTuple):
    """A fused belief in both forms, and its argmax (the prediction)."""

    log_belief: torch.Tensor
    belief: torch.Tensor
    prediction: torch.Tensor


def fuse(log_belief: torch.Tensor, log_frame_belief: torch.Tensor, log_floor: float = DEFAULT_LOG_FLOOR) -> Fused:
    """Naive-Bayes fusion (TD3 eq. 5), normalised product of beliefs in log space.

    One pass of each elementwise op serves the log belief, the belief and the prediction. Both
    forms are floored at ``log_floor`` (as frame beliefs are): an object ruled out by many views
    stays recoverable, and exp() never meets the denormal range, where it is ~50x slower.
    """
    combined = log_belief + log_frame_belief
    top, prediction = combined.max(dim=-1, keepdim=True)
    unnormalised = (combined - top).exp_()
    total = unnormalised.sum(dim=-1, keepdim=True)
    fused_log = combined.sub_(top + total.log()).clamp_min_(log_floor)
    fused = unnormalised.div_(total).clamp_min_(math.exp(log_floor))
    return Fused(fused_log, fused, prediction.squeeze(-1))


def entropy(log_belief: torch.Tensor, belief: torch.Tensor | None = None) -> torch.Tensor:
    """Shannon entropy (nats) of normalised log beliefs; finite because logs are floored."""
    if belief is None:
        belief = log_belief.exp()
    return -torch.linalg.vecdot(belief, log_belief)


def entropy_reward(
    correct: torch.Tensor, entropy_before: torch.Tensor, entropy_after: torch.Tensor, tie: str
) -> torch.Tensor:
    """TD3 eq. 6: -1 if wrong; +1 if right and entropy decreased; 0 if right and it rose.

    ``tie`` decides an unchanged entropy: "zero" (TD3, PPO-DE) or "positive" (E-TRPO).
    """
    decreased = entropy_after < entropy_before if tie == "zero" else entropy_after <= entropy_before
    right = torch.where(decreased, 1.0, 0.0)
    return torch.where(correct, right, -1.0).to(torch.float32)


def margin_reward(correct: torch.Tensor, belief: torch.Tensor, scale: float) -> torch.Tensor:
    """Original DQL reward: scale * (top-1 minus top-2 belief) if right, -scale if wrong."""
    top2 = belief.topk(2, dim=-1).values
    return torch.where(correct, scale * (top2[:, 0] - top2[:, 1]), -scale).to(torch.float32)


def nearest_frames(tracks: TrackSet, track: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Flat index of the frame of ``track`` whose position is nearest to ``target`` (float64).

    Ties go to the lower position, as ``argmin |p - target|`` over position-sorted frames does.
    """
    keys = track.to(torch.float64) * KEY_STRIDE + target
    upper = torch.searchsorted(tracks.search_keys, keys)
    first = tracks.track_start[track]
    last = first + tracks.track_length[track] - 1
    upper = torch.minimum(torch.maximum(upper, first), last)
    lower = torch.maximum(upper - 1, first)
    take_lower = (target - tracks.positions[lower]).abs() <= (tracks.positions[upper] - target).abs()
    return torch.where(take_lower, lower, upper)


class ViewpointPlanningVecEnv:
    """B parallel viewpoint-planning episodes over one :class:`TrackSet`.

    Declares what a learning method may see: ``observation_dim``, ``action_kind``,
    ``action_low``/``action_high`` (continuous) or ``n_actions`` (discrete), ``horizon``,
    ``num_envs``. Everything else (tracks, labels, positions) is there for the evaluator, the
    baselines and the oracle.
    """

    def __init__(self, tracks: TrackSet, config: EnvConfig, num_envs: int, seed: int = 0) -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.tracks = tracks
        self.config = config
        self.num_envs = num_envs
        self.generator = torch.Generator().manual_seed(seed)
        self.moves = torch.tensor(config.discrete_moves, dtype=torch.float64)
        self.track = torch.zeros(num_envs, dtype=torch.int64)
        self.frame = torch.zeros(num_envs, dtype=torch.int64)
        self.t = torch.zeros(num_envs, dtype=torch.int64)
        self.done = torch.ones(num_envs, dtype=torch.bool)
        self.log_floor = math.log(config.belief_floor)
        self.log_belief = torch.zeros(num_envs, tracks.n_classes)
        self.belief = torch.zeros(num_envs, tracks.n_classes)
        self.entropy = torch.zeros(num_envs)
        # revisits="no_evidence": which frames of its track each episode has fused (offset in the track).
        seen_width = int(tracks.track_length.max()) if config.revisits == "no_evidence" else 0
        self.seen = torch.zeros(num_envs, seen_width, dtype=torch.bool)
        # state="belief+history": the last m moves (encoded) and whether each changed the frame, newest first.
        self.history_moves = torch.full((num_envs, config.history_length), 0.5)
        self.history_changed = torch.zeros(num_envs, config.history_length)
        self.first_frames: torch.Tensor | None = tracks.first_frames() if config.starts == "first_frame" else None
        self.reset()

    # What a method may see -------------------------------------------------------------------
    @property
    def observation_dim(self) -> int:
        return self.tracks.n_classes + self.config.extra_observation_dim

    @property
    def action_kind(self) -> str:
        return self.config.actions

    @property
    def action_low(self) -> float:
        return -self.config.max_move

    @property
    def action_high(self) -> float:
        return self.config.max_move

    @property
    def n_actions(self) -> int:
        return len(self.config.discrete_moves)

    @property
    def horizon(self) -> int:
        return self.config.horizon

    # Episode state ---------------------------------------------------------------------------
    @property
    def position(self) -> torch.Tensor:
        return self.tracks.positions[self.frame]

    @property
    def label(self) -> torch.Tensor:
        return self.tracks.track_label[self.track]

    def observation(self) -> torch.Tensor:
        """(B, D) what a method sees: the belief, encoded by ``EnvConfig.state``."""
        if self.config.state == "belief":
            return self.belief
        if self.config.state == "belief+position":
            low, high = self.tracks.track_min[self.track], self.tracks.track_max[self.track]
            where = (self.position - low) / (high - low).clamp_min(1e-9)
            return torch.cat([self.belief, where.to(self.belief.dtype)[:, None]], dim=1)
        history = torch.stack([self.history_moves, self.history_changed], dim=2).reshape(self.num_envs, -1)
        return torch.cat([self.belief, history], dim=1)

    def _mark_seen(self, rows: torch.Tensor, frames: torch.Tensor) -> None:
        offset = frames - self.tracks.track_start[self.tracks.frame_track[frames]]
        self.seen[rows, offset] = True

    def reset(self, mask: torch.Tensor | None = None, start_frames: torch.Tensor | None = None) -> torch.Tensor:
        """Start new episodes; return the (B, M) observation of every episode.

        ``mask`` (B,) bool selects the episodes to reset (default: all). ``start_frames`` gives
        their flat starting frame indices (one per selected episode); by default each starts at
        a frame drawn uniformly from all frames of the split, or (``EnvConfig.starts`` =
        "first_frame") at the first frame of a track drawn uniformly.
        """
        rows = torch.arange(self.num_envs) if mask is None else mask.nonzero().squeeze(1)
        if rows.numel():
            if start_frames is None and self.config.starts == "first_frame":
                track = torch.randint(self.tracks.n_tracks, (rows.numel(),), generator=self.generator)
                start_frames = self.first_frames[track]
            elif start_frames is None:
                start_frames = torch.randint(self.tracks.n_frames, (rows.numel(),), generator=self.generator)
            elif start_frames.shape != rows.shape:
                raise ValueError(f"start_frames has shape {tuple(start_frames.shape)}, expected {tuple(rows.shape)}")
            start_frames = start_frames.to(torch.int64)
            log_belief, belief, _ = fuse(
                torch.zeros(rows.numel(), self.tracks.n_classes), self.tracks.log_beliefs[start_frames], self.log_floor
            )
            # Out of place: observations returned earlier (e.g. a Step's obs) must not change.
            self.frame = self.frame.index_put((rows,), start_frames)
            self.track = self.track.index_put((rows,), self.tracks.frame_track[start_frames])
            self.t = self.t.index_put((rows,), torch.zeros_like(rows))
            self.log_belief = self.log_belief.index_put((rows,), log_belief)
            self.belief = self.belief.index_put((rows,), belief)
            self.entropy = self.entropy.index_put((rows,), entropy(log_belief, belief))
            self.done = self.done.index_put((rows,), self._confident(belief))
            if self.config.revisits == "no_evidence":
                self.seen[rows] = False
                self._mark_seen(rows, start_frames)
            if self.config.state == "belief+history":
                self.history_moves = self.history_moves.index_put((rows,), torch.tensor(0.5))
                self.history_changed = self.history_changed.index_put((rows,), torch.tensor(0.0))
        return self.observation()

    def _confident(self, belief: torch.Tensor) -> torch.Tensor:
        if self.config.threshold is None:
            return torch.zeros(belief.shape[0], dtype=torch.bool)
        return belief.amax(dim=-1) >= self.config.threshold

    def moves_of(self, actions: torch.Tensor) -> torch.Tensor:
        """Joint moves (B,) float64 of a batch of actions, checked against the action space."""
        if self.config.actions == "discrete":
            index = actions.reshape(-1)
            if index.dtype.is_floating_point or index.dtype == torch.bool:
                raise ValueError(f"discrete actions must be integer indices, got {index.dtype}")
            if index.numel() and (index.min() < 0 or index.max() >= self.n_actions):
                raise ValueError(f"discrete action outside 0..{self.n_actions - 1}")
            return self.moves[index]
        move = actions.reshape(-1).to(torch.float64)
        if torch.isnan(move).any():
            raise ValueError("continuous action is NaN")
        limit = self.config.max_move
        if self.config.out_of_range == "error" and (move.abs() > limit).any():
            raise ValueError(f"continuous action outside [-{limit:g}, {limit:g}]")
        return move.clamp(-limit, limit)

    def frames_after(self, move: torch.Tensor) -> torch.Tensor:
        """Flat index of the frame each episode would see after ``move`` (B,) float64."""
        target = self.position + move
        if self.config.boundary == "wrap":
            low, high = self.tracks.track_min[self.track], self.tracks.track_max[self.track]
            span = (high - low).clamp_min(1e-9)
            # Only targets beyond the range wrap: one exactly at the maximum keeps the last frame
            # (remainder(high - low, span) = 0 would send it to the first).
            outside = (target < low) | (target > high)
            target = torch.where(outside, low + torch.remainder(target - low, span), target)
        return nearest_frames(self.tracks, self.track, target)

    def _remember(self, move: torch.Tensor, changed: torch.Tensor, active: torch.Tensor) -> None:
        """Shift the move history of the active episodes and put this move first."""
        encoded = (move / self.config.max_move).clamp(-1.0, 1.0).to(torch.float32).add(1.0).div(2.0)
        moves = torch.cat([encoded[:, None], self.history_moves[:, :-1]], dim=1)
        flags = torch.cat([changed.to(torch.float32)[:, None], self.history_changed[:, :-1]], dim=1)
        self.history_moves = torch.where(active[:, None], moves, self.history_moves)
        self.history_changed = torch.where(active[:, None], flags, self.history_changed)

    def step(self, actions: torch.Tensor, stop: torch.Tensor | None = None) -> Step:
        """Move every running episode by its action; ``stop`` (B,) bool ends episodes instead."""
        move = self.moves_of(actions)
        if move.shape[0] != self.num_envs:
            raise ValueError(f"got {move.shape[0]} actions for {self.num_envs} episodes")
        if stop is not None:
            self.done = self.done | stop
        active = ~self.done
        frame = self.frames_after(move)
        evidence = self.tracks.log_beliefs[frame]
        if self.config.revisits == "no_evidence":
            # A frame fused before in this episode adds nothing: fusing log 1 = 0 keeps the belief.
            rows = torch.arange(self.num_envs)
            revisit = self.seen[rows, frame - self.tracks.track_start[self.track]]
            evidence = torch.where(revisit[:, None], 0.0, evidence)
            self._mark_seen(rows[active], frame[active])
        if self.config.state == "belief+history":
            self._remember(move, frame != self.frame, active)
        log_belief, belief, prediction = fuse(self.log_belief, evidence, self.log_floor)
        new_entropy = entropy(log_belief, belief)
        correct = prediction == self.label
        if self.config.reward == "entropy":
            reward = entropy_reward(correct, self.entropy, new_entropy, self.config.entropy_tie)
        else:
            reward = margin_reward(correct, belief, self.config.margin_scale)

        if bool(active.all()):  # the common case in training: skip the masked merges
            self.frame, self.log_belief, self.belief, self.entropy = frame, log_belief, belief, new_entropy
        else:
            keep = active[:, None]
            self.frame = torch.where(active, frame, self.frame)
            self.log_belief = torch.where(keep, log_belief, self.log_belief)
            self.belief = torch.where(keep, belief, self.belief)
            self.entropy = torch.where(active, new_entropy, self.entropy)
        self.t = self.t + active
        truncated = active & (self.t >= self.config.horizon)
        terminated = active & self._confident(self.belief)
        self.done = self.done | truncated | terminated
        return Step(
            obs=self.observation(),
            reward=torch.where(active, reward, 0.0),
            terminated=terminated,
            truncated=truncated,
            active=active,
        )
