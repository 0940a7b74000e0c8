"""Every table of the report, as data that writes itself as Markdown, CSV, LaTeX (booktabs) and HTML.

- :func:`leaderboard`: every method and baseline under one protocol, per arm: accuracy at
  k = 1..T and its mean over k, mean +- std over seeds, 95% t-interval of the mean and IQM;
- :func:`claims_summary` / :func:`claims_details`: the verdicts of :mod:`benchmarks.reporting.claims`;
- :func:`dataset_table`: the papers' Table 1 (tracks, images per track, images per split);
- :func:`hyperparameter_table` / :func:`variants_table`: a method's config with each field's
  meaning (E-TRPO Table I) and its variants (PPO-DE Table 2);
- :func:`deviations_table`, :func:`training_env_table`, :func:`protocol_table`: where the papers
  are ambiguous, what was chosen and why; how each method trains and every method is scored;
- :func:`provenance_tables`, :func:`cost_table`, :func:`performance_table`: commits, versions,
  machines, wall time, and the pytest-benchmark suite.

Numbers are formatted once, here, with fixed precision, so a rebuild gives identical bytes.
"""

from __future__ import annotations

import ast
import dataclasses
import html
import inspect
import itertools
import json
import math
import textwrap
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from aorbench.config import replace_checked
from aorbench.errors import AorError
from aorbench.evaluate import BOUNDARY_INTERPRETATION, EvalConfig
from benchmarks.definitions.catalog import MethodEntry
from benchmarks.definitions.studies import ResolvedEntry
from benchmarks.reporting import stats
from benchmarks.reporting.claims import (
    DECLARED_EFFECTS,
    NON_INFERIORITY_MARGIN,
    NON_INFERIORITY_WHY,
    ClaimResult,
    budget_percent,
)
from benchmarks.reporting.stats import CLAIM_RULE, VERDICT_RULES, Verdict
from benchmarks.store.results import SCHEDULING_GOAL, ResultTables, scheduling_floor, scheduling_ratio
from data.rendered_report import statistics_table

MISSING = "—"
ONE_SEED = "descriptive, 1 seed"
"""The label of every number computed from one seed: it describes, it is never a verdict."""
LATEX_SYMBOLS = {
    "±": r"$\pm$",
    "σ": r"$\sigma$",
    "≥": r"$\geq$",
    "≤": r"$\leq$",
    "≈": r"$\approx$",
    "×": r"$\times$",
    "°": r"$^\circ$",
    "→": r"$\rightarrow$",
    "—": "---",
    "−": "-",
    "…": r"\ldots{}",
}
"""Unicode the tables use, as LaTeX commands (other text is escaped)."""
LATEX_SPECIAL = {
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
    "\\": r"\textbackslash{}",
}


# Formatting ----------------------------------------------------------------------------------------
def number(value: float, digits: int = 3) -> str:
    return MISSING if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def mean_std(mean: float, std: float, digits: int = 3) -> str:
    return number(mean, digits) if not math.isfinite(std) else f"{number(mean, digits)} ± {number(std, digits)}"


def interval(low: float, high: float, digits: int = 3) -> str:
    return (
        MISSING
        if not (math.isfinite(low) and math.isfinite(high))
        else f"[{number(low, digits)}, {number(high, digits)}]"
    )


def value_text(value: Any) -> str:
    """A config value as the tables show it."""
    if isinstance(value, str):
        return value
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, tuple | list):
        return "(" + ", ".join(value_text(item) for item in value) + ")"
    if isinstance(value, dict):
        return json.dumps(value, sort_keys=True)
    return str(value)


def _latex_cell(text: str) -> str:
    escaped = "".join(LATEX_SPECIAL.get(char, char) for char in text)
    for symbol, command in LATEX_SYMBOLS.items():
        escaped = escaped.replace(symbol, command)
    return escaped


def _markdown_cell(text: str) -> str:
    return text.replace("|", r"\|").replace("\n", " ")


