"""The grid: selected studies x profile x arms x seeds, resolved into validated runs.

A :class:`RunSpec` carries everything a worker needs to train and evaluate one run from its key
alone: the method's module path, its fully resolved config (variant, then profile budgets, then
the user's ``--set`` overrides, every value type- and range-checked), the training environment
and the evaluation protocol. Each run appears once even if several studies use it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import pandas as pd

from aorbench.config import config_to_dict, replace_checked
from aorbench.errors import ConfigError
from aorbench.evaluate import EvalConfig
from aorbench.nn import PRECISIONS
from benchmarks.definitions import catalog, settings
from benchmarks.definitions.profiles import ARMS, Profile
from benchmarks.definitions.studies import ResolvedEntry, Study, StudyUnavailable, resolve
from benchmarks.store.results import RunKey

DATA_PREFIX = "data"
"""``--set data.FIELD=VALUE`` overrides a field of the data set's build config."""
EVAL_PREFIX = "eval"
"""``--set eval.FIELD=VALUE`` overrides a field of the evaluation protocol (:class:`EvalConfig`)
for every run, e.g. ``eval.boundary="wrap"``; its seed is always the run's."""


@dataclass(frozen=True)
class DatasetRef:
    """The data set of a grid: its name, content hash, and how a worker loads it."""

    name: str
    hash: str
    germs_dir: str | None = None
    options: tuple[tuple[str, Any], ...] = ()
    """``--set data.*`` overrides of the build config, as sorted pairs."""


@dataclass(frozen=True)
class TrainedPolicy:
    """A finished run's trained policy and training record, shipped to the worker that evaluates
    it under another protocol (workers read no result files)."""

    policy: bytes
    """The bytes of its policy file (:func:`benchmarks.store.results.policy_bytes`)."""
    curves: pd.DataFrame
    train_cpu_s: float | None
    """The CPU seconds its training took (the run that reuses it trains nothing); None for a run
    stored before CPU time was recorded (provenance is JSON: no NaN)."""


@dataclass(frozen=True)
class RunSpec:
    """One run, resolved: what the worker trains and how it is evaluated."""

    key: RunKey
    module: str
    method_config: dict[str, Any]
    training_env: dict[str, Any] | None
    eval_config: dict[str, Any]
    variant_overrides: dict[str, Any]
    budgets: dict[str, Any]
    user_overrides: dict[str, Any]
    baseline: bool
    cheats: bool
    work: float
    """Training work of the resolved config (:func:`training_work`; 0 for baselines)."""
    budget_scale: float
    """``work`` relative to the same variant on the ``smoke`` profile: orders runs longest first."""
    env_overrides: dict[str, Any] = dataclasses.field(default_factory=dict)
    """EnvConfig fields a setting (``VARIANT@SETTING``) changes in the method's training environment;
    ``training_env`` already shows them."""
    trained_as: RunKey | None = None
    """The run that trains this run's policy, when a setting changes only the evaluation
    (:func:`benchmarks.definitions.settings.evaluation_only`: ``ours@first-frame`` trains as ``ours``, with the same
    config, environment and seed, so by determinism the same policy). Once that run is finished the
    driver attaches its policy (:attr:`trained`) and this run only evaluates it; until then, or if it
    failed, this run trains its own."""
    validation_config: dict[str, Any] | None = None
    """The protocol the run's validation scores are taken under, when it is not ``eval_config``: a
    run of an evaluation-only setting is scored as the run that trains its policy (:attr:`trained_as`,
    the common protocol), whether it reuses that run's curve or trains its own. Not stored."""
    trained: TrainedPolicy | None = dataclasses.field(default=None, compare=False, repr=False)
    """Filled by the driver at dispatch: :attr:`trained_as`'s policy, to evaluate instead of training."""

    def stored_config(self, dataset: DatasetRef) -> dict[str, Any]:
        """What ``config.json`` holds besides the key."""
        return {
            "method": {
                "name": self.key.method,
                "module": self.module,
                "variant": self.key.variant,
                "variant_overrides": self.variant_overrides,
                "baseline": self.baseline,
                "cheats": self.cheats,
            },
            "method_config": self.method_config,
            "training_env": self.training_env,
            "eval_config": self.eval_config,
            "profile": {
                "name": self.key.profile,
                "budgets": self.budgets,
                "max_starts": self.eval_config["max_starts"],
            },
            "user_overrides": self.user_overrides,
            "dataset": {"name": dataset.name, "hash": dataset.hash, "options": dict(dataset.options)},
        }


