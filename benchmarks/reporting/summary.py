"""The report's answer first: the summary at its top and the failed runs.

Functions here return report blocks (:mod:`benchmarks.reporting.document`'s Heading, Text,
TableBlock, ...), tables and figure files; :func:`benchmarks.reporting.builder.build_document`
places them. They read the stored results only
through the objects the report already holds. The summary's findings are computed from the runs
(never written by hand): each number with its 95% Welch CI, as the claims use. Where the summary
counts planners that beat random, the p-values are Holm-adjusted across the planners; where it
names the best configuration, the pick is made on these runs, so its difference is shown with an
interval simultaneous over every configuration it was picked from (Bonferroni) and is said to be
biased upward by the pick; a number from one seed is labelled descriptive.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from benchmarks.definitions import catalog
from benchmarks.definitions.studies import CROSS, STUDIES, ResolvedEntry, Study
from benchmarks.reporting import figures, stats
from benchmarks.reporting.claims import Accuracy, ClaimResult, budget_percent
from benchmarks.reporting.document import Block, FigureBlock, Heading, Items, TableBlock, Text
from benchmarks.reporting.stats import Verdict
from benchmarks.reporting.tables import ONE_SEED, Table, interval
from benchmarks.store import results
from benchmarks.store.results import ResultTables

FAILED_RUNS_HEADING = "Failed runs"


def relevant_failures(
    failures: Sequence[results.RunFailureRecord], dataset_hash: str, profile: str
) -> list[results.RunFailureRecord]:
    """The failures of the reported data set and profile (and unreadable logs, which may be)."""
    return [failure for failure in failures if failure.key.profile == "?" or failure.of(dataset_hash, profile)]


def failed_configurations(failures: Sequence[results.RunFailureRecord]) -> dict[tuple[str, str, str], str]:
    """(method, variant, arm) -> the one-line error of its first failed seed, for evaluate_claims."""
    failed: dict[tuple[str, str, str], str] = {}
    for failure in failures:
        key = failure.key
        failed.setdefault((key.method, key.variant, key.arm), f"seed {key.seed}: {failure.error}")
    return failed


def failed_runs_table(failures: Sequence[results.RunFailureRecord]) -> Table:
    rows = [
        {
            "method": failure.key.method,
            "variant": failure.key.variant,
            "arm": failure.key.arm,
            "seed": failure.key.seed,
            "error": failure.error,
            "traceback": f"{results.FAILURES_SUBFOLDER}/{failure.log.name}",
        }
        for failure in failures
    ]
    columns = ["method", "variant", "arm", "seed", "error", "traceback"]
    return Table(
        "failed_runs",
        "Runs that failed (the grid retries them on its next call); the claims that need them read failed run",
        pd.DataFrame(rows, columns=columns),
    )


def failed_run_blocks(failures: Sequence[results.RunFailureRecord]) -> tuple[list[Block], list[Table]]:
    """The "Failed runs" section: every failed run with its one-line error, or one sentence."""
    if not failures:
        return [Heading(2, FAILED_RUNS_HEADING), Text("No run failed.")], []
    table = failed_runs_table(failures)
    text = Text(
        f"{len(failures)} run(s) failed and have not succeeded since; their tracebacks are in the results folder. "
        "Rerun the same python -m benchmarks.replicate command to retry them."
    )
    return [Heading(2, FAILED_RUNS_HEADING), text, TableBlock(table)], [table]


# The summary at the top of the report ------------------------------------------------------------------
SUMMARY_HEADING = "Summary"
HEADLINE = Study(
    "headline",
    CROSS,
    "",
    "Accuracy against the number of planned moves of every method and baseline (the oracle, which cheats, dashed)",
    "accuracy",
    STUDIES["leaderboard"].entries,
    open_to_new_methods=True,
    needs_every_entry=False,
)
"""The headline figure: the leaderboard's entries (every method and baseline) against k."""
PAPER_OF_FIGURE = {"TD3-VTM": "TD3-VTM", "PPO-DE": "PPO-DE", "E-TRPO": "E-TRPO", "Thesis": "thesis (Reacher)"}
"""A claim's paper, from the first word of its figure ("PPO-DE Fig. 9")."""
VERDICT_ORDER = (
    Verdict.HOLDS,
    Verdict.FAILS,
    Verdict.INCONCLUSIVE,
    Verdict.BUDGET_TOO_SMALL,
    Verdict.FAILED_RUN,
    Verdict.NOT_RUN,
)
PRIMARY = Accuracy(1, None)
"""The statistic of every finding: the mean accuracy over k = 1..T (the claims' primary statistic)."""


