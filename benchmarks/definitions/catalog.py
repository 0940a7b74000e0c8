"""Every trainable thing the harness knows, behind the method module contract of :mod:`methods`.

Learning methods come from :data:`methods.METHOD_MODULES`. The baselines of :mod:`baselines`
join them as pseudo-methods: a ``Config`` (empty, or the baseline's own parameters), one variant
``default``, no budgets, and a ``train`` that returns the baseline at once. Studies, the grid and
the report therefore treat "random" exactly like "td3_vtm".

This is the one registry: everything else (studies, grid, figures, report) asks it, never
:data:`methods.METHOD_MODULES` itself. Entries are built once: the baselines on first use, a
method's entry once per (name, module path), so a method registered at run time (a line added to
``METHOD_MODULES`` by a test or a user's script) is picked up, and looking a method up again costs
nothing. Workers import a method by the module path the driver resolved
(:attr:`MethodEntry.module`), so such a method also reaches worker processes and Ray workers.
"""

from __future__ import annotations

import functools
import importlib
import logging
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import methods
from aorbench.config import replace_checked
from aorbench.errors import ConfigError
from aorbench.policy import Policy
from aorbench.record import TrainingRecord

log = logging.getLogger(__name__)

BASELINE_VARIANT = "default"

BASELINE_MODULE = "benchmarks.catalog"
"""What a baseline's ``config.json`` records as its module (``method.module``): the catalog's path when
the first runs were stored, kept so that run folders stay byte-identical across the move to
:mod:`benchmarks.definitions`. Informational only: :func:`get_entry` resolves a baseline by its name."""


@dataclass(frozen=True)
class MethodEntry:
    """One method as the harness sees it (a learning method module or a baseline)."""

    name: str
    module: str
    """Importable module path (``methods.td3_vtm``; ``benchmarks.definitions.catalog`` for baselines)."""
    config_cls: type
    variants: dict[str, dict[str, Any]]
    default_variant: str
    profile_budgets: dict[str, dict[str, Any]]
    train: Callable[..., Policy]
    """``train(env, config, seed, record) -> Policy``; baselines ignore ``env`` (None)."""
    training_env: Callable[[Any], Any] | None
    """``training_env(config) -> methods.TrainingEnv``; None for baselines (nothing to train)."""
    paper: str
    interpretations: dict[str, str] = field(default_factory=dict)
    training_budget: Callable[[Any], float] | None = None
    """Optional ``training_budget(config)``: training work in units proportional to its time
    (e.g. environment steps); the harness orders runs and extrapolates timings with it."""
    baseline: bool = False
    cheats: bool = False
    """Marked everywhere it is shown (the oracle peeks at the true label)."""
    report_words: dict[str, str] = field(default_factory=dict)
    """What the report says about the method (its module's ``REPORT_WORDS``): captions of its
    hyper-parameter and variant tables, keys ``hyperparameters`` and ``variants``."""
    eval_overrides: dict[str, Any] = field(default_factory=dict)
    """Fields of the evaluation protocol this method is evaluated with besides the profile's (the
    random baselines: ``repeats`` = 20, E-TRPO sec. V-C); ``--set eval.*`` goes on top."""

    def check_variant(self, variant: str) -> None:
        """``variant`` is one of ``variants``, or ``VARIANT@SETTING`` with a known setting
        (:mod:`benchmarks.definitions.settings`)."""
        from benchmarks.definitions.settings import split_variant

        base, _ = split_variant(variant)
        if base not in self.variants:
            raise ConfigError(f"method {self.name} has no variant {base!r} (choose from {', '.join(self.variants)})")

    def variant_overrides(self, variant: str) -> dict[str, Any]:
        """The config overrides of ``variant`` (of its base variant for ``VARIANT@SETTING``)."""
        from benchmarks.definitions.settings import split_variant

        self.check_variant(variant)
        return dict(self.variants[split_variant(variant)[0]])

    def canonical_variant(self, variant: str) -> str:
        """The first variant (in ``variants`` order) whose config equals ``variant``'s.

        Figures reuse configurations under their own names (PPO-DE's ``c=0.3`` is
        ``BL+SSDN+ER(c=0.3)``, TD3-VTM's ``ours-K1e6`` is ``ours``): such a run is trained once,
        under the canonical name, and every study that names an alias reads that run. Equal
        variants stay equal under any profile budget or user override, both applied on top.
        """
        key = (self.module, self.name, self.config_cls, variant)
        if key not in _CANONICAL:
            _CANONICAL[key] = self._canonical_variant(variant)
        return _CANONICAL[key]

    def _canonical_variant(self, variant: str) -> str:
        self.check_variant(variant)
        from benchmarks.definitions import settings

        variant, setting = settings.split_variant(variant)
        config = replace_checked(self.config_cls(), self.variants[variant])
        variant = next(
            name for name, overrides in self.variants.items() if replace_checked(self.config_cls(), overrides) == config
        )
        if setting is settings.COMMON:
            return variant
        # A setting that leaves this configuration as it is reads the common protocol's run.
        canonical = settings.canonical_setting(
            self.config_cls, self.variants[variant], self.baseline, budget_fields(self), self.training_env, setting
        )
        return settings.join_variant(variant, canonical)


