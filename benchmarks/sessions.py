"""What each grid session cost, beside what ``--dry-run`` predicted: the report's scheduling check.

Run folders hold each run's own compute time. Two more records live beside them:

- ``RESULTS/estimates/DATASET-HASH8-PROFILE.json``: the last ``--dry-run``'s estimate of every run
  still to do (seconds, by run folder name) and of the grid's wall time on its workers;
- ``RESULTS/sessions.jsonl``: one line per grid session that ran to its end (an interrupted
  session leaves none; its finished runs are in their folders): wall time, workers, the compute of
  its runs, and the dry run's estimate for exactly those runs where one was made.

From them the report shows, per session, the wall time against the ideal ``compute / workers``
(longest-first scheduling with no idle worker and no serial tail gives a ratio near 1) and against
the estimate.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pandas as pd

ESTIMATES_SUBFOLDER = "estimates"
SESSIONS_FILE = "sessions.jsonl"
SESSION_COLUMNS = (
    "started_utc",
    "dataset",
    "dataset_hash",
    "profile",
    "executor",
    "workers",
    "runs",
    "failed",
    "wall_s",
    "compute_s",
    "longest_run_s",
    "estimated_wall_s",
)


def estimate_path(results: Path, dataset: str, dataset_hash: str, profile: str) -> Path:
    return Path(results) / ESTIMATES_SUBFOLDER / f"{dataset}-{dataset_hash[:8]}-{profile}.json"


def write_estimate(path: Path, workers: int, per_run_s: dict[str, float], wall_s: float) -> None:
    """Store a dry run's estimate (a temporary name, then rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    staging = path.with_name(f".{path.name}.tmp")
    staging.write_text(json.dumps({"workers": workers, "wall_s": wall_s, "runs": per_run_s}, indent=2, sort_keys=True))
    os.replace(staging, path)


def estimated_runs(path: Path) -> dict[str, float]:
    """Per-run estimates of the last dry run (folder name -> seconds); empty if there was none."""
    try:
        return {str(name): float(seconds) for name, seconds in json.loads(path.read_text())["runs"].items()}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return {}


def append_session(results: Path, record: dict[str, Any]) -> None:
    """Append one session line (a single write of one line, flushed to disk)."""
    unknown = set(record) - set(SESSION_COLUMNS)
    if unknown:
        raise ValueError(f"unknown session fields {sorted(unknown)}")
    path = Path(results) / SESSIONS_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    line = json.dumps({name: record.get(name) for name in SESSION_COLUMNS}, sort_keys=True) + "\n"
    with open(path, "a") as handle:
        handle.write(line)
        handle.flush()
        os.fsync(handle.fileno())


def load_sessions(results: Path) -> pd.DataFrame:
    """Every recorded session, oldest first; lines that do not parse (a torn last line) are skipped."""
    path = Path(results) / SESSIONS_FILE
    rows = []
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                row = json.loads(line)
            except ValueError:
                continue
            if isinstance(row, dict):
                rows.append({name: row.get(name) for name in SESSION_COLUMNS})
    return pd.DataFrame(rows, columns=list(SESSION_COLUMNS))
