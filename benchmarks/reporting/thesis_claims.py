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
(:data:`~benchmarks.thesis_study.INTERPRETATIONS`'s ``sample_efficiency``). Comparisons that need a
cell the suite cannot run (:data:`~benchmarks.thesis_study.NOT_RUNNABLE`) are left out of a claim,
and its note says so; a claim left with none is "not run" with the reason.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from benchmarks.reporting.claims import (
    Claim,
    ClaimResult,
    Comparison,
    Group,
    Statistic,
    at_least,
    evaluate_claims,
    greater,
    one_group,
)
from benchmarks.reporting.stats import Direction, Verdict
from benchmarks.thesis_study import (
    BINS,
    NOT_RUNNABLE,
    OBSERVATIONS,
    PROFILES,
    TABLES,
    THESIS_NUMBERS,
    Cell,
    all_cells,
    budget,
)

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
""""Learns nothing": the late training return improves on the early one by less than this share of
the early return's size."""
EARLY_LATE_FRACTION = 0.2
"""The early / late part of a run: its first / last fifth of training episodes."""
N_EQUIVALENCE_MARGIN = max(THESIS_NUMBERS[("6.3", "feature", b)] for b in BINS) - min(
    THESIS_NUMBERS[("6.3", "feature", b)] for b in BINS
)
"""C6's "no clear effect of N": two N's converged values differ by less than the spread the
thesis itself calls no clear effect (Table 6.3's feature row: max - min = 77.59)."""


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
class AreaUnderCurve(EpisodeStatistic):
    """The mean return of every training episode (the area under the learning curve per episode)."""

    def describe(self) -> str:
        return "area under the learning curve (mean training-episode return)"

    def value(self, tables, group, row, returns) -> float:
        return float(returns.mean())


@dataclass(frozen=True)
class AreaUnderCommonCurve(EpisodeStatistic):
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
class ConvergedReturn(EpisodeStatistic):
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


AUC = AreaUnderCurve()
SPEED = BudgetLeftAtThreshold()
CONVERGED = ConvergedReturn()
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
        f"relative improvement of {cell.name} < {NO_LEARNING_FRACTION:g}",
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
    # C11: in every row of every table, feature above each other observation.
    rows = [[dqn[(o, b)] for o in OBSERVATIONS] for b in BINS] + [[ppo_d[(o, b)] for o in OBSERVATIONS] for b in BINS]
    rows += [[ddpg[o] for o in OBSERVATIONS], [ppo_c[o] for o in OBSERVATIONS]]
    best_rows = [greater(g(feature), g(other)) for feature, *others in rows for other in others]
    finer = [greater(g(cells[("feature", 5)]), g(cells[("feature", 11)])) for cells in (dqn, ppo_d)]
    return [
        (
            "C1",
            "Thesis Fig. 6.1",
            "For DQN, a finer discretisation learns more slowly (N=5 fastest)",
            [
                greater(g(dqn[("feature", 5)]), g(dqn[("feature", 7)])),
                greater(g(dqn[("feature", 7)]), g(dqn[("feature", 11)])),
            ],
            SAMPLE_EFFICIENCY,
            1,
        ),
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
            "C6",
            "Thesis Fig. 6.3",
            f"For discrete PPO, N has no clear effect (converged values within {N_EQUIVALENCE_MARGIN:.2f})",
            [
                at_least(g(ppo_d[("feature", a)]), g(ppo_d[("feature", b)]), N_EQUIVALENCE_MARGIN)
                for a, b in ((5, 7), (7, 5), (7, 11), (11, 7), (5, 11), (11, 5))
            ],
            (CONVERGED, AUC),
            1,
        ),
        (
            "C6-pixels",
            "Thesis Fig. 6.3",
            "Discrete PPO on pixels learns nothing in its budget",
            [_no_learning(ppo_d[("pixels", b)]) for b in BINS],
            (RelativeImprovement(),),
            1,
        ),
        (
            "C7",
            "Thesis Fig. 6.4",
            "Continuous PPO: feature converges faster and higher than detection",
            [greater(g(ppo_c["feature"]), g(ppo_c["detection"]))],
            (AUC, CONVERGED, SPEED),
            2,
        ),
        (
            "C7-pixels",
            "Thesis Fig. 6.4",
            "Continuous PPO on pixels fails to learn",
            [_no_learning(ppo_c["pixels"])],
            (RelativeImprovement(),),
            1,
        ),
        (
            "C11",
            "Thesis ch. 7",
            "The feature vector gives the best policy; a finer N gives a worse one",
            [*best_rows, *finer],
            (CONVERGED,),
            1,
        ),
    ]