_CANONICAL: dict[tuple[str, str, type, str], str] = {}
"""canonical_variant's answers (the report asks for each configuration many times)."""


# Baselines as pseudo-methods -----------------------------------------------------------------------
@dataclass(frozen=True)
class NoParameters:
    """A baseline without parameters."""


@dataclass(frozen=True)
class SequentialConfig:
    """The sequential baseline (TD3 4.3.1.2, E-TRPO V-C)."""

    direction: int = 1
    """+1: always to the next frame up in position; -1: down."""

    def __post_init__(self) -> None:
        if self.direction not in (-1, 1):
            raise ValueError(f"direction must be +1 or -1, got {self.direction}")


@dataclass(frozen=True)
class OracleConfig:
    """The cheating oracle (an upper bound of greedy one-step planning)."""

    n_candidates: int = 65
    """Candidate moves evenly spaced over [-512, 512]."""

    def __post_init__(self) -> None:
        if self.n_candidates < 2:
            raise ValueError(f"n_candidates must be >= 2, got {self.n_candidates}")


@dataclass(frozen=True)
class ConstantConfig:
    """One member of the blind family: the same move at every step."""

    move: float = 128.0
    """Joint units (512 = 45 degrees); the default is a member of the family's grid, nothing more."""


@dataclass(frozen=True)
class BestBlindConfig:
    """The best blind policy of a setting: the member of :func:`baselines.blind_family` with the
    highest score on the VALIDATION split under the run's protocol (starts, revisits, track ends:
    the setting's), then scored on the test split like every run. Its training record holds one
    row per member (``member``: :func:`baselines.member_name` reads the code; ``val_accuracy``,
    ``val_mean_accuracy``; ``chosen``: 1 for the pick). Not in any paper: the suite's yardstick for
    "purposeful beats blind", read beside the papers' uniform random (which their claims keep).

    Its runs evaluate one pass over the starting views (``repeats`` = 1, in validation and on the
    test split), not the 20 of the random baselines: 20 passes of each of the 37 members would cost
    20 times as much for the 32 deterministic ones, and one pass over the quick profile's 2,000
    starts already bounds a random member's sampling error near 0.01."""

    grid_step: int = 32
    """Spacing of the constant moves over [-512, 512] (``baselines.GRID_STEP`` says why 32)."""
    selection_metric: Literal["val_accuracy", "val_mean_accuracy"] = "val_accuracy"
    """What the pick maximises: validation accuracy at k = T (what the why-studies compare), or
    its mean over k = 1..T."""

    def __post_init__(self) -> None:
        if self.grid_step < 1:
            raise ValueError(f"grid_step must be >= 1, got {self.grid_step}")
        if self.selection_metric not in ("val_accuracy", "val_mean_accuracy"):
            raise ValueError(f"selection_metric must be val_accuracy or val_mean_accuracy: {self.selection_metric!r}")


def _best_blind_env(config: BestBlindConfig) -> Any:
    """A training environment only so the harness hands ``train`` its validation scorer (the run's
    ``eval.validate_every`` > 0, set by the entry); nothing steps it."""
    from aorbench.env import EnvConfig

    return methods.TrainingEnv(EnvConfig())


def train_best_blind(env: Any, config: BestBlindConfig, seed: int, record: TrainingRecord) -> Policy:
    """Score every member on the validation split (``record.validator``), log each, return the pick."""
    import baselines

    if record.validator is None:
        raise ConfigError("best_blind picks on the validation split: it needs eval.validate_every > 0")
    scores, rows = {}, []
    for index, code in enumerate(baselines.member_codes(config.grid_step)):
        row = {name: float(value) for name, value in record.validator(baselines.make_member(code)).items()}
        scores[code] = row[config.selection_metric]
        rows.append((index, code, row))
    chosen = baselines.choose_blind(scores)
    for index, code, row in rows:
        record.log(index, member=code, chosen=float(code == chosen), **row)
    return baselines.make_member(chosen)


