"""Named protocol, state and budget settings: one configuration of a method run under another reading
of the problem, without a code fork.

A setting changes fields that already exist: of the training environment
(:class:`~aorbench.env.EnvConfig`: ``revisits``, ``state``, ``boundary``, ``starts``), of the evaluation
(:class:`~aorbench.evaluate.EvalConfig`: ``starts`` and the same environment fields, so that a
policy is evaluated on the state it was trained on), of the method's config (``horizon``, for
methods that have it), or a fraction of the training budget. A run under a setting is the
variant ``VARIANT@SETTING`` of its method (``ours@first-frame``), so it has its own run folder and
shows up in every table as a configuration of its own; ``ours`` alone is the common protocol.

Runs that a setting does not change are shared: :func:`canonical_setting` maps a setting that
leaves a configuration as it is to the common protocol (TD3-VTM already trains on T = 12, so its
``train-T12`` run is its ``ours`` run; a baseline reads no observation, so it has one run for
every state encoder; a budget fraction does not touch a baseline). A setting that changes only the evaluation
(:func:`evaluation_only`) keeps its own run folder but trains nothing: its run evaluates the
policy its common-protocol twin trained (:attr:`~benchmarks.running.grid.RunSpec.trained_as`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from aorbench.config import config_to_dict, replace_checked
from aorbench.errors import ConfigError

MARK = "@"
"""Separates a variant from its setting in a variant name: ``ours@first-frame``."""

STATE_FIELDS = ("state", "history_length")
"""Environment fields that only change what a policy observes (baselines read none of it)."""
COUPLED_BUDGET_FIELDS = ("learning_starts",)
"""Fields scaled with the budget: TD3-VTM's warm-up is a fixed share of its budget in every
profile (smoke 128 of 300, quick 300 of 1,000, paper 1,000 of 20,000), so a tenth of the budget
keeps the same share of warm-up instead of never learning."""


@dataclass(frozen=True)
class Setting:
    """One reading of the problem, applied on top of a configuration."""

    name: str
    label: str
    """As the study's figures and tables name it."""
    description: str
    env: dict[str, Any] = field(default_factory=dict)
    """EnvConfig fields of the training environment; the evaluation takes the same values
    (every key is also an EvalConfig field)."""
    eval: dict[str, Any] = field(default_factory=dict)
    """EvalConfig fields of the evaluation only (e.g. ``starts``)."""
    method: dict[str, Any] = field(default_factory=dict)
    """Method config fields, applied to methods whose config has the field (e.g. ``horizon``)."""
    budget_fraction: float = 1.0
    """Fraction of the profile's training budget: the method's first budget field (TD3-VTM's
    ``total_steps``, PPO-DE's and DQL's ``iterations``, E-TRPO's ``passes``) and its warm-up
    (:data:`COUPLED_BUDGET_FIELDS`) are scaled, rounded, at least 1. Under the paper profile this is
    the fraction of the paper's budget."""

    def __post_init__(self) -> None:
        if not 0.0 < self.budget_fraction <= 1.0:
            raise ValueError(f"budget_fraction must lie in (0, 1], got {self.budget_fraction}")
        if MARK in self.name:
            raise ValueError(f"a setting name must not contain {MARK!r}: {self.name!r}")


COMMON = Setting("", "common protocol", "every test frame starts, revisits fused again, nearest pose, papers' T")

SETTINGS: dict[str, Setting] = {
    setting.name: setting
    for setting in (
        COMMON,
        Setting(
            "first-frame",
            "first frame of each track",
            "evaluation starts at the first frame (in time) of each test track (E-TRPO V-C), not every frame",
            eval={"starts": "first_frame"},
        ),
        Setting(
            "first-frame-train",
            "trained and evaluated from first frames",
            "training episodes start at the first frame of a train track (E-TRPO Algorithm 1 line 4) and the "
            "evaluation at the first frame of each test track (E-TRPO V-C)",
            env={"starts": "first_frame"},
        ),
        Setting(
            "no-revisit",
            "revisits add no evidence",
            "a frame already fused in the episode adds no evidence (naive Bayes over distinct views), "
            "in training and evaluation",
            env={"revisits": "no_evidence"},
        ),
        Setting(
            "wrap",
            "wrap at track ends",
            "a target beyond the track wraps around its range (the original DQL code), in training and evaluation",
            env={"boundary": "wrap"},
            method={"boundary": "wrap"},
        ),
        Setting(
            "train-T12",
            "trained on T = 12",
            "every method trains on the evaluation's horizon T = 12 (DQL's paper trains on 5, E-TRPO's on 10)",
            method={"horizon": 12},
        ),
        Setting(
            "position",
            "belief + position",
            "the state is the belief and the normalised position within the track",
            env={"state": "belief+position"},
        ),
        Setting(
            "history",
            "belief + last 4 moves",
            "the state is the belief and the last 4 moves with whether each changed the frame",
            env={"state": "belief+history", "history_length": 4},
        ),
        Setting(
            "position-no-revisit",
            "belief + position, revisits add no evidence",
            "the position encoder under the no-evidence revisit rule",
            env={"state": "belief+position", "revisits": "no_evidence"},
        ),
        Setting("budget-10", "10% of the budget", "a tenth of the profile's training budget", budget_fraction=0.1),
        Setting("budget-30", "30% of the budget", "30% of the profile's training budget", budget_fraction=0.3),
    )
}


