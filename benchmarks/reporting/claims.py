"""The claims of the three papers, as data, and their evaluation on stored results (the thesis's
claims are :mod:`benchmarks.reporting.gymnasium.thesis_claims`, evaluated by the same functions).

A :class:`Claim` is a sentence of one paper (with the figure it rests on) and the comparisons
that test it. A :class:`Comparison` is a contrast of configuration means of one per-run
:class:`Statistic` (e.g. TD3-VTM's mean accuracy over k = 1..T minus TRPO's) with a
:class:`~benchmarks.reporting.stats.Direction`; :func:`evaluate_claims` gives, per claim and arm, each
comparison's estimate, its Welch t-interval, its own p and its Holm-adjusted "fails" p within the
claim, P(improvement) over seeds (with a stratified-bootstrap interval from 3 seeds per
configuration) and a verdict by :data:`~benchmarks.reporting.stats.VERDICT_RULES` and
:data:`~benchmarks.reporting.stats.CLAIM_RULE` (holds: intersection-union, no adjustment; fails: Holm).
Every judged comparison also gets, prospectively, the minimum detectable effect of its design and the
seeds per configuration that would detect each declared effect size of its statistic
(:attr:`Statistic.declared_effects`; 0.03 and 0.05 for accuracy), both from the pooled seed-to-seed
std of the claim's configurations, never from the observed effect.
Accuracy claims are tested on two statistics: the mean accuracy over k = 1..T, which decides the
verdict (the primary statistic), and the accuracy at k = T, shown beside it; T is the claim's own
horizon where its paper states one (E-TRPO: T = 10), else the last k every compared run evaluated.
A claim is evaluated on every arm the results hold; a comparison whose runs are missing is "not
run" and names them, one whose runs failed is "failed run". Every claim carries the fraction of
its paper's training budget its runs had (:func:`budget_fractions`), and a claim with a
:class:`Mechanism` that did not show at a budget under the paper's reads "budget too small",
whatever its comparisons gave (holds as well as fails or inconclusive: runs in which the mechanism
never engaged cannot confirm the paper's claim any more than refute it).

Margins are declared per comparison (:attr:`Comparison.margin`, with :attr:`Comparison.margin_why`
saying where the number comes from), never computed from the data being judged.
"""

from __future__ import annotations

import abc
import dataclasses
import functools
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from aorbench.config import config_from_dict, replace_checked
from aorbench.errors import AorError
from benchmarks.definitions import catalog
from benchmarks.definitions.studies import STUDIES
from benchmarks.reporting import stats
from benchmarks.reporting.stats import Direction, Estimate, Verdict, combine, contrast
from benchmarks.store.results import ResultTables

ACCURACY_SEED_STD = 0.033
"""The seed-to-seed standard deviation of the mean accuracy over k = 1..T of one learned planner,
pooled over stored runs: sqrt(sum (n - 1) s^2 / sum (n - 1)) = 0.0326 over the 38 learned
configurations (trained methods, every setting but the evaluation-only ``@first-frame``) with at
least two seeds in the synth paper-profile grid (``results-paper/all_runs.parquet``: E-TRPO@history
5 seeds, PPO-DE full and full@history 3 each) and the synth quick-profile why-studies grid
(``results-why/all_runs.parquet``: 35 configurations of DQL, E-TRPO, PPO-DE and TD3-VTM, 3 seeds
each), 78 degrees of freedom; with the ``@first-frame`` settings (one fixed first view) it is 0.044,
the paper-profile configurations alone give 0.035. Measured once (2026-12-21) and declared here:
the report never estimates a margin or a planning std from the runs it judges."""
NON_INFERIORITY_MARGIN = 0.03
"""How much lower mean accuracy (absolute) "A >= B" tolerates: 0.03, about one seed-to-seed std
(:data:`ACCURACY_SEED_STD` = 0.033, rounded down to the smaller declared effect size). A margin
of a third of that std (the 0.01 used before) made non-inferiority unreachable at any budget the
suite can train (172 seeds per configuration to show A >= B at A = B with 80% power); at 0.03 and A = B,
10 seeds show it about half the time (0.49 simulated by :mod:`benchmarks.reporting.calibration`,
0.22 at 5 seeds, 0.10 at 3)."""
NON_INFERIORITY_WHY = (
    f"about one seed-to-seed std of the mean accuracy over k = 1..T: {ACCURACY_SEED_STD:g}, pooled over the "
    "stored synth paper and why-studies runs of the learned planners"
)
"""The justification every accuracy non-inferiority comparison carries into the claims table."""
DECLARED_EFFECTS = (0.03, 0.05)
"""The accuracy differences the suite declares worth detecting (absolute mean accuracy over
k = 1..T): the seeds needed are sized for these, prospectively, never for an observed effect."""
EXPLOSION_FACTOR = 10.0
"""sigma-bar "explodes" if it ends above this multiple of its first logged value."""
INSIDE_BOUNDS_FRACTION = 0.8
"""sigma-bar is "kept inside its bounds" if at least this fraction of logged iterations are."""
ETRPO_HORIZON = 10
"""E-TRPO's maximum number of steps T (its sec. V-A: "we set the maximum step T for recognition as
T = 10"): its claims are judged at k <= 10 even where the common protocol evaluates further."""


def resolve_variant(method: str, variant: str | None) -> str:
    """The stored variant a claim's ``variant`` reads: for None the method's default (the paper's
    own configuration), and an alias as its canonical variant, under which its runs are trained
    (PPO-DE's ``c=0`` is ``BL+SSDN``); a method that is not registered keeps ``variant``, or gets
    the baselines' ``default``."""
    if not catalog.is_available(method):
        return catalog.BASELINE_VARIANT if variant is None else variant
    entry = catalog.get_entry(method)
    return entry.canonical_variant(entry.default_variant if variant is None else variant)


