"""Baselines behind the same :class:`~aorbench.policy.Policy` interface as the methods.

- :class:`SingleView`: no move; recognition from the first view alone (k = 0 at every k).
- :class:`RandomContinuous`: a uniform move in [-512, 512] (TD3 4.3.1.2, E-TRPO V-C).
- :class:`RandomDiscrete`: a uniform choice of the 10 discrete moves (the original DQL code).
- :class:`RandomFullMove`: the largest move (512), its sign uniform: what a Gaussian policy whose
  sigma has exploded far beyond 512 does once the environment clamps its action (none of the
  papers has it; this suite's, to tell such a policy from a learned one).
- :class:`Sequential`: the next adjacent frame in one direction (TD3 4.3.1.2, E-TRPO V-C).
- :class:`Constant`: the same move at every step (one member per size and sign of a grid).
- :func:`blind_family`: every blind policy above (constant moves on a grid over [-512, 512], the
  sequential step both ways, uniform random continuous and discrete, random full moves);
  :func:`choose_blind` picks the member with the highest validation score (the harness's
  ``best_blind`` runs it on the validation split under each setting's protocol).
- :class:`EveryFrame`, :class:`EvenSweep`: label-free ceilings (not planners): fusing every frame
  of the start's track, and fusing k + 1 views spread evenly over it (an ideal open-loop sweep).
- :class:`Oracle`: CHEATS. Peeks at the candidate next frames and takes the move that most raises
  the true object's belief; an upper bound on what greedy planning could gain on the data.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import torch

from aorbench.env import ViewpointPlanningVecEnv, fuse
from aorbench.evaluate import FusionCeiling, even_sweep_views, every_frame_views
from aorbench.policy import Policy, register_policy
from aorbench.tracks import KEY_STRIDE, TrackSet


@register_policy("single_view")
class SingleView(Policy):
    """Recognise from the starting view only: every episode stops before its first move."""

    def act(self, obs: torch.Tensor, env: ViewpointPlanningVecEnv, generator: torch.Generator) -> torch.Tensor:
        return torch.zeros(env.num_envs)

    def wants_stop(self, obs: torch.Tensor, env: ViewpointPlanningVecEnv) -> torch.Tensor:
        return torch.ones(env.num_envs, dtype=torch.bool)


@register_policy("random_continuous")
class RandomContinuous(Policy):
    """A move drawn uniformly from [action_low, action_high] (+-45 degrees)."""

    def act(self, obs: torch.Tensor, env: ViewpointPlanningVecEnv, generator: torch.Generator) -> torch.Tensor:
        unit = torch.rand(env.num_envs, generator=generator, dtype=torch.float64)
        return env.action_low + unit * (env.action_high - env.action_low)


@register_policy("random_full_move")
class RandomFullMove(Policy):
    """A move of the full range, action_low or action_high, each with probability 1/2.

    PPO-DE's fixed entropy coefficients c = 0.3 and 0.5 drive sigma to thousands of joint units
    (fig. 3's 'explosion'); clamped to [-512, 512], nearly every action is then +-512. This is that
    policy without a network, so that its accuracy is not read as planning."""

    def act(self, obs: torch.Tensor, env: ViewpointPlanningVecEnv, generator: torch.Generator) -> torch.Tensor:
        high = torch.rand(env.num_envs, generator=generator) < 0.5
        return torch.where(high, float(env.action_high), float(env.action_low)).to(torch.float64)


@register_policy("random_discrete")
class RandomDiscrete(Policy):
    """One of the discrete moves, uniformly."""

    action_kind = "discrete"

    def act(self, obs: torch.Tensor, env: ViewpointPlanningVecEnv, generator: torch.Generator) -> torch.Tensor:
        return torch.randint(env.n_actions, (env.num_envs,), generator=generator)


@register_policy("sequential")
class Sequential(Policy):
    """Move to the next frame of the track with a different position, in one direction.

    At the end of the track there is no next frame and the episode stays where it is (the
    E-TRPO paper: "always ... moves in the same direction to the next immediate position").
    """

    def __init__(self, direction: int = 1) -> None:
        if direction not in (-1, 1):
            raise ValueError(f"direction must be +1 or -1, got {direction}")
        self.direction = direction

    def config_dict(self) -> dict[str, Any]:
        return {"direction": self.direction}

    def act(self, obs: torch.Tensor, env: ViewpointPlanningVecEnv, generator: torch.Generator) -> torch.Tensor:
        tracks = env.tracks
        here = env.position
        # searchsorted over the flat (track, position) keys finds the first frame strictly past
        # this position (or strictly before it, going down), skipping frames at the same pose.
        keys = env.track.to(torch.float64) * KEY_STRIDE + here
        first = tracks.track_start[env.track]
        last = first + tracks.track_length[env.track] - 1
        if self.direction > 0:
            nxt = torch.searchsorted(tracks.search_keys, keys, right=True).clamp(max=tracks.n_frames - 1)
            nxt = torch.where(nxt > last, last, nxt)
        else:
            nxt = torch.searchsorted(tracks.search_keys, keys) - 1
            nxt = torch.where(nxt < first, first, nxt)
        return tracks.positions[nxt] - here


@register_policy("oracle")
class Oracle(Policy):
    """CHEATS: greedy one-step lookahead on the true label, over a grid of candidate moves.

    Candidates are ``n_candidates`` moves evenly spaced over [action_low, action_high] (plus the
    discrete moves for a discrete env); it takes the one whose next frame gives the highest fused
    belief in the true object.
    """

    cheats = True

    def __init__(self, n_candidates: int = 65) -> None:
        if n_candidates < 2:
            raise ValueError(f"n_candidates must be >= 2, got {n_candidates}")
        self.n_candidates = n_candidates

    def config_dict(self) -> dict[str, Any]:
        return {"n_candidates": self.n_candidates}

    def act(self, obs: torch.Tensor, env: ViewpointPlanningVecEnv, generator: torch.Generator) -> torch.Tensor:
        tracks = env.tracks
        if env.action_kind == "discrete":
            moves = env.moves
        else:
            moves = torch.linspace(env.action_low, env.action_high, self.n_candidates, dtype=torch.float64)
        label = env.label[:, None]
        # One candidate at a time keeps memory at B x M (a loop over ~65 moves, not samples).
        true_belief = torch.empty(env.num_envs, moves.numel())
        for index, move in enumerate(moves):
            frames = env.frames_after(move.expand(env.num_envs))
            log_belief = fuse(env.log_belief, tracks.log_beliefs[frames], env.log_floor).log_belief
            true_belief[:, index] = log_belief.gather(1, label).squeeze(1)
        best = true_belief.argmax(dim=1)
        return best if env.action_kind == "discrete" else moves[best]


@register_policy("constant")
class Constant(Policy):
    """The same move at every step, whatever the belief (``move`` joint units, clamped by the env)."""

    def __init__(self, move: float = 128.0) -> None:
        self.move = float(move)

    def config_dict(self) -> dict[str, Any]:
        return {"move": self.move}

    def act(self, obs: torch.Tensor, env: ViewpointPlanningVecEnv, generator: torch.Generator) -> torch.Tensor:
        return torch.full((env.num_envs,), self.move, dtype=torch.float64)


# The blind family ------------------------------------------------------------------------------------------
GRID_STEP = 32
"""Spacing of the constant moves of :func:`blind_family` (joint units; 512 units = 45 degrees, so
32 = 2.8 degrees). Chosen so the grid resolves the structure measured on synth's left arm: under
wrap the constant moves of 128-400 units form one plateau (~270 units wide, 8 grid points) and under
nearest-pose the accuracy rises from 64 to 512 units (``aorbench.evaluate.BOUNDARY_INTERPRETATION``);
and so it stays cheap to validate (32 constant members, each one evaluation of the validation split).
Finer grids add members whose scores differ by less than the validation split's sampling error."""

#: Member codes of the non-constant members (a constant move's code is the move itself, |code| <= 512).
_OTHER_MEMBERS = {
    1001.0: ("sequential +1", lambda: Sequential(direction=1)),
    -1001.0: ("sequential -1", lambda: Sequential(direction=-1)),
    2001.0: ("random (continuous)", RandomContinuous),
    2002.0: ("random (discrete)", RandomDiscrete),
    2003.0: ("random full move", RandomFullMove),
}


def member_codes(grid_step: int = GRID_STEP, max_move: float = 512.0) -> tuple[float, ...]:
    """The family's members as numbers (stored in a run's training record): the constant moves
    -max_move..max_move in steps of ``grid_step`` without 0 (single view is a baseline of its own),
    then the sequential step (+1, -1), random continuous, random discrete and random full moves."""
    if grid_step < 1:
        raise ValueError(f"grid_step must be >= 1, got {grid_step}")
    sizes = [float(size) for size in range(grid_step, int(max_move) + 1, grid_step)]
    return (*(-size for size in reversed(sizes)), *sizes, *_OTHER_MEMBERS)


def member_name(code: float) -> str:
    """``constant +128``, ``sequential -1``, ``random (continuous)``, ... for a member code."""
    if code in _OTHER_MEMBERS:
        return _OTHER_MEMBERS[code][0]
    return f"constant {code:+g}"


def make_member(code: float) -> Policy:
    return _OTHER_MEMBERS[code][1]() if code in _OTHER_MEMBERS else Constant(move=code)


def blind_family(grid_step: int = GRID_STEP, max_move: float = 512.0) -> dict[float, Callable[[], Policy]]:
    """Member code -> a maker of that blind policy, in :func:`member_codes` order."""
    return {code: (lambda code=code: make_member(code)) for code in member_codes(grid_step, max_move)}


def choose_blind(scores: Mapping[float, float]) -> float:
    """The member with the highest validation score; a tie goes to the first in the family's order.
    NaN scores are never chosen (ValueError if every score is NaN)."""
    finite = [(code, score) for code, score in scores.items() if score == score]
    if not finite:
        raise ValueError("no member has a validation score")
    best = max(score for _, score in finite)
    return next(code for code, score in finite if score == best)


# Label-free ceilings ---------------------------------------------------------------------------------------
@register_policy("every_frame")
class EveryFrame(FusionCeiling):
    """Label-free ceiling: after any k >= 1 the fusion of every frame of the start's track (the
    whole object as the track saw it), in position order. Not reachable by T moves; the level a
    planner that could see everything would reach."""

    def views(self, tracks: TrackSet, track: torch.Tensor, k: int) -> torch.Tensor:
        return every_frame_views(tracks, track)


@register_policy("even_sweep")
class EvenSweep(FusionCeiling):
    """Label-free ceiling: after k moves the fusion of k + 1 views spread evenly over the start's
    track (its lowest to its highest position): what an ideal open-loop sweep, free to start
    anywhere, could reach with the views the protocol allows."""

    def views(self, tracks: TrackSet, track: torch.Tensor, k: int) -> torch.Tensor:
        return even_sweep_views(tracks, track, k)