def get_setting(name: str) -> Setting:
    if name not in SETTINGS:
        raise ConfigError(f"unknown setting {name!r} (choose from {', '.join(s for s in SETTINGS if s)})")
    return SETTINGS[name]


def split_variant(name: str) -> tuple[str, Setting]:
    """``ours@first-frame`` -> (``ours``, its setting); ``ours`` -> (``ours``, :data:`COMMON`)."""
    variant, sep, setting = name.partition(MARK)
    if sep and not setting:
        raise ConfigError(f"variant {name!r} names an empty setting")
    return variant, get_setting(setting) if sep else COMMON


def evaluation_only(setting: Setting) -> bool:
    """Whether ``setting`` changes the evaluation alone (``first-frame``): a method trains under it
    exactly as under the common protocol (same config, environment and seed), so the harness
    evaluates the common run's trained policy instead of training the same policy again."""
    return bool(setting.eval) and not setting.env and not setting.method and setting.budget_fraction == 1.0


def join_variant(variant: str, setting: Setting | str) -> str:
    name = setting if isinstance(setting, str) else setting.name
    return f"{variant}{MARK}{name}" if name else variant


def _field_names(config_cls: type) -> set[str]:
    return {item.name for item in dataclasses.fields(config_cls)}


def method_overrides(setting: Setting, config_cls: type) -> dict[str, Any]:
    """The setting's method fields that ``config_cls`` has."""
    names = _field_names(config_cls)
    return {name: value for name, value in setting.method.items() if name in names}


def scaled_budgets(setting: Setting, budget_fields: list[str], config: Any) -> dict[str, Any]:
    """Overrides scaling ``config``'s first budget field (and its warm-up) by the setting's fraction."""
    if setting.budget_fraction == 1.0 or not budget_fields:
        return {}
    names = [budget_fields[0], *(name for name in COUPLED_BUDGET_FIELDS if name in _field_names(type(config)))]
    return {name: max(1, math.floor(getattr(config, name) * setting.budget_fraction + 0.5)) for name in names}


def env_overrides(setting: Setting, baseline: bool) -> dict[str, Any]:
    """EnvConfig fields of the training environment (a baseline trains on none)."""
    return {} if baseline else dict(setting.env)


def eval_overrides(setting: Setting, baseline: bool) -> dict[str, Any]:
    """EvalConfig fields: the setting's environment fields and its evaluation-only ones. A baseline
    reads no observation, so the state encoder is left out for it (one run for every encoder)."""
    shared = {name: value for name, value in setting.env.items() if not (baseline and name in STATE_FIELDS)}
    return {**shared, **setting.eval}


def effect(
    setting: Setting,
    config_cls: type,
    variant_overrides: dict[str, Any],
    baseline: bool,
    budget_fields: list[str],
    training_env: Any,
) -> tuple[Any, ...]:
    """What a setting makes of one configuration (at the paper's budget): its method config,
    training environment and evaluation overrides. Equal effects are the same run."""
    config = replace_checked(config_cls(), {**variant_overrides, **method_overrides(setting, config_cls)})
    config = replace_checked(config, scaled_budgets(setting, budget_fields, config))
    env = None
    if training_env is not None and not baseline:
        env = config_to_dict(dataclasses.replace(training_env(config).env, **env_overrides(setting, baseline)))
    return config, env, tuple(sorted(eval_overrides(setting, baseline).items()))


def canonical_setting(
    config_cls: type,
    variant_overrides: dict[str, Any],
    baseline: bool,
    budget_fields: list[str],
    training_env: Any,
    setting: Setting,
) -> Setting:
    """The first setting (in :data:`SETTINGS` order, the common protocol first) with the same effect."""
    target = effect(setting, config_cls, variant_overrides, baseline, budget_fields, training_env)
    for candidate in SETTINGS.values():
        if effect(candidate, config_cls, variant_overrides, baseline, budget_fields, training_env) == target:
            return candidate
    return setting