BEST_BLIND_INTERPRETATIONS = {
    "grid_step": (
        "None of the papers has it. The papers' blind baselines are uniform random and the sequential step "
        "(TD3 4.3.1.2, E-TRPO V-C); this suite adds a constant move of every size and sign on a grid over "
        "[-512, 512] (grid_step = 32 units, baselines.GRID_STEP says why) and random full moves, and takes the "
        "member best on the validation split under each setting's protocol as the yardstick 'purposeful beats "
        "blind' is read against; the papers' claims keep uniform random."
    ),
    "selection_metric": (
        "Validation accuracy at k = T, what the why-studies compare; one pass over the starting views (the random "
        "baselines take E-TRPO's 20), BestBlindConfig says why."
    ),
}
CEILING_INTERPRETATIONS = {
    "ceiling": (
        "None of the papers has it. A label-free reference level (no moves, no label read): every frame of the "
        "start's track fused by naive Bayes (TD3 eq. 5), or k + 1 views spread evenly over the track. The "
        "why-studies measure the share of the gap closed from random to the better of the two under each "
        "setting; the oracle, which reads the label, is shown but never that ceiling. Naive Bayes counts "
        "correlated frames as independent, so on synth fusing every frame is below an even sweep, and a "
        "well-chosen constant move can exceed both: a level, not a bound."
    ),
}


#: E-TRPO (sec. V-C) repeats its random strategy 20 times and reports the average.
RANDOM_REPEATS = {"repeats": 20}


def _baseline(
    name: str,
    make: Callable[[Any], Policy],
    config_cls: type,
    paper: str,
    cheats: bool = False,
    eval_overrides: dict[str, Any] | None = None,
    train: Callable[..., Policy] | None = None,
    training_env: Callable[[Any], Any] | None = None,
    interpretations: dict[str, str] | None = None,
) -> MethodEntry:
    def make_only(env: Any, config: Any, seed: int, record: TrainingRecord) -> Policy:
        return make(config)

    return MethodEntry(
        name=name,
        module=BASELINE_MODULE,
        config_cls=config_cls,
        variants={BASELINE_VARIANT: {}},
        default_variant=BASELINE_VARIANT,
        profile_budgets={},
        train=train or make_only,
        training_env=training_env,
        paper=paper,
        baseline=True,
        cheats=cheats,
        eval_overrides=dict(eval_overrides or {}),
        interpretations=dict(interpretations or {}),
    )


@functools.cache
def _baselines() -> dict[str, MethodEntry]:
    import baselines

    entries = [
        _baseline(
            "single_view", lambda c: baselines.SingleView(), NoParameters, "no move: recognition from the first view"
        ),
        _baseline(
            "random",
            lambda c: baselines.RandomContinuous(),
            NoParameters,
            "uniform move in [-45, 45] degrees (TD3 4.3.1.2, E-TRPO V-C)",
            eval_overrides=RANDOM_REPEATS,
        ),
        _baseline(
            "random_discrete",
            lambda c: baselines.RandomDiscrete(),
            NoParameters,
            "uniform over the 10 discrete moves (DQL code)",
            eval_overrides=RANDOM_REPEATS,
        ),
        _baseline(
            "random_full_move",
            lambda c: baselines.RandomFullMove(),
            NoParameters,
            "the largest move, its sign uniform: what an exploded-sigma Gaussian policy does after the clamp",
            eval_overrides=RANDOM_REPEATS,
        ),
        _baseline(
            "sequential",
            lambda c: baselines.Sequential(direction=c.direction),
            SequentialConfig,
            "next adjacent frame in one direction (TD3 4.3.1.2, E-TRPO V-C)",
        ),
        _baseline(
            "oracle",
            lambda c: baselines.Oracle(n_candidates=c.n_candidates),
            OracleConfig,
            "CHEATS: greedy one-step lookahead on the true label (an upper bound)",
            cheats=True,
        ),
        _baseline(
            "constant",
            lambda c: baselines.Constant(move=c.move),
            ConstantConfig,
            "the same move at every step (a member of the blind family; --set constant.move=M)",
        ),
        _baseline(
            "best_blind",
            lambda c: None,
            BestBlindConfig,
            "the blind policy (constant moves on a 32-unit grid, sequential, random) best on the validation split",
            eval_overrides={"validate_every": 1},  # one pass (BestBlindConfig says why)
            train=train_best_blind,
            training_env=_best_blind_env,
            interpretations=BEST_BLIND_INTERPRETATIONS,
        ),
        _baseline(
            "every_frame",
            lambda c: baselines.EveryFrame(),
            NoParameters,
            "label-free ceiling: fusing every frame of the start's track",
            interpretations=CEILING_INTERPRETATIONS,
        ),
        _baseline(
            "even_sweep",
            lambda c: baselines.EvenSweep(),
            NoParameters,
            "label-free ceiling: fusing k + 1 views spread evenly over the start's track",
            interpretations=CEILING_INTERPRETATIONS,
        ),
    ]
    return {entry.name: entry for entry in entries}