@dataclass(frozen=True)
class Group:
    """One configuration: a (method, variant) and the name the claim gives it."""

    method: str
    variant: str | None
    """None: the method's default variant (:func:`resolve_variant`)."""
    label: str

    @property
    def name(self) -> str:
        return f"{self.method}/{resolve_variant(self.method, self.variant)}"

    def resolved(self) -> Group:
        return dataclasses.replace(self, variant=resolve_variant(self.method, self.variant))


# Statistics ---------------------------------------------------------------------------------------
class Statistic(abc.ABC):
    """A number per run (seed), computed from its evaluation table or its training curves."""

    uses_horizon: bool = False
    """Whether the statistic depends on T, the last k of the runs compared."""
    declared_effects: tuple[float, ...] = ()
    """Effect sizes (distance from a comparison's boundary, on the statistic's scale) the report sizes
    seeds for, prospectively; empty: none declared (only the design's MDE is shown)."""

    @abc.abstractmethod
    def describe(self) -> str:
        """What the number is, for the claims table."""

    def curve_metrics(self) -> tuple[str, ...]:
        """The training-curve columns it reads (none for evaluation statistics)."""
        return ()

    @abc.abstractmethod
    def per_seed(self, tables: ResultTables, group: Group, arm: str, horizon: int) -> tuple[np.ndarray, str | None]:
        """(values over seeds, sorted by seed; why it cannot be computed, or None)."""


@dataclass(frozen=True)
class Accuracy(Statistic):
    """Mean accuracy over k = first_k..last_k; None stands for T (the last k of every run compared)."""

    first_k: int | None = 1
    last_k: int | None = None
    uses_horizon = True
    declared_effects = DECLARED_EFFECTS

    def describe(self) -> str:
        first = "T" if self.first_k is None else str(self.first_k)
        last = "T" if self.last_k is None else str(self.last_k)
        return f"accuracy at k = {last}" if first == last else f"mean accuracy over k = {first}..{last}"

    def per_seed(self, tables: ResultTables, group: Group, arm: str, horizon: int) -> tuple[np.ndarray, str | None]:
        runs = tables.runs_of(group, arm)
        first = horizon if self.first_k is None else self.first_k
        last = horizon if self.last_k is None else self.last_k
        window = runs[(runs["k"] >= first) & (runs["k"] <= last)]
        return window.groupby("seed")["accuracy"].mean().sort_index().to_numpy(), None


def _curve(
    tables: ResultTables, group: Group, arm: str, metrics: Sequence[str]
) -> tuple[dict[int, pd.DataFrame], str | None]:
    """Per seed, the training curve restricted to ``metrics`` (rows logging all of them)."""
    curves = tables.curves_of(group, arm)
    lacking = [metric for metric in metrics if not curves or any(metric not in frame for frame in curves.values())]
    if lacking:
        return {}, f"{group.name} ({arm}) curves lack {', '.join(lacking)}"
    per_seed = {seed: curves[seed].loc[:, list(metrics)].dropna() for seed in sorted(curves)}
    empty = [seed for seed, frame in per_seed.items() if frame.empty]
    if empty:
        return {}, f"{group.name} ({arm}) seed {empty[0]} logs no row with all of {', '.join(metrics)}"
    return per_seed, None


@dataclass(frozen=True)
class CurveChange(Statistic):
    """Mean of ``metric`` over the last ``fraction`` of logged rows minus over the first ``fraction``."""

    metric: str
    fraction: float = 0.2

    def curve_metrics(self) -> tuple[str, ...]:
        return (self.metric,)

    def describe(self) -> str:
        share = f"{self.fraction:.0%}"
        return f"{self.metric}: mean over the last {share} of training minus over the first {share}"

    def per_seed(self, tables: ResultTables, group: Group, arm: str, horizon: int) -> tuple[np.ndarray, str | None]:
        curves, missing = _curve(tables, group, arm, [self.metric])
        if missing:
            return np.empty(0), missing
        values = []
        for seed in sorted(curves):
            series = curves[seed][self.metric].to_numpy()
            width = max(1, math.ceil(self.fraction * series.size))
            values.append(series[-width:].mean() - series[:width].mean())
        return np.asarray(values), None


@dataclass(frozen=True)
class CurveLogRatio(Statistic):
    """log(``metric`` at the first row at or past ``at_fraction`` of training / its first logged value)."""

    metric: str
    at_fraction: float

    def curve_metrics(self) -> tuple[str, ...]:
        return (self.metric,)

    def describe(self) -> str:
        where = "the end" if self.at_fraction >= 1.0 else f"{self.at_fraction:.0%} of training"
        return f"log({self.metric} at {where} / {self.metric} at the start)"

    def per_seed(self, tables: ResultTables, group: Group, arm: str, horizon: int) -> tuple[np.ndarray, str | None]:
        curves, missing = _curve(tables, group, arm, [self.metric])
        if missing:
            return np.empty(0), missing
        values = []
        for seed in sorted(curves):
            series = curves[seed][self.metric]
            steps = series.index.to_numpy()
            target = steps[0] + self.at_fraction * (steps[-1] - steps[0])
            later = series[steps >= target - 1e-9]
            if series.iloc[0] <= 0 or later.iloc[0] <= 0:
                return np.empty(0), f"{group.name} ({arm}) seed {seed}: {self.metric} is not positive"
            values.append(math.log(later.iloc[0] / series.iloc[0]))
        return np.asarray(values), None