def thesis_claims() -> tuple[tuple[Claim, ...], dict[str, str]]:
    """The thesis's claims with the comparisons the suite can run, and per claim what was left out
    (the cells :data:`~benchmarks.thesis_study.NOT_RUNNABLE` names, with why)."""
    claims, left_out = [], {}
    for claim_id, figure, statement, comparisons, statistics, deciding in _claim_specs():
        kept = tuple(c for c in comparisons if _runnable(c))
        if len(kept) < len(comparisons):
            left_out[claim_id] = _left_out(comparisons)
        claims.append(Claim(claim_id, figure, statement, kept, statistics=statistics, deciding=deciding))
    return tuple(claims), left_out


CLAIM_RULES: dict[str, str] = {
    "sample efficiency": (
        "area under the learning curve decides (higher is more efficient); the share of the budget left when the "
        f"{RUNNING_MEAN}-episode running mean reached the table's threshold is shown beside it"
    ),
    "C3": (
        f"the ratio of wall seconds per step (pixels / feature, the Welch interval of the difference of logs) "
        f"lies between {SPEED_RATIO_RANGE[0]:g}x and {SPEED_RATIO_RANGE[1]:g}x (about 18x)"
    ),
    "C6": (
        f"equivalence: every pair of N non-inferior both ways within {N_EQUIVALENCE_MARGIN:.2f} (the spread of "
        "the thesis's own Table 6.3 feature row)"
    ),
    "learns nothing": (
        f"the late-over-early relative improvement is below {NO_LEARNING_FRACTION:g} (first and last "
        f"{EARLY_LATE_FRACTION:.0%} of training episodes)"
    ),
    "C7": "both the area under the curve and the converged value of feature exceed detection's",
}
"""The rules beyond the shared verdict rules, for the reports."""


def budget_fractions(tables: ThesisTables) -> dict[tuple[str, str], float]:
    """(``thesis``, cell) -> the smallest share of the paper profile's steps its runs had."""
    paper = PROFILES["paper"]
    fractions = {}
    for name, rows in tables.runs.items():
        full = budget(tables.cells[name], paper)
        fractions[(METHOD, name)] = min(row["steps"] for row in rows) / full
    return fractions


def evaluate(
    runs: Mapping[str, Sequence[dict[str, Any]]], failed: Mapping[tuple[str, int], str] | None = None
) -> list[ClaimResult]:
    """Every thesis claim on the stored runs (cell name -> rows); ``failed``: (cell, seed) -> the
    one-line error of a failed run (its comparisons read "failed run")."""
    tables = ThesisTables(runs)
    claims, left_out = thesis_claims()
    failures: dict[tuple[str, str, str], str] = {}
    for (cell, seed), error in (failed or {}).items():
        failures.setdefault((METHOD, cell, ARM), f"seed {seed}: {error}")
    results = evaluate_claims(tables, claims, arms=[ARM], budgets=budget_fractions(tables), failed=failures)
    out = []
    for result in results:
        notes = [result.note] if result.note else []
        if result.claim.id in left_out:
            notes.append(left_out[result.claim.id])
        if result.verdict is Verdict.NOT_RUN and not result.claim.comparisons:
            notes.append("no comparison of this claim can run")
        out.append(dataclasses.replace(result, note="; ".join(notes)))
    return out
