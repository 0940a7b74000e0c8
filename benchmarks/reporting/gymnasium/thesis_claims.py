"""The thesis's claims C1-C7 and C11 as :class:`~benchmarks.reporting.claims.Claim` objects, judged
by the same machinery as the three papers' claims (Welch t-intervals, Holm within a claim, the
statuses "not run" and "failed run"): :func:`evaluate` gives :class:`~benchmarks.reporting.claims.ClaimResult`
rows that the thesis report and the main report render with the same tables.

The thesis study stores one JSON run per cell and seed (:mod:`benchmarks.thesis`); :class:`ThesisTables`
presents them in the form the claims read (``runs_of(group, arm)`` with one row per seed, and each
seed's training episodes). A configuration is a :class:`~benchmarks.reporting.claims.Group` with
method ``thesis`` and the cell's name as its variant (``thesis/dqn-feature-N5``); the arm is the
task, ``reacher``.

"Sample efficiency" is undefined in the thesis; here it is the area under the learning curve (the
mean of every training episode's return), which decides, and the share of the budget left when the
10-episode running mean first reached the table's threshold, shown beside it
(:data:`~benchmarks.definitions.gymnasium.thesis_definition.INTERPRETATIONS`'s
``sample_efficiency``). Comparisons that need a cell the suite cannot run
(:data:`~benchmarks.definitions.gymnasium.thesis_definition.NOT_RUNNABLE`) are left out of a claim,
and its note says so; a claim left with none is "not run" with the reason.

Three kinds of claim are read as the thesis wrote them, beyond the shared rules: "converged values
differ little" / "no clear effect of N" (C5-converged, C6) are equivalence claims, Schuirmann's TOST
(:func:`~benchmarks.reporting.stats.equivalence_decisions`) within a margin relative to the return
scale (:data:`RELATIVE_MARGIN` of the uniformly random policy's return on the cell's action set,
``scales.json`` of the runs folder); "tends to" (C11) is a trend over the rows and N levels, a
one-sided test of a scale-normalised contrast (:func:`judge_one_sided`); "learns nothing"
(C6-pixels, C7-pixels) reads the greedy policy's final fingertip-target distance against the early
training episodes', not the return (a policy that stops moving avoids the control penalty without
reaching). The budget column reads each run against the budget the thesis's tables state
(:data:`~benchmarks.definitions.gymnasium.thesis_definition.STATED_BUDGETS`), the code's 1e5 beside it in the report.
The thesis states no effect sizes; each comparison of a return statistic sizes seeds for a tenth of
its cells' return scale, the equivalence margins' unit (:func:`declare_effects`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats as scipy_stats

from benchmarks.definitions.gymnasium.thesis_definition import (
    BINS,
    NOT_RUNNABLE,
    OBSERVATIONS,
    PROFILES,
    TABLES,
    THESIS_NUMBERS,
    Cell,
    all_cells,
    budget,
    stated_budget,
)
from benchmarks.reporting import stats
from benchmarks.reporting.claims import (
    Claim,
    ClaimResult,
    Comparison,
    ComparisonResult,
    Group,
    Statistic,
    evaluate_claims,
    greater,
    judge_samples,
    not_judged,
    one_group,
)
from benchmarks.reporting.stats import Direction, Verdict, combine, contrast

METHOD = "thesis"
"""The method name of every thesis configuration in the claims (its variant is the cell's name)."""
ARM = "reacher"
"""The one arm of the thesis's claims: the task."""
FIGURE_PREFIX = "Thesis"
"""The first word of every thesis claim's figure (the main report's verdict counts group by it)."""

RUNNING_MEAN = 10
"""Episodes in the running mean that must reach a table's threshold (steps to threshold)."""
SPEED_RATIO_RANGE = (9.0, 36.0)
"""C3's "about 18x": the wall-time ratio holds between half and twice 18."""
NO_LEARNING_FRACTION = 0.1
""""Learns nothing": the greedy policy's final fingertip-target distance is less than this share
below the early training episodes' (a policy that reaches cuts it by far more)."""
EARLY_LATE_FRACTION = 0.2
"""The early / late part of a run: its first / last fifth of training episodes."""
RELATIVE_MARGIN = 0.1
"""The equivalence margin of "differ little" (C5-converged) and "no clear effect of N" (C6): a tenth
of the return scale, the size of the uniformly random policy's return on the cell's action set
(``scales.json``; Reacher, 128 steps, actions over [-1, 1]: about -108 continuous, -152 / -140 /
-126 for N = 5 / 7 / 11). Declared before any run; what the thesis's own numbers give under it is
in :data:`CLAIM_RULES`."""
THESIS_N_SPREAD = max(THESIS_NUMBERS[("6.3", "feature", b)] for b in BINS) - min(
    THESIS_NUMBERS[("6.3", "feature", b)] for b in BINS
)
"""The spread of Table 6.3's feature row (77.59) that the thesis calls no clear effect of N: at its
code's -3..3 action values (random return about -1,180) a tenth of the return scale is about 118."""
SCALES_FILE = "scales.json"
"""The runs folder's return scales: action set (``continuous``, ``N5`` ...) -> the random policy's return."""


def cell_group(cell: Cell) -> Group:
    return Group(METHOD, cell.name, cell.name)


def _cell(table: str, observation: str, bins: int = 0) -> Cell:
    return Cell(table, observation, bins)


# The runs, in the form the claims read --------------------------------------------------------------
class ThesisTables:
    """The thesis study's stored runs (cell name -> its JSON rows) for the claims machinery."""

    def __init__(self, runs: Mapping[str, Sequence[dict[str, Any]]]) -> None:
        self.runs = {name: sorted(rows, key=lambda row: row["seed"]) for name, rows in runs.items() if rows}
        self.cells = {cell.name: cell for cell in all_cells()}
        self._thresholds: dict[str, float] = {}

    @property
    def arms(self) -> list[str]:
        return [ARM]

    def rows_of(self, group: Group, arm: str) -> list[dict[str, Any]]:
        return self.runs.get(group.variant, []) if group.method == METHOD and arm == ARM else []

    def runs_of(self, group: Group, arm: str) -> pd.DataFrame:
        """One row per seed: seed, steps, wall_s."""
        rows = self.rows_of(group, arm)
        return pd.DataFrame(
            [{"seed": r["seed"], "steps": r["steps"], "wall_s": r["wall_s"]} for r in rows],
            columns=["seed", "steps", "wall_s"],
        )

    def table_of(self, group: Group) -> str:
        return self.cells[group.variant].table

    def common_steps(self, table: str) -> int:
        """The fewest environment steps of any stored run of the table (a profile may give its pixel
        cells fewer steps than the others)."""
        steps = [row["steps"] for name, rows in self.runs.items() if self.cells[name].table == table for row in rows]
        return min(steps) if steps else 0

    def threshold(self, table: str) -> float:
        """The midpoint between the mean first-10 running mean of the table's runs and the best
        running mean any of them reached (pooled over the table's cells)."""
        if table not in self._thresholds:
            starts, bests = [], []
            for name, rows in self.runs.items():
                if self.cells[name].table != table:
                    continue
                for row in rows:
                    running = running_mean(np.asarray(row["episode_returns"], dtype=np.float64))
                    if running.size:
                        starts.append(running[0])
                        bests.append(running.max())
            self._thresholds[table] = (float(np.mean(starts)) + max(bests)) / 2 if starts else math.nan
        return self._thresholds[table]


def running_mean(returns: np.ndarray, width: int = RUNNING_MEAN) -> np.ndarray:
    """Means of every ``width`` consecutive episodes (of all of them if fewer)."""
    if returns.size == 0:
        return returns
    width = min(width, returns.size)
    sums = np.cumsum(np.concatenate([[0.0], returns]))
    return (sums[width:] - sums[:-width]) / width


def converged(returns: np.ndarray, k: int) -> tuple[float, int]:
    """Mean of the last K episode returns; of the last quarter if the run has fewer than 4K
    (INTERPRETATIONS' ``converged_value``); (NaN, 0) without episodes."""
    if returns.size == 0:
        return math.nan, 0
    used = k if returns.size >= 4 * k else max(1, returns.size // 4)
    return float(returns[-used:].mean()), used


# Statistics over the runs of one cell ---------------------------------------------------------------
class EpisodeStatistic(Statistic):
    """A number per seed from its training episodes (``episode_returns``, ``episode_steps``)."""

    def per_seed(self, tables: ThesisTables, group: Group, arm: str, horizon: int) -> tuple[np.ndarray, str | None]:
        values = []
        for row in tables.rows_of(group, arm):
            returns = np.asarray(row["episode_returns"], dtype=np.float64)
            if returns.size == 0:
                return np.empty(0), f"{group.name} ({arm}) seed {row['seed']} ended no training episode"
            values.append(self.value(tables, group, row, returns))
        return np.asarray(values, dtype=np.float64), None

    def value(self, tables: ThesisTables, group: Group, row: dict[str, Any], returns: np.ndarray) -> float:
        raise NotImplementedError


@dataclass(frozen=True)
class ReturnStatistic(EpisodeStatistic):
    """A statistic in return units: the claims size seeds for a tenth of the return scale of the
    claim's cells (:func:`declare_effects`), the unit of the equivalence margin."""

    declared_effects: tuple[float, ...] = ()


@dataclass(frozen=True)
class AreaUnderCurve(ReturnStatistic):
    """The mean return of every training episode (the area under the learning curve per episode)."""

    def describe(self) -> str:
        return "area under the learning curve (mean training-episode return)"

    def value(self, tables, group, row, returns) -> float:
        return float(returns.mean())


@dataclass(frozen=True)
class AreaUnderCommonCurve(ReturnStatistic):
    """The mean return of the training episodes that ended within the table's common steps
    (:meth:`ThesisTables.common_steps`): cells trained for different numbers of steps are compared
    over the steps all of them reached (a whole-run mean would favour the longer runs, whose later
    episodes are better)."""

    def describe(self) -> str:
        return "area under the learning curve over the steps every cell of the table reached"

    def value(self, tables, group, row, returns) -> float:
        until = tables.common_steps(tables.table_of(group))
        ended = np.asarray(row["episode_steps"], dtype=np.int64) <= until
        return float(returns[ended].mean()) if ended.any() else math.nan


@dataclass(frozen=True)
class ConvergedReturn(ReturnStatistic):
    """The thesis's converged value: the mean of the last K training-episode returns, K of the cell's table."""

    def describe(self) -> str:
        return "converged value (mean of the last K training episodes, K per table; the last quarter if shorter)"

    def value(self, tables, group, row, returns) -> float:
        return converged(returns, TABLES[tables.table_of(group)][2])[0]


@dataclass(frozen=True)
class BudgetLeftAtThreshold(EpisodeStatistic):
    """1 - (steps when the 10-episode running mean first reached the table's threshold) / the run's
    steps; 0 if it never did. Higher is more sample-efficient."""

    def describe(self) -> str:
        return f"share of the budget left when the {RUNNING_MEAN}-episode running mean first reached the threshold"

    def value(self, tables, group, row, returns) -> float:
        threshold = tables.threshold(tables.table_of(group))
        running = running_mean(returns)
        reached = np.flatnonzero(running >= threshold)
        if reached.size == 0:
            return 0.0
        width = min(RUNNING_MEAN, returns.size)
        step = row["episode_steps"][int(reached[0]) + width - 1]
        return 1.0 - step / max(row["steps"], 1)


@dataclass(frozen=True)
class LogSecondsPerStep(EpisodeStatistic):
    """log(wall seconds per environment step) of a run (training and rendering together)."""

    def describe(self) -> str:
        return "log(wall seconds per environment step), measured"

    def value(self, tables, group, row, returns) -> float:
        return math.log(row["wall_s"] / max(row["steps"], 1))


@dataclass(frozen=True)
class RelativeImprovement(EpisodeStatistic):
    """(mean return of the last fifth of training episodes - of the first fifth) / |of the first fifth|."""

    def describe(self) -> str:
        share = f"{EARLY_LATE_FRACTION:.0%}"
        return f"(late - early training return) / |early|, over the first and last {share} of episodes"

    def value(self, tables, group, row, returns) -> float:
        width = max(1, math.ceil(EARLY_LATE_FRACTION * returns.size))
        early, late = returns[:width].mean(), returns[-width:].mean()
        return float((late - early) / max(abs(early), 1e-9))


@dataclass(frozen=True)
class GreedyReturn(ReturnStatistic):
    """The mean return of the greedy evaluation episodes (no exploration, held-out targets)."""

    def describe(self) -> str:
        return "greedy return (no exploration) on held-out targets"

    def value(self, tables, group, row, returns) -> float:
        greedy = row.get("greedy")
        return float(np.mean(greedy["returns"])) if greedy and greedy["returns"] else math.nan

    def per_seed(self, tables, group, arm, horizon):
        rows = tables.rows_of(group, arm)
        if any(not row.get("greedy") for row in rows):
            return np.empty(0), f"{group.name} ({arm}): a run without greedy evaluation (stored before protocol 2)"
        return super().per_seed(tables, group, arm, horizon)


@dataclass(frozen=True)
class ReachImprovement(EpisodeStatistic):
    """1 - (the greedy episodes' mean final fingertip-target distance) / (the first fifth of the
    training episodes' mean final distance): how much closer the trained policy ends than the
    untrained one; 0 for a policy that reaches no closer, whatever its control penalty."""

    def describe(self) -> str:
        return f"1 - greedy final distance / final distance of the first {EARLY_LATE_FRACTION:.0%} of training"

    def per_seed(self, tables, group, arm, horizon):
        rows = tables.rows_of(group, arm)
        if any(not row.get("greedy") or not row.get("episode_quality") for row in rows):
            return np.empty(0), f"{group.name} ({arm}): a run without policy-quality records (before protocol 2)"
        return super().per_seed(tables, group, arm, horizon)

    def value(self, tables, group, row, returns) -> float:
        return run_reach_improvement(row)


def run_reach_improvement(row: dict[str, Any]) -> float:
    """:func:`reach_improvement` of one stored run (its training and greedy episodes' final distances)."""
    return reach_improvement(
        [e["final_distance"] for e in row["episode_quality"]],
        [e["final_distance"] for e in row["greedy"]["quality"]],
    )


def reach_improvement(training_final: Sequence[float], greedy_final: Sequence[float]) -> float:
    """1 - mean(greedy final distances) / mean(final distances of the first fifth of training episodes)."""
    training = np.asarray(training_final, dtype=np.float64)
    width = max(1, math.ceil(EARLY_LATE_FRACTION * training.size))
    early = float(training[:width].mean())
    return 1.0 - float(np.mean(greedy_final)) / max(early, 1e-12)


AUC = AreaUnderCurve()
SPEED = BudgetLeftAtThreshold()
CONVERGED = ConvergedReturn()
GREEDY = GreedyReturn()
REACH = ReachImprovement()
SAMPLE_EFFICIENCY = (AUC, SPEED)
"""The area under the curve decides; the budget left at the threshold is shown beside it."""
COMMON_AUC = AreaUnderCommonCurve()
ACROSS_BUDGETS = (COMMON_AUC, SPEED)
"""Sample efficiency of cells that may have different budgets (pixels against the vectors, C2 and C5):
the area over the steps all of them reached decides."""


# The claims ---------------------------------------------------------------------------------------
def _runnable(comparison: Comparison) -> bool:
    return all(_cell_of(group).runnable for group in comparison.groups)


def _cell_of(group: Group) -> Cell:
    return next(cell for cell in all_cells() if cell.name == group.variant)


def _left_out(comparisons: Sequence[Comparison]) -> str:
    reasons = {
        f"{_cell_of(g).algo} on {_cell_of(g).observation}": NOT_RUNNABLE[(_cell_of(g).algo, _cell_of(g).observation)]
        for c in comparisons
        for g in c.groups
        if not _cell_of(g).runnable
    }
    return "; ".join(f"{where} left out ({why})" for where, why in reasons.items())


def _no_learning(cell: Cell) -> Comparison:
    return one_group(
        cell_group(cell),
        Direction.LESS,
        NO_LEARNING_FRACTION,
        f"reach improvement of {cell.name} < {NO_LEARNING_FRACTION:g}",
    )


def _speed_ratio(pixels: Cell, feature: Cell) -> tuple[Comparison, Comparison]:
    low, high = SPEED_RATIO_RANGE
    terms = ((cell_group(pixels), 1.0), (cell_group(feature), -1.0))
    label = f"wall time per step, {pixels.name} / {feature.name}"
    return (
        Comparison(f"{label} > {low:g}x", terms, Direction.GREATER, reference=math.log(low)),
        Comparison(f"{label} < {high:g}x", terms, Direction.LESS, reference=math.log(high)),
    )


def _claim_specs() -> list[tuple[str, str, str, list[Comparison], tuple[Statistic, ...], int]]:
    """(id, figure, statement, every comparison before the unrunnable ones are left out, statistics, deciding)."""
    dqn = {(o, b): _cell("6.1", o, b) for o in OBSERVATIONS for b in BINS}
    ppo_d = {(o, b): _cell("6.3", o, b) for o in OBSERVATIONS for b in BINS}
    ddpg = {o: _cell("6.2", o) for o in OBSERVATIONS}
    ppo_c = {o: _cell("6.4", o) for o in OBSERVATIONS}
    g = cell_group
    # C1 on every row of Fig. 6.1 (its three panels): N = 5 above 7 above 11 in sample efficiency.
    c1 = [
        (
            "C1" if observation == "feature" else f"C1-{observation}",
            "Thesis Fig. 6.1",
            f"For DQN, a finer discretisation learns more slowly (N=5 fastest): {observation} row",
            [
                greater(g(dqn[(observation, 5)]), g(dqn[(observation, 7)])),
                greater(g(dqn[(observation, 7)]), g(dqn[(observation, 11)])),
            ],
            (*SAMPLE_EFFICIENCY, GREEDY),
            1,
        )
        for observation in OBSERVATIONS
    ]
    return [
        *c1,
        (
            "C2",
            "Thesis Fig. 6.1",
            "DQN on raw pixels is more sample-efficient than on either feature vector",
            [greater(g(dqn[("pixels", b)]), g(dqn[(o, b)])) for b in BINS for o in ("feature", "detection")],
            ACROSS_BUDGETS,
            1,
        ),
        (
            "C3",
            "Thesis Sec. 6.1.1",
            "DQN on pixels takes about 18x the wall time of the feature runs",
            [c for b in BINS for c in _speed_ratio(dqn[("pixels", b)], dqn[("feature", b)])],
            (LogSecondsPerStep(),),
            1,
        ),
        (
            "C3-ppo",
            "Thesis Sec. 6.1.1",
            "The suite's check beside C3 (the thesis timed DQN): PPO on pixels also takes about 18x the wall time",
            [c for b in BINS for c in _speed_ratio(ppo_d[("pixels", b)], ppo_d[("feature", b)])]
            + list(_speed_ratio(ppo_c["pixels"], ppo_c["feature"])),
            (LogSecondsPerStep(),),
            1,
        ),
        (
            "C5",
            "Thesis Fig. 6.2",
            "For DDPG, sample efficiency ranks feature > detection > pixels",
            [greater(g(ddpg["feature"]), g(ddpg["detection"])), greater(g(ddpg["detection"]), g(ddpg["pixels"]))],
            ACROSS_BUDGETS,
            1,
        ),
        (
            "C6-pixels",
            "Thesis Fig. 6.3",
            "Discrete PPO on pixels learns nothing in its budget (its greedy policy ends no closer to the target)",
            [_no_learning(ppo_d[("pixels", b)]) for b in BINS],
            (REACH,),
            1,
        ),
        (
            "C7",
            "Thesis Fig. 6.4",
            "Continuous PPO: feature converges faster and higher than detection",
            [greater(g(ppo_c["feature"]), g(ppo_c["detection"]))],
            (AUC, CONVERGED, SPEED, GREEDY),
            2,
        ),
        (
            "C7-pixels",
            "Thesis Fig. 6.4",
            "Continuous PPO on pixels fails to learn (its greedy policy ends no closer to the target)",
            [_no_learning(ppo_c["pixels"])],
            (REACH,),
            1,
        ),
    ]


def thesis_claims() -> tuple[tuple[Claim, ...], dict[str, str]]:
    """The thesis's claims the shared rules judge, with the comparisons the suite can run, and per
    claim what was left out (the cells
    :data:`~benchmarks.definitions.gymnasium.thesis_definition.NOT_RUNNABLE` names, with why).
    The equivalence and trend claims are :func:`equivalence_specs` and :func:`trend_specs`."""
    claims, left_out = [], {}
    for claim_id, figure, statement, comparisons, statistics, deciding in _claim_specs():
        kept = tuple(c for c in comparisons if _runnable(c))
        if len(kept) < len(comparisons):
            left_out[claim_id] = _left_out(comparisons)
        claims.append(Claim(claim_id, figure, statement, kept, statistics=statistics, deciding=deciding))
    return tuple(claims), left_out


# Equivalence and trend claims ----------------------------------------------------------------------
Scales = Mapping[str, float]
"""Action set (``continuous``, ``N5``, ``N7``, ``N11``) -> the uniformly random policy's return."""


def action_set(cell: Cell) -> str:
    return f"N{cell.bins}" if cell.bins else "continuous"


def scale_of(cells: Sequence[Cell], scales: Scales) -> float:
    """The return scale of a group of cells: the mean size of their action sets' random returns."""
    return float(np.mean([abs(scales[action_set(c)]) for c in cells]))


def declare_effects(claim: Claim, scales: Scales | None) -> Claim:
    """``claim`` with one declared effect on each of its return statistics (:class:`ReturnStatistic`):
    :data:`RELATIVE_MARGIN` of the return scale of its cells (:func:`scale_of`), the unit the
    equivalence claims' margins use, so that every judged comparison shows the seeds that detect
    it. Declared before any run, from the random policy's returns, never from the runs judged;
    unchanged without stored scales (or one of its action sets missing from them)."""
    cells = [_cell_of(group) for group in claim.groups]
    if not scales or not cells or any(action_set(cell) not in scales for cell in cells):
        return claim
    effect = round(RELATIVE_MARGIN * scale_of(cells, scales), 2)
    statistics = tuple(
        dataclasses.replace(s, declared_effects=(effect,)) if isinstance(s, ReturnStatistic) else s
        for s in claim.statistics
    )
    return dataclasses.replace(claim, statistics=statistics)


@dataclass(frozen=True)
class EquivalenceSpec:
    """A claim that every pair of cells is equivalent (TOST) within RELATIVE_MARGIN of their scale."""

    id: str
    figure: str
    statement: str
    pairs: tuple[tuple[Cell, Cell], ...]
    statistics: tuple[Statistic, ...] = (CONVERGED, GREEDY)
    """The first decides (the thesis's converged value); the greedy return is shown beside it."""


@dataclass(frozen=True)
class TrendSpec:
    """A one-sided test of one scale-normalised contrast over many cells (:func:`trend_terms`)."""

    label: str
    kind: str
    """``feature-best`` (feature minus the mean of the other observations, per row) or ``finer-worse``
    (the least-squares slope of the value on N, per row)."""


def equivalence_specs() -> list[EquivalenceSpec]:
    ddpg = {o: _cell("6.2", o) for o in OBSERVATIONS}
    ppo_d = {b: _cell("6.3", "feature", b) for b in BINS}
    return [
        EquivalenceSpec(
            "C5-converged",
            "Thesis Table 6.2",
            f"For DDPG, the converged values differ little (|A - B| < {RELATIVE_MARGIN:g} of the return scale)",
            (
                (ddpg["feature"], ddpg["detection"]),
                (ddpg["feature"], ddpg["pixels"]),
                (ddpg["detection"], ddpg["pixels"]),
            ),
        ),
        EquivalenceSpec(
            "C6",
            "Thesis Fig. 6.3",
            f"For discrete PPO, N has no clear effect (converged values within {RELATIVE_MARGIN:g} of the scale)",
            ((ppo_d[5], ppo_d[7]), (ppo_d[7], ppo_d[11]), (ppo_d[5], ppo_d[11])),
        ),
    ]


TREND_STATEMENT = "The feature vector tends to give the best policy; a finer N tends to give a worse one"
TRENDS = (
    TrendSpec("feature above the other observations (mean over rows, in return scales)", "feature-best"),
    TrendSpec("slope of the value on N < 0 (mean over rows, in return scales per unit N)", "finer-worse"),
)


def trend_rows(kind: str) -> list[list[Cell]]:
    """The rows a trend reads: per table row of Tables 6.1-6.4, the cells it compares."""
    if kind == "feature-best":
        rows = [[_cell(t, o, b) for o in OBSERVATIONS] for t in ("6.1", "6.3") for b in BINS]
        return rows + [[_cell(t, o) for o in OBSERVATIONS] for t in ("6.2", "6.4")]
    return [[_cell(t, o, b) for b in BINS] for t in ("6.1", "6.3") for o in OBSERVATIONS]


def trend_terms(kind: str, present: set[str], scales: Scales) -> tuple[list[tuple[Cell, float]], int, int]:
    """(cell, weight) of the trend's contrast over the rows whose cells it needs are stored, the rows
    used and the rows there are. ``feature-best``: per row, (feature - mean of the other stored
    observations) / the row's scale; ``finer-worse``: per row with all three N, the least-squares slope
    sum_N (N - mean N) value_N / sum_N (N - mean N)^2, divided by the row's scale; both averaged
    over the rows used (a positive / negative contrast is the trend the thesis states)."""
    rows = trend_rows(kind)
    used: list[list[tuple[Cell, float]]] = []
    for row in rows:
        stored = [c for c in row if c.name in present and c.runnable]
        scale = scale_of(row, scales)
        if kind == "feature-best":
            feature, others = row[0], [c for c in stored if c.observation != "feature"]
            if feature in stored and others:
                used.append([(feature, 1.0 / scale), *((c, -1.0 / (len(others) * scale)) for c in others)])
        elif len(stored) == len(row):
            n = np.array([c.bins for c in row], dtype=np.float64)
            centred = n - n.mean()
            slope = centred / (centred**2).sum()
            used.append([(c, float(w) / scale) for c, w in zip(row, slope, strict=True)])
    terms = [(cell, weight / len(used)) for row in used for cell, weight in row]
    return terms, len(used), len(rows)


def judge_one_sided(
    comparisons: Sequence[Comparison], statistic: str, primary: bool, samples: Sequence[Sequence[np.ndarray]]
) -> list[ComparisonResult]:
    """Each contrast tested one-sided in its claimed direction (GREATER: effect > 0; LESS: < 0),
    Holm over the family: holds if the adjusted one-sided p is below 0.05, fails if the adjusted
    one-sided p of the opposite direction is, inconclusive otherwise. Pure: arrays in, results out."""
    estimates = [contrast(s, [w for _, w in c.terms]) for c, s in zip(comparisons, samples, strict=True)]
    claimed, opposite = [], []
    for comparison, estimate in zip(comparisons, estimates, strict=True):
        sign = 1.0 if comparison.direction is Direction.GREATER else -1.0
        if not estimate.se > 0:
            t = math.inf * sign * np.sign(estimate.value) if estimate.se == 0 else math.nan
        else:
            t = sign * estimate.value / estimate.se
        claimed.append(float(scipy_stats.t.sf(t, estimate.df)) if not math.isnan(t) else math.nan)
        opposite.append(float(scipy_stats.t.cdf(t, estimate.df)) if not math.isnan(t) else math.nan)
    adjusted, adjusted_opposite = stats.holm(np.array(claimed)), stats.holm(np.array(opposite))
    results = []
    for i, (comparison, estimate) in enumerate(zip(comparisons, estimates, strict=True)):
        verdict = Verdict.INCONCLUSIVE
        if adjusted[i] < stats.ALPHA:
            verdict = Verdict.HOLDS
        elif adjusted_opposite[i] < stats.ALPHA:
            verdict = Verdict.FAILS
        results.append(
            ComparisonResult(
                comparison=comparison,
                statistic=statistic,
                primary=primary,
                horizon=None,
                seeds=tuple(len(v) for v in samples[i]),
                means=tuple(float(np.mean(v)) for v in samples[i]),
                estimate=estimate,
                verdict=verdict,
                missing=(),
                stds=tuple(float(np.std(v, ddof=1)) if len(v) > 1 else math.nan for v in samples[i]),
                p_value=claimed[i],
                adjusted_p=float(adjusted[i]),
                family=len(comparisons),
            )
        )
    return results


def _samples(tables: ThesisTables, comparison: Comparison, statistic: Statistic) -> tuple[list[np.ndarray], str | None]:
    out = []
    for group in comparison.groups:
        values, why = statistic.per_seed(tables, group, ARM, 0)
        if why:
            return [], why
        out.append(values)
    return out, None


def _missing(tables: ThesisTables, comparison: Comparison) -> tuple[str, ...]:
    return tuple(f"{g.name} ({ARM})" for g in comparison.groups if not tables.rows_of(g, ARM))


def _failed(comparison: Comparison, failures: Mapping[str, str]) -> tuple[str, ...]:
    return tuple(f"{g.name} ({ARM}) failed: {failures[g.variant]}" for g in comparison.groups if g.variant in failures)


def _not_judged(comparison, statistic, primary, tables, failures, why=()) -> ComparisonResult | None:
    failed = _failed(comparison, failures)
    missing = _missing(tables, comparison)
    if failed or missing or why:
        seeds = tuple(len(tables.rows_of(g, ARM)) for g in comparison.groups)
        return not_judged(
            comparison, statistic.describe(), primary, None, seeds, failed or missing or why, bool(failed)
        )
    return None


def _claim_budget(cells: Sequence[Cell], budgets: Mapping[tuple[str, str], float]) -> float | None:
    known = [budgets[(METHOD, c.name)] for c in cells if (METHOD, c.name) in budgets]
    return min(known) if known else None


def evaluate_equivalence(
    spec: EquivalenceSpec,
    tables: ThesisTables,
    scales: Scales | None,
    budgets: Mapping[tuple[str, str], float],
    failures: Mapping[str, str],
) -> ClaimResult:
    margin_of = {pair: RELATIVE_MARGIN * scale_of(pair, scales) for pair in spec.pairs} if scales else {}
    comparisons = tuple(
        Comparison(
            f"|{a.name} - {b.name}| < {margin_of[(a, b)]:.2f}" if scales else f"|{a.name} - {b.name}| < margin",
            ((cell_group(a), 1.0), (cell_group(b), -1.0)),
            Direction.EQUIVALENT,
            margin=margin_of.get((a, b), math.nan),
        )
        for a, b in spec.pairs
    )
    claim = Claim(spec.id, spec.figure, spec.statement, comparisons, statistics=spec.statistics, deciding=1)
    results = []
    for comparison in comparisons:
        for index, statistic in enumerate(spec.statistics):
            primary = index == 0
            why = () if scales else (f"no return scale stored ({SCALES_FILE} of the runs folder)",)
            skipped = _not_judged(comparison, statistic, primary, tables, failures, why)
            if skipped is None:
                samples, reason = _samples(tables, comparison, statistic)
                skipped = _not_judged(comparison, statistic, primary, tables, failures, (reason,)) if reason else None
                if skipped is None:
                    # TOST per pair (claims.judge_samples); every pair must hold, an intersection-union
                    # test, so each p stands unadjusted.
                    result = judge_samples(comparison, statistic.describe(), primary, samples)
                    results.append(dataclasses.replace(result, adjusted_p=result.p_value, family=1))
                    continue
            results.append(skipped)
    verdict = combine([r.verdict for r in results if r.primary])
    note = "; ".join(dict.fromkeys(m for r in results if r.verdict is Verdict.FAILED_RUN for m in r.missing))
    cells = [c for pair in spec.pairs for c in pair]
    return ClaimResult(claim, ARM, verdict, tuple(results), _claim_budget(cells, budgets), note=note)


def evaluate_trend(
    tables: ThesisTables,
    scales: Scales | None,
    budgets: Mapping[tuple[str, str], float],
    failures: Mapping[str, str],
    statistics: tuple[Statistic, ...] = (CONVERGED, GREEDY),
) -> ClaimResult:
    """C11 as a trend: both of :data:`TRENDS` one-sided (Holm over the two), on the first statistic
    (the converged value) deciding, the greedy return beside it; rows whose cells are not stored are
    left out and the note counts them."""
    present = set(tables.runs)
    built, notes = [], []
    for spec in TRENDS:
        terms, used, total = trend_terms(spec.kind, present, scales) if scales else ([], 0, 0)
        direction = Direction.GREATER if spec.kind == "feature-best" else Direction.LESS
        groups = tuple((cell_group(c), w) for c, w in terms)
        if not groups:  # nothing stored to test: name the feature cells it would read
            groups = tuple((cell_group(row[0]), 0.0) for row in trend_rows(spec.kind))
        built.append(Comparison(spec.label, groups, direction))
        if scales and used < total:
            notes.append(f"{spec.kind}: {used} of {total} rows stored")
    claim = Claim("C11", "Thesis ch. 7", TREND_STATEMENT, tuple(built), statistics=statistics, deciding=1)
    results: list[ComparisonResult] = []
    for index, statistic in enumerate(statistics):
        primary = index == 0
        judged, to_judge, samples = {}, [], []
        for i, comparison in enumerate(built):
            if not scales:
                why = (f"no return scale stored ({SCALES_FILE} of the runs folder)",)
            elif all(w == 0.0 for _, w in comparison.terms):
                why = ("no row of this trend has the cells it needs",)
            else:
                why = ()
            skipped = _not_judged(comparison, statistic, primary, tables, failures, why)
            if skipped is None:
                values, reason = _samples(tables, comparison, statistic)
                if reason:
                    skipped = _not_judged(comparison, statistic, primary, tables, failures, (reason,))
                else:
                    to_judge.append(i)
                    samples.append(values)
            if skipped is not None:
                judged[i] = skipped
        done = judge_one_sided([built[i] for i in to_judge], statistic.describe(), primary, samples) if to_judge else []
        judged.update(dict(zip(to_judge, done, strict=True)))
        results += [judged[i] for i in range(len(built))]
    verdict = combine([r.verdict for r in results if r.primary])
    note = "; ".join([*notes, *dict.fromkeys(m for r in results if r.verdict is Verdict.FAILED_RUN for m in r.missing)])
    cells = [c for row in trend_rows("feature-best") for c in row]
    return ClaimResult(claim, ARM, verdict, tuple(results), _claim_budget(cells, budgets), note=note)


MARGINS_RULE = (
    "Margins are declared with each claim, never computed from the runs judged: the equivalence claims "
    f"(C5-converged, C6) take {RELATIVE_MARGIN:g} of the return scale of the pair's cells (below); learns nothing "
    "compares one configuration's per-seed statistic with the threshold it names."
)
"""The thesis claims' margins sentence of the verdict rules (the papers' speaks of accuracy)."""
DECLARED_EFFECTS_RULE = (
    f"return statistics: {RELATIVE_MARGIN:g} of the return scale of the claim's cells, the equivalence margins' unit, "
    "declared from the random policy's returns before any run; none for a share, a log time or the trend claim C11, "
    "and no power for an equivalence, whose TOST power is not the two-sided test's"
)
"""The thesis claims' declared effects as the verdict rules' power sentence names them (:func:`declare_effects`)."""

CLAIM_RULES: dict[str, str] = {
    "sample efficiency": (
        "area under the learning curve decides (higher is more efficient); the share of the budget left when the "
        f"{RUNNING_MEAN}-episode running mean reached the table's threshold, and the greedy return, are shown beside it"
    ),
    "C1": "judged on every row of Fig. 6.1 (C1: feature, C1-detection, C1-pixels), N=5 > N=7 > N=11 in each",
    "C3": (
        f"the ratio of wall seconds per step (pixels / feature, the Welch interval of the difference of logs) "
        f"lies between {SPEED_RATIO_RANGE[0]:g}x and {SPEED_RATIO_RANGE[1]:g}x (about 18x)"
    ),
    "return scale": (
        "the size of the uniformly random policy's return on the cell's action set (20 episodes, stored in the "
        f"runs folder's {SCALES_FILE}); a pair's scale is the mean of its cells'"
    ),
    "C5-converged and C6": (
        f"equivalence (TOST, Schuirmann 1987): every pair's 90% Welch t-interval of A - B lies inside "
        f"+-{RELATIVE_MARGIN:g} of the return scale (holds), wholly outside it (fails), else inconclusive; an "
        "intersection-union test, so no multiplicity adjustment. The thesis's own numbers under this rule: Table "
        f"6.3's feature spread {THESIS_N_SPREAD:.2f} is inside a tenth of its -3..3 scale (about 118); Table 6.2's "
        "feature - pixels gap (13.55) is outside a tenth of the continuous scale (about 11), feature - detection "
        "(5.01) inside"
    ),
    "C11": (
        "a trend, not 18 strict inequalities: (a) per row of Tables 6.1-6.4, feature minus the mean of the other "
        "stored observations, divided by the row's return scale, averaged over the rows, is > 0; (b) per row of "
        "Tables 6.1 and 6.3 with all three N, the least-squares slope of the value on N, divided by the row's return "
        "scale, averaged over the rows, is < 0; each one-sided (Welch t over seeds), Holm over the two; the "
        "converged value decides, the greedy return is shown beside it"
    ),
    "learns nothing": (
        f"the greedy policy's final fingertip-target distance is less than {NO_LEARNING_FRACTION:g} below that of the "
        f"first {EARLY_LATE_FRACTION:.0%} of training episodes (1 - greedy / early < {NO_LEARNING_FRACTION:g}, one "
        "seed-level Welch test): avoiding large actions is not learning to reach"
    ),
    "C7": "both the area under the curve and the converged value of feature exceed detection's",
    "budget": (
        "each claim's budget share is its runs' steps over the budget the thesis's tables state (DQN 1e4 epochs of "
        "128 steps = 1.28e6, DDPG and PPO 1e6); the thesis's code and text use 1e5 (PPO continuous 5e5), the "
        "suite's paper profile: the report gives both shares"
    ),
}
"""The rules beyond the shared verdict rules, for the reports."""


def budget_fractions(tables: ThesisTables, against: str = "stated") -> dict[tuple[str, str], float]:
    """(``thesis``, cell) -> the smallest share of a budget its runs had: the budget the thesis's
    tables state (``stated``, :func:`~benchmarks.definitions.gymnasium.thesis_definition.stated_budget`) or the paper
    profile's, its code's (``code``)."""
    paper = PROFILES["paper"]
    fractions = {}
    for name, rows in tables.runs.items():
        cell = tables.cells[name]
        full = stated_budget(cell) if against == "stated" else budget(cell, paper)
        fractions[(METHOD, name)] = min(row["steps"] for row in rows) / full
    return fractions


CLAIM_ORDER = ("C1", "C1-detection", "C1-pixels", "C2", "C3", "C3-ppo", "C5", "C5-converged", "C6", "C6-pixels")


def evaluate(
    runs: Mapping[str, Sequence[dict[str, Any]]],
    failed: Mapping[tuple[str, int], str] | None = None,
    scales: Scales | None = None,
) -> list[ClaimResult]:
    """Every thesis claim on the stored runs (cell name -> rows); ``failed``: (cell, seed) -> the
    one-line error of a failed run (its comparisons read "failed run"); ``scales``: the return scales
    of the runs folder (None: the equivalence and trend claims are "not run")."""
    tables = ThesisTables(runs)
    claims, left_out = thesis_claims()
    claims = tuple(declare_effects(claim, scales) for claim in claims)
    failures: dict[tuple[str, str, str], str] = {}
    by_cell: dict[str, str] = {}
    for (cell, seed), error in (failed or {}).items():
        failures.setdefault((METHOD, cell, ARM), f"seed {seed}: {error}")
        by_cell.setdefault(cell, f"seed {seed}: {error}")
    budgets = budget_fractions(tables)
    results = evaluate_claims(tables, claims, arms=[ARM], budgets=budgets, failed=failures)
    results += [evaluate_equivalence(spec, tables, scales, budgets, by_cell) for spec in equivalence_specs()]
    results.append(evaluate_trend(tables, scales, budgets, by_cell))
    out = []
    for result in results:
        notes = [result.note] if result.note else []
        if result.claim.id in left_out:
            notes.append(left_out[result.claim.id])
        if result.verdict is Verdict.NOT_RUN and not result.claim.comparisons:
            notes.append("no comparison of this claim can run")
        out.append(dataclasses.replace(result, note="; ".join(notes)))
    order = {claim_id: i for i, claim_id in enumerate(CLAIM_ORDER)}
    return sorted(out, key=lambda r: order.get(r.claim.id, len(order)))
