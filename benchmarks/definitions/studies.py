"""Every figure of the three papers as a named study: which (method, variant) runs it needs, the
label each gets, and what the figure shows.

A study names runs, not a way to train them: two studies that use TD3-VTM ``ours`` share its
runs (the grid runs each once). ``variant=None`` means the method's ``DEFAULT_VARIANT`` (the
paper's own configuration). A study whose method is not registered yet (or lacks a variant) is
*unavailable*: :func:`resolve` says why in one line and the harness skips it.

``plot`` tells the report what to draw:

- ``accuracy``: accuracy against the number of moves k, one curve per entry (mean over seeds);
- ``entropy``: belief entropy against k;
- ``track``: the belief evolution along one example test track, from a stored policy;
- ``curve``: a training curve, the TrainingRecord column ``curve_metric`` against ``step``;
- ``leaderboard``: the cross-paper table of every method and baseline.

``Entry.group`` splits a figure into panels (TD3 fig. 8: one panel per capacity K).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from aorbench.errors import ConfigError
from benchmarks.definitions import catalog

TD3 = "TD3-VTM (Sun et al. 2023)"
PPO = "PPO-DE (continuous viewpoint planning with dynamic exploration)"
ETRPO = "E-TRPO (Liu et al. 2018)"
CROSS = "all papers"


@dataclass(frozen=True)
class Entry:
    """One curve (or row) of a study."""

    method: str
    variant: str | None
    """None: the method's default variant."""
    label: str
    """As the paper's legend names it."""
    group: str = ""
    """Panel of the figure ("" for a single panel)."""


@dataclass(frozen=True)
class Study:
    """A figure (or table) of a paper and the runs it needs."""

    name: str
    paper: str
    figure: str
    """e.g. ``Fig. 5``; "" for studies the papers do not have (``leaderboard``, ``bc``)."""
    title: str
    plot: Literal["accuracy", "entropy", "track", "curve", "leaderboard"]
    entries: tuple[Entry, ...]
    curve_metric: str | None = None
    """For ``plot="curve"``: the TrainingRecord column drawn (e.g. ``episode_reward``)."""
    open_to_new_methods: bool = False
    """Comparisons and the leaderboard also show every registered method that no study names
    (a user's own method appears there without editing this file)."""
    needs_every_entry: bool = True
    """False: entries of methods not registered yet are left out instead of making the whole
    study unavailable (the leaderboard shows whatever exists)."""

    @property
    def caption(self) -> str:
        where = f"{self.paper}, {self.figure}" if self.figure else self.paper
        return f"{self.title} (replicates {where})"


@dataclass(frozen=True)
class ResolvedEntry:
    """An entry with its variant resolved to the method's canonical name for it
    (:meth:`~benchmarks.definitions.catalog.MethodEntry.canonical_variant`: an alias reads the run it equals)."""

    method: str
    variant: str
    label: str
    group: str
    cheats: bool


_TD3_COMPARISON = (
    Entry("single_view", None, "Single view"),
    Entry("random", None, "Random"),
    Entry("sequential", None, "Sequential"),
    Entry("dql", None, "DQL"),
    Entry("etrpo", None, "TRPO"),
    Entry("td3_vtm", "ours", "Ours (TD3-VTM)"),
)
#: TD3-VTM with eq. 11's rho divided by its minibatch maximum (the usual prioritised-replay reading).
MAXNORM_LABEL = "Ours (rho / max rho)"
_CAPACITY = tuple(
    Entry("td3_vtm", variant, label, group=f"K = {k}")
    for k in ("1e4", "1e5", "1e6")
    for variant, label in (
        (f"ours-K{k}", "Ours"),
        (f"maxnorm-K{k}", MAXNORM_LABEL),
        (f"woBC-K{k}", "Ours-woBC"),
        ("woVTM", "Ours-woVTM"),
    )
)
_ENTROPY_SWEEP = (
    *(Entry("ppo_de", f"c={c}", f"c = {c}") for c in ("0", "0.03", "0.04", "0.05", "0.1", "0.3", "0.5")),
    Entry("ppo_de", "full", "Adaptive c"),
)

