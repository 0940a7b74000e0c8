"""The training record of a run: scalar rows a method logs, and an optional progress bar."""

from __future__ import annotations

import time
from collections.abc import Callable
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
        self.validator: Callable[[Any], dict[str, float]] | None = None
        self.validate_every = 0
        self.validation_seconds = 0.0
        self.validation_cpu_seconds = 0.0
        self._next_validation = 0

    def set_validation(self, validator: Callable[[Any], dict[str, float]], every: int) -> None:
        """Score the policy with ``validator(policy) -> {name: value}`` every ``every`` steps
        (from the first :meth:`checkpoint` on); the harness passes an evaluation on the
        validation split (``EvalConfig.validate_every``)."""
        if every < 1:
            raise ValueError(f"validation every {every} steps: must be >= 1")
        self.validator, self.validate_every, self._next_validation = validator, every, every

    def checkpoint(self, step: int, make_policy: Callable[[], Any]) -> None:
        """Method-agnostic validation curve: a method calls this after logging a row; when a
        validator is set and ``step`` has reached the next validation point, ``make_policy()`` (the
        current policy) is scored and the scores join the row of that step (or a new row). Without
        a validator it costs nothing and the policy is not built. It must not draw from the
        method's generators (the harness's evaluation seeds its own), so training is unchanged."""
        if self.validator is None or step < self._next_validation:
            return
        while self._next_validation <= step:
            self._next_validation += self.validate_every
        started, started_cpu = time.perf_counter(), time.process_time()
        scores = {name: float(value) for name, value in self.validator(make_policy()).items()}
        self.validation_seconds += time.perf_counter() - started
        self.validation_cpu_seconds += time.process_time() - started_cpu
        if self.rows and self.rows[-1]["step"] == int(step):
            self.rows[-1].update(scores)
        else:
            self.log(step, **scores)

    def validate_final(self, validator: Callable[[Any], dict[str, float]], policy: Any) -> None:
        """Score the trained ``policy`` once with ``validator`` after training, into the last row
        (a row at step 0 if none was logged), unless that row already holds the scores (a
        :meth:`checkpoint` at the last logged step scored the policy training ended with). So every
        run's curve ends with its final policy's validation score, whatever ``validate_every``."""
        if self.rows and any(name in self.rows[-1] for name in ("val_accuracy", "val_mean_accuracy")):
            return
        started, started_cpu = time.perf_counter(), time.process_time()
        scores = {name: float(value) for name, value in validator(policy).items()}
        self.validation_seconds += time.perf_counter() - started
        self.validation_cpu_seconds += time.process_time() - started_cpu
        if self.rows:
            self.rows[-1].update(scores)
        else:
            self.log(0, **scores)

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
