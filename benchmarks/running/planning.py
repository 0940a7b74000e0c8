"""Planning a grid: the options a grid runs with (:class:`GridOptions`, what ``python -m
benchmarks.replicate`` and ``python -m benchmarks.ablation`` hand over), every input checked before
anything is written (:func:`validate_options`, :func:`check_outputs`), what the grid is about to do
(:func:`preamble`), and the resolved grid against the results folder (:func:`plan`: the runs done,
to do and corrupt, :func:`scan_results`).
"""

from __future__ import annotations

import logging
import os
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from aorbench.config import parse_overrides
from aorbench.dataset import BeliefDataset
from aorbench.errors import AorError, ConfigError, DataError, check_output_folder
from benchmarks.definitions import catalog
from benchmarks.definitions.profiles import Profile, get_profile
from benchmarks.definitions.studies import Study
from benchmarks.running.executors import check_address
from benchmarks.running.grid import (
    SEMANTIC_SECTIONS,
    DatasetRef,
    Grid,
    RunSpec,
    build_grid,
    longest_first,
    parse_arms,
    split_overrides,
    with_precision,
)
from benchmarks.store.results import (
    DEFAULT_RESULTS,
    ESTIMATES_SUBFOLDER,
    RUNS_SUBFOLDER,
    CorruptRun,
    RunKey,
    estimated_runs,
    run_folders,
    stored_config,
    verify_folder,
)
from data.registry import DATASETS, load_dataset


@dataclass(frozen=True)
class GridOptions:
    """What a grid runs with: the flags of ``python -m benchmarks.replicate`` (and of
    ``python -m benchmarks.ablation``, which takes the same), typed at the door. Their meaning is the
    flags' help; defaults are those of the command line."""

    profile: str = "quick"
    dataset: str = "rendered"
    germs_dir: str | None = None
    seeds: int | None = None
    """Seeds 0..seeds-1 of every configuration; None: the profile's."""
    arms: str | None = None
    """Comma-separated tasks; None: the profile's."""
    method: tuple[str, ...] = ()
    """``NAME[:VARIANT]`` runs asked for by ``--method``."""
    overrides: tuple[str, ...] = ()
    """``METHOD.FIELD=VALUE`` items of ``--set``."""
    precision: str | None = None
    executor: str = "local"
    workers: int | None = None
    """Parallel runs; None: one per CPU."""
    address: str | None = None
    nodes: int = 1
    results: Path = DEFAULT_RESULTS
    report_dir: Path | None = None
    """The report's folder; None: :func:`report_dir`'s default."""
    no_report: bool = False
    dry_run: bool = False
    no_gymnasium: bool = False


DEFAULT_REPORT_DIR = Path("paper_tables")


OWN_REPORT_SUBFOLDER = "paper_tables"
"""A results folder other than the default gets its report here, inside it (``RESULTS/paper_tables``):
never over the main report of ``paper_tables/``, and ignored by git wherever the results are."""


log = logging.getLogger("benchmarks")


@dataclass(frozen=True)
class Plan:
    """A validated grid, ready to run: nothing has been written yet."""

    grid: Grid
    profile: Profile
    dataset: DatasetRef
    runs_root: Path
    done: frozenset[RunKey]
    corrupt: tuple[str, ...]
    """One line per partial or corrupt folder of this grid (they are redone)."""

    @property
    def to_do(self) -> list[RunSpec]:
        return longest_first(spec for spec in self.grid.runs if spec.key not in self.done)


def parse_method_options(items: Sequence[str]) -> list[tuple[str, str | None]]:
    runs = []
    for item in items:
        name, sep, variant = item.partition(":")
        if not name or (sep and not variant):
            raise ConfigError(f"--method {item!r} must be NAME or NAME:VARIANT")
        catalog.get_entry(name)
        runs.append((name, variant or None))
    return runs


