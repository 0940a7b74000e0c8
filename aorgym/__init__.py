"""The Gymnasium face of aorbench: ``aor/ViewpointPlanning-v0`` with data sets resolved by name.

``import aorbench`` registers the id with string entry points naming the classes below, so
gymnasium imports this module only on ``gymnasium.make``; the core itself imports nothing above
it. These subclasses of :mod:`aorbench.gym_env`'s environments (which take a
:class:`~aorbench.dataset.BeliefDataset`) resolve ``dataset`` (a name such as ``"synth"`` or a
BeliefDataset) and ``dataset_options`` (overrides of the data set's config) through
:func:`data.registry.load_dataset`. This package sits above the core and :mod:`data`.
"""

from __future__ import annotations

from typing import Any

from aorbench import gym_env
from aorbench.dataset import BeliefDataset
from data.registry import load_dataset


class ViewpointPlanningEnv(gym_env.ViewpointPlanningEnv):
    """One viewpoint-planning episode at a time, on a data set given by name or as an object."""

    def __init__(
        self,
        dataset: str | BeliefDataset = "synth",
        arm: str = "left",
        split: str = "train",
        seed: int = 0,
        dataset_options: dict[str, Any] | None = None,
        **env_kwargs,
    ) -> None:
        super().__init__(load_dataset(dataset, **(dataset_options or {})), arm, split, seed, **env_kwargs)


class ViewpointPlanningVectorEnv(gym_env.ViewpointPlanningVectorEnv):
    """``num_envs`` episodes as one Gymnasium VectorEnv, on a data set given by name or as an object."""

    def __init__(
        self,
        num_envs: int,
        dataset: str | BeliefDataset = "synth",
        arm: str = "left",
        split: str = "train",
        seed: int = 0,
        dataset_options: dict[str, Any] | None = None,
        **env_kwargs,
    ) -> None:
        super().__init__(num_envs, load_dataset(dataset, **(dataset_options or {})), arm, split, seed, **env_kwargs)
