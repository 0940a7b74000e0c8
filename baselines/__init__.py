"""Baselines behind the same :class:`~aorbench.policy.Policy` interface as the methods.

- :class:`SingleView`: no move; recognition from the first view alone (k = 0 at every k).
- :class:`RandomContinuous`: a uniform move in [-512, 512] (TD3 4.3.1.2, E-TRPO V-C).
- :class:`RandomDiscrete`: a uniform choice of the 10 discrete moves (the original DQL code).
- :class:`RandomFullMove`: the largest move (512), its sign uniform: what a Gaussian policy whose
  sigma has exploded far beyond 512 does once the environment clamps its action (none of the
  papers has it; this suite's, to tell such a policy from a learned one).
- :class:`Sequential`: the next adjacent frame in one direction (TD3 4.3.1.2, E-TRPO V-C).
- :class:`Oracle`: CHEATS. Peeks at the candidate next frames and takes the move that most raises
  the true object's belief; an upper bound on what greedy planning could gain on the data.
"""

from __future__ import annotations

from typing import Any

import torch

from aorbench.env import ViewpointPlanningVecEnv, fuse
from aorbench.policy import Policy, register_policy
from aorbench.tracks import KEY_STRIDE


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