def load_grid_dataset(options: GridOptions, data_options: dict[str, Any]) -> tuple[BeliefDataset, DatasetRef]:
    if options.dataset not in DATASETS:
        raise DataError(f"unknown data set {options.dataset!r} (choose from {', '.join(DATASETS)})")
    if options.germs_dir is not None and options.dataset != "germs":
        raise ConfigError("--germs-dir applies to --dataset germs only")
    germs_dir = None
    if options.dataset == "germs":
        if options.germs_dir is None:
            raise DataError("--dataset germs needs --germs-dir PATH (the folder of the GERMS pickles)")
        folder = Path(options.germs_dir)
        if not folder.is_dir() or not os.access(folder, os.R_OK | os.X_OK):
            raise DataError(f"--germs-dir {folder} is not a readable folder")
        germs_dir = str(folder.resolve())
    dataset = load_dataset(options.dataset, germs_dir=germs_dir, **data_options)
    ref = DatasetRef(options.dataset, dataset.hash, germs_dir, tuple(sorted(data_options.items())))
    return dataset, ref


def scan_results(runs_root: Path, grid: Grid, dataset: DatasetRef) -> tuple[frozenset[RunKey], tuple[str, ...]]:
    """Complete runs of this grid and one line per corrupt folder of it.

    Refuses (AorError) a results folder holding runs of another data set hash, or runs of this
    grid stored with a different resolved config.
    """
    specs = {spec.key.folder_name: spec for spec in grid.runs}
    done: set[RunKey] = set()
    corrupt: list[str] = []
    others: dict[str, int] = defaultdict(int)
    for folder in run_folders(runs_root):
        try:
            key = verify_folder(folder)
        except CorruptRun as error:
            if folder.name in specs:
                corrupt.append(f"{error}; redoing it")
            else:
                log.warning("%s (not part of this grid; left alone)", error)
            continue
        if (key.dataset, key.dataset_hash) != (dataset.name, dataset.hash):
            others[f"{key.dataset}-{key.dataset_hash[:8]}"] += 1
            continue
        spec = specs.get(folder.name)
        if spec is None:
            continue
        stored = stored_config(folder)
        expected = spec.stored_config(dataset)
        for section in SEMANTIC_SECTIONS:
            if stored.get(section) != expected[section]:
                raise AorError(
                    f"{folder} was made with a different {section.replace('_', ' ')} than this grid "
                    f"({_first_difference(stored.get(section), expected[section])}); use another --results folder"
                )
        done.add(key)
    if others:
        listing = ", ".join(f"{name} ({count} runs)" for name, count in sorted(others.items()))
        raise AorError(
            f"{runs_root} holds results of another data set ({listing}), this grid uses "
            f"{dataset.name}-{dataset.hash[:8]}; use another --results folder"
        )
    return frozenset(done), tuple(corrupt)


def _first_difference(stored: Any, expected: Any) -> str:
    if isinstance(stored, dict) and isinstance(expected, dict):
        for name in sorted(set(stored) | set(expected)):
            if stored.get(name) != expected.get(name):
                return f"{name}: stored {stored.get(name)!r}, now {expected.get(name)!r}"
    return f"stored {stored!r}, now {expected!r}"


def report_dir(options: GridOptions) -> Path:
    """Where the report goes: ``--report-dir``, else ``paper_tables`` for the default results folder
    and ``RESULTS/paper_tables`` for any other (:data:`OWN_REPORT_SUBFOLDER`)."""
    if options.report_dir is not None:
        return Path(options.report_dir)
    results = Path(options.results)
    if results.resolve() == DEFAULT_RESULTS.resolve():
        return DEFAULT_REPORT_DIR
    return results / OWN_REPORT_SUBFOLDER


def check_outputs(options: GridOptions) -> None:
    """Refuse, before any work, output folders that cannot be written and a Ray address nobody answers."""
    check_output_folder(options.results, "--results")
    if not options.no_report and not options.dry_run:
        check_output_folder(report_dir(options), "--report-dir")
    if options.executor == "ray" and options.address:
        check_address(options.address)


def core_hours(options: GridOptions, dataset: str, profile: str) -> tuple[float, int, Path] | None:
    """The last stored estimate of this data set and profile (any hash: the data set is not built
    yet): its runs' core-hours, its number of runs and its file; None if there is none."""
    folder = Path(options.results) / ESTIMATES_SUBFOLDER
    candidates = sorted(folder.glob(f"{dataset}-*-{profile}.json"), key=lambda path: path.stat().st_mtime)
    for path in reversed(candidates):
        runs = estimated_runs(path)
        if runs:
            return sum(runs.values()) / 3600.0, len(runs), path
    return None