BASELINE_NAMES = (
    "single_view",
    "random",
    "random_discrete",
    "random_full_move",
    "sequential",
    "oracle",
    "constant",
    "best_blind",
    "every_frame",
    "even_sweep",
)
LABEL_FREE_CEILINGS = ("every_frame", "even_sweep")
"""Baselines that are reference levels, not planners (no moves; they read no label)."""


@functools.cache
def _from_module(name: str, module_path: str) -> MethodEntry:
    try:
        module = importlib.import_module(module_path)
    except ImportError as error:
        raise ConfigError(f"method {name}: cannot import {module_path} ({error})") from None
    missing = [
        attribute
        for attribute in ("Config", "VARIANTS", "DEFAULT_VARIANT", "PROFILE_BUDGETS", "training_env", "train", "PAPER")
        if not hasattr(module, attribute)
    ]
    if missing:
        raise ConfigError(f"method {name} ({module_path}) lacks {', '.join(missing)} of the method contract")
    return MethodEntry(
        name=name,
        module=module_path,
        config_cls=module.Config,
        variants=dict(module.VARIANTS),
        default_variant=module.DEFAULT_VARIANT,
        profile_budgets=dict(module.PROFILE_BUDGETS),
        train=module.train,
        training_env=module.training_env,
        paper=module.PAPER,
        interpretations=dict(getattr(module, "INTERPRETATIONS", {})),
        training_budget=getattr(module, "training_budget", None),
        report_words=dict(getattr(module, "REPORT_WORDS", {})),
    )


def method_names() -> list[str]:
    """Baselines first (in their fixed order), then registered learning methods, sorted."""
    return [*BASELINE_NAMES, *sorted(name for name in methods.METHOD_MODULES if name not in BASELINE_NAMES)]


def learning_method_names() -> list[str]:
    """The registered learning methods (no baselines), sorted."""
    return sorted(name for name in methods.METHOD_MODULES if name not in BASELINE_NAMES)


def is_available(name: str) -> bool:
    return name in BASELINE_NAMES or name in methods.METHOD_MODULES


def get_entry(name: str, module: str | None = None) -> MethodEntry:
    """The entry of method ``name``: a baseline, a registered method, or (in a worker) the module
    path the driver resolved. Unknown names raise a ConfigError listing the known ones."""
    if name in BASELINE_NAMES:
        return _baselines()[name]
    if module is None:
        if name not in methods.METHOD_MODULES:
            raise ConfigError(f"unknown method {name!r} (choose from {', '.join(method_names())})")
        module = methods.METHOD_MODULES[name]
    return _from_module(name, module)


def import_policy_types() -> None:
    """Import the baselines and every registered method so their policy kinds can be loaded."""
    import baselines  # noqa: F401  (registers the baseline policy kinds)

    for name, module_path in methods.METHOD_MODULES.items():
        try:
            importlib.import_module(module_path)
        except ImportError as error:
            log.warning("method %s (%s) does not import: %s", name, module_path, error)


_BUDGET_FIELD = re.compile(r"steps|iterations|episodes|epochs|updates|passes|samples|sequences")
"""Names of the config fields that size a method's training."""


def budget_fields(entry: MethodEntry) -> list[str]:
    """The fields of the method's smoke overrides that size its training: positive numbers whose
    names contain steps, iterations, episodes, epochs, updates, passes, samples or sequences."""
    return [
        name
        for name, value in entry.profile_budgets.get("smoke", {}).items()
        if _BUDGET_FIELD.search(name) and isinstance(value, (int, float)) and not isinstance(value, bool) and value > 0
    ]
