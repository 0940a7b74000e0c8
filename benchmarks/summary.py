"""The parts of the report built from the verdicts' inputs: failed runs (and, below, the summary).

Functions here return report blocks (:mod:`benchmarks.report`'s Heading, Text, TableBlock, ...)
and tables; ``report.build_document`` places them. They read the stored results only through the
objects the report already holds.
"""

from __future__ import annotations

from collections.abc import Sequence

import pandas as pd

from benchmarks import results
from benchmarks.report import Block, Heading, TableBlock, Text
from benchmarks.tables import Table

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