OURS = "aorbench (this suite's own study)"
"""The paper column of the studies none of the three papers has (:data:`WHY_STUDIES`)."""

#: The learned planners the why-studies compare (each in its paper's configuration), and the bounds.
WHY_METHODS = (
    ("td3_vtm", "ours", "TD3-VTM"),
    ("ppo_de", "full", "PPO-DE"),
    ("etrpo", None, "E-TRPO"),
    ("dql", None, "DQL"),
)
#: The bounds each planner is read against: uniform random (the papers' blind baseline, the
#: verdicts' reference), random full moves, the best blind policy (the member of the blind family
#: best on the validation split under the same setting: the strongest blind yardstick, so "beats
#: random" alone cannot flatter a planner that only learned one good move), the label-free
#: ceilings (fusing every frame of the track; an even sweep of T + 1 views) and the cheating oracle.
WHY_BOUNDS = (
    ("random", None, "Random"),
    ("random_full_move", None, "Random full move"),
    ("best_blind", None, "Best blind (validation)"),
    ("every_frame", None, "Every frame (label-free ceiling)"),
    ("even_sweep", None, "Even sweep (label-free ceiling)"),
    ("oracle", None, "Oracle (cheats)"),
)
#: Training-curve columns the why-studies read: the validation accuracy each pick is made on, and
#: the member the best blind policy chose (``baselines.member_name`` reads its code).
WHY_CURVE_METRICS = ("val_accuracy", "member", "chosen")
#: Baselines the papers' comparison claims name besides random (cheap: nothing to train), so
#: each claim can be judged under each setting.
WHY_CLAIM_BASELINES = (
    ("single_view", None, "Single view"),
    ("sequential", None, "Sequential"),
    ("random_discrete", None, "Random (discrete)"),
)


def _axis(settings: tuple[str, ...], with_bounds: bool = True) -> tuple[Entry, ...]:
    """Every learned planner (and random and the oracle) under each setting, one panel per setting.

    A variant ``VARIANT@SETTING`` is the configuration run under that setting
    (:mod:`benchmarks.definitions.settings`); one that the setting leaves unchanged reads the common run."""
    from benchmarks.definitions.settings import get_setting, join_variant

    rows = (*WHY_METHODS, *((*WHY_BOUNDS, *WHY_CLAIM_BASELINES) if with_bounds else ()))
    entries = []
    for name in settings:
        setting = get_setting(name)
        for method, variant, label in rows:
            if not catalog.is_available(method):
                entries.append(Entry(method, variant, label, group=setting.label))
                continue
            base = variant or catalog.get_entry(method).default_variant
            entries.append(Entry(method, join_variant(base, setting), label, group=setting.label))
    return tuple(entries)


PROTOCOL_SETTINGS = ("", "first-frame", "first-frame-train", "no-revisit", "wrap", "train-T12")
STATE_SETTINGS = ("", "position", "history", "position-no-revisit")
BUDGET_SETTINGS = ("budget-10", "budget-30", "")