@dataclass(frozen=True)
class Table:
    """One table: what a reader sees (``display``, strings) and what a program reads (``data``)."""

    name: str
    """File stem under ``tables/``."""
    caption: str
    display: pd.DataFrame
    data: pd.DataFrame | None = None
    """Numbers for the CSV (tidy); None: the CSV is ``display``."""

    def markdown(self) -> str:
        header = [_markdown_cell(str(column)) for column in self.display.columns]
        lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
        for row in self.display.itertuples(index=False):
            lines.append("| " + " | ".join(_markdown_cell(str(cell)) for cell in row) + " |")
        return "\n".join(lines) + "\n"

    def latex(self) -> str:
        columns = "l" * len(self.display.columns)
        lines = [
            r"\begin{table}[ht]",
            r"\centering",
            rf"\caption{{{_latex_cell(self.caption)}}}",
            rf"\begin{{tabular}}{{{columns}}}",
            r"\toprule",
            " & ".join(_latex_cell(str(column)) for column in self.display.columns) + r" \\",
            r"\midrule",
        ]
        lines += [
            " & ".join(_latex_cell(str(cell)) for cell in row) + r" \\" for row in self.display.itertuples(index=False)
        ]
        lines += [r"\bottomrule", r"\end{tabular}", r"\end{table}"]
        return "\n".join(lines) + "\n"

    def html(self) -> str:
        head = "".join(f"<th>{html.escape(str(column))}</th>" for column in self.display.columns)
        body = "".join(
            "<tr>" + "".join(f"<td>{html.escape(str(cell))}</td>" for cell in row) + "</tr>\n"
            for row in self.display.itertuples(index=False)
        )
        return f"<table>\n<thead><tr>{head}</tr></thead>\n<tbody>\n{body}</tbody>\n</table>\n"

    def csv(self) -> str:
        frame = self.display if self.data is None else self.data
        return frame.to_csv(index=False, lineterminator="\n", float_format="%.6g")

    def files(self) -> dict[str, str]:
        """Relative path -> content of the table's Markdown, CSV and LaTeX files."""
        return {
            f"tables/{self.name}.md": self.markdown(),
            f"tables/{self.name}.csv": self.csv(),
            f"tables/{self.name}.tex": self.latex(),
        }


def _frame(rows: list[dict[str, Any]], columns: Sequence[str]) -> pd.DataFrame:
    return pd.DataFrame(rows, columns=list(columns))


# Leaderboard ---------------------------------------------------------------------------------------
def _accuracy_matrix(runs: pd.DataFrame) -> pd.DataFrame:
    """seeds x k (k >= 1) accuracy of one configuration on one arm, over the k every seed evaluated."""
    matrix = runs.pivot_table(index="seed", columns="k", values="accuracy", aggfunc="first").sort_index()
    return matrix.loc[:, [k for k in matrix.columns if k >= 1]].dropna(axis=1)


def _per_k_summaries(moves: pd.DataFrame) -> dict[int, stats.SeedSummary]:
    """Each k's summary over seeds, with the CIs of all k computed at once (vectorised)."""
    values = moves.to_numpy()
    low, high = stats.mean_ci(values, axis=0)
    return {
        int(k): stats.SeedSummary(
            values.shape[0],
            float(values[:, i].mean()),
            stats.std(values[:, i]),
            float(low[i]),
            float(high[i]),
            stats.iqm(values[:, i]),
        )
        for i, k in enumerate(moves.columns)
    }


def per_seed_mean_accuracy(runs: pd.DataFrame) -> pd.Series:
    """One configuration's mean accuracy over k = 1..T per seed (the leaderboard's "mean k=1..T"
    before it is averaged over seeds), indexed by seed."""
    return _accuracy_matrix(runs).mean(axis=1)


LEADERBOARD_COLUMNS = (
    "arm", "label", "method", "variant", "cheats", "statistic", "n_seeds", "mean", "std", "ci_low", "ci_high", "iqm",
)  # fmt: skip
"""Columns of a leaderboard's CSV: one row per configuration, arm and statistic (each k, and the mean)."""


def leaderboard(
    tables: ResultTables, entries: Sequence[ResolvedEntry], arm: str, name: str, caption: str
) -> tuple[Table, list[str]]:
    """Accuracy at k = 1..T and its mean over k, for every entry with runs on ``arm``, best first.

    A configuration that cheats is listed last and not ranked. Returns the table and the entries
    without runs.
    """
    measured, missing = [], []
    for entry in entries:
        runs = tables.runs_of(entry, arm)
        if runs.empty:
            missing.append(f"{entry.label} ({entry.method}/{entry.variant})")
            continue
        moves = _accuracy_matrix(runs)
        measured.append((entry, moves, stats.summarize(per_seed_mean_accuracy(runs).to_numpy())))
    measured.sort(key=lambda item: (item[0].cheats, -item[2].mean, item[0].label))
    horizon = max((int(moves.columns.max()) for _, moves, _ in measured), default=0)
    rows, tidy, rank = [], [], 0
    for entry, moves, summary in measured:
        rank += 0 if entry.cheats else 1
        row = {"rank": MISSING if entry.cheats else str(rank), "method": entry.label, "seeds": str(summary.n)}
        per_k = _per_k_summaries(moves)
        for k in range(1, horizon + 1):
            row[f"k={k}"] = mean_std(per_k[k].mean, per_k[k].std) if k in per_k else MISSING
        tidy += [_tidy_row(arm, entry, f"k={k}", per_k[k]) for k in sorted(per_k)]
        row["mean k=1..T"] = mean_std(summary.mean, summary.std)
        row["95% CI"] = ONE_SEED if summary.n < 2 else interval(summary.ci_low, summary.ci_high)
        row["IQM"] = number(summary.iqm)
        rows.append(row)
        tidy.append(_tidy_row(arm, entry, "mean k=1..T", summary))
    columns = ["rank", "method", "seeds", *(f"k={k}" for k in range(1, horizon + 1)), "mean k=1..T", "95% CI", "IQM"]
    return Table(name, caption, _frame(rows, columns), pd.DataFrame(tidy, columns=list(LEADERBOARD_COLUMNS))), missing


