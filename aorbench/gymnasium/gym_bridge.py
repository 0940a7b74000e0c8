"""Any Gymnasium environment through the interface the learning methods see.

The methods train on anything that declares what :class:`~aorbench.env.ViewpointPlanningVecEnv`
declares: ``observation_dim`` (and ``observation_shape``), ``action_kind``, ``action_dim`` and
``action_low``/``action_high`` (continuous) or ``n_actions`` (discrete), ``horizon``, ``num_envs``;
``reset(mask=None)`` returns the (B, D) float32 observations (flattened: a network that wants an
image reshapes them to ``observation_shape``), and ``step(actions)`` a
:class:`~aorbench.env.Step` whose rows of episodes that had already ended are inactive (reward 0,
observation frozen) until the method resets them. :class:`GymVecEnv` gives a Gymnasium
environment exactly that form: ``num_envs`` copies in a ``gymnasium.vector.SyncVectorEnv`` with
autoreset disabled, so an episode ends when Gymnasium says so (``terminated`` or ``truncated``) and
restarts only on ``reset(mask=...)``, as in the viewpoint-planning env (while some copies wait
for their reset, only the running ones are stepped). A truncation (a time
limit) is reported as ``truncated`` and a true end as ``terminated``; a method bootstraps across
the first when its ``bootstrap_at_horizon`` field says so.

Every finished episode's undiscounted return and length are kept in :attr:`GymVecEnv.episodes`
(with the number of environment steps taken when it ended), so a study can read learning curves
and "the mean of the last K training episodes" without help from the method.

Continuous actions are clipped to the Box before they reach the environment (as Stable-Baselines3
does for its Gaussian policies); a Box whose bounds differ per dimension or are not symmetric is
refused with the wrapper that fixes it named (``gymnasium.wrappers.RescaleAction``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from aorbench.env import Step
from aorbench.errors import AorError


@dataclass(frozen=True)
class Episode:
    """One finished training episode."""

    env_steps: int
    """Environment steps taken by all copies together when it ended (the curves' x axis)."""
    ret: float
    """Undiscounted sum of its rewards."""
    length: int
    """Its number of steps."""


@dataclass
class EpisodeLog:
    """The finished episodes of a :class:`GymVecEnv`, in the order they ended."""

    episodes: list[Episode] = field(default_factory=list)

    def returns(self) -> np.ndarray:
        return np.array([e.ret for e in self.episodes], dtype=np.float64)

    def steps(self) -> np.ndarray:
        return np.array([e.env_steps for e in self.episodes], dtype=np.int64)

    def last_mean(self, k: int) -> float:
        """Mean return of the last ``k`` episodes (all of them if fewer); NaN if none ended."""
        returns = self.returns()
        return float(returns[-k:].mean()) if returns.size else float("nan")

    def __len__(self) -> int:
        return len(self.episodes)


EnvFactory = Callable[[], gymnasium.Env]


class GymVecEnv:
    """``num_envs`` copies of a Gymnasium env behind the methods' env interface (module docstring).

    ``env`` is a registered id (made with ``gymnasium.make(env, **make_kwargs)``) or a factory
    returning a fresh env. ``seed`` seeds copy i with ``seed + i`` on the first reset; later
    resets continue each copy's own random stream. ``horizon`` defaults to the env's
    ``max_episode_steps`` (a time limit is required: the methods size rollouts by it).
    """

    def __init__(
        self,
        env: str | EnvFactory,
        num_envs: int = 1,
        seed: int = 0,
        horizon: int | None = None,
        **make_kwargs: Any,
    ) -> None:
        if num_envs < 1:
            raise AorError(f"num_envs must be >= 1, got {num_envs}")
        if isinstance(env, str):
            env_id = env

            def factory() -> gymnasium.Env:
                return gymnasium.make(env_id, **make_kwargs)
        else:
            if make_kwargs:
                raise AorError("make_kwargs apply only to an env id, not to a factory")
            factory = env
        self.vec = SyncVectorEnv([factory for _ in range(num_envs)], autoreset_mode=AutoresetMode.DISABLED)
        self.num_envs = num_envs
        self.seed = seed
        single = self.vec.single_observation_space
        if not isinstance(single, spaces.Box):
            raise AorError(f"observations must be a Box, got {single}")
        self.observation_shape: tuple[int, ...] = tuple(single.shape)
        self.action_space = self.vec.single_action_space
        if isinstance(self.action_space, spaces.Box):
            low, high = self.action_space.low, self.action_space.high
            if len(self.action_space.shape) != 1 or not (np.all(low == -high) and np.all(high == high.flat[0])):
                raise AorError(
                    f"continuous actions need a 1-D Box with equal symmetric bounds, got {self.action_space}; "
                    "wrap the env in gymnasium.wrappers.RescaleAction(env, -1, 1)"
                )
        elif not isinstance(self.action_space, spaces.Discrete):
            raise AorError(f"actions must be a Box or Discrete, got {self.action_space}")
        spec_steps = getattr(self.vec.envs[0].spec, "max_episode_steps", None)
        self._horizon = horizon if horizon is not None else spec_steps
        if self._horizon is None or self._horizon < 1:
            raise AorError("the env has no time limit: give horizon= or make it with max_episode_steps")
        self.episodes = EpisodeLog()
        self.env_steps = 0
        self._obs = torch.zeros(num_envs, self.observation_dim)
        self._done = torch.ones(num_envs, dtype=torch.bool)
        self._return = np.zeros(num_envs)
        self._length = np.zeros(num_envs, dtype=np.int64)
        self._seeded = False

    # What a method may see -------------------------------------------------------------------------
    @property
    def observation_dim(self) -> int:
        return int(np.prod(self.observation_shape))

    @property
    def action_kind(self) -> str:
        return "discrete" if isinstance(self.action_space, spaces.Discrete) else "continuous"

    @property
    def action_dim(self) -> int:
        return 1 if self.action_kind == "discrete" else int(self.action_space.shape[0])

    @property
    def action_low(self) -> float:
        return float(self.action_space.low.flat[0])

    @property
    def action_high(self) -> float:
        return float(self.action_space.high.flat[0])

    @property
    def n_actions(self) -> int:
        if self.action_kind != "discrete":
            raise AorError("n_actions: the action space is continuous")
        return int(self.action_space.n)

    @property
    def horizon(self) -> int:
        return int(self._horizon)

    @property
    def done(self) -> torch.Tensor:
        return self._done

    # Episodes -------------------------------------------------------------------------------------
    def _as_tensor(self, obs: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(np.asarray(obs, dtype=np.float32)).reshape(self.num_envs, self.observation_dim)

    def reset(self, mask: torch.Tensor | None = None) -> torch.Tensor:
        """Start new episodes where ``mask`` (B,) is True (default: all); the observations of all."""
        rows = np.ones(self.num_envs, dtype=bool) if mask is None else np.asarray(mask, dtype=bool).reshape(-1)
        if not rows.any():
            return self._obs
        if not self._seeded:
            obs, _ = self.vec.reset(seed=self.seed)
            self._seeded = True
            rows[:] = True
        elif rows.all():
            obs, _ = self.vec.reset()
        else:
            obs, _ = self.vec.reset(options={"reset_mask": rows})
        fresh = torch.from_numpy(rows)
        self._obs = torch.where(fresh[:, None], self._as_tensor(obs), self._obs)
        self._done = self._done & ~fresh
        self._return[rows] = 0.0
        self._length[rows] = 0
        return self._obs

    def step(self, actions: torch.Tensor) -> Step:
        """Step every copy; rows of episodes already ended are inactive (reward 0, obs frozen)."""
        if self.action_kind == "discrete":
            index = torch.as_tensor(actions).reshape(-1)
            if index.dtype.is_floating_point or index.dtype == torch.bool:
                raise AorError(f"discrete actions must be integer indices, got {index.dtype}")
            if index.numel() != self.num_envs:
                raise AorError(f"got {index.numel()} actions for {self.num_envs} episodes")
            if index.min() < 0 or index.max() >= self.n_actions:
                raise AorError(f"discrete action outside 0..{self.n_actions - 1}")
            sent = index.numpy().astype(np.int64)
        else:
            move = torch.as_tensor(actions, dtype=torch.float32)
            if move.numel() != self.num_envs * self.action_dim:
                raise AorError(f"got {move.numel()} action values for {self.num_envs} episodes x {self.action_dim}")
            if torch.isnan(move).any():
                raise AorError("continuous action is NaN")
            sent = np.clip(move.reshape(self.num_envs, self.action_dim).numpy(), self.action_low, self.action_high)
        active = ~self._done
        active_np = active.numpy()
        if active_np.all():
            obs, reward, terminated, truncated, _ = self.vec.step(sent)
        else:
            # SyncVectorEnv without autoreset refuses to step an ended copy: step the running ones.
            obs = self._obs.numpy().copy()
            reward, terminated, truncated = np.zeros(self.num_envs), *np.zeros((2, self.num_envs), dtype=bool)
            for i in np.flatnonzero(active_np):
                o, reward[i], terminated[i], truncated[i], _ = self.vec.envs[i].step(sent[i])
                obs[i] = np.asarray(o, dtype=np.float32).reshape(-1)
        reward = np.where(active_np, reward, 0.0)
        terminated = torch.from_numpy(np.asarray(terminated, dtype=bool)) & active
        truncated = torch.from_numpy(np.asarray(truncated, dtype=bool)) & active & ~terminated
        new_obs = self._as_tensor(obs)
        self._obs = torch.where(active[:, None], new_obs, self._obs)
        self.env_steps += int(active_np.sum())
        self._return += reward
        self._length += active_np
        ended = (terminated | truncated).numpy()
        for i in np.flatnonzero(ended):
            self.episodes.episodes.append(Episode(self.env_steps, float(self._return[i]), int(self._length[i])))
        self._done = self._done | terminated | truncated
        return Step(
            obs=self._obs,
            reward=torch.as_tensor(reward, dtype=torch.float32),
            terminated=terminated,
            truncated=truncated,
            active=active,
        )

    def close(self) -> None:
        self.vec.close()


def random_return(env: Any, episodes: int, seed: int) -> float:
    """Mean undiscounted return of the uniformly random policy on a Gymnasium ``env`` over
    ``episodes`` episodes (reset seeds ``seed``, ``seed + 1``, ...; action space seeded by ``seed``):
    a task's return scale. Closes ``env``."""
    env.action_space.seed(seed)
    total = 0.0
    for episode in range(episodes):
        env.reset(seed=seed + episode)
        done = False
        while not done:
            _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
            total += float(reward)
            done = terminated or truncated
    env.close()
    return total / episodes