SEMANTIC_SECTIONS = ("method_config", "training_env", "eval_config")
"""Sections of config.json that must agree between a stored run and the grid that reuses it."""


def split_overrides(
    overrides: dict[str, Any],
) -> tuple[dict[str, dict[str, Any]], dict[str, Any], dict[str, Any]]:
    """Split ``--set`` items into per-method, data set and evaluation-protocol overrides.

    Every method name must be known and every method and evaluation field must exist with the
    right type and range (checked against the default config now, before anything runs).
    """
    per_method: dict[str, dict[str, Any]] = {}
    data: dict[str, Any] = {}
    evaluation: dict[str, Any] = {}
    for dotted, value in overrides.items():
        scope, sep, name = dotted.partition(".")
        if not sep or not name:
            raise ConfigError(f"override {dotted!r} must be METHOD.FIELD=VALUE, data.FIELD=VALUE or eval.FIELD=VALUE")
        if scope == DATA_PREFIX:
            data[name] = value
            continue
        if scope == EVAL_PREFIX:
            if name == "seed":
                raise ConfigError("eval.seed cannot be set: every run is evaluated with its own seed")
            evaluation[name] = value
            replace_checked(EvalConfig(), evaluation)
            continue
        entry = catalog.get_entry(scope)
        per_method.setdefault(scope, {})[name] = value
        replace_checked(entry.config_cls(), per_method[scope])
    return per_method, data, evaluation


PRECISION_FIELD = "precision"
"""The config field ``--precision`` sets in every method that has it (TD3-VTM, PPO-DE)."""


def with_precision(per_method: dict[str, dict[str, Any]], precision: str | None) -> dict[str, dict[str, Any]]:
    """``--precision`` as a ``METHOD.precision`` override of every method with that field.

    An explicit ``--set METHOD.precision=...`` wins for its method; None leaves everything as it is.
    """
    if precision is None:
        return per_method
    if precision not in PRECISIONS:
        raise ConfigError(f"unknown precision {precision!r} (choose from {', '.join(PRECISIONS)})")
    merged = {name: dict(fields) for name, fields in per_method.items()}
    for name in catalog.method_names():
        entry = catalog.get_entry(name)
        if PRECISION_FIELD in {field.name for field in dataclasses.fields(entry.config_cls)}:
            merged.setdefault(name, {}).setdefault(PRECISION_FIELD, precision)
    return merged


budget_fields = catalog.budget_fields


def training_work(entry: catalog.MethodEntry, config: Any) -> float:
    """How much training ``config`` asks for, in units proportional to its training time.

    The method's own ``training_budget(config)`` where it defines one (optional in the method
    contract); otherwise the product of its :func:`budget_fields`, a heuristic that is wrong for a
    method whose budget fields are alternatives (e.g. steps for one algorithm, iterations for
    another). 0 for baselines, which train nothing.
    """
    if entry.baseline:
        return 0.0
    if entry.training_budget is not None:
        return float(entry.training_budget(config))
    work = 1.0
    for name in budget_fields(entry):
        work *= float(getattr(config, name))
    return work


def resolve_run(
    entry: catalog.MethodEntry,
    variant: str,
    profile: Profile,
    arm: str,
    seed: int,
    dataset: DatasetRef,
    user_overrides: dict[str, Any],
    eval_overrides: dict[str, Any] | None = None,
) -> RunSpec:
    """The fully checked spec of one run (``eval_overrides``: ``--set eval.*`` on the protocol)."""
    variant_overrides = entry.variant_overrides(variant)
    setting = settings.split_variant(variant)[1]
    # A setting (benchmarks.definitions.settings) adds method fields, scales the budget, and changes the
    # training environment and the evaluation; the common protocol changes nothing.
    variant_overrides.update(settings.method_overrides(setting, entry.config_cls))
    budgets = profile.budgets(entry)
    config = replace_checked(entry.config_cls(), {**variant_overrides, **budgets, **user_overrides})
    budgets.update(settings.scaled_budgets(setting, budget_fields(entry), config))
    config = replace_checked(entry.config_cls(), {**variant_overrides, **budgets, **user_overrides})
    smoke_budgets = entry.profile_budgets.get("smoke", {})
    smoke_config = replace_checked(entry.config_cls(), {**variant_overrides, **smoke_budgets, **user_overrides})
    work = training_work(entry, config)
    smoke_work = training_work(entry, smoke_config)
    env_overrides = settings.env_overrides(setting, entry.baseline)
    training_env = None
    if entry.training_env is not None:
        training = entry.training_env(config)
        training_env = config_to_dict(dataclasses.replace(training, env=replace_checked(training.env, env_overrides)))
    user_eval_overrides = eval_overrides
    eval_overrides = {**settings.eval_overrides(setting, entry.baseline), **(eval_overrides or {})}
    key = RunKey(dataset.name, dataset.hash, profile.name, entry.name, variant, arm, seed)
    trained_as, validation_config = None, None
    if not entry.baseline and settings.evaluation_only(setting):
        trained_as = dataclasses.replace(key, variant=settings.split_variant(variant)[0])
        validation_config = config_to_dict(
            replace_checked(profile.eval_config(seed), {**entry.eval_overrides, **(user_eval_overrides or {})})
        )
    return RunSpec(
        key=key,
        module=entry.module,
        method_config=config_to_dict(config),
        training_env=training_env,
        eval_config=config_to_dict(
            replace_checked(profile.eval_config(seed), {**entry.eval_overrides, **(eval_overrides or {})})
        ),
        variant_overrides=variant_overrides,
        budgets=budgets,
        user_overrides=dict(user_overrides),
        baseline=entry.baseline,
        cheats=entry.cheats,
        work=work,
        budget_scale=work / smoke_work if smoke_work > 0 else 0.0,
        env_overrides=env_overrides,
        trained_as=trained_as,
        validation_config=validation_config,
    )