def _tidy_row(arm: str, entry: ResolvedEntry, statistic: str, summary: stats.SeedSummary) -> dict[str, Any]:
    return {
        "arm": arm,
        "label": entry.label,
        "method": entry.method,
        "variant": entry.variant,
        "cheats": entry.cheats,
        "statistic": statistic,
        "n_seeds": summary.n,
        "mean": summary.mean,
        "std": summary.std,
        "ci_low": summary.ci_low,
        "ci_high": summary.ci_high,
        "iqm": summary.iqm,
    }


# Claims --------------------------------------------------------------------------------------------
PAPERS_MARGINS = (
    f"Margins are declared with each claim, never computed from the runs judged: A >= B tolerates "
    f"{NON_INFERIORITY_MARGIN:g} mean accuracy ({NON_INFERIORITY_WHY}); A >= B holds even when A is "
    "significantly below B, as long as it is significantly less than the margin below. Claims about training "
    "curves compare one configuration's per-seed statistic with the threshold the claim names."
)
"""The margins sentence of the papers' claims (another study states its own in :func:`verdict_rules_text`)."""
PAPERS_DECLARED_EFFECTS = f"accuracy: {', '.join(f'{d:g}' for d in DECLARED_EFFECTS)}"
"""The declared effect sizes of the papers' claims, as the power sentence names them."""


def verdict_rules_text(margins: str = PAPERS_MARGINS, declared_effects: str = PAPERS_DECLARED_EFFECTS) -> list[str]:
    """The verdict rules, stated once in the report; ``margins`` and ``declared_effects`` say what a
    study's claims declare (the papers' accuracy margins and effects by default)."""
    return [
        *(f"{rule}." for rule in VERDICT_RULES.values()),
        CLAIM_RULE,
        "The effect is the claimed contrast of configuration means (e.g. A - B) of a statistic computed per seed; "
        f"its {stats.CONFIDENCE:.0%} CI is Welch's t-interval (seeds of different configurations are independent "
        "runs; no equal variances assumed), calibrated at 3-10 seeds where a percentile bootstrap is not.",
        "Columns: p is the comparison's own p (the test that reads holds: two-sided Welch at the boundary, TOST's "
        "p for an equivalence), p fails (Holm) the p that reads fails, Holm-adjusted over the claim's deciding "
        "comparisons (m of them). A comparison can therefore hold with p < 0.05 in a large claim, and a comparison "
        "whose own 95% CI lies on the wrong side of 0 can stay inconclusive there.",
        margins,
        "P(improvement) is the probability that one seed of each configuration shows the claimed order "
        "(rliable's probability of improvement; ties count half), with its stratified-bootstrap 95% interval "
        f"(each configuration's seeds resampled on their own, {stats.BOOTSTRAP_REPS} resamples) where every "
        f"configuration has at least {stats.MIN_SEEDS_FOR_INTERVAL} seeds; below that it is shown without an "
        "interval and says so. It describes, it decides nothing.",
        f"Power is prospective: every judged comparison shows its design's minimum detectable effect (MDE: the "
        f"distance from the boundary its seeds detect with {stats.POWER:.0%} power at 0.05, the level at which a "
        "comparison holds) and the seeds per configuration that detect each declared effect size of its statistic "
        f"({declared_effects}), both computed from the pooled seed-to-seed "
        "std of the claim's configurations, never from the observed effect. They describe what the design could "
        "see; an inconclusive comparison is not evidence of no effect (only an equivalence test can show that).",
        "A configuration with fewer than two seeds has no CI: its numbers are descriptive (1 seed) and its "
        "comparisons inconclusive, with neither an MDE nor a number of seeds (one seed has no std to size them from).",
        "A claim is not run if any comparison lacks its runs and reads failed run if a run it needs failed (the "
        "error is listed under Failed runs). Only the first statistic listed (for accuracy claims, the mean accuracy "
        "over k = 1..T) decides (a claim may name several deciding statistics, e.g. the thesis's C7: then every one "
        "must hold, and Holm's family for fails spans all of them); the accuracy at k = T is shown beside it (the "
        "column decides says which). T is the claim's paper's own horizon where it states one (E-TRPO: T = 10), "
        "else the last k every compared run evaluated.",
        "Budget: every claim shows the fraction of its paper's training budget its runs had (the smallest over its "
        "trained configurations). A claim whose mechanism did not show in training reads budget too small, whatever "
        "its comparisons gave (holds included: runs in which the mechanism never engaged can neither confirm nor "
        "refute the paper's claim; the comparisons' own reading is given beside it), when that fraction is under 1 "
        "(the rule is stated beside it: e.g. PPO-DE's entropy schedule shows only once adaptive c's sigma-bar has "
        "reached the first stage's lower bound). At the paper's budget the verdict stands.",
    ]