@dataclass(frozen=True)
class FractionInsideBounds(Statistic):
    """Fraction of logged rows with ``low <= metric <= high``, counted from the first row inside
    the bounds (the climb into the first stage is excluded) and over rows whose upper bound is
    positive (a bound below zero cannot hold a standard deviation)."""

    metric: str
    low: str
    high: str

    def curve_metrics(self) -> tuple[str, ...]:
        return (self.metric, self.low, self.high)

    def describe(self) -> str:
        bounds = f"{self.low} <= {self.metric} <= {self.high}"
        return f"fraction of iterations with {bounds} (after first entry; {self.high} > 0)"

    def per_seed(self, tables: ResultTables, group: Group, arm: str, horizon: int) -> tuple[np.ndarray, str | None]:
        curves, missing = _curve(tables, group, arm, [self.metric, self.low, self.high])
        if missing:
            return np.empty(0), missing
        values = []
        for seed in sorted(curves):
            frame = curves[seed]
            frame = frame[frame[self.high] > 0]
            inside = ((frame[self.metric] >= frame[self.low]) & (frame[self.metric] <= frame[self.high])).to_numpy()
            if not inside.any():
                values.append(0.0)
                continue
            values.append(float(inside[int(inside.argmax()) :].mean()))
        return np.asarray(values), None


@dataclass(frozen=True)
class Mechanism:
    """What must have happened in training for a claim to be testable at all: some seed of
    ``group`` logged ``metric`` at or above the curve column ``bound`` at least once.

    A claim whose mechanism did not show, in runs trained on less than the paper's budget, reads
    "budget too small" whatever its comparisons give, "holds" included (the comparisons' own
    reading is kept beside it, :attr:`ClaimResult.comparisons_verdict`): runs in which the mechanism
    never engaged could not have shown what the paper measures, so they can neither confirm nor
    refute it; a hold there says that something other than the paper's mechanism made the difference.
    At the paper's budget the verdict stands, whatever the mechanism did (the paper's own budget is
    then the test).
    """

    group: Group
    metric: str
    bound: str
    rule: str
    """The rule in words, for the report."""

    def shows(self, tables: ResultTables, arm: str) -> bool | None:
        """True if some seed reached the bound, False if none did, None if the curves are not stored."""
        curves, missing = _curve(tables, self.group.resolved(), arm, [self.metric, self.bound])
        if missing:
            return None
        return any(bool((frame[self.metric] >= frame[self.bound]).any()) for frame in curves.values())


ACCURACY_STATISTICS: tuple[Statistic, ...] = (Accuracy(1, None), Accuracy(None, None))
"""Mean accuracy over k = 1..T (primary: decides the verdict) and accuracy at k = T."""


# Comparisons and claims ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Comparison:
    """``sum_i weight_i * mean(statistic of group_i) - reference`` compared with 0 by ``direction``."""

    label: str
    terms: tuple[tuple[Group, float], ...]
    direction: Direction
    reference: float = 0.0
    margin: float = 0.0
    """Tolerance of :attr:`Direction.AT_LEAST` and :attr:`Direction.EQUIVALENT`, declared with the
    claim (never computed from the runs judged)."""
    margin_why: str = ""
    """Where the margin's number comes from (shown beside the comparison); empty without a margin."""

    @property
    def groups(self) -> tuple[Group, ...]:
        return tuple(group for group, _ in self.terms)


def greater(a: Group, b: Group) -> Comparison:
    """A > B."""
    return Comparison(f"{a.label} > {b.label}", ((a, 1.0), (b, -1.0)), Direction.GREATER)


def at_least(a: Group, b: Group, margin: float = NON_INFERIORITY_MARGIN, why: str | None = None) -> Comparison:
    """A >= B, within ``margin`` (non-inferiority); ``why``: the margin's justification (default: the
    accuracy margin's, :data:`NON_INFERIORITY_WHY`, when ``margin`` is that one)."""
    if why is None:
        why = NON_INFERIORITY_WHY if margin == NON_INFERIORITY_MARGIN else ""
    return Comparison(
        f"{a.label} >= {b.label}", ((a, 1.0), (b, -1.0)), Direction.AT_LEAST, margin=margin, margin_why=why
    )


def equivalent(a: Group, b: Group, margin: float, why: str) -> Comparison:
    """A = B within +-``margin`` (TOST at 90%: :func:`~benchmarks.reporting.stats.equivalence_decisions`);
    ``why``: where the margin comes from."""
    if not margin > 0:
        raise ValueError(f"an equivalence margin must be positive, got {margin}")
    return Comparison(
        f"{a.label} = {b.label} (within {margin:g})",
        ((a, 1.0), (b, -1.0)),
        Direction.EQUIVALENT,
        margin=margin,
        margin_why=why,
    )


def gap_grows(a_small: Group, b_small: Group, a_large: Group, b_large: Group) -> Comparison:
    """(A - B) in the large setting exceeds (A - B) in the small one."""
    return Comparison(
        f"({a_large.label} - {b_large.label}) > ({a_small.label} - {b_small.label})",
        ((a_large, 1.0), (b_large, -1.0), (a_small, -1.0), (b_small, 1.0)),
        Direction.GREATER,
    )


def one_group(group: Group, direction: Direction, reference: float, label: str) -> Comparison:
    """The statistic of one configuration against a fixed reference."""
    return Comparison(label, ((group, 1.0),), direction, reference=reference)


@dataclass(frozen=True)
class Claim:
    """One claim of a paper and the comparisons that test it."""

    id: str
    figure: str
    """The paper figure the claim rests on, e.g. "TD3-VTM Fig. 5"."""
    statement: str
    comparisons: tuple[Comparison, ...]
    statistics: tuple[Statistic, ...] = ACCURACY_STATISTICS
    """The first ``deciding`` decide the verdict; the others are shown beside it."""
    horizon: int | None = None
    """T the claim is judged on where its paper states one (E-TRPO's T = 10); None: the last k
    every compared run evaluated."""
    mechanism: Mechanism | None = None
    """What must show in training for the claim to be testable (None: nothing beyond the runs)."""
    deciding: int = 1
    """How many of the first ``statistics`` decide: the claim holds only if every one of them holds
    (e.g. the thesis's "converges faster and higher": the area under the curve and the converged value)."""

    def __post_init__(self) -> None:
        if not 1 <= self.deciding <= len(self.statistics):
            raise ValueError(f"claim {self.id}: deciding must lie in 1..{len(self.statistics)}, got {self.deciding}")

    @property
    def groups(self) -> tuple[Group, ...]:
        seen: dict[Group, None] = {}
        for comparison in self.comparisons:
            seen.update(dict.fromkeys(comparison.groups))
        return tuple(seen)

    @property
    def curve_metrics(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(metric for statistic in self.statistics for metric in statistic.curve_metrics()))