@dataclass(frozen=True)
class Grid:
    """The runs of the selected studies, each once, and which studies use which runs."""

    runs: tuple[RunSpec, ...]
    studies: dict[str, tuple[ResolvedEntry, ...]]
    unavailable: dict[str, str]
    """Study name -> the one-line reason it was skipped."""


def parse_arms(text: str | None, profile: Profile) -> tuple[str, ...]:
    if text is None:
        return profile.arms
    arms = tuple(part.strip() for part in text.split(",") if part.strip())
    unknown = [arm for arm in arms if arm not in ARMS]
    if unknown or not arms:
        raise ConfigError(f"unknown arm {', '.join(unknown) or repr(text)} (choose from {', '.join(ARMS)})")
    return tuple(dict.fromkeys(arms))


def build_grid(
    studies: Iterable[Study],
    profile: Profile,
    dataset: DatasetRef,
    *,
    seeds: int | None = None,
    arms: tuple[str, ...] | None = None,
    overrides: dict[str, dict[str, Any]] | None = None,
    extra_runs: Iterable[tuple[str, str | None]] = (),
    strict: bool = False,
    eval_overrides: dict[str, Any] | None = None,
) -> Grid:
    """Resolve ``studies`` (plus ``extra_runs``: (method, variant or None)) into a grid.

    ``strict``: an unavailable study is an error (the user named it) instead of being skipped.
    """
    n_seeds = profile.seeds if seeds is None else seeds
    if n_seeds < 1:
        raise ConfigError(f"--seeds must be >= 1, got {n_seeds}")
    arms = profile.arms if arms is None else arms
    overrides = overrides or {}
    resolved: dict[str, tuple[ResolvedEntry, ...]] = {}
    unavailable: dict[str, str] = {}
    for study in studies:
        try:
            resolved[study.name] = resolve(study)
        except StudyUnavailable as reason:
            if strict:
                raise
            unavailable[study.name] = str(reason)
    pairs: dict[tuple[str, str], None] = {}
    for entries in resolved.values():
        for entry in entries:
            pairs[(entry.method, entry.variant)] = None
    for method, variant in extra_runs:
        entry = catalog.get_entry(method)
        pairs[(method, entry.canonical_variant(variant or entry.default_variant))] = None
    runs: list[RunSpec] = []
    folders: dict[str, RunKey] = {}
    for method, variant in pairs:
        entry = catalog.get_entry(method)
        for arm in arms:
            for seed in range(n_seeds):
                spec = resolve_run(
                    entry, variant, profile, arm, seed, dataset, overrides.get(method, {}), eval_overrides
                )
                clash = folders.setdefault(spec.key.folder_name, spec.key)
                if clash != spec.key:
                    raise ConfigError(f"runs {clash} and {spec.key} would share the folder {spec.key.folder_name}")
                runs.append(spec)
    return Grid(runs=tuple(runs), studies=resolved, unavailable=unavailable)


def longest_first(runs: Iterable[RunSpec]) -> list[RunSpec]:
    """Runs ordered by :attr:`RunSpec.budget_scale`, largest first, baselines last, so the grid
    has no serial tail of one long run; ties keep the grid's order (studies, arms, seeds)."""
    return sorted(runs, key=lambda spec: spec.budget_scale, reverse=True)