def budget_text(fraction: float | None) -> str:
    """A claim's share of its paper's training budget, e.g. "1.4%"; "—" for baselines only."""
    if fraction is None or not math.isfinite(fraction):
        return MISSING
    return budget_percent(fraction)


def claims_summary(results: Sequence[ClaimResult]) -> Table:
    rows = []
    for result in results:
        decisive = [r for r in result.comparisons if r.primary]
        held = sum(r.verdict is Verdict.HOLDS for r in decisive)
        rows.append(
            {
                "claim": result.claim.id,
                "figure": result.claim.figure,
                "statement": result.claim.statement,
                "arm": result.arm,
                "verdict": str(result.verdict),
                "comparisons holding": f"{held}/{len(decisive)}",
                "budget": budget_text(result.budget_fraction),
                "why": "; ".join(
                    part
                    for part in (
                        result.note,
                        f"{ONE_SEED}: a configuration has one seed, no verdict possible"
                        if any(r.one_seed for r in decisive)
                        else "",
                    )
                    if part
                )
                or MISSING,
                "missing runs": "; ".join(m for m in result.missing if " failed: " not in m) or MISSING,
            }
        )
    columns = ["claim", "figure", "statement", "arm", "verdict", "comparisons holding", "budget", "why", "missing runs"]
    return Table(
        "claims_summary",
        "Claims of the papers: one verdict per claim and arm, and the share of the paper's budget its runs had",
        _frame(rows, columns),
    )


def _seeds_needed(comparison: Any) -> str:
    """Seeds per configuration for each declared effect, e.g. "0.03: 18; 0.05: 8"."""
    if comparison.estimate is None or min(comparison.seeds, default=0) < 2 or not comparison.seeds_needed:
        return MISSING  # one seed has no std to size a sample from
    return "; ".join(
        f"{effect:g}: {f'> {stats.MAX_SEEDS}' if seeds is None else seeds}" for effect, seeds in comparison.seeds_needed
    )


def probability_text(probability: float, interval_ends: tuple[float, float], seeds: Sequence[int]) -> str:
    """P(improvement) with its bootstrap interval, or labelled where the seeds allow none."""
    if not math.isfinite(probability):
        return MISSING
    if min(seeds, default=0) < 2:
        return f"{number(probability, 2)} ({ONE_SEED})"
    if not all(math.isfinite(end) for end in interval_ends):
        return f"{number(probability, 2)} (no interval: < {stats.MIN_SEEDS_FOR_INTERVAL} seeds)"
    return f"{number(probability, 2)} {interval(*interval_ends, digits=2)}"


def _effect_text(comparison: Any) -> str:
    estimate = comparison.estimate
    if estimate is None:
        return MISSING
    return f"{number(estimate.value)} ({ONE_SEED})" if comparison.one_seed else number(estimate.value)


def _margin_text(comparison: Any) -> str:
    declared = comparison.comparison
    if declared.direction not in (stats.Direction.AT_LEAST, stats.Direction.EQUIVALENT):
        return MISSING
    return f"{declared.margin:g}" + (f" ({declared.margin_why})" if declared.margin_why else "")