def _g(method: str, variant: str, label: str) -> Group:
    return Group(method, variant, label)


SINGLE_VIEW = _g("single_view", None, "single view")
RANDOM = _g("random", None, "random")
RANDOM_DISCRETE = _g("random_discrete", None, "random (discrete)")
SEQUENTIAL = _g("sequential", None, "sequential")
DQL = _g("dql", None, "DQL")
REPS = _g("reps", None, "REPS")
ETRPO = _g("etrpo", None, "E-TRPO")
TRPO = _g("etrpo", None, "TRPO")
DDPG = _g("td3_vtm", "ddpg", "DDPG")
TD3_VTM = _g("td3_vtm", "ours", "TD3-VTM")
WO_BC = _g("td3_vtm", "woBC", "woBC")
WO_VTM = _g("td3_vtm", "woVTM", "woVTM")
UNIFORM = _g("td3_vtm", "uniform", "uniform replay")
OURS_K = {k: _g("td3_vtm", f"ours-K{k}", f"Ours(K={k})") for k in ("1e4", "1e5", "1e6")}
WO_BC_K = {k: _g("td3_vtm", f"woBC-K{k}", f"woBC(K={k})") for k in ("1e4", "1e5", "1e6")}
PPO_DE = _g("ppo_de", "full", "PPO-DE")
PPO_ABLATIONS = tuple(
    _g("ppo_de", variant, variant.replace("sigma", "σ").replace("=", " = "))  # as fig. 7 writes them
    for variant in ("BL(sigma=0.1)", "BL(sigma=100)", "BL+SSDN", "BL+SSDN+ER(c=0.03)", "BL+SSDN+ER(c=0.3)")
)
PPO_ER_03 = PPO_ABLATIONS[-1]
ILDDE = _g("ppo_de", "ILDDE", "ILDDE")
ADAPTIVE_C = _g("ppo_de", "full", "adaptive c")


def _ppo_c(c: str) -> Group:
    return _g("ppo_de", f"c={c}", f"c = {c}")


SIGMA = STUDIES["entropy"].curve_metric
"""The PPO-DE curve column of sigma-bar (PPO fig. 3's study)."""
SIGMA_BOUNDS = ("sigma_low", "sigma_high")
"""The PPO-DE curve columns of sigma_L(t) and sigma_H(t) (eq. 8)."""
SIGMA_EARLY = CurveLogRatio(SIGMA, at_fraction=0.2)
SIGMA_END = CurveLogRatio(SIGMA, at_fraction=1.0)
ETRPO_REWARD = STUDIES["etrpo-reward"].curve_metric
"""The E-TRPO curve column of the average reward per episode (E-TRPO fig. 2's study)."""
SCHEDULE_SHOWS = Mechanism(
    ADAPTIVE_C,
    SIGMA,
    SIGMA_BOUNDS[0],
    "PPO-DE's entropy schedule (eq. 7-8) shows only once adaptive c's sigma-bar has reached the first stage's "
    "lower bound sigma_L in at least one seed",
)
"""PPO-DE figs. 3, 7 and 8 are about the dynamic exploration of eq. 7-8: without sigma-bar ever
entering the stage bounds (e.g. 60 of 4,200 iterations: sigma-bar stays near 0.7 under bounds of
106-120), neither the schedule nor its ablations nor the constant-c sweep can show what the paper
measures."""

