"""Resolve a data set by name: the one entry point the env, evaluator and harness use."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from aorbench.config import replace_checked
from aorbench.dataset import BeliefDataset
from aorbench.errors import DataError
from data.store import cached_build

DATASETS = ("synth", "rendered", "germs")


def load_dataset(name: str | BeliefDataset, germs_dir: str | Path | None = None, **overrides: Any) -> BeliefDataset:
    """``synth`` or ``rendered`` (built on first use, then cached) or ``germs`` (from ``germs_dir``).

    ``overrides`` replace fields of the source's config (checked: unknown names, wrong types).
    A :class:`BeliefDataset` is returned as it is.
    """
    if isinstance(name, BeliefDataset):
        return name
    if name == "synth":
        from data import synth

        return cached_build("synth", replace_checked(synth.SynthConfig(), overrides), synth.build)
    if name == "rendered":
        from data import rendered

        return cached_build("rendered", replace_checked(rendered.RenderedConfig(), overrides), rendered.build)
    if name == "germs":
        from data import germs

        if germs_dir is None:
            raise DataError("the germs data set needs its folder: pass germs_dir (CLI: --germs-dir PATH)")
        if overrides:
            raise DataError(f"the germs data set takes no options, got {', '.join(overrides)}")
        return germs.load_germs(Path(germs_dir))
    raise DataError(f"unknown data set {name!r} (choose from {', '.join(DATASETS)})")