def claims_details(results: Sequence[ClaimResult]) -> Table:
    rows, tidy = [], []
    for result in results:
        for comparison in result.comparisons:
            estimate = comparison.estimate
            rows.append(
                {
                    "claim": result.claim.id,
                    "arm": result.arm,
                    "comparison": comparison.comparison.label,
                    "statistic": comparison.statistic,
                    "T": MISSING if comparison.horizon is None else str(comparison.horizon),
                    "decides": "yes" if comparison.primary else "no",
                    "seeds": " vs ".join(str(n) for n in comparison.seeds),
                    "means": " vs ".join(number(mean) for mean in comparison.means)
                    + (f" ({ONE_SEED})" if comparison.one_seed else ""),
                    "effect": _effect_text(comparison),
                    "margin": _margin_text(comparison),
                    "95% CI": interval(estimate.ci_low, estimate.ci_high) if estimate else MISSING,
                    "p": number(comparison.p_value) if estimate else MISSING,
                    "p fails (Holm)": f"{number(comparison.adjusted_p)} (m = {comparison.family})"
                    if estimate
                    else MISSING,
                    "P(improvement)": probability_text(
                        comparison.probability, comparison.probability_ci, comparison.seeds
                    ),
                    "verdict": str(comparison.verdict),
                    "pooled std": number(comparison.pooled_std) if estimate else MISSING,
                    "MDE (80%)": number(comparison.detectable) if estimate else MISSING,
                    "seeds for declared effects": _seeds_needed(comparison),
                    "why not run": "; ".join(comparison.missing) or MISSING,
                }
            )
            tidy.append(
                {
                    "claim": result.claim.id,
                    "figure": result.claim.figure,
                    "arm": result.arm,
                    "comparison": comparison.comparison.label,
                    "direction": str(comparison.comparison.direction),
                    "reference": comparison.comparison.reference,
                    "margin": comparison.comparison.margin,
                    "margin_why": comparison.comparison.margin_why,
                    "statistic": comparison.statistic,
                    "primary": comparison.primary,
                    "horizon": comparison.horizon,
                    "seeds": " ".join(str(n) for n in comparison.seeds),
                    "one_seed": comparison.one_seed,
                    "effect": estimate.value if estimate else math.nan,
                    "ci_low": estimate.ci_low if estimate else math.nan,
                    "ci_high": estimate.ci_high if estimate else math.nan,
                    "se": estimate.se if estimate else math.nan,
                    "df": estimate.df if estimate else math.nan,
                    "p": comparison.p_value,
                    "p_fails_holm": comparison.adjusted_p,
                    "family": comparison.family,
                    "probability_of_improvement": comparison.probability,
                    "probability_ci_low": comparison.probability_ci[0],
                    "probability_ci_high": comparison.probability_ci[1],
                    "pooled_std": comparison.pooled_std,
                    "mde": comparison.detectable,
                    **{
                        f"seeds_for_{effect:g}": math.nan if seeds is None else seeds
                        for effect, seeds in comparison.seeds_needed
                    },
                    "verdict": str(comparison.verdict),
                    "budget_fraction": result.budget_fraction,
                    "missing": "; ".join(comparison.missing),
                }
            )
    columns = [
        "claim",
        "arm",
        "comparison",
        "statistic",
        "T",
        "decides",
        "seeds",
        "means",
        "effect",
        "margin",
        "95% CI",
        "p",
        "p fails (Holm)",
        "P(improvement)",
        "verdict",
        "pooled std",
        "MDE (80%)",
        "seeds for declared effects",
        "why not run",
    ]
    return Table(
        "claims",
        "Every comparison behind the claims: effect, its 95% Welch CI, its own p (holds: no adjustment) and its "
        "Holm-adjusted p for fails, P(improvement), the verdict, and prospectively what its design could detect",
        _frame(rows, columns),
        pd.DataFrame(tidy),
    )


# Data set ------------------------------------------------------------------------------------------
def dataset_table(frames: pd.DataFrame, by_arm: bool) -> Table:
    """The papers' Table 1 from a data set's frames table (both arms together, or per arm)."""
    table = statistics_table(frames, by_arm=by_arm).reset_index()
    keys = ["arm", "split"] if by_arm else ["split"]
    display = pd.DataFrame(
        {
            **{key: table[key] for key in keys},
            "tracks": table["tracks"].astype(int).astype(str),
            "images/track (mean ± std)": [
                f"{mean:.0f} ± {std:.0f}"
                for mean, std in zip(table["images_per_track_mean"], table["images_per_track_std"], strict=True)
            ],
            "images": [f"{int(n):,}" for n in table["images"]],
        }
    )
    name, caption = (
        ("dataset_by_arm", "Data set statistics per arm and split (mean ± std)")
        if by_arm
        else ("dataset", "Data set statistics, both arms (mean ± std; replicates the papers' Table 1)")
    )
    return Table(name, caption, display, table)


# Methods -------------------------------------------------------------------------------------------
def field_docs(cls: type) -> dict[str, str]:
    """The docstring under each field of a dataclass (read from its source; {} without source)."""
    try:
        source = textwrap.dedent(inspect.getsource(cls))
    except (OSError, TypeError):
        return {}
    body = ast.parse(source).body[0].body
    docs = {}
    for node, following in itertools.pairwise(body):
        if (
            isinstance(node, ast.AnnAssign)
            and isinstance(node.target, ast.Name)
            and isinstance(following, ast.Expr)
            and isinstance(following.value, ast.Constant)
            and isinstance(following.value.value, str)
        ):
            docs[node.target.id] = " ".join(following.value.value.split())
    return docs


def hyperparameter_table(entry: MethodEntry) -> Table:
    """Every field of a method's config: its default (the paper's value) and its meaning."""
    docs = field_docs(entry.config_cls)
    default = entry.config_cls()
    rows = [
        {
            "parameter": field.name,
            "value": value_text(getattr(default, field.name)),
            "meaning": docs.get(field.name, MISSING),
        }
        for field in dataclasses.fields(default)
    ]
    caption = entry.report_words.get("hyperparameters", f"{entry.name} hyper-parameters ({entry.paper})")
    return Table(f"hyperparameters_{entry.name}", caption, _frame(rows, ["parameter", "value", "meaning"]))


def variants_table(entry: MethodEntry) -> Table:
    """A method's variants: the config fields each changes from the paper's configuration."""
    rows = [
        {
            "variant": name + (" (default)" if name == entry.default_variant else ""),
            "overrides": ", ".join(f"{key}={value_text(value)}" for key, value in overrides.items())
            or "(the paper's configuration)",
        }
        for name, overrides in entry.variants.items()
    ]
    caption = entry.report_words.get("variants", f"{entry.name} variants (ablations are variants of one module)")
    return Table(f"variants_{entry.name}", caption, _frame(rows, ["variant", "overrides"]))