def verdict_counts(claim_results: Sequence[ClaimResult]) -> Table:
    """Claims per paper and verdict (a claim on two arms counts twice)."""
    rows = []
    papers = list(dict.fromkeys(PAPER_OF_FIGURE.get(r.claim.figure.split(" ", 1)[0], "other") for r in claim_results))
    for paper in papers:
        chosen = [r for r in claim_results if PAPER_OF_FIGURE.get(r.claim.figure.split(" ", 1)[0], "other") == paper]
        row = {"paper": paper, "claims": str(len(chosen))}
        row.update({str(v): str(sum(r.verdict is v for r in chosen)) for v in VERDICT_ORDER})
        rows.append(row)
    columns = ["paper", "claims", *(str(v) for v in VERDICT_ORDER)]
    return Table("verdict_counts", "Verdicts per paper (one per claim and arm)", pd.DataFrame(rows, columns=columns))


@dataclass(frozen=True)
class Measured:
    """One configuration's mean accuracy over k = 1..T per seed, on one arm."""

    entry: ResolvedEntry
    values: np.ndarray
    at_t: np.ndarray
    """Accuracy at k = T per seed."""
    horizon: int


def _measure(tables: ResultTables, entries: Sequence[ResolvedEntry], arm: str) -> list[Measured]:
    stored = [(entry, tables.runs_of(entry, arm)) for entry in entries]
    stored = [(entry, runs) for entry, runs in stored if not runs.empty]
    if not stored:
        return []
    horizon = int(min(runs["k"].max() for _, runs in stored))
    return [
        Measured(
            entry,
            PRIMARY.per_seed(tables, entry, arm, horizon)[0],
            Accuracy(None, None).per_seed(tables, entry, arm, horizon)[0],
            horizon,
        )
        for entry, _ in stored
    ]


def _is_baseline(method: str) -> bool:
    return method in catalog.BASELINE_NAMES or (catalog.is_available(method) and catalog.get_entry(method).baseline)


def _difference(a: np.ndarray, b: np.ndarray, among: int = 1) -> str:
    """mean(a) - mean(b) with its Welch CI; ``among`` > 1: the pair was picked from that many
    configurations, so the interval is simultaneous over them (level 1 - 0.05 / among)."""
    confidence = 1.0 - stats.ALPHA / among
    estimate = stats.contrast([a, b], [1.0, -1.0], confidence=confidence)
    if min(a.size, b.size) < 2:
        return f"{estimate.value:+.3f} ({ONE_SEED})"
    ci = interval(estimate.ci_low, estimate.ci_high)
    if among == 1:
        return f"{estimate.value:+.3f} (95% CI {ci})"
    return (
        f"{estimate.value:+.3f} (95% CI {ci} simultaneous over the {among} it was picked from: Bonferroni, each at "
        f"{confidence:.1%})"
    )


def beating_random(learned: Sequence[Measured], random: Measured) -> list[bool]:
    """Which learned planners beat random: Welch's two-sided test of each planner's difference from
    random, the p-values Holm-adjusted across the planners (a planner with one seed has no test and
    stays in the family with p = 1), beating where the adjusted p is below 0.05 and the difference
    positive. Under a global null the chance that any planner reads "beats random" is at most 5%."""
    estimates = [stats.contrast([m.values, random.values], [1.0, -1.0]) for m in learned]
    codes, _ = stats.change_decisions(
        np.array([e.value for e in estimates]), np.array([e.se for e in estimates]), np.array([e.df for e in estimates])
    )  # the same rule as python -m benchmarks.compare: Welch, Holm across, the sign says which way
    return [bool(code == 1) for code in codes]