CLAIMS: tuple[Claim, ...] = (
    Claim(
        "td3-fig5-planning",
        "TD3-VTM Fig. 5",
        "Viewpoint planning of any kind beats single-view recognition",
        tuple(greater(group, SINGLE_VIEW) for group in (RANDOM, SEQUENTIAL, DQL, TRPO, TD3_VTM)),
    ),
    Claim(
        "td3-fig5-purposeful",
        "TD3-VTM Fig. 5",
        "Purposeful planning (DQL, TRPO, TD3-VTM) beats blind planning (random, sequential)",
        tuple(greater(a, b) for a in (DQL, TRPO, TD3_VTM) for b in (RANDOM, SEQUENTIAL)),
    ),
    Claim(
        "td3-fig5-continuous",
        "TD3-VTM Fig. 5",
        "Continuous planning (TRPO, TD3-VTM) beats discrete planning (DQL)",
        (greater(TRPO, DQL), greater(TD3_VTM, DQL)),
    ),
    Claim("td3-fig5-ours", "TD3-VTM Fig. 5", "TD3-VTM beats TRPO", (greater(TD3_VTM, TRPO),)),
    Claim(
        "td3-fig8-order",
        "TD3-VTM Fig. 8",
        "Ours > woBC > woVTM",
        (greater(TD3_VTM, WO_BC), greater(WO_BC, WO_VTM)),
    ),
    Claim(
        "td3-fig8-gap",
        "TD3-VTM Fig. 8",
        "The gap between Ours and woBC grows with the buffer capacity K",
        (
            gap_grows(OURS_K["1e4"], WO_BC_K["1e4"], OURS_K["1e5"], WO_BC_K["1e5"]),
            gap_grows(OURS_K["1e5"], WO_BC_K["1e5"], OURS_K["1e6"], WO_BC_K["1e6"]),
        ),
    ),
    Claim("td3-fig9", "TD3-VTM Fig. 9", "Prioritized sampling beats uniform sampling", (greater(TD3_VTM, UNIFORM),)),
    Claim(
        "ppo-fig3-shrink",
        "PPO-DE Fig. 3",
        "With c = 0, sigma-bar shrinks early in training",
        (one_group(_ppo_c("0"), Direction.LESS, 0.0, "sigma-bar(20%) / sigma-bar(0) of c = 0 < 1"),),
        statistics=(SIGMA_EARLY,),
        mechanism=SCHEDULE_SHOWS,
    ),
    Claim(
        "ppo-fig3-small-c",
        "PPO-DE Fig. 3",
        "A constant c <= 0.03 does not prevent the early shrinkage",
        (one_group(_ppo_c("0.03"), Direction.LESS, 0.0, "sigma-bar(20%) / sigma-bar(0) of c = 0.03 < 1"),),
        statistics=(SIGMA_EARLY,),
        mechanism=SCHEDULE_SHOWS,
    ),
    Claim(
        "ppo-fig3-explode",
        "PPO-DE Fig. 3",
        f"A constant c > 0.03 makes sigma-bar explode (end above {EXPLOSION_FACTOR:g}x its start)",
        tuple(
            one_group(
                _ppo_c(c),
                Direction.GREATER,
                math.log(EXPLOSION_FACTOR),
                f"sigma-bar(end) / sigma-bar(0) of c = {c} > {EXPLOSION_FACTOR:g}",
            )
            for c in ("0.04", "0.05", "0.1", "0.3", "0.5")
        ),
        statistics=(SIGMA_END,),
        mechanism=SCHEDULE_SHOWS,
    ),
    Claim(
        "ppo-fig3-adaptive",
        "PPO-DE Fig. 3",
        f"Adaptive c keeps sigma-bar inside its bounds (at least {INSIDE_BOUNDS_FRACTION:.0%} of iterations)",
        (
            one_group(
                ADAPTIVE_C,
                Direction.GREATER,
                INSIDE_BOUNDS_FRACTION,
                f"fraction inside [sigma_L, sigma_H] of adaptive c > {INSIDE_BOUNDS_FRACTION:g}",
            ),
        ),
        statistics=(FractionInsideBounds(SIGMA, *SIGMA_BOUNDS),),
        mechanism=SCHEDULE_SHOWS,
    ),
    Claim(
        "ppo-fig7-full",
        "PPO-DE Fig. 7",
        "The full scheme beats every ablation",
        tuple(greater(PPO_DE, ablation) for ablation in PPO_ABLATIONS),
        mechanism=SCHEDULE_SHOWS,
    ),
    Claim(
        "ppo-fig7-worst",
        "PPO-DE Fig. 7",
        "BL+SSDN+ER(c=0.3) is the worst ablation",
        tuple(greater(ablation, PPO_ER_03) for ablation in PPO_ABLATIONS[:-1]),
        mechanism=SCHEDULE_SHOWS,
    ),
    Claim(
        "ppo-fig8",
        "PPO-DE Fig. 8",
        "Dynamic exploration beats ILDDE",
        (greater(PPO_DE, ILDDE),),
        mechanism=SCHEDULE_SHOWS,
    ),
    Claim(
        "ppo-fig9",
        "PPO-DE Fig. 9",
        "PPO-DE > E-TRPO > DQL > random, sequential",
        (greater(PPO_DE, ETRPO), greater(ETRPO, DQL), greater(DQL, RANDOM_DISCRETE), greater(DQL, SEQUENTIAL)),
    ),
    Claim(
        "etrpo-fig2",
        "E-TRPO Fig. 2",
        "The average reward rises over training",
        (one_group(ETRPO, Direction.GREATER, 0.0, "late - early average reward of E-TRPO > 0"),),
        statistics=(CurveChange(ETRPO_REWARD),),
    ),
    Claim(
        "etrpo-fig3-best",
        "E-TRPO Fig. 3",
        "E-TRPO is at least as good as DQL, REPS, DDPG, random and sequential",
        tuple(at_least(ETRPO, other) for other in (DQL, REPS, DDPG, RANDOM, SEQUENTIAL)),
        horizon=ETRPO_HORIZON,
    ),
    Claim(
        "etrpo-fig3-sequential",
        "E-TRPO Fig. 3",
        "Sequential is the poorest strategy",
        tuple(greater(other, SEQUENTIAL) for other in (ETRPO, DQL, REPS, DDPG, RANDOM)),
        horizon=ETRPO_HORIZON,
    ),
)


# Evaluation ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ComparisonResult:
    """One comparison of one claim on one arm, for one statistic."""

    comparison: Comparison
    statistic: str
    primary: bool
    """True for the statistic that decides the claim's verdict."""
    horizon: int | None
    """T: the claim's horizon or the last k every compared run evaluated; None for statistics that
    do not use it or when not run."""
    seeds: tuple[int, ...]
    """Seeds per group, in the order of ``comparison.terms``."""
    means: tuple[float, ...]
    """Mean of the statistic over seeds, per group (NaN if not run)."""
    estimate: Estimate | None
    """None if not run."""
    verdict: Verdict
    missing: tuple[str, ...]
    """Why it is not run: missing runs or curve columns, or the runs that failed."""
    stds: tuple[float, ...] = ()
    """Standard deviation of the statistic over seeds, per group (empty if not run)."""
    p_value: float = math.nan
    """The p of the test whose rejection reads "holds", unadjusted (intersection-union): the two-sided
    Welch p at the boundary (0, or -margin for A >= B); TOST's p for an equivalence."""
    adjusted_p: float = math.nan
    """The "fails" p adjusted by Holm's method over the claim's deciding comparisons (or, for a
    statistic shown beside them, over that statistic's comparisons)."""
    family: int = 1
    """Number of comparisons in that family (m of Holm's method)."""
    probability: float = math.nan
    """P(improvement): the probability that one seed of each configuration shows the claimed order."""
    probability_ci: tuple[float, float] = (math.nan, math.nan)
    """Stratified-bootstrap 95% interval of ``probability`` (NaN below 3 seeds per configuration)."""
    pooled_std: float = math.nan
    """Pooled seed-to-seed std of the statistic over the claim's configurations on this arm (the
    nuisance parameter of the prospective power below; NaN below two seeds)."""
    detectable: float = math.nan
    """The design's minimum detectable effect: the smallest distance from the boundary that these
    seeds detect with 80% power at the unadjusted 0.05 of "holds", every configuration having
    ``pooled_std`` (NaN for an equivalence or below two seeds)."""
    seeds_needed: tuple[tuple[float, int | None], ...] = ()
    """(declared effect, seeds per configuration that detect it with 80% power at 0.05, from
    ``pooled_std``; None beyond :data:`~benchmarks.reporting.stats.MAX_SEEDS`) per declared effect
    of the statistic (:attr:`Statistic.declared_effects`): sized prospectively, not from the observed effect."""

    @property
    def one_seed(self) -> bool:
        """Whether a configuration has a single seed: its numbers are descriptive, never a verdict."""
        return self.estimate is not None and min(self.seeds) < 2


