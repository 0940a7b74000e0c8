"""On-policy rollout storage and generalised advantage estimation, shared by on-policy methods.

A :class:`Rollout` holds one batch of the kind PPO-DE's and E-TRPO's Algorithm 1 collect: N
episodes started together and run side by side for up to T steps, with no reset inside the
batch. It stores the T + 1 observations s_0..s_T of every episode (an episode that stopped early
keeps its frozen last observation, as the environment returns it), the actions, their
log-probabilities under the behaviour policy and what each step returned. Rows of steps taken
after an episode stopped are marked inactive and never reach a loss (:meth:`Rollout.flat`).

:func:`gae` is GAE (Schulman et al. 2016; PPO-DE eq. 11), vectorised over the N episodes: one
backward sweep over the T steps. Whether an episode's last step bootstraps from V(s_{t+1}) is the
caller's choice through ``terminal``: a step that reaches a terminal state (e.g. a confidence
threshold) never bootstraps; a step that only hits the time limit bootstraps when the method
treats the horizon as a truncation. :func:`discounted_returns` is the lambda = 1 case plus V(s_t):
r_t + gamma r_{t+1} + ... + gamma^{T-t} V(s_T), PPO-DE's value target (text after Algorithm 1).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import torch

from aorbench.env import Step


def gae(
    rewards: torch.Tensor,
    values: torch.Tensor,
    terminal: torch.Tensor,
    ended: torch.Tensor,
    gamma: float,
    lam: float,
) -> torch.Tensor:
    """Advantages A_t = sum_k (gamma lambda)^k delta_{t+k} within each episode (eq. 11).

    Args:
        rewards: (T, N) r_t.
        values: (T + 1, N) V(s_0) .. V(s_T).
        terminal: (T, N) bool: s_{t+1} is terminal, delta_t = r_t - V(s_t) (no bootstrap).
        ended: (T, N) bool: the episode's last step is t (terminal or truncated); the sum over
            k stops there. A truncated end that is not terminal bootstraps from V(s_{t+1}).
        gamma, lam: discount and GAE parameter.

    Returns (T, N) advantages; entries of steps after an episode ended are meaningless and must
    be masked by the caller (they never leak into active steps, because the sum stops at ``ended``).
    """
    if values.shape[0] != rewards.shape[0] + 1:
        raise ValueError(f"values needs T + 1 = {rewards.shape[0] + 1} rows, got {values.shape[0]}")
    # delta_t = r_t + gamma V(s_{t+1}) - V(s_t) (eq. 11), without the bootstrap at terminal states.
    deltas = rewards + gamma * torch.where(terminal, 0.0, values[1:]) - values[:-1]
    carry = torch.where(ended, 0.0, gamma * lam)
    advantages = torch.empty_like(deltas)
    running = torch.zeros_like(deltas[0])
    for t in range(deltas.shape[0] - 1, -1, -1):
        running = deltas[t] + carry[t] * running
        advantages[t] = running
    return advantages


def discounted_returns(
    rewards: torch.Tensor, values: torch.Tensor, terminal: torch.Tensor, ended: torch.Tensor, gamma: float
) -> torch.Tensor:
    """r_t + gamma r_{t+1} + ... up to the episode's end, plus gamma^k V(s_end) if it bootstraps.

    This is GAE with lambda = 1 plus V(s_t) (the sum of deltas telescopes); arguments as :func:`gae`.
    """
    return gae(rewards, values, terminal, ended, gamma, 1.0) + values[:-1]


@dataclass
class Rollout:
    """One batch of N episodes run together for up to T steps (PPO-DE Algorithm 1 lines 4-5).

    Fields are indexed [t, episode]: ``obs`` (T + 1, N, D) holds s_0..s_T; ``actions`` (T, N, A),
    ``log_probs``, ``rewards`` (T, N) float32; ``terminated``, ``truncated``, ``active`` (T, N)
    bool as the environment's :class:`~aorbench.env.Step` reported them.
    """

    obs: torch.Tensor
    actions: torch.Tensor
    log_probs: torch.Tensor
    rewards: torch.Tensor
    terminated: torch.Tensor
    truncated: torch.Tensor
    active: torch.Tensor

    @classmethod
    def empty(cls, horizon: int, num_envs: int, obs_dim: int, action_shape: tuple[int, ...] = ()) -> Rollout:
        def flags() -> torch.Tensor:
            return torch.zeros(horizon, num_envs, dtype=torch.bool)

        return cls(
            obs=torch.zeros(horizon + 1, num_envs, obs_dim),
            actions=torch.zeros(horizon, num_envs, *action_shape),
            log_probs=torch.zeros(horizon, num_envs),
            rewards=torch.zeros(horizon, num_envs),
            terminated=flags(),
            truncated=flags(),
            active=flags(),
        )

    @property
    def horizon(self) -> int:
        return self.rewards.shape[0]

    def store(self, t: int, action: torch.Tensor, log_prob: torch.Tensor, step: Step) -> None:
        """Record step t: the action taken in ``obs[t]``, its log-probability and what it returned."""
        self.actions[t] = action.reshape(self.actions.shape[1:])
        self.log_probs[t] = log_prob
        self.rewards[t] = step.reward
        self.terminated[t] = step.terminated
        self.truncated[t] = step.truncated
        self.active[t] = step.active
        self.obs[t + 1] = step.obs

    def ends(self, bootstrap_truncated: bool) -> tuple[torch.Tensor, torch.Tensor]:
        """``(terminal, ended)`` for :func:`gae`: every end is terminal unless truncations bootstrap."""
        ended = self.terminated | self.truncated
        return (self.terminated if bootstrap_truncated else ended), ended

    def episode_returns(self) -> torch.Tensor:
        """(N,) undiscounted sum of each episode's rewards (inactive steps carry reward 0)."""
        return self.rewards.sum(dim=0)

    def flat(self, **per_step: torch.Tensor) -> dict[str, torch.Tensor]:
        """The active steps as one batch: obs, actions, log_probs and any extra (T, N) tensors."""
        mask = self.active
        batch = {"obs": self.obs[:-1][mask], "actions": self.actions[mask], "log_probs": self.log_probs[mask]}
        batch.update({name: value[mask] for name, value in per_step.items()})
        return batch


def minibatches(n: int, size: int, generator: torch.Generator) -> Iterator[torch.Tensor]:
    """Index tensors of a random split of range(n) into minibatches of ``size`` (the last may be short)."""
    yield from torch.randperm(n, generator=generator).split(size)