_EVAL = EvalConfig()
PROTOCOL_INTERPRETATIONS: tuple[tuple[str, str, str], ...] = (
    (
        "EvalConfig.horizon",
        value_text(_EVAL.horizon),
        "TD3-VTM and PPO-DE plot k = 0..12; E-TRPO's T = 10 is the first 10 moves of the same curves.",
    ),
    (
        "EvalConfig.threshold",
        value_text(_EVAL.threshold),
        "TD3-VTM trains with a 0.99 stop; every method is scored with T moves and no early stop, so accuracy after k "
        "moves compares like with like.",
    ),
    ("EvalConfig.boundary", value_text(_EVAL.boundary), BOUNDARY_INTERPRETATION),
    (
        "EvalConfig.max_starts",
        "profile",
        "The papers average over the entire test set (paper profile: every frame starts an episode); reduced profiles "
        "use a seeded subsample, the same for every method of a seed.",
    ),
    (
        "EnvConfig.entropy_tie",
        "per method",
        "TD3 eq. 6 and PPO eq. 9 need a strict entropy decrease for +1, E-TRPO IV-C accepts equality: each method "
        "trains with its paper's rule (training environment table).",
    ),
)
"""Choices of the shared environment and evaluation protocol where the papers differ."""


def deviations_table(entries: Sequence[MethodEntry]) -> Table:
    """The protocol's choices, then every interpretation a method declares: field, value, why."""
    rows = [
        {"method": "protocol", "field": name, "chosen": value, "why": why}
        for name, value, why in PROTOCOL_INTERPRETATIONS
    ]
    for entry in entries:
        # The default variant's values (DQL's default variant, ``original``, is a set of overrides on
        # its config class's field defaults, which are the ``hybrid``'s).
        default = replace_checked(entry.config_cls(), entry.variant_overrides(entry.default_variant))
        for field_name, why in entry.interpretations.items():
            value = getattr(default, field_name, MISSING)
            value = MISSING if value is MISSING or callable(value) else value_text(value)  # a method is no field
            rows.append({"method": entry.name, "field": field_name, "chosen": value, "why": " ".join(why.split())})
    return Table(
        "deviations",
        "Deviations and interpretations: where a paper is ambiguous, the named choice and why",
        _frame(rows, ["method", "field", "chosen", "why"]),
    )


def training_env_table(entries: Sequence[MethodEntry]) -> Table:
    """How each learning method's training episodes run (horizon, threshold, actions, reward tie)."""
    rows = []
    for entry in entries:
        if entry.training_env is None:
            continue
        training = entry.training_env(entry.config_cls())
        env = training.env
        rows.append(
            {
                "method": entry.name,
                "horizon T": str(env.horizon),
                "threshold": value_text(env.threshold),
                "actions": env.actions,
                "reward": env.reward,
                "entropy tie": env.entropy_tie,
                "boundary": env.boundary,
                "parallel episodes": str(training.num_envs),
            }
        )
    columns = ["method", "horizon T", "threshold", "actions", "reward", "entropy tie", "boundary", "parallel episodes"]
    return Table(
        "training_env",
        "Training environment of each method (papers' values; the tie rule differs by paper)",
        _frame(rows, columns),
    )


def protocol_table(eval_configs: dict[str, dict[str, Any]]) -> Table:
    """The evaluation protocol every method is scored under, per profile, with each field's meaning."""
    docs = field_docs(EvalConfig)
    rows = []
    for field in dataclasses.fields(EvalConfig):
        row = {"field": field.name}
        for profile, config in eval_configs.items():
            row[profile] = "the run's seed" if field.name == "seed" else value_text(config.get(field.name, MISSING))
        row["meaning"] = docs.get(field.name, MISSING)
        rows.append(row)
    return Table(
        "protocol",
        "Evaluation protocol (docs/design.md section 4), as stored with the runs",
        _frame(rows, ["field", *eval_configs, "meaning"]),
    )


# Provenance, cost, performance ---------------------------------------------------------------------
def provenance_tables(provenance: pd.DataFrame) -> list[Table]:
    """Commits, package versions and machines of the runs (one row of ``provenance`` per run, with
    columns ``commit, dirty, machine`` and one ``package:<name>`` column per package)."""
    commits = provenance.groupby(["commit", "dirty"], dropna=False).size().reset_index(name="runs")
    commit_rows = [
        {"commit": str(c), "uncommitted changes": str(d), "runs": str(n)} for c, d, n in commits.itertuples(index=False)
    ]
    package_rows = []
    for column in sorted(c for c in provenance.columns if c.startswith("package:")):
        counts = provenance[column].fillna("not installed").value_counts().sort_index()
        package_rows.append(
            {
                "package": column.split(":", 1)[1],
                "versions (runs)": ", ".join(f"{version} ({n})" for version, n in counts.items()),
            }
        )
    machines = provenance.groupby("machine").size().reset_index(name="runs")
    machine_rows = [{"machine": str(m), "runs": str(n)} for m, n in machines.itertuples(index=False)]
    return [
        Table(
            "provenance_commits",
            "Code the runs were trained with",
            _frame(commit_rows, ["commit", "uncommitted changes", "runs"]),
        ),
        Table(
            "provenance_packages", "Package versions of the runs", _frame(package_rows, ["package", "versions (runs)"])
        ),
        Table("provenance_machines", "Machines the runs were trained on", _frame(machine_rows, ["machine", "runs"])),
    ]


