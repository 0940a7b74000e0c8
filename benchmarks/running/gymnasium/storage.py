"""What the thesis study and the validation share when they store a run: one JSON file per run,
written atomically, and a run that raises turned into a failure record instead of an exception, so
that one run's failure never stops the others in a pool (rerunning the command retries it)."""

from __future__ import annotations

import json
import os
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

from aorbench.errors import one_line


def store_run(path: Path, train: Callable[[], dict[str, Any]], identity: dict[str, Any]) -> dict[str, Any]:
    """Call ``train`` and write its row to ``path`` (a temporary name, then rename: a crash never
    leaves half a file that a rerun would read as done); return the row. If ``train`` raises, write
    nothing and return ``identity`` with the one-line ``error`` and its ``traceback``."""
    try:
        row = train()
    except Exception as error:
        return {**identity, "error": one_line(error), "traceback": traceback.format_exc()}
    staging = path.with_suffix(".tmp")
    staging.write_text(json.dumps(row))
    staging.replace(path)
    return row


def worker_count(requested: int | None, profile_default: int | None = None, smoke: bool = False) -> int:
    """``requested`` workers, else the profile's own default, else one per CPU core (smoke: 1)."""
    return max(1, requested or profile_default or (1 if smoke else os.cpu_count() or 1))
