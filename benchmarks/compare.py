"""Compare two results folders of one data set: does a change move any accuracy or any verdict?

    python -m benchmarks.compare RESULTS_A RESULTS_B [--profile P] [--out FILE.md]

A is the reference (e.g. fp32), B the change (e.g. ``--precision bf16``, ``--set eval.boundary=wrap``,
another commit). For every configuration and arm stored in both: the mean accuracy over k = 1..T
(mean over seeds) of A and of B, A's 95% t-interval of the mean, and whether B's mean lies outside it; for
every claim: both verdicts. Nothing is trained; both folders are read as the report reads them.
The exit status is 0 whatever the differences (they are the result, not an error).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from aorbench.errors import AorError, cli_entry
from benchmarks.reporting.claims import budget_fractions, evaluate_claims
from benchmarks.reporting.figures import configuration_entries, report_curve_metrics
from benchmarks.reporting.tables import Table, interval, leaderboard, number
from benchmarks.results import StoredResults, read_results

MEAN_STATISTIC = "mean k=1..T"
"""The leaderboard statistic compared: accuracy averaged over k = 1..T, per seed, then over seeds."""


@dataclass(frozen=True)
class Comparison:
    """The two tables of a comparison and its one-line summary."""

    accuracy: Table
    claims: Table
    summary: str


def _configuration_means(stored: StoredResults) -> pd.DataFrame:
    """One row per stored configuration and arm: mean, CI and seeds of the mean accuracy over k."""
    entries = configuration_entries(stored)
    frames = [leaderboard(stored.tables, entries, arm, f"configurations_{arm}", "")[0].data for arm in stored.arms]
    every = pd.concat(frames, ignore_index=True)
    every = every[every["statistic"] == MEAN_STATISTIC]
    return every[["arm", "method", "variant", "n_seeds", "mean", "ci_low", "ci_high"]]


def compare(reference: StoredResults, change: StoredResults) -> Comparison:
    """The accuracy and claims tables of ``change`` against ``reference`` (same data set)."""
    if reference.dataset_hash != change.dataset_hash:
        raise AorError(
            f"the folders hold different data sets ({reference.dataset} {reference.dataset_hash[:8]}, "
            f"{change.dataset} {change.dataset_hash[:8]}): compare results of one data set"
        )
    merged = _configuration_means(reference).merge(
        _configuration_means(change), on=["arm", "method", "variant"], suffixes=("_a", "_b")
    )
    if merged.empty:
        raise AorError("the two folders share no configuration (method, variant, arm)")
    merged = merged.sort_values(["arm", "method", "variant"]).reset_index(drop=True)
    outside = (merged["mean_b"] < merged["ci_low_a"]) | (merged["mean_b"] > merged["ci_high_a"])
    accuracy = pd.DataFrame(
        {
            "arm": merged["arm"],
            "configuration": merged["method"] + "/" + merged["variant"],
            "seeds A, B": merged["n_seeds_a"].astype(str) + ", " + merged["n_seeds_b"].astype(str),
            "A": [number(value) for value in merged["mean_a"]],
            "A's 95% CI": [
                interval(low, high) for low, high in zip(merged["ci_low_a"], merged["ci_high_a"], strict=True)
            ],
            "B": [number(value) for value in merged["mean_b"]],
            "B - A": [number(value) for value in merged["mean_b"] - merged["mean_a"]],
            "B outside A's CI": ["yes" if flag else "no" for flag in outside],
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
    summary = (
        f"{int(outside.sum())} of {len(merged)} configurations have B's mean accuracy outside A's 95% CI; "
        f"{changed} of {len(shared)} claim verdicts differ"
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


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.compare", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("reference", type=Path, metavar="RESULTS_A", help="the reference results folder")
    parser.add_argument("change", type=Path, metavar="RESULTS_B", help="the results folder to compare with it")
    parser.add_argument("--profile", help="the profile to compare (default: the largest stored in A)")
    parser.add_argument("--out", type=Path, help="also write the comparison to this Markdown file")
    return parser.parse_args(argv)


@cli_entry
def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    reference = read_results(args.reference, args.profile, report_curve_metrics())
    change = read_results(args.change, reference.profile, report_curve_metrics())
    text = to_markdown(compare(reference, change))
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