@dataclass(frozen=True)
class ClaimResult:
    """One claim on one arm: its verdict (from the primary statistic) and every comparison."""

    claim: Claim
    arm: str
    verdict: Verdict
    comparisons: tuple[ComparisonResult, ...]
    budget_fraction: float | None = None
    """The smallest fraction of its paper's training budget any trained configuration of the claim
    had (:func:`budget_fractions`); None if no trained configuration's budget is known."""
    comparisons_verdict: Verdict | None = None
    """What the comparisons alone give (:func:`~benchmarks.reporting.stats.combine`) where the claim's
    verdict is "budget too small"; None otherwise (then it is ``verdict``)."""
    note: str = ""
    """Why the verdict is "budget too small" or "failed run", and what a claim left out (empty otherwise)."""

    @property
    def missing(self) -> tuple[str, ...]:
        seen: dict[str, None] = {}
        for result in self.comparisons:
            seen.update(dict.fromkeys(result.missing))
        return tuple(seen)


FailedRuns = Mapping[tuple[str, str, str], str]
"""(method, variant, arm) -> the one-line error of a failed run of that configuration."""


def _evaluate_comparison(
    tables: ResultTables,
    comparison: Comparison,
    statistic: Statistic,
    primary: bool,
    arm: str,
    horizon: int | None = None,
    failed: FailedRuns | None = None,
) -> ComparisonResult:
    """The per-seed samples of one comparison from the stored results, judged by
    :func:`judge_samples` (its verdict alone; :func:`_judge_family` adjusts it).

    ``tables`` is anything with ``runs_of(group, arm)`` (a frame with a ``seed`` column, and ``k``
    where the statistic uses the horizon) that the statistic's ``per_seed`` reads: the papers'
    :class:`~benchmarks.store.results.ResultTables`, or another study's runs in that form."""
    stored = [tables.runs_of(group, arm) for group in comparison.groups]
    seeds = tuple(runs["seed"].nunique() for runs in stored)
    failures = tuple(
        f"{group.name} ({arm}) failed: {failed[(group.method, group.variant, arm)]}"
        for group in comparison.groups
        if failed and (group.method, group.variant, arm) in failed
    )
    missing = tuple(
        f"{group.name} ({arm})" for group, runs in zip(comparison.groups, stored, strict=True) if runs.empty
    )
    if missing:
        return not_judged(comparison, statistic.describe(), primary, None, seeds, failures or missing, bool(failures))
    last_k = 0
    if statistic.uses_horizon:
        last_k = int(min(runs["k"].max() for runs in stored))
        if horizon is not None:
            last_k = min(last_k, horizon)
    used_horizon = last_k if statistic.uses_horizon else None
    computed = [statistic.per_seed(tables, group, arm, last_k) for group in comparison.groups]
    reasons = tuple(reason for _, reason in computed if reason)
    if reasons:
        return not_judged(
            comparison, statistic.describe(), primary, used_horizon, seeds, failures or reasons, bool(failures)
        )
    return judge_samples(
        comparison, statistic.describe(), primary, [values for values, _ in computed], used_horizon, failures
    )


def not_judged(
    comparison: Comparison,
    statistic: str,
    primary: bool,
    horizon: int | None,
    seeds: tuple[int, ...],
    why: tuple[str, ...],
    failed: bool,
) -> ComparisonResult:
    """A comparison without samples: "failed run" if a run it needs failed, else "not run"."""
    state = Verdict.FAILED_RUN if failed else Verdict.NOT_RUN
    not_run = (math.nan,) * len(comparison.terms)
    return ComparisonResult(comparison, statistic, primary, horizon, seeds, not_run, None, state, why)


def judge_samples(
    comparison: Comparison,
    statistic: str,
    primary: bool,
    samples: Sequence[np.ndarray],
    horizon: int | None = None,
    failures: tuple[str, ...] = (),
) -> ComparisonResult:
    """One comparison from its per-seed samples (one array per term): the Welch estimate, its p at
    the boundary, P(improvement) and the unadjusted verdict. Pure: arrays in, result out."""
    weights = [weight for _, weight in comparison.terms]
    estimate = contrast(samples, weights, comparison.reference)
    p, _ = stats.decision_p_values(comparison.direction, estimate.value, estimate.se, estimate.df, comparison.margin)
    direction = None if comparison.direction is Direction.EQUIVALENT else comparison.direction
    return ComparisonResult(
        comparison=comparison,
        statistic=statistic,
        primary=primary,
        horizon=horizon,
        seeds=tuple(len(values) for values in samples),
        means=tuple(float(np.mean(values)) for values in samples),
        estimate=estimate,
        verdict=Verdict.FAILED_RUN if failures else stats.verdict(comparison.direction, estimate, comparison.margin),
        missing=failures,
        stds=tuple(float(np.std(values, ddof=1)) if len(values) > 1 else math.nan for values in samples),
        p_value=float(p),
        probability=stats.probability_of_improvement(samples, weights, comparison.reference, direction),
        probability_ci=stats.probability_of_improvement_ci(samples, weights, comparison.reference, direction),
    )


