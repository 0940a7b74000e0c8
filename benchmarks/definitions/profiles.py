"""Profiles: how much of the papers' budget a grid spends. A profile only scales budgets
(training steps or iterations through each method's ``PROFILE_BUDGETS``, the number of seeds,
the arms, the subsample of evaluation starting views), never semantics: every variant, reward,
horizon and evaluation protocol is the same in every profile.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from aorbench.errors import ConfigError
from aorbench.evaluate import EvalConfig
from benchmarks.definitions.catalog import MethodEntry

ARMS = ("left", "right")


@dataclass(frozen=True)
class Profile:
    """One budget level of the grid."""

    name: str
    description: str
    seeds: int
    """Seeds 0..seeds-1 of every configuration."""
    arms: tuple[str, ...]
    """Tasks run by default (``--arms`` overrides)."""
    max_starts: int | None
    """Evaluation starting views: a seeded subsample of this many test frames; None: every frame."""

    def budgets(self, entry: MethodEntry) -> dict[str, Any]:
        """The method's budget overrides for this profile (``paper``: none, the papers' values)."""
        return dict(entry.profile_budgets.get(self.name, {}))

    def eval_config(self, seed: int) -> EvalConfig:
        """The one evaluation protocol (docs/design.md section 4), T = 12 moves, seeded by the run seed:
        every method of seed s starts from the same views."""
        return EvalConfig(max_starts=self.max_starts, seed=seed)


PROFILES: dict[str, Profile] = {
    profile.name: profile
    for profile in (
        Profile(
            "smoke", "seconds per run, for CI: whole grid under 3 minutes", seeds=1, arms=("left",), max_starts=256
        ),
        Profile(
            "quick", "every figure with 3 seeds, under 30 minutes on 2 cores", seeds=3, arms=("left",), max_starts=2000
        ),
        Profile(
            "paper",
            "the papers' budgets, 10 seeds, both arms, every starting view",
            seeds=10,
            arms=ARMS,
            max_starts=None,
        ),
    )
}


def get_profile(name: str) -> Profile:
    if name not in PROFILES:
        raise ConfigError(f"unknown profile {name!r} (choose from {', '.join(PROFILES)})")
    return PROFILES[name]