def _cpu_seconds(value: float) -> str:
    return "n/a" if pd.isna(value) else number(value, 1)


def cost_table(runs: pd.DataFrame) -> Table:
    """Wall time per configuration: runs, mean train and evaluation time per run, total, and the mean
    training CPU time per run (the process's, one torch thread: what an idle worker would take when
    the machine was shared; "n/a" for runs stored before it was recorded). A configuration that
    evaluates another run's policy (an evaluation-only setting, ``@first-frame``) trains 0 s."""
    per_run = runs.drop_duplicates(["method", "variant", "arm", "seed"])
    grouped = (
        per_run.groupby(["method", "variant"], sort=True)
        .agg(
            runs=("seed", "size"),
            train=("train_time_s", "mean"),
            eval=("eval_time_s", "mean"),
            total=("wall_time_s", "sum"),
            train_cpu=("train_cpu_s", "mean"),
        )
        .reset_index()
    )
    rows = [
        {
            "configuration": f"{r.method}/{r.variant}",
            "runs": str(r.runs),
            "train s/run": number(r.train, 1),
            "eval s/run": number(r.eval, 1),
            "total s": number(r.total, 1),
            "train CPU s/run": _cpu_seconds(r.train_cpu),
        }
        for r in grouped.itertuples(index=False)
    ]
    rows.append(
        {
            "configuration": "all",
            "runs": str(len(per_run)),
            "train s/run": number(per_run["train_time_s"].mean(), 1),
            "eval s/run": number(per_run["eval_time_s"].mean(), 1),
            "total s": number(per_run["wall_time_s"].sum(), 1),
            "train CPU s/run": _cpu_seconds(per_run["train_cpu_s"].mean()),
        }
    )
    return Table(
        "cost",
        "Wall time of the stored runs (seconds, one worker each)",
        _frame(rows, ["configuration", "runs", "train s/run", "eval s/run", "total s", "train CPU s/run"]),
        grouped,
    )


def sessions_table(frame: pd.DataFrame) -> Table | None:
    """Each grid session: wall time against the ideal compute / workers (the scheduling check: longest
    runs first, no idle worker, no serial tail) and against the ``--dry-run`` estimate; None if none."""
    if frame.empty:
        return None
    rows = []
    for session, r in zip(frame.to_dict("records"), frame.itertuples(index=False), strict=True):
        workers = r.workers if r.workers and r.workers > 0 else None
        ideal = scheduling_floor(session)
        ratio = scheduling_ratio(session)
        estimated = r.estimated_wall_s if r.estimated_wall_s is not None and pd.notna(r.estimated_wall_s) else None
        rows.append(
            {
                "started (UTC)": r.started_utc,
                "profile": r.profile,
                "runs": str(r.runs),
                "workers": MISSING if workers is None else str(workers),
                "wall s": number(r.wall_s, 0),
                "compute s": number(r.compute_s, 0),
                "ideal s": MISSING if ideal is None else number(ideal, 0),
                "wall / ideal": MISSING if ratio is None else number(ratio, 2),
                "estimated s": MISSING if estimated is None else number(estimated, 0),
                "wall / estimated": MISSING if not estimated else number(r.wall_s / estimated, 2),
            }
        )
    columns = list(rows[0])
    return Table(
        "sessions",
        "Grid sessions: wall time against the ideal max(compute / workers, longest run) (goal: wall / ideal "
        f"<= {SCHEDULING_GOAL}) and against the --dry-run estimate of the same runs",
        _frame(rows, columns),
        frame,
    )


def _extra_text(extra: dict[str, Any]) -> str:
    """A benchmark's own figures (ratios, rates) from its extra_info, compactly."""
    parts = []
    for name, value in sorted(extra.items()):
        if name == "role":
            continue
        if isinstance(value, float):
            parts.append(f"{name} {value:.3g}")
        elif isinstance(value, (int, bool, str)):
            parts.append(f"{name} {value}")
    return "; ".join(parts) or MISSING


