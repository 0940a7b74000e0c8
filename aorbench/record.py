"""The training record of a run: scalar rows a method logs, and an optional progress bar."""

from __future__ import annotations

from typing import Any

import pandas as pd
from tqdm.auto import tqdm


class TrainingRecord:
    """Collects ``log(step=..., name=value, ...)`` rows; ``frame()`` gives the tidy table.

    ``total`` and ``description`` set up a progress bar that methods advance with
    :meth:`advance`; ``show_progress=False`` (the harness's workers) keeps it silent.
    """

    def __init__(self, total: int | None = None, description: str = "", show_progress: bool = False) -> None:
        self.rows: list[dict[str, Any]] = []
        self.bar = tqdm(total=total, desc=description, leave=False) if show_progress else None

    def log(self, step: int, **scalars: float) -> None:
        row = {"step": int(step)}
        for name, value in scalars.items():
            row[name] = float(value)
        self.rows.append(row)

    def advance(self, n: int = 1) -> None:
        if self.bar is not None:
            self.bar.update(n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()

    def frame(self) -> pd.DataFrame:
        return pd.DataFrame(self.rows)