@functools.lru_cache(maxsize=4096)
def _design_power(
    direction: Direction, pooled: float, counts: tuple[int, ...], weights: tuple[float, ...], effects: tuple[float, ...]
) -> tuple[float, tuple[tuple[float, int | None], ...]]:
    """(MDE, seeds per declared effect) of one design, every configuration with std ``pooled``."""
    if not math.isfinite(pooled) or min(counts) < 2:
        return math.nan, ()
    if direction is Direction.EQUIVALENT:  # TOST's power is not the two-sided test's: none shown
        return math.nan, ()
    stds = [pooled] * len(counts)
    mde = stats.minimum_detectable_effect(stds, list(counts), list(weights), stats.ALPHA)
    return mde, tuple((effect, stats.seeds_to_detect(effect, stds, list(weights), stats.ALPHA)) for effect in effects)


def _hardest(comparisons: Sequence[Comparison], effect: float, std: float, alpha: float, power: float) -> int | None:
    """The most seeds any of ``comparisons`` needs (None if one needs more than stats.MAX_SEEDS)."""
    needed = [
        stats.seeds_to_detect(effect, [std] * len(c.terms), [w for _, w in c.terms], alpha, power) for c in comparisons
    ]
    return None if any(n is None for n in needed) else max(needed)


def seed_plan(
    claims: Sequence[Claim] = CLAIMS,
    std: float = ACCURACY_SEED_STD,
    effects: Sequence[float] = DECLARED_EFFECTS,
    target: float = stats.POWER,
) -> pd.DataFrame:
    """The seeds per configuration each claim needs, planned before any run: every configuration
    has the pooled seed-to-seed std ``std`` and every comparison the declared effect (its distance
    from the boundary, as :func:`_design_power` reads it), Welch's test at 0.05 (:func:`stats.seeds_to_detect`).

    - ``holds``: the intersection-union rule tests each of the m comparisons at 0.05, and the claim
      holds only if all do; with each at power ``target ** (1 / m)`` the claim's power is at least
      about ``target`` (the comparisons share configurations, so they rarely fail apart);
    - ``fails``: Holm over the m comparisons; to show one comparison reversed by the effect, it is
      tested at 0.05 / m in the worst case;
    - ``one comparison``: the hardest comparison alone at ``target`` (what a single figure asks).

    Claims on another statistic than accuracy (PPO-DE fig. 3's sigma, E-TRPO fig. 2's reward) and
    equivalence comparisons (TOST's power is not this test's) read None."""
    rows = []
    for claim in claims:
        tested = [c for c in claim.comparisons if c.direction is not Direction.EQUIVALENT]
        row: dict[str, object] = {"claim": claim.id, "figure": claim.figure, "comparisons": len(tested)}
        accuracy = claim.statistics == ACCURACY_STATISTICS and bool(tested)
        m = len(tested)
        for effect in effects:
            designs = {"one comparison": (stats.ALPHA, target), "holds": (stats.ALPHA, target ** (1 / max(m, 1)))}
            designs["fails"] = (stats.ALPHA / max(m, 1), target)
            for name, (alpha, power) in designs.items():
                row[f"{name} ({effect:g})"] = _hardest(tested, effect, std, alpha, power) if accuracy else None
        rows.append(row)
    return pd.DataFrame(rows)


def _pooled_std(results: Sequence[ComparisonResult]) -> float:
    """Pooled std over the distinct configurations of ``results`` (each counted once)."""
    seen: dict[str, tuple[int, float]] = {}
    for result in results:
        for (group, _), n, sd in zip(result.comparison.terms, result.seeds, result.stds, strict=False):
            if n > 1 and math.isfinite(sd):
                seen[group.name] = (n, sd)
    dof = sum(n - 1 for n, _ in seen.values())
    return math.sqrt(sum((n - 1) * sd**2 for n, sd in seen.values()) / dof) if dof else math.nan


def _judge_family(
    results: Sequence[ComparisonResult], effects: Sequence[tuple[float, ...]] = ()
) -> list[ComparisonResult]:
    """One claim's family of comparisons judged together by
    :func:`~benchmarks.reporting.stats.family_decisions` (holds: each at its own 0.05; fails: Holm
    over the family), with each judged comparison's prospective MDE and seeds per declared effect
    (``effects``, one tuple per result; from the pooled std of the family's configurations)."""
    m = len(results)
    if not m:
        return []
    effects = list(effects) or [()] * m
    estimates = [result.estimate for result in results]
    value = np.array([e.value if e else math.nan for e in estimates])
    se = np.array([e.se if e else math.nan for e in estimates])
    df = np.array([e.df if e else math.nan for e in estimates])
    codes, adjusted, _ = stats.family_decisions(
        [r.comparison.direction for r in results], value, se, df, [r.comparison.margin for r in results]
    )
    pooled = _pooled_std(results)
    judged = []
    for result, code, p, declared in zip(results, codes, adjusted, effects, strict=True):
        if result.estimate is None:
            judged.append(dataclasses.replace(result, family=m))
            continue
        comparison = result.comparison
        decided = {1: Verdict.HOLDS, -1: Verdict.FAILS, 0: Verdict.INCONCLUSIVE}[int(code)]
        verdict = Verdict.FAILED_RUN if result.verdict is Verdict.FAILED_RUN else decided
        weights = tuple(weight for _, weight in comparison.terms)
        mde, needed = _design_power(comparison.direction, pooled, result.seeds, weights, tuple(declared))
        judged.append(
            dataclasses.replace(
                result,
                adjusted_p=float(p),
                family=m,
                verdict=verdict,
                pooled_std=pooled,
                detectable=mde,
                seeds_needed=needed,
            )
        )
    return judged


