"""The comparison of two results folders of one data set (``python -m benchmarks.compare``): per
configuration and arm stored in both, the mean accuracy over k = 1..T of each and the change with its
95% Welch t-interval, detectable by Welch's two-sided test Holm-adjusted across the configurations
compared (:func:`compare`); per claim, both verdicts. Reads both folders as the report reads them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from aorbench.errors import AorError
from benchmarks.reporting import stats
from benchmarks.reporting.claims import budget_fractions, evaluate_claims
from benchmarks.reporting.figures import configuration_entries
from benchmarks.reporting.tables import MISSING, ONE_SEED, Table, interval, number, per_seed_mean_accuracy
from benchmarks.store.results import StoredResults


@dataclass(frozen=True)
class Comparison:
    """The two tables of a comparison and its one-line summary."""

    accuracy: Table
    claims: Table
    summary: str


def _per_seed(stored: StoredResults) -> dict[tuple[str, str, str], np.ndarray]:
    """(arm, method, variant) -> mean accuracy over k = 1..T per seed, for every stored configuration."""
    values = {}
    for arm in stored.arms:
        for entry in configuration_entries(stored):
            runs = stored.tables.runs_of(entry, arm)
            if not runs.empty:
                values[(arm, entry.method, entry.variant)] = per_seed_mean_accuracy(runs).to_numpy()
    return values


def _changed_text(code: int, one_seed: bool) -> str:
    if one_seed:
        return f"untested ({ONE_SEED})"
    return {1: "yes: B higher", -1: "yes: B lower", 0: "no"}[code]


def compare(reference: StoredResults, change: StoredResults) -> Comparison:
    """The accuracy and claims tables of ``change`` against ``reference`` (same data set)."""
    if reference.dataset_hash != change.dataset_hash:
        raise AorError(
            f"the folders hold different data sets ({reference.dataset} {reference.dataset_hash[:8]}, "
            f"{change.dataset} {change.dataset_hash[:8]}): compare results of one data set"
        )
    a, b = _per_seed(reference), _per_seed(change)
    shared_keys = sorted(key for key in a if key in b)
    if not shared_keys:
        raise AorError("the two folders share no configuration (method, variant, arm)")
    estimates = [stats.contrast([b[key], a[key]], [1.0, -1.0]) for key in shared_keys]
    codes, adjusted = stats.change_decisions(
        np.array([e.value for e in estimates]), np.array([e.se for e in estimates]), np.array([e.df for e in estimates])
    )
    one_seed = [min(a[key].size, b[key].size) < 2 for key in shared_keys]
    accuracy = pd.DataFrame(
        {
            "arm": [arm for arm, _, _ in shared_keys],
            "configuration": [f"{method}/{variant}" for _, method, variant in shared_keys],
            "seeds A, B": [f"{a[key].size}, {b[key].size}" for key in shared_keys],
            "A": [number(a[key].mean()) for key in shared_keys],
            "B": [number(b[key].mean()) for key in shared_keys],
            "B - A": [number(e.value) for e in estimates],
            "95% CI of B - A": [interval(e.ci_low, e.ci_high) for e in estimates],
            "p (Holm)": [MISSING if single else number(p) for p, single in zip(adjusted, one_seed, strict=True)],
            "changed": [_changed_text(int(c), single) for c, single in zip(codes, one_seed, strict=True)],
        }
    )
    verdicts_a = {
        (r.claim.id, r.arm): r.verdict.value
        for r in evaluate_claims(reference.tables, budgets=budget_fractions(reference.configs))
    }
    verdicts_b = {
        (r.claim.id, r.arm): r.verdict.value
        for r in evaluate_claims(change.tables, budgets=budget_fractions(change.configs))
    }
    shared = [key for key in verdicts_a if key in verdicts_b]
    claims = pd.DataFrame(
        {
            "claim": [name for name, _ in shared],
            "arm": [arm for _, arm in shared],
            "verdict A": [verdicts_a[key] for key in shared],
            "verdict B": [verdicts_b[key] for key in shared],
            "changed": ["yes" if verdicts_a[key] != verdicts_b[key] else "no" for key in shared],
        }
    )
    changed = sum(verdicts_a[key] != verdicts_b[key] for key in shared)
    untested = sum(one_seed)
    summary = (
        f"{int(np.count_nonzero(codes))} of {len(shared_keys)} configurations changed their mean accuracy detectably "
        f"(Welch's test of B - A on both folders' seeds, Holm-adjusted across the {len(shared_keys)} configurations)"
        + (f", {untested} untested ({ONE_SEED})" if untested else "")
        + f"; {changed} of {len(shared)} claim verdicts differ"
    )
    caption = f"Mean accuracy over k = 1..T, A = {reference.results_folder}, B = {change.results_folder}"
    return Comparison(
        Table("compare_accuracy", caption, accuracy),
        Table("compare_claims", "Claim verdicts of A and B", claims),
        summary,
    )


def to_markdown(comparison: Comparison) -> str:
    parts = [f"# Comparison\n\n{comparison.summary}.\n"]
    for table in (comparison.accuracy, comparison.claims):
        parts.append(f"## {table.caption}\n\n{table.markdown()}")
    return "\n".join(parts)


@dataclass(frozen=True)
class CompareOptions:
    """What ``python -m benchmarks.compare`` asks for (its arguments, typed at the door)."""

    reference: Path
    """Results folder A, the reference."""
    change: Path
    """Results folder B, compared with it."""
    profile: str | None = None
    """The profile to compare; None: the largest stored in A."""
    out: Path | None = None
    """Also write the comparison to this Markdown file."""