def preamble(options: GridOptions, studies: Sequence[Study], strict: bool, full: bool) -> list[str]:
    """What a grid is about to do, said before the data set is built: profile, runs, cost, how to
    stop and resume, and the quick profile as the first thing to try."""
    profile = get_profile(options.profile)
    arms = parse_arms(options.arms, profile)
    per_method, data_options, eval_overrides = split_overrides(parse_overrides(options.overrides))
    provisional = DatasetRef(options.dataset, "0" * 64, None, tuple(sorted(data_options.items())))
    grid = build_grid(
        studies,
        profile,
        provisional,
        seeds=options.seeds,
        arms=arms,
        overrides=with_precision(per_method, options.precision),
        extra_runs=parse_method_options(options.method),
        strict=strict,
        eval_overrides=eval_overrides,
    )
    seeds = profile.seeds if options.seeds is None else options.seeds
    gym = " then the Gymnasium studies (thesis-reacher, validation);" if full and not options.no_gymnasium else ""
    lines = [
        f"about to run the {profile.name} profile on {options.dataset}: {len(grid.runs)} runs ({len(grid.studies)} "
        f"studies, {seeds} seed{'s' if seeds != 1 else ''}, arms {', '.join(arms)}; those already finished under "
        f"{options.results} are skipped);{gym} the report goes to {report_dir(options)}",
    ]
    stored = core_hours(options, options.dataset, profile.name)
    if stored is None:
        when = "a short calibration runs first" if profile.name in ESTIMATE_UP_FRONT else "--dry-run estimates it"
        lines.append(f"cost: unknown until calibrated ({when}, after the data set is loaded)")
    else:
        hours, n_runs, path = stored
        lines.append(f"cost: about {hours:,.1f} core-hours for the {n_runs} runs the last estimate ({path}) left to do")
    lines.append(
        "stop at any time (Ctrl-C, kill, a crash): the same command resumes where it stopped, finished runs are "
        "never redone"
    )
    if profile.name not in ("smoke", "quick"):
        lines.append(
            "new here? try the quick profile first: python -m benchmarks.replicate --profile quick --dataset synth"
        )
    lines.append(f"loading the data set {options.dataset} (built and cached on first use)...")
    return lines


def validate_options(options: GridOptions) -> None:
    """The options checked without any data: raises ConfigError / DataError (one line)."""
    if options.workers is not None and options.workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {options.workers}")
    if options.nodes < 1:
        raise ConfigError(f"--nodes must be >= 1, got {options.nodes}")
    if options.executor not in ("local", "ray"):
        raise ConfigError(f"unknown executor {options.executor!r} (choose from local, ray)")
    if options.dataset not in DATASETS:
        raise DataError(f"unknown data set {options.dataset!r} (choose from {', '.join(DATASETS)})")
    if options.germs_dir is not None and options.dataset != "germs":
        raise ConfigError("--germs-dir applies to --dataset germs only")
    if options.dataset == "germs" and options.germs_dir is None:
        raise DataError("--dataset germs needs --germs-dir PATH (the folder of the GERMS pickles)")


def plan(options: GridOptions, studies: Sequence[Study], strict: bool) -> tuple[Plan, BeliefDataset]:
    """Validate every input and resolve the grid; raises AorError before anything is written."""
    profile = get_profile(options.profile)
    arms = parse_arms(options.arms, profile)
    per_method, data_options, eval_overrides = split_overrides(parse_overrides(options.overrides))
    per_method = with_precision(per_method, options.precision)
    extra_runs = parse_method_options(options.method)
    validate_options(options)
    check_outputs(options)
    dataset, ref = load_grid_dataset(options, data_options)
    grid = build_grid(
        studies,
        profile,
        ref,
        seeds=options.seeds,
        arms=arms,
        overrides=per_method,
        extra_runs=extra_runs,
        strict=strict,
        eval_overrides=eval_overrides,
    )
    for arm in arms:
        dataset.rows(arm, "train")
        dataset.rows(arm, "test")
    runs_root = Path(options.results) / RUNS_SUBFOLDER
    done, corrupt = scan_results(runs_root, grid, ref)
    return Plan(grid, profile, ref, runs_root, done, corrupt), dataset


ESTIMATE_UP_FRONT = frozenset({"paper"})
"""Profiles whose grid estimates its cost before it spends it (a short calibration, ~1-2 min, when
no dry run has estimated these runs): the paper profile runs for tens of hours."""