STUDIES: dict[str, Study] = {
    study.name: study
    for study in (
        Study(
            "td3-comparison",
            TD3,
            "Fig. 5",
            "Recognition accuracy against the number of planned views",
            "accuracy",
            _TD3_COMPARISON,
            open_to_new_methods=True,
        ),
        Study(
            "td3-entropy",
            TD3,
            "Fig. 6",
            "Belief entropy against the number of planned views",
            "entropy",
            _TD3_COMPARISON,
            open_to_new_methods=True,
        ),
        Study(
            "td3-track",
            TD3,
            "Fig. 7",
            "An example track: the belief in the true object as views are planned",
            "track",
            (Entry("td3_vtm", "ours", "Ours (TD3-VTM)"),),
        ),
        Study(
            "vtm",
            TD3,
            "Fig. 8",
            "Ablation of viewpoint transition management and bias correction",
            "accuracy",
            (
                Entry("td3_vtm", "ours", "Ours"),
                Entry("td3_vtm", "woBC", "Ours-woBC"),
                Entry("td3_vtm", "woVTM", "Ours-woVTM"),
            ),
        ),
        Study(
            "capacity",
            TD3,
            "Fig. 8",
            "Ablation across the capacity K of the viewpoint transition buffer",
            "accuracy",
            _CAPACITY,
        ),
        Study(
            "sampling",
            TD3,
            "Fig. 9",
            "Prioritised (clipped double-Q, bias-corrected) against uniform sampling",
            "accuracy",
            (
                Entry("td3_vtm", "ours", "Ours (prioritised)"),
                Entry("td3_vtm", "ours-maxnorm", f"{MAXNORM_LABEL} (prioritised)"),
                Entry("td3_vtm", "uniform", "Uniform"),
            ),
        ),
        Study(
            "bc",
            TD3,
            "",
            "Bias correction: ours against ours without it",
            "accuracy",
            (
                Entry("td3_vtm", "ours", "Ours"),
                Entry("td3_vtm", "ours-maxnorm", MAXNORM_LABEL),
                Entry("td3_vtm", "woBC", "Ours-woBC"),
            ),
        ),
        Study(
            "entropy",
            PPO,
            "Fig. 3",
            "Mean policy standard deviation during training, constant c against adaptive c",
            "curve",
            _ENTROPY_SWEEP,
            curve_metric="sigma_bar",
        ),
        Study(
            "exploration",
            PPO,
            "Fig. 7",
            "Ablation of the dynamic exploration components",
            "accuracy",
            (
                Entry("ppo_de", "BL(sigma=0.1)", "BL(σ = 0.1)"),
                Entry("ppo_de", "BL(sigma=100)", "BL(σ = 100)"),
                Entry("ppo_de", "BL+SSDN", "BL+SSDN"),
                Entry("ppo_de", "BL+SSDN+ER(c=0.03)", "BL+SSDN+ER(c = 0.03)"),
                Entry("ppo_de", "BL+SSDN+ER(c=0.3)", "BL+SSDN+ER(c = 0.3)"),
                Entry("ppo_de", "full", "Ours (full)"),
            ),
        ),
        Study(
            "ildde",
            PPO,
            "Fig. 8",
            "Dynamic exploration against linearly decaying exploration (ILDDE)",
            "accuracy",
            (Entry("ppo_de", "full", "Dynamic exploration (ours)"), Entry("ppo_de", "ILDDE", "ILDDE")),
        ),
        Study(
            "ppo-comparison",
            PPO,
            "Fig. 9",
            "Continuous viewpoint planning against competing approaches",
            "accuracy",
            (
                Entry("ppo_de", "full", "Ours (PPO-DE)"),
                Entry("etrpo", None, "E-TRPO"),
                Entry("dql", None, "DQL"),
                Entry("random_discrete", None, "Random (discrete)"),  # the paper's: uniform over its 10 moves
                Entry("sequential", None, "Sequential"),
            ),
            open_to_new_methods=True,
        ),
        Study(
            "etrpo-reward",
            ETRPO,
            "Fig. 2",
            "Average reward against the training episode",
            "curve",
            (Entry("etrpo", None, "E-TRPO"),),
            curve_metric="average_reward",
        ),
        Study(
            "etrpo-comparison",
            ETRPO,
            "Fig. 3",
            "Accuracy against the number of selected views",
            "accuracy",
            (
                Entry("etrpo", None, "E-TRPO"),
                Entry("dql", None, "DQL"),
                Entry("reps", None, "REPS"),
                Entry("td3_vtm", "ddpg", "DDPG"),
                Entry("random", None, "Random"),
                Entry("sequential", None, "Sequential"),
            ),
            open_to_new_methods=True,
        ),
        Study(
            "leaderboard",
            CROSS,
            "",
            "Every method and baseline under one protocol",
            "leaderboard",
            (
                Entry("td3_vtm", "ours", "TD3-VTM"),
                Entry("ppo_de", "full", "PPO-DE"),
                Entry("etrpo", None, "E-TRPO"),
                Entry("reps", None, "REPS"),
                Entry("td3_vtm", "ddpg", "DDPG"),
                Entry("dql", None, "DQL"),
                Entry("single_view", None, "Single view"),
                Entry("random", None, "Random (continuous)"),
                Entry("random_discrete", None, "Random (discrete)"),
                Entry("random_full_move", None, "Random full move (+-512)"),
                Entry("sequential", None, "Sequential"),
                Entry("best_blind", None, "Best blind (validation)"),
                Entry("every_frame", None, "Every frame (label-free ceiling)"),
                Entry("even_sweep", None, "Even sweep (label-free ceiling)"),
                Entry("oracle", None, "Oracle (cheats)"),
            ),
            open_to_new_methods=True,
            needs_every_entry=False,
        ),
        Study(
            "protocol",
            OURS,
            "",
            "Why blind moves win, the protocol: starts, revisits, track ends, training horizon",
            "accuracy",
            _axis(PROTOCOL_SETTINGS),
        ),
        Study(
            "state",
            OURS,
            "",
            "Why blind moves win, the state: the belief alone against belief + position or move history",
            "accuracy",
            _axis(STATE_SETTINGS),
        ),
        Study(
            "budget",
            OURS,
            "",
            "Why blind moves win, the budget: test accuracy at 10%, 30% and 100% of the training budget",
            "accuracy",
            _axis(BUDGET_SETTINGS),
        ),
    )
}