def budget_percent(fraction: float) -> str:
    """A share of the paper's budget for a reader: "25%", "1.4%", "0.048%"."""
    return f"{fraction:.0%}" if fraction >= 0.1 else f"{100 * fraction:.2g}%"


def _budget_fraction(claim: Claim, budgets: Mapping[tuple[str, str], float] | None) -> float | None:
    known = [budgets[(g.method, g.variant)] for g in claim.groups if budgets and (g.method, g.variant) in budgets]
    return min(known) if known else None


def evaluate_claims(
    tables: ResultTables,
    claims: Iterable[Claim] = CLAIMS,
    arms: Sequence[str] | None = None,
    budgets: Mapping[tuple[str, str], float] | None = None,
    failed: FailedRuns | None = None,
) -> list[ClaimResult]:
    """Every claim on every arm (default: the arms the results hold), in claim order.

    ``budgets``: (method, variant) -> fraction of the paper's training budget its runs had
    (:func:`budget_fractions`); ``failed``: the configurations with a failed run on an arm, with
    its one-line error (their comparisons are "failed run")."""
    results = []
    for claim in claims:
        claim = dataclasses.replace(
            claim,
            comparisons=tuple(
                dataclasses.replace(
                    comparison, terms=tuple((group.resolved(), weight) for group, weight in comparison.terms)
                )
                for comparison in claim.comparisons
            ),
        )
        fraction = _budget_fraction(claim, budgets)
        n = len(claim.comparisons)
        for arm in tables.arms if arms is None else arms:
            raw = [
                [
                    _evaluate_comparison(
                        tables, comparison, statistic, index < claim.deciding, arm, claim.horizon, failed
                    )
                    for comparison in claim.comparisons
                ]
                for index, statistic in enumerate(claim.statistics)
            ]
            effects = [statistic.declared_effects for statistic in claim.statistics]
            # The deciding statistics' comparisons are one family (Holm for "fails" over all of them);
            # a statistic shown beside them is its own family.
            deciding = _judge_family(
                [r for family in raw[: claim.deciding] for r in family],
                [effects[i] for i in range(claim.deciding) for _ in range(n)],
            )
            by_statistic = [deciding[i * n : (i + 1) * n] for i in range(claim.deciding)]
            by_statistic += [
                _judge_family(raw[i], [effects[i]] * n) for i in range(claim.deciding, len(claim.statistics))
            ]
            comparisons = tuple(family[i] for i in range(n) for family in by_statistic)
            verdict = combine([result.verdict for result in deciding])
            note, alone = "", None
            if verdict is Verdict.FAILED_RUN:
                note = "; ".join(
                    dict.fromkeys(m for r in deciding if r.verdict is Verdict.FAILED_RUN for m in r.missing)
                )
            elif (
                verdict in (Verdict.HOLDS, Verdict.FAILS, Verdict.INCONCLUSIVE)
                and claim.mechanism is not None
                and fraction is not None
                and fraction < 1.0
                and claim.mechanism.shows(tables, arm) is False
            ):
                verdict, alone = Verdict.BUDGET_TOO_SMALL, verdict
                note = (
                    f"{claim.mechanism.rule}; in no seed did it, at {budget_percent(fraction)} of the paper's budget "
                    f"(the comparisons alone read {alone}: without the mechanism they test something else)"
                )
            results.append(ClaimResult(claim, arm, verdict, comparisons, fraction, alone, note))
    return results


# Budgets ------------------------------------------------------------------------------------------
_WORK_FIELD = ("steps", "iterations", "episodes", "epochs", "updates", "passes", "samples", "sequences", "timesteps")
"""Names of the config fields that size training (a profile shortens a run through them)."""


def budget_fraction(method: str, stored: Mapping[str, object]) -> float | None:
    """The fraction of the paper's training budget one stored run had, from its ``config.json``.

    The paper's config is the method's defaults with the run's variant overrides (the defaults are
    the papers' values). The work is the method's ``training_budget(config)`` where it has one,
    else the product of the fields its profiles shorten whose names say they size training
    (steps, iterations, passes, ...; for a method whose fields are alternatives, e.g. SB3's
    timesteps for TD3 and iterations for PPO, the product understates its share). None for a
    baseline (nothing to train), a method that is not registered, or a config it cannot read.
    """
    if not catalog.is_available(method):
        return None
    entry = catalog.get_entry(method)
    if entry.baseline:
        return None
    method_section = stored.get("method", {})
    overrides = method_section.get("variant_overrides", {}) if isinstance(method_section, dict) else {}
    if not isinstance(stored.get("method_config"), dict):
        return None
    try:
        paper = replace_checked(entry.config_cls(), dict(overrides))
        run = config_from_dict(entry.config_cls, dict(stored["method_config"]))
    except (AorError, TypeError, ValueError):  # a config of an older version of the method
        return None
    if entry.training_budget is not None:
        full = float(entry.training_budget(paper))
        return float(entry.training_budget(run)) / full if full > 0 else None
    names = sorted(
        {name for budgets in entry.profile_budgets.values() for name in budgets if any(w in name for w in _WORK_FIELD)}
    )
    fraction = 1.0
    for name in names:
        full, used = getattr(paper, name), getattr(run, name)
        if isinstance(full, (int, float)) and not isinstance(full, bool) and full > 0:
            fraction *= float(used) / float(full)
    return fraction


def budget_fractions(configs: Mapping[object, Mapping[str, object]]) -> dict[tuple[str, str], float]:
    """(method, variant) -> the smallest :func:`budget_fraction` of its stored runs (keys with
    ``method`` and ``variant``, e.g. RunKeys, to their ``config.json``); baselines are left out."""
    fractions: dict[tuple[str, str], float] = {}
    for key, stored in configs.items():
        fraction = budget_fraction(key.method, stored)
        if fraction is not None:
            name = (key.method, key.variant)
            fractions[name] = min(fraction, fractions.get(name, fraction))
    return fractions