def _against_ceilings(every: Sequence[Measured], measured: dict[str, Measured], arm: str, horizon: int) -> list[str]:
    """The best policy at k = T (a planner or a blind baseline: neither a label-free ceiling nor
    the oracle) against the better label-free ceiling where one is stored (the gap that matters is
    to what seeing the object without its label allows), the oracle beside it; without a ceiling,
    the gap to the oracle (an upper bound that reads the label)."""
    honest = [m for m in every if not m.entry.cheats]
    policies = [m for m in honest if m.entry.method not in catalog.LABEL_FREE_CEILINGS]
    ceilings = [measured[name] for name in catalog.LABEL_FREE_CEILINGS if name in measured]
    oracle = next((m for m in every if m.entry.cheats), None)
    if not ceilings:
        if oracle is None or not honest:
            return []
        best = max(honest, key=lambda m: m.at_t.mean())
        gap = _difference(oracle.at_t, best.at_t, len(honest)).replace("+", "", 1)
        return [
            f"{arm} arm, accuracy at k = {horizon}: the highest of {len(honest)} configurations is "
            f"{best.entry.label} with {best.at_t.mean():.3f}, {gap} below the oracle's {oracle.at_t.mean():.3f} "
            "(picked on these runs, so the gap is biased downward; the oracle peeks at the true object: an upper "
            "bound, not a rival)."
        ]
    if not policies:
        return []
    best = max(policies, key=lambda m: m.at_t.mean())
    ceiling = max(ceilings, key=lambda m: m.at_t.mean())
    gap = _difference(ceiling.at_t, best.at_t, len(policies))
    oracle_text = (
        f"; the oracle, which peeks at the true object, reaches {oracle.at_t.mean():.3f}" if oracle is not None else ""
    )
    return [
        f"{arm} arm, accuracy at k = {horizon}: the highest of {len(policies)} policies is {best.entry.label} with "
        f"{best.at_t.mean():.3f}; the better label-free ceiling, {ceiling.entry.label}, reaches "
        f"{ceiling.at_t.mean():.3f} ({gap} above it; a level a policy may pass, not a bound){oracle_text} "
        "(picked on these runs, so the gap is biased downward)."
    ]


def findings(tables: ResultTables, arms: Sequence[str], claim_results: Sequence[ClaimResult]) -> list[str]:
    """Three to five sentences computed from the results: which learned planners beat random and by
    how much, how far the best is from the oracle, what planning adds over the first view, and what
    the claims say (never hard-coded: each number comes from the stored runs, with its Welch CI)."""
    entries = figures.study_entries(HEADLINE)
    lines: list[str] = []
    for arm in arms:
        every = _measure(tables, entries, arm)
        if not every:
            continue
        measured = {m.entry.method: m for m in every if _is_baseline(m.entry.method)}  # one entry per baseline
        horizon = every[0].horizon
        where = f"{arm} arm, mean accuracy over k = 1..{horizon}"
        learned = [m for m in every if not _is_baseline(m.entry.method)]
        random = measured.get("random")
        if random is not None and learned:
            beating = [
                m.entry.label for m, beats in zip(learned, beating_random(learned, random), strict=True) if beats
            ]
            single = [m.entry.label for m in learned if m.values.size < 2]
            best = max(learned, key=lambda m: m.values.mean())
            named = f": {', '.join(beating)}" if beating else ""
            untested = f"; {len(single)} with one seed not tested ({ONE_SEED})" if single else ""
            blind = measured.get("best_blind")
            against_blind = ""
            if blind is not None:
                over_blind = [
                    m.entry.label for m, beats in zip(learned, beating_random(learned, blind), strict=True) if beats
                ]
                named_blind = f": {', '.join(over_blind)}" if over_blind else ""
                against_blind = (
                    f"; {len(over_blind)} of {len(learned)} beat the best blind policy (picked on validation, "
                    f"{blind.values.mean():.3f}; the same test{named_blind})"
                )
            lines.append(
                f"{where}: {len(beating)} of {len(learned)} learned planners beat uniform random moves (Welch's test "
                f"of the difference, Holm-adjusted across the {len(learned)} planners{named}{untested})"
                f"{against_blind}; "
                f"the highest mean, {best.entry.label}, scores {best.values.mean():.3f} against random's "
                f"{random.values.mean():.3f}: {_difference(best.values, random.values, len(learned))}; picked on "
                "these runs, so the estimate is biased upward by the pick."
            )
        lines.extend(_against_ceilings(every, measured, arm, horizon))
        single = measured.get("single_view")
        if single is not None and random is not None:
            lines.append(
                f"{arm} arm: {horizon} random moves add {_difference(random.at_t, single.at_t)} accuracy over the "
                f"first view alone ({single.at_t.mean():.3f} to {random.at_t.mean():.3f})."
            )
    if claim_results:
        counts = {v: sum(r.verdict is v for r in claim_results) for v in VERDICT_ORDER}
        told = ", ".join(f"{n} {v}" for v, n in counts.items() if n)
        fractions = [r.budget_fraction for r in claim_results if r.budget_fraction is not None]
        budget = (
            f"; the runs had {_span(budget_percent(min(fractions)), budget_percent(max(fractions)))} of their papers' "
            "training budgets"
            if fractions
            else ""
        )
        lines.append(f"Claims (per claim and arm): {told}{budget}.")
    return lines[:5]