def performance_table(bench_files: Sequence[Path]) -> Table | None:
    """The pytest-benchmark JSON files under ``results/bench/``; None if there are none.

    Each benchmark's mean is also given as a multiple of its group's reference (the benchmark of
    the group whose extra_info has ``role = "reference"``: a plain-torch PPO iteration, a plain TD3
    step, the bare environment under the evaluator) and of the machine unit (``role =
    "machine_unit"``), both from the same file, so that runs on drifting machines compare by ratio.
    """
    rows = []
    for path in bench_files:
        try:
            report = json.loads(path.read_text())
            benchmarks = report["benchmarks"]
        except (OSError, ValueError, KeyError, TypeError) as error:
            raise AorError(f"benchmark file {path} is not pytest-benchmark JSON ({error})") from None
        machine = report.get("machine_info", {})
        commit = report.get("commit_info", {})
        references: dict[str | None, float] = {}
        unit = math.nan
        for bench in benchmarks:
            role = bench.get("extra_info", {}).get("role")
            mean = bench.get("stats", {}).get("mean", math.nan)
            if role == "reference":
                references[bench.get("group")] = mean
            elif role == "machine_unit":
                unit = mean
        for bench in benchmarks:
            numbers = bench.get("stats", {})
            extra = bench.get("extra_info", {})
            mean = numbers.get("mean", math.nan)
            reference = references.get(bench.get("group"), math.nan)
            rows.append(
                {
                    "file": path.name,
                    "group": str(bench.get("group") or MISSING),
                    "benchmark": bench.get("name", bench.get("fullname", MISSING)),
                    "mean ms": number(1e3 * mean, 3),
                    "std ms": number(1e3 * numbers.get("stddev", math.nan), 3),
                    "rounds": str(numbers.get("rounds", MISSING)),
                    "x reference": "reference" if extra.get("role") == "reference" else number(mean / reference, 2),
                    "x machine unit": number(mean / unit, 1),
                    "its own figures": _extra_text(extra),
                    "machine": f"{machine.get('node', MISSING)} ({machine.get('cpu', {}).get('brand_raw', MISSING)})",
                    "commit": str(commit.get("id", MISSING))[:12] + (" (dirty)" if commit.get("dirty") else ""),
                }
            )
    if not rows:
        return None
    columns = list(rows[0])
    return Table(
        "performance",
        "Performance suite (pytest-benchmark, results/bench/*.json): means, and ratios to each group's reference "
        "and to the machine unit (one Adam update of a 136-1024-1 network) measured in the same run",
        _frame(rows, columns),
    )


#: The training-record column of TD3-VTM's buffer fill fraction (``methods.td3_vtm``).
BUFFER_FILL_METRIC = "buffer_fill"


FULL_BY = "full by (first logged transition)"


def buffer_fill_table(
    curves: dict[tuple[str, str, str], dict[int, pd.DataFrame]], entries: Sequence[ResolvedEntry], arms: Sequence[str]
) -> tuple[Table, str] | None:
    """The capacity study's (TD3 fig. 8) buffer fill: per configuration with a buffer, the fraction of
    its capacity K that held transitions at the end of training (mean and min over runs) and the
    first logged step (transitions) at which it was full (a curve logged every 1,000 updates of 100
    transitions says "100,017" for a K = 1e4 buffer that filled earlier); and one sentence saying whether the
    largest K filled (if not, the K comparison only tests rho's 1/K: degenerate at this profile).
    None when no stored run logged its fill."""
    rows, full_at_largest = [], []
    for entry in entries:
        ends, full_steps = [], []
        for arm in arms:
            for frame in curves.get((entry.method, entry.variant, arm), {}).values():
                if BUFFER_FILL_METRIC not in frame:
                    continue
                fill = frame[BUFFER_FILL_METRIC].dropna()
                if fill.empty:
                    continue
                ends.append(float(fill.iloc[-1]))
                full = fill.index[fill >= 1.0]
                full_steps.append(int(full[0]) if len(full) else None)
        if not ends:
            continue
        steps = [step for step in full_steps if step is not None]
        rows.append(
            {
                "panel": entry.group or "-",
                "configuration": entry.label,
                "variant": entry.variant,
                "runs": str(len(ends)),
                "fill at the end (mean)": number(sum(ends) / len(ends)),
                "fill at the end (min)": number(min(ends)),
                FULL_BY: f"{max(steps):,}" if len(steps) == len(ends) else "never (some runs)",
            }
        )
        full_at_largest.append((entry.group, min(ends)))
    if not rows:
        return None
    columns = [
        "panel",
        "configuration",
        "variant",
        "runs",
        "fill at the end (mean)",
        "fill at the end (min)",
        FULL_BY,
    ]
    largest = max(group for group, _ in full_at_largest)  # "K = 1e6" sorts last of "K = 1eN"
    fills = [fill for group, fill in full_at_largest if group == largest]
    if min(fills) < 1.0:
        note = (
            f"The largest buffer ({largest}) did not fill in this profile (fill {min(fills):.3f}): its runs differ "
            "from the smaller ones only by rho's 1/K, so this panel's K comparison is degenerate here."
        )
    else:
        note = f"Every run of the largest buffer ({largest}) filled before training ended."
    table = Table(
        "capacity_buffer_fill",
        "TD3-VTM capacity study (fig. 8): fraction of the buffer capacity K holding transitions at the end of training",
        _frame(rows, columns),
    )
    return table, note
