"""The environment for Gymnasium: ``aor/ViewpointPlanning-v0`` (single episode) and its vector form.

Both wrap :class:`~aorbench.env.ViewpointPlanningVecEnv`, so they share its semantics exactly::

    import aorbench, gymnasium
    env = gymnasium.make("aor/ViewpointPlanning-v0", dataset="synth", arm="left", split="test")
    vec = gymnasium.make_vec("aor/ViewpointPlanning-v0", num_envs=64, vectorization_mode="vector_entry_point",
                             dataset="synth")

(``gymnasium.make("aorbench:aor/ViewpointPlanning-v0", ...)`` imports the package itself.)
Observations are the fused belief (float32, M values in [0, 1]); continuous actions are a
``Box(-512, 512, (1,))`` move, discrete ones a ``Discrete(10)`` index. ``reset(options={"track":
i, "frame": j})`` starts at frame number j of the split's i-th track. Keyword arguments: ``dataset``
(a name or a BeliefDataset), ``dataset_options`` (overrides of the data set's config), ``arm``,
``split``, ``seed``, ``T`` (the horizon) and any :class:`~aorbench.env.EnvConfig` field
(``threshold``, ``actions``, ``boundary``, ...). If the first view already
reaches the threshold, the first step ends the episode with no move and reward 0.

The classes here take a :class:`~aorbench.dataset.BeliefDataset`: the core knows no data set
names. The registered id makes the facade of :mod:`aorgym` (the layer above the core and
:mod:`data`), whose subclasses resolve ``dataset="synth"`` and ``dataset_options`` through
:func:`data.registry.load_dataset` and hand the data set down (see docs/design.md).
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from aorbench.dataset import BeliefDataset
from aorbench.env import EnvConfig, ViewpointPlanningVecEnv
from aorbench.errors import AorError
from aorbench.tracks import TrackSet


def _make_core(
    dataset: BeliefDataset,
    arm: str,
    split: str,
    num_envs: int,
    seed: int,
    env_kwargs: dict[str, Any],
) -> ViewpointPlanningVecEnv:
    config = EnvConfig(**env_kwargs)
    tracks = TrackSet.from_dataset(dataset, arm, split, belief_floor=config.belief_floor)
    return ViewpointPlanningVecEnv(tracks, config, num_envs=num_envs, seed=seed)


def _spaces(core: ViewpointPlanningVecEnv) -> tuple[spaces.Space, spaces.Space]:
    observation = spaces.Box(0.0, 1.0, (core.observation_dim,), dtype=np.float32)
    if core.action_kind == "discrete":
        return observation, spaces.Discrete(core.n_actions)
    return observation, spaces.Box(core.action_low, core.action_high, (1,), dtype=np.float32)


def _start_frame(tracks: TrackSet, options: dict[str, Any]) -> int:
    """Flat frame index of ``options`` {"track": i, "frame": j}."""
    track, frame = options.get("track"), options.get("frame", 0)
    if track is None:
        raise AorError("reset options need 'track' (and optionally 'frame')")
    if not 0 <= int(track) < tracks.n_tracks:
        raise AorError(f"track {track} outside 0..{tracks.n_tracks - 1}")
    start = int(tracks.track_start[int(track)])
    length = int(tracks.track_length[int(track)])
    matches = np.flatnonzero(tracks.frame_id[start : start + length] == int(frame))
    if matches.size == 0:
        raise AorError(f"track {track} has no frame {frame}")
    return start + int(matches[0])


class ViewpointPlanningEnv(gymnasium.Env):
    """One viewpoint-planning episode at a time (see the module docstring)."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(
        self,
        dataset: BeliefDataset,
        arm: str = "left",
        split: str = "train",
        seed: int = 0,
        **env_kwargs,
    ) -> None:
        horizon = env_kwargs.pop("T", 12)
        self.core = _make_core(dataset, arm, split, 1, seed, {"horizon": horizon, **env_kwargs})
        self.observation_space, self.action_space = _spaces(self.core)

    def _info(self) -> dict[str, Any]:
        core = self.core
        frame = int(core.frame[0])
        return {
            "track": int(core.track[0]),
            "frame": int(core.tracks.frame_id[frame]),
            "position": float(core.position[0]),
            "label": int(core.label[0]),
            "entropy": float(core.entropy[0]),
        }

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.core.generator.manual_seed(seed)
        starts = None if not options else torch.tensor([_start_frame(self.core.tracks, options)])
        obs = self.core.reset(start_frames=starts)
        return obs[0].numpy(), self._info()

    def step(self, action):
        if self.core.action_kind == "discrete":
            actions = torch.as_tensor(np.asarray(action, dtype=np.int64).reshape(1))
        else:
            actions = torch.as_tensor(np.asarray(action, dtype=np.float64).reshape(1))
        was_done = bool(self.core.done[0])
        step = self.core.step(actions)
        terminated = bool(step.terminated[0]) or was_done
        return step.obs[0].numpy(), float(step.reward[0]), terminated, bool(step.truncated[0]), self._info()


class ViewpointPlanningVectorEnv(VectorEnv):
    """``num_envs`` episodes as one Gymnasium VectorEnv, resetting finished ones on the next step."""

    metadata: ClassVar[dict[str, Any]] = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int,
        dataset: BeliefDataset,
        arm: str = "left",
        split: str = "train",
        seed: int = 0,
        **env_kwargs,
    ) -> None:
        horizon = env_kwargs.pop("T", 12)
        self.core = _make_core(dataset, arm, split, num_envs, seed, {"horizon": horizon, **env_kwargs})
        self.num_envs = num_envs
        self.single_observation_space, self.single_action_space = _spaces(self.core)
        self.observation_space = gymnasium.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space, num_envs)
        self._needs_reset = torch.zeros(num_envs, dtype=torch.bool)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            self.core.generator.manual_seed(seed)
        self._needs_reset[:] = False
        return self.core.reset().numpy(), {}

    def step(self, actions):
        dtype = np.int64 if self.core.action_kind == "discrete" else np.float64
        move = torch.as_tensor(np.asarray(actions, dtype=dtype).reshape(self.num_envs))
        resetting = self._needs_reset.clone()
        step = self.core.step(move)
        obs = self.core.reset(mask=resetting) if resetting.any() else step.obs
        reward = torch.where(resetting, 0.0, step.reward)
        # An episode whose first view already reached the threshold ends here with no move.
        ended_at_start = ~step.active & ~resetting
        terminated = (step.terminated | ended_at_start) & ~resetting
        truncated = step.truncated & ~resetting
        self._needs_reset = (terminated | truncated).clone()
        return obs.numpy(), reward.numpy(), terminated.numpy(), truncated.numpy(), {}