def headline_figure(panels: Sequence[figures.Panel]) -> Figure:
    """Accuracy against k, one wide panel per arm (:func:`figures.headline_figure`): learned
    planners solid, blind baselines dashed, bounds dotted, each line its own colour."""
    return figures.headline_figure(panels, figures.line_kinds(HEADLINE))


def _span(low: object, high: object) -> str:
    return str(low) if low == high else f"{low}-{high}"


def summary_blocks(
    tables: ResultTables,
    arms: Sequence[str],
    dataset: str,
    profile: str,
    claim_results: Sequence[ClaimResult],
    n_failed: int,
) -> tuple[list[Block], list[Table], dict[str, bytes]]:
    """The summary at the top of the report: what was run, the headline figure, the verdict counts
    per paper and the findings; with its tables and the headline figure's files."""
    runs = tables.runs
    seeds = sorted(set(runs["seed"]))
    per_configuration = (
        runs.drop_duplicates(["method", "variant", "arm", "seed"]).groupby(["method", "variant", "arm"]).size()
    )
    blocks: list[Block] = [
        Heading(2, SUMMARY_HEADING),
        Text(
            f"Data set {dataset}, profile {profile}, arms {', '.join(arms)}; seeds {seeds[0]}..{seeds[-1]} "
            f"({_span(per_configuration.min(), per_configuration.max())} per configuration). "
            + (f"{n_failed} run(s) failed: see Failed runs." if n_failed else "No run failed.")
        ),
    ]
    files: dict[str, bytes] = {}
    panels, data, missing = figures.per_k_panels(HEADLINE, tables, arms, "accuracy")
    if any(panel.lines for panel in panels):
        png, svg = figures.render(headline_figure([panel for panel in panels if panel.lines]))
        files = {
            f"figures/{HEADLINE.name}.png": png,
            f"figures/{HEADLINE.name}.svg": svg,
            f"figures/{HEADLINE.name}.csv": data.to_csv(index=False, lineterminator="\n", float_format="%.6g").encode(),
        }
        caption = (
            f"{HEADLINE.title}. Lines: mean over seeds; bands: 95% t-interval of the mean (the per-figure plots "
            "below also show the std over seeds)."
        )
        if missing:
            caption += f" Not run: {'; '.join(dict.fromkeys(missing))}."
        blocks.append(FigureBlock(HEADLINE.name, caption, png))
    counts = verdict_counts(claim_results)
    blocks += [TableBlock(counts), Items(tuple(findings(tables, arms, claim_results)))]
    return blocks, [counts], files