WHY_STUDIES = ("protocol", "state", "budget")
"""The studies of the suite's own question (why uniform-random moves beat the learned planners
here): one axis each, every learned planner and the two bounds under each setting."""


READABLE_PREFIXES = {"sb3": "SB3"}
"""Methods that no study names whose label is a prefix and their variant (``sb3/td3`` reads "SB3 TD3")."""


def readable_label(method: str, variant: str) -> str:
    """The label of a method that no study names, in figures and tables: "SB3 TD3" for ``sb3/td3``,
    else the method's registered name."""
    if method in READABLE_PREFIXES:
        return f"{READABLE_PREFIXES[method]} {variant.upper()}"
    return method


class StudyUnavailable(ConfigError):
    """A study needs a method (or variant) that is not registered yet."""


def get_study(name: str) -> Study:
    if name not in STUDIES:
        raise ConfigError(f"unknown study {name!r} (choose from {', '.join(STUDIES)}; --list describes them)")
    return STUDIES[name]


def methods_named_by_studies() -> set[str]:
    return {entry.method for study in STUDIES.values() for entry in study.entries}


def resolve(study: Study) -> tuple[ResolvedEntry, ...]:
    """The study's entries with variants resolved; StudyUnavailable (one line) if one is missing.

    Open studies append every registered method that no study names, in its default variant;
    a study that does not need every entry leaves out those of unregistered methods.
    """
    resolved = []
    missing = sorted({entry.method for entry in study.entries if not catalog.is_available(entry.method)})
    if missing and study.needs_every_entry:
        names = f"method {missing[0]} is" if len(missing) == 1 else f"methods {', '.join(missing)} are"
        raise StudyUnavailable(f"study {study.name} is unavailable: {names} not registered")
    for entry in study.entries:
        if entry.method in missing:
            continue
        method = catalog.get_entry(entry.method)
        variant = entry.variant or method.default_variant
        try:
            method.check_variant(variant)
        except ConfigError:
            raise StudyUnavailable(
                f"study {study.name} is unavailable: method {entry.method} has no variant {variant!r}"
            ) from None
        variant = method.canonical_variant(variant)
        resolved.append(ResolvedEntry(entry.method, variant, entry.label, entry.group, method.cheats))
    if study.open_to_new_methods:
        named = methods_named_by_studies()
        for name in sorted(set(catalog.learning_method_names()) - named):
            method = catalog.get_entry(name)
            label = readable_label(name, method.default_variant)
            resolved.append(ResolvedEntry(name, method.default_variant, label, "", method.cheats))
    return tuple(resolved)
