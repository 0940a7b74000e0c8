"""Run the grid of every study of the three papers, then build the report.

    python -m benchmarks.replicate --profile quick              # every figure, 3 seeds (start here)
    python -m benchmarks.replicate --profile paper --dataset rendered   # the papers' budgets
    python -m benchmarks.replicate --only vtm sampling --seeds 5
    python -m benchmarks.replicate --method my_method --profile smoke   # just one method
    python -m benchmarks.replicate --dry-run                    # what is done / to do, and how long

Each run (data set, profile, method, variant, arm, seed) is trained once, even if several studies
use it, and stored in its own folder under RESULTS/runs. A finished run is never redone, so an
interrupted grid (Ctrl-C, SIGKILL, a reboot) resumes where it stopped by running the same command
again and ends with exactly the results of an uninterrupted run; a partial or corrupt run folder
is reported and redone. Runs go longest first, on a local process pool (one torch thread per
worker) or on Ray. Afterwards RESULTS/all_runs.{parquet,csv} and RESULTS/all_curves.{parquet,csv}
hold every run as tidy tables, and the report is built into --report-dir (default paper_tables/
for the default results folder, RESULTS/paper_tables for any other, so that a grid of another
results folder never overwrites the main report).

Before anything is built or trained, a grid prints what it is about to do: the profile, the number
of runs, their cost in core-hours from the last stored estimate (or that it is unknown until
calibrated), how to stop and resume, and, for the paper profile, the quick profile to try first.
An output folder that cannot be written (a file, no permission) is refused before that; an
OSError later (a full disk) is one error line naming the path.

A full replicate (no --only, no --method) then runs the Gymnasium studies at the same profile, one
run after another: the thesis study on Reacher (thesis-reacher, results in RESULTS/thesis, its
report in REPORT_DIR/thesis) and the validation against Stable-Baselines3 (TD3 and PPO on
Pendulum-v1; every case at paper; seeds 0-9, RESULTS/validation); they resume the same way,
their estimated cost is printed with the grid's, and the main report shows their claims and
table. --no-gymnasium leaves them out.

--set METHOD.FIELD=VALUE changes a method's config field (values are JSON literals),
--set data.FIELD=VALUE a field of the data set's build config and --set eval.FIELD=VALUE a field
of the evaluation protocol for every run (e.g. eval.boundary='"wrap"', the original code's rule,
together with td3_vtm.boundary='"wrap"' and the like for training); a results folder whose
stored runs were made with other values is refused (use another --results folder).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import fcntl
import heapq
import logging
import math
import os
import sys
import time
from collections import defaultdict
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm.auto import tqdm

from aorbench.config import parse_overrides
from aorbench.dataset import BeliefDataset
from aorbench.errors import AorError, ConfigError, DataError, OneLineParser, check_output_folder, cli_entry
from aorbench.nn import set_threads
from benchmarks import gymnasium_studies
from benchmarks.definitions import catalog, settings
from benchmarks.definitions.profiles import PROFILES, Profile, get_profile
from benchmarks.definitions.studies import STUDIES, Study, get_study
from benchmarks.running.executors import (
    RunFailure,
    check_address,
    default_workers,
    execute_run,
    git_commit,
    make_executor,
)
from benchmarks.running.grid import (
    SEMANTIC_SECTIONS,
    DatasetRef,
    Grid,
    RunSpec,
    TrainedPolicy,
    budget_fields,
    build_grid,
    longest_first,
    parse_arms,
    resolve_run,
    split_overrides,
    with_precision,
)
from benchmarks.store.results import (
    DEFAULT_RESULTS,
    ESTIMATES_SUBFOLDER,
    RUNS_SUBFOLDER,
    SCHEDULING_GOAL,
    CorruptRun,
    RunKey,
    append_session,
    estimate_path,
    estimated_runs,
    export_tables,
    is_complete,
    load_run_training,
    load_runs,
    remove_stale_partials,
    run_folders,
    scheduling_floor,
    scheduling_ratio,
    stored_config,
    verify_folder,
    write_estimate,
    write_run,
)
from data.registry import DATASETS, load_dataset

DEFAULT_REPORT_DIR = Path("paper_tables")
OWN_REPORT_SUBFOLDER = "paper_tables"
"""A results folder other than the default gets its report here, inside it (``RESULTS/paper_tables``):
never over the main report of ``paper_tables/``, and ignored by git wherever the results are."""
log = logging.getLogger("benchmarks")


def add_grid_arguments(parser: argparse.ArgumentParser) -> None:
    """The options replicate and ablation share."""
    parser.add_argument("--profile", default="quick", help=f"budget level: {', '.join(PROFILES)} (default quick)")
    parser.add_argument("--dataset", default="rendered", help=f"{', '.join(DATASETS)} (default rendered)")
    parser.add_argument("--germs-dir", help="folder of the GERMS release pickles (with --dataset germs)")
    parser.add_argument("--seeds", type=int, help="seeds 0..N-1 of every configuration (default: the profile's)")
    parser.add_argument("--arms", help="comma-separated tasks, e.g. left,right (default: the profile's)")
    parser.add_argument(
        "--method",
        action="append",
        default=[],
        metavar="NAME[:VARIANT]",
        help="run this method (its default variant unless given; repeatable): instead of all "
        "studies, or in addition to those of --only / NAME",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="METHOD.FIELD=VALUE",
        dest="overrides",
        help="override a config field of a method (data.FIELD: of the data set; eval.FIELD: of the "
        "evaluation protocol); repeatable",
    )
    parser.add_argument(
        "--precision",
        help="fp32 or bf16: the training arithmetic of every method with a precision field (TD3-VTM, "
        "PPO-DE; default: fp32, their config's). bf16 pays only on CPUs with AMX; runs of another precision "
        "need their own --results folder",
    )
    parser.add_argument("--executor", default="local", help="local (process pool, default) or ray")
    parser.add_argument(
        "--workers", type=int, help="parallel runs (default: one per CPU; ray: the local instance's CPUs)"
    )
    parser.add_argument(
        "--address",
        help="HOST:PORT of a Ray cluster's head (with --executor ray; every CPU of the cluster is a worker); "
        "default: a local instance",
    )
    parser.add_argument(
        "--nodes",
        type=int,
        default=1,
        help="with --dry-run: also estimate the wall time on a cluster of this many such machines, "
        "each with --workers workers (default 1)",
    )
    parser.add_argument(
        "--results",
        type=Path,
        default=DEFAULT_RESULTS,
        help="results folder: runs in RESULTS/runs, tidy tables beside them (default results)",
    )
    parser.add_argument(
        "--report-dir",
        type=Path,
        help="report output (default: paper_tables for the default results folder, RESULTS/paper_tables for another)",
    )
    parser.add_argument("--no-report", action="store_true", help="run the grid and the tables, skip the report")
    parser.add_argument(
        "--dry-run",
        action="store_true",
        help="print the grid (done / to do) and a wall-time estimate from a short calibration; train nothing "
        "(the estimate is kept under RESULTS/estimates/, and the report sets it beside the measured wall time)",
    )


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


def load_grid_dataset(args: argparse.Namespace, data_options: dict[str, Any]) -> tuple[BeliefDataset, DatasetRef]:
    if args.dataset not in DATASETS:
        raise DataError(f"unknown data set {args.dataset!r} (choose from {', '.join(DATASETS)})")
    if args.germs_dir is not None and args.dataset != "germs":
        raise ConfigError("--germs-dir applies to --dataset germs only")
    germs_dir = None
    if args.dataset == "germs":
        if args.germs_dir is None:
            raise DataError("--dataset germs needs --germs-dir PATH (the folder of the GERMS pickles)")
        folder = Path(args.germs_dir)
        if not folder.is_dir() or not os.access(folder, os.R_OK | os.X_OK):
            raise DataError(f"--germs-dir {folder} is not a readable folder")
        germs_dir = str(folder.resolve())
    dataset = load_dataset(args.dataset, germs_dir=germs_dir, **data_options)
    ref = DatasetRef(args.dataset, dataset.hash, germs_dir, tuple(sorted(data_options.items())))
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


def report_dir(args: argparse.Namespace) -> Path:
    """Where the report goes: ``--report-dir``, else ``paper_tables`` for the default results folder
    and ``RESULTS/paper_tables`` for any other (:data:`OWN_REPORT_SUBFOLDER`)."""
    if args.report_dir is not None:
        return Path(args.report_dir)
    results = Path(args.results)
    if results.resolve() == DEFAULT_RESULTS.resolve():
        return DEFAULT_REPORT_DIR
    return results / OWN_REPORT_SUBFOLDER


def check_outputs(args: argparse.Namespace) -> None:
    """Refuse, before any work, output folders that cannot be written and a Ray address nobody answers."""
    check_output_folder(args.results, "--results")
    if not args.no_report and not args.dry_run:
        check_output_folder(report_dir(args), "--report-dir")
    if args.executor == "ray" and args.address:
        check_address(args.address)


def core_hours(args: argparse.Namespace, dataset: str, profile: str) -> tuple[float, int, Path] | None:
    """The last stored estimate of this data set and profile (any hash: the data set is not built
    yet): its runs' core-hours, its number of runs and its file; None if there is none."""
    folder = Path(args.results) / ESTIMATES_SUBFOLDER
    candidates = sorted(folder.glob(f"{dataset}-*-{profile}.json"), key=lambda path: path.stat().st_mtime)
    for path in reversed(candidates):
        runs = estimated_runs(path)
        if runs:
            return sum(runs.values()) / 3600.0, len(runs), path
    return None


def preamble(args: argparse.Namespace, studies: Sequence[Study], strict: bool, full: bool) -> list[str]:
    """What a grid is about to do, said before the data set is built: profile, runs, cost, how to
    stop and resume, and the quick profile as the first thing to try."""
    profile = get_profile(args.profile)
    arms = parse_arms(args.arms, profile)
    per_method, data_options, eval_overrides = split_overrides(parse_overrides(args.overrides))
    provisional = DatasetRef(args.dataset, "0" * 64, None, tuple(sorted(data_options.items())))
    grid = build_grid(
        studies,
        profile,
        provisional,
        seeds=args.seeds,
        arms=arms,
        overrides=with_precision(per_method, args.precision),
        extra_runs=parse_method_options(args.method),
        strict=strict,
        eval_overrides=eval_overrides,
    )
    seeds = profile.seeds if args.seeds is None else args.seeds
    gym = " then the Gymnasium studies (thesis-reacher, validation);" if full and not args.no_gymnasium else ""
    lines = [
        f"about to run the {profile.name} profile on {args.dataset}: {len(grid.runs)} runs ({len(grid.studies)} "
        f"studies, {seeds} seed{'s' if seeds != 1 else ''}, arms {', '.join(arms)}; those already finished under "
        f"{args.results} are skipped);{gym} the report goes to {report_dir(args)}",
    ]
    stored = core_hours(args, args.dataset, profile.name)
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
    lines.append(f"loading the data set {args.dataset} (built and cached on first use)...")
    return lines


def validate_options(args: argparse.Namespace) -> None:
    """The options checked without any data: raises ConfigError / DataError (one line)."""
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {args.workers}")
    if args.nodes < 1:
        raise ConfigError(f"--nodes must be >= 1, got {args.nodes}")
    if args.executor not in ("local", "ray"):
        raise ConfigError(f"unknown executor {args.executor!r} (choose from local, ray)")
    if args.dataset not in DATASETS:
        raise DataError(f"unknown data set {args.dataset!r} (choose from {', '.join(DATASETS)})")
    if args.germs_dir is not None and args.dataset != "germs":
        raise ConfigError("--germs-dir applies to --dataset germs only")
    if args.dataset == "germs" and args.germs_dir is None:
        raise DataError("--dataset germs needs --germs-dir PATH (the folder of the GERMS pickles)")


def plan(args: argparse.Namespace, studies: Sequence[Study], strict: bool) -> tuple[Plan, BeliefDataset]:
    """Validate every input and resolve the grid; raises AorError before anything is written."""
    profile = get_profile(args.profile)
    arms = parse_arms(args.arms, profile)
    per_method, data_options, eval_overrides = split_overrides(parse_overrides(args.overrides))
    per_method = with_precision(per_method, args.precision)
    extra_runs = parse_method_options(args.method)
    validate_options(args)
    check_outputs(args)
    dataset, ref = load_grid_dataset(args, data_options)
    grid = build_grid(
        studies,
        profile,
        ref,
        seeds=args.seeds,
        arms=arms,
        overrides=per_method,
        extra_runs=extra_runs,
        strict=strict,
        eval_overrides=eval_overrides,
    )
    for arm in arms:
        dataset.rows(arm, "train")
        dataset.rows(arm, "test")
    runs_root = Path(args.results) / RUNS_SUBFOLDER
    done, corrupt = scan_results(runs_root, grid, ref)
    return Plan(grid, profile, ref, runs_root, done, corrupt), dataset


@contextlib.contextmanager
def exclusive(runs_root: Path) -> Iterator[None]:
    """Hold a lock on the results folder: two grids writing one folder would race."""
    runs_root.mkdir(parents=True, exist_ok=True)
    with open(runs_root / ".lock", "w") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise AorError(f"another grid is writing to {runs_root}") from None
        yield


ESTIMATE_UP_FRONT = frozenset({"paper"})
"""Profiles whose grid estimates its cost before it spends it (a short calibration, ~1-2 min, when
no dry run has estimated these runs): the paper profile runs for tens of hours."""


def run_weights(to_do: Sequence[RunSpec], estimates: dict[str, float]) -> tuple[list[float], bool]:
    """Each run's weight in the progress bar: its estimated seconds where the estimates cover every
    run to do (runs go longest first, so a count-based ETA is wrong by hours), else 1 per run.
    Returns the weights (in ``to_do``'s order) and whether they are estimates."""
    names = [spec.key.folder_name for spec in to_do]
    if names and all(estimates.get(name, 0.0) > 0.0 for name in names):
        return [estimates[name] for name in names], True
    return [1.0] * len(names), False


def announce(plan: Plan, wall_s: float | None, workers: int) -> str:
    """The line a grid prints as it starts: what it will cost, and how to resume."""
    cost = f"estimated {_duration(wall_s)} on {workers} worker{'s' if workers != 1 else ''}; " if wall_s else ""
    return (
        f"{cost}interrupt at any time (Ctrl-C, a crash, kill -9): the same command resumes where it stopped, "
        f"finished runs are never redone (results in {plan.runs_root})"
    )


def run_plan(
    plan: Plan, dataset: BeliefDataset, args: argparse.Namespace, estimates: dict[str, float] | None = None
) -> list[RunFailure]:
    """Run every run still to do; the driver writes each result as it arrives. ``estimates``
    (folder name -> estimated seconds) weight the progress bar, so its ETA is one of time."""
    executor = make_executor(args.executor, args.workers, args.address)
    to_do = plan.to_do
    for line in plan.corrupt:
        print(f"warning: {line}", file=sys.stderr)
    for reason in plan.grid.unavailable.values():
        print(f"skipped: {reason}", file=sys.stderr)
    failures: list[RunFailure] = []
    with exclusive(plan.runs_root):
        remove_stale_partials(plan.runs_root)
        print(
            f"{len(plan.grid.runs)} runs in the grid ({plan.profile.name} profile, {plan.dataset.name}-"
            f"{plan.dataset.hash[:8]}): {len(plan.grid.runs) - len(to_do)} done, {len(to_do)} to do",
            file=sys.stderr,
        )
        if not to_do:
            return failures
        code = git_commit()
        spec_of = {spec.key: spec for spec in to_do}
        run_seconds: dict[str, float] = {}
        started_utc = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
        started = time.monotonic()
        weights, weighted = run_weights(to_do, estimates or {})
        weight_of = {spec.key: weight for spec, weight in zip(to_do, weights, strict=True)}
        bar = tqdm(
            total=sum(weights),
            desc="runs",
            file=sys.stderr,
            dynamic_ncols=True,
            # Weighted by estimated seconds, the bar's percentage and ETA are of time, not of runs.
            bar_format="{desc}: {percentage:3.0f}%|{bar}| [{elapsed}<{remaining}{postfix}]",
            postfix=f"0/{len(to_do)} runs" + (" (ETA from the estimate)" if weighted else ""),
        )
        for finished, outcome in enumerate(_reusing_runs(executor, plan, to_do, dataset, code), start=1):
            if isinstance(outcome, RunFailure):
                failures.append(outcome)
                _write_failure(Path(args.results), outcome)
                bar.write(f"failed: {outcome.key}: {outcome.error}", file=sys.stderr)
            else:
                spec = spec_of[outcome.key]
                write_run(
                    plan.runs_root,
                    outcome.key,
                    config=spec.stored_config(plan.dataset),
                    evaluation=outcome.evaluation,
                    curves=outcome.curves,
                    policy=outcome.policy,
                    provenance=outcome.provenance,
                )
                run_seconds[outcome.key.folder_name] = sum(outcome.provenance["wall_time_s"].values())
                last = f"{outcome.key.method}/{outcome.key.variant} s{outcome.key.seed}"
                bar.set_postfix_str(f"{finished}/{len(to_do)} runs, last {last}", refresh=False)
            bar.update(weight_of[outcome.key])
        bar.close()
        session = _record_session(
            plan, args, started_utc, time.monotonic() - started, run_seconds, len(failures), executor.slots
        )
        print(scheduling_line(session), file=sys.stderr)
    return failures


def trained_policy(runs_root: Path, spec: RunSpec) -> TrainedPolicy | None:
    """The finished policy ``spec`` may evaluate instead of training (:attr:`RunSpec.trained_as`),
    or None: no such run, not finished, or stored with another training config (then ``spec``
    trains its own)."""
    twin = spec.trained_as
    stored = None if twin is None else load_run_training(runs_root, twin)
    if stored is None:
        return None
    trained_with = (stored.config.get("method_config"), stored.config.get("training_env"))
    if trained_with != (spec.method_config, spec.training_env):
        return None
    train_cpu = stored.provenance.get("cpu_time_s", {}).get("train")
    return TrainedPolicy(
        policy=stored.policy,
        curves=stored.curves,
        train_cpu_s=None if train_cpu is None else float(train_cpu),
    )


def with_trained(runs_root: Path, spec: RunSpec) -> RunSpec:
    trained = trained_policy(runs_root, spec)
    return spec if trained is None else dataclasses.replace(spec, trained=trained)


def _reusing_runs(
    executor: Any, plan: Plan, to_do: Sequence[RunSpec], dataset: BeliefDataset, code: dict[str, Any]
) -> Iterator[Any]:
    """The executor's outcomes for ``to_do`` in two rounds: first every run but those whose policy
    a run of this round trains (:attr:`RunSpec.trained_as`), then those, given the finished
    policies. The second round is evaluation only, a short tail."""
    pending = {spec.key for spec in to_do}
    later = [spec for spec in to_do if spec.trained_as in pending]
    first = [with_trained(plan.runs_root, spec) for spec in to_do if spec.trained_as not in pending]
    # Evaluation-only runs go last in their round: they are short and must not delay a long run.
    first.sort(key=lambda spec: spec.trained is not None)
    if first:
        yield from executor.run(first, plan.dataset, dataset, code)
    if later:
        yield from executor.run([with_trained(plan.runs_root, spec) for spec in later], plan.dataset, dataset, code)


def scheduling_line(session: dict[str, Any]) -> str:
    """The grid's closing line: its wall time against the floor its runs allow (the scheduling check)."""
    ratio = scheduling_ratio(session)
    line = f"wall time {_duration(session['wall_s'])} for {_duration(session['compute_s'])} of runs"
    if ratio is None:
        return line
    workers = f"{session['workers']} worker{'s' if session['workers'] != 1 else ''}"
    return (
        f"{line} on {workers}: {ratio:.2f} x the floor max(compute / workers, longest run) "
        f"= {_duration(scheduling_floor(session))} (goal <= {SCHEDULING_GOAL})"
    )


def _record_session(
    plan: Plan,
    args: argparse.Namespace,
    started_utc: str,
    wall_s: float,
    run_seconds: dict[str, float],
    failed: int,
    workers: int | None,
) -> dict[str, Any]:
    """Append the session's cost, with the last dry run's estimate of exactly these runs if it made one.
    ``workers``: the runs the executor could run at once (a Ray cluster's CPUs)."""
    results = Path(args.results)
    estimates = estimated_runs(estimate_path(results, plan.dataset.name, plan.dataset.hash, plan.profile.name))
    estimated = None
    if run_seconds and workers and all(name in estimates for name in run_seconds):
        estimated = makespan([estimates[name] for name in run_seconds], workers)
    session = {
        "started_utc": started_utc,
        "dataset": plan.dataset.name,
        "dataset_hash": plan.dataset.hash,
        "profile": plan.profile.name,
        "executor": args.executor,
        "workers": workers,
        "runs": len(run_seconds),
        "failed": failed,
        "wall_s": wall_s,
        "compute_s": sum(run_seconds.values()),
        "longest_run_s": max(run_seconds.values(), default=0.0),
        "estimated_wall_s": estimated,
    }
    append_session(results, session)
    return session


def _write_failure(results: Path, failure: RunFailure) -> None:
    folder = results / "failures"
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{failure.key.folder_name}.log").write_text(f"{failure.key}\n{failure.traceback}")


# Dry run ---------------------------------------------------------------------------------------------
RELEVANT_SLOWDOWN = 0.3
"""A budget field sizes training if doubling it adds at least this share to the training time."""


@dataclass(frozen=True)
class Calibration:
    """Timings of one method on this machine: train time = fixed_s + per_work_s x work, where
    work is the method's ``training_budget`` or, lacking it, the product of ``work_fields``."""

    fixed_s: float
    per_work_s: float
    eval_s: float
    eval_starts: int
    work_fields: tuple[str, ...] | None
    """The budget fields found to size training; None: the method's own training_budget."""

    def work(self, spec: RunSpec) -> float:
        if self.work_fields is None or spec.baseline:
            return spec.work
        return math.prod(float(spec.method_config[name]) for name in self.work_fields)

    def estimate(self, spec: RunSpec, candidates: int, trains: bool = True) -> float:
        """Seconds of ``spec``: training extrapolated along its work (none if it does not ``trains``:
        it evaluates another run's policy), evaluation along its number of starting views, of
        ``candidates`` (the arm's test frames, or its test tracks for first-frame starts)."""
        starts = min(spec.eval_config["max_starts"] or candidates, candidates) * spec.eval_config.get("repeats", 1)
        training = self.fixed_s + self.per_work_s * self.work(spec) if trains else 0.0
        return training + self.eval_s * starts / self.eval_starts


def calibrate(plan: Plan, dataset: BeliefDataset) -> dict[str, Calibration]:
    """Time each method of the runs to do here, on the smoke profile, in its default variant
    with the user's overrides of fields other than budgets (e.g. ``--precision``).

    After one untimed warm-up run, a smoke run gives the base time; then each budget field is
    doubled in turn (only the first one whose doubling adds work, for a method with its own
    ``training_budget``). Without ``training_budget``, the fields whose doubling slows training
    by at least RELEVANT_SLOWDOWN are taken to size it (multiplicatively), the others ignored.
    """
    smoke = get_profile("smoke")
    calibrations: dict[str, Calibration] = {}
    code = git_commit()
    arm = plan.to_do[0].key.arm
    methods = dict.fromkeys(spec.key.method for spec in plan.to_do)

    def timed(entry: catalog.MethodEntry, overrides: dict[str, Any]) -> tuple[RunSpec, float, float, int]:
        spec = resolve_run(entry, entry.default_variant, smoke, arm, 0, plan.dataset, overrides)
        result = execute_run(spec, plan.dataset, code, dataset)
        seconds = result.provenance["wall_time_s"]
        return spec, seconds["train"], seconds["eval"], int(result.evaluation["n_starts"].iloc[0])

    for method in tqdm(methods, desc="calibrating", unit="method", file=sys.stderr, leave=False):
        entry = catalog.get_entry(method)
        # The user's overrides that change what a step costs (e.g. precision), not how many there are.
        user = next(spec.user_overrides for spec in plan.to_do if spec.key.method == method)
        fields_of_budget = [] if entry.baseline else budget_fields(entry)
        semantic = {name: value for name, value in user.items() if name not in fields_of_budget}
        timed(entry, semantic)  # warm-up: first calls pay one-time costs (allocations, kernel choice)
        base, train_s, eval_s, starts = timed(entry, semantic)
        own_budget = entry.training_budget is not None
        slopes, relevant = [], []
        for name in fields_of_budget:
            doubled = {**semantic, name: 2 * entry.profile_budgets["smoke"][name]}
            if own_budget:
                larger = resolve_run(entry, entry.default_variant, smoke, arm, 0, plan.dataset, doubled)
                if larger.work > base.work:
                    larger_train_s = timed(entry, doubled)[1]
                    slopes.append(max(larger_train_s - train_s, 0.0) / (larger.work - base.work))
                    break
                continue
            larger_train_s = timed(entry, doubled)[1]
            if larger_train_s - train_s >= RELEVANT_SLOWDOWN * train_s:
                relevant.append(name)
                slopes.append(larger_train_s - train_s)  # per doubling of a product: x work
        fields = None if own_budget else tuple(relevant)
        calibration = Calibration(train_s, 0.0, eval_s, starts, fields)
        if slopes:
            base_work = calibration.work(base)
            per_work = sum(slopes) / len(slopes) / (1.0 if own_budget else base_work)
            calibration = Calibration(max(train_s - per_work * base_work, 0.0), per_work, eval_s, starts, fields)
        calibrations[method] = calibration
    return calibrations


def makespan(durations: Sequence[float], workers: int) -> float:
    """Wall time of running ``durations`` longest first on ``workers`` parallel slots."""
    slots = [0.0] * workers
    for duration in sorted(durations, reverse=True):
        heapq.heapreplace(slots, slots[0] + duration)
    return max(slots)


def _duration(seconds: float) -> str:
    seconds = round(seconds)
    hours, rest = divmod(seconds, 3600)
    minutes, seconds = divmod(rest, 60)
    return f"{hours} h {minutes:02d} min" if hours else f"{minutes} min {seconds:02d} s"


def estimate_runs(
    plan: Plan, dataset: BeliefDataset, args: argparse.Namespace
) -> tuple[
    dict[str, float], dict[tuple[str, str], list[int | float]], float, dict[tuple[str, str | None], tuple[float, int]]
]:
    """Estimated seconds of every run still to do (folder name -> s), the per-(method, variant)
    rows [done, to do, seconds], the makespan on ``args.workers`` and the per-method corrections; stored under
    ``RESULTS/estimates/`` for the session record, the report and the progress bar.

    A run is estimated by the measured seconds of its own configuration's finished runs (other
    seeds or arms) where there are any; else by the smoke extrapolation, times its method's
    correction (:func:`measured_corrections`: its variant's, else its method's)."""
    to_do = plan.to_do
    measured = _measured_seconds(plan.runs_root)
    timings = calibrate(plan, dataset) if to_do else {}
    candidates: dict[tuple[str, bool], int] = {}
    in_grid = {spec.key for spec in plan.grid.runs}

    def extrapolated(spec: RunSpec) -> float:
        first_frames = spec.eval_config.get("starts") == "first_frame"
        where = (spec.key.arm, first_frames)
        if where not in candidates:  # counting starting views is slow: once per arm and start rule
            rows = dataset.rows(spec.key.arm, "test")
            candidates[where] = dataset.frames["track"].iloc[rows].nunique() if first_frames else len(rows)
        # A run whose policy another run trains, in this grid or stored, only evaluates (RunSpec.trained_as).
        twin = spec.trained_as
        trains = twin is None or not (twin in in_grid or is_complete(plan.runs_root, twin))
        return timings[spec.key.method].estimate(spec, candidates[where], trains)

    corrections = measured_corrections(plan, measured, extrapolated, set(timings))
    rows: dict[tuple[str, str], list[int | float]] = {}
    estimates: dict[str, float] = {}
    for spec in plan.grid.runs:
        row = rows.setdefault((spec.key.method, spec.key.variant), [0, 0, 0.0])
        if spec.key in plan.done:
            row[0] += 1
            continue
        seconds = measured.get((spec.key.method, spec.key.variant, spec.key.profile))
        if seconds is None:
            seconds = extrapolated(spec) * correction(corrections, spec)
        row[1] += 1
        row[2] += seconds
        estimates[spec.key.folder_name] = seconds
    workers = args.workers or default_workers()
    wall_s = makespan(list(estimates.values()), workers)
    if estimates:
        path = estimate_path(Path(args.results), plan.dataset.name, plan.dataset.hash, plan.profile.name)
        write_estimate(path, workers, estimates, wall_s)
    return estimates, rows, wall_s, corrections


def measured_corrections(
    plan: Plan,
    measured: dict[tuple[str, str, str], float],
    extrapolated: Callable[[RunSpec], float],
    calibrated: set[str],
) -> dict[tuple[str, str | None], tuple[float, int]]:
    """Ratios of measured to extrapolated seconds over the finished configurations of this grid
    (at its profile), as (mean ratio, number of configurations): per (method, variant without its
    setting) -- ``ours@first-frame`` trains as ``ours`` does -- and per (method, None) over all of
    the method's finished configurations, for methods with runs to do.

    The smoke extrapolation drifts with the load during calibration and with what a smoke budget
    leaves out (measured on these 2 cores: PPO-DE's paper run extrapolated to 1,637 s idle and to
    2,601 s under load, against 1,795 and 1,918 s of training and evaluation CPU); a finished
    paper-budget run of the same method at the same budget fields measures the same loop. A run that
    only evaluated another run's policy (:attr:`RunSpec.trained_as`) is left out."""
    ratios: dict[tuple[str, str | None], list[float]] = {}
    seen: set[tuple[str, str, str]] = set()
    for spec in plan.grid.runs:
        config_key = (spec.key.method, spec.key.variant, spec.key.profile)
        if spec.key not in plan.done or spec.key.method not in calibrated or config_key in seen:
            continue
        if spec.trained_as is not None:  # may have only evaluated: says nothing of training's speed
            continue
        seen.add(config_key)
        seconds, guess = measured.get(config_key), extrapolated(spec)
        if seconds is not None and guess > 0:
            base = settings.split_variant(spec.key.variant)[0]
            for key in ((spec.key.method, base), (spec.key.method, None)):
                ratios.setdefault(key, []).append(seconds / guess)
    return {key: (sum(values) / len(values), len(values)) for key, values in ratios.items()}


def correction(corrections: dict[tuple[str, str | None], tuple[float, int]], spec: RunSpec) -> float:
    """The ratio that corrects ``spec``'s extrapolation: its own variant's, else its method's, else 1."""
    base = settings.split_variant(spec.key.variant)[0]
    found = corrections.get((spec.key.method, base)) or corrections.get((spec.key.method, None))
    return found[0] if found else 1.0


def dry_run(plan: Plan, dataset: BeliefDataset, args: argparse.Namespace) -> None:
    """Print the grid per (method, variant): runs done and to do, and the estimated wall time."""
    to_do = plan.to_do
    for line in plan.corrupt:
        print(f"corrupt (will be redone): {line}")
    for reason in plan.grid.unavailable.values():
        print(f"unavailable: {reason}")
    estimates, rows, wall_s, corrections = estimate_runs(plan, dataset, args)
    width = max([len("method / variant"), *(len(f"{m} / {v}") for m, v in rows)])
    print(f"{'method / variant':<{width}}  done  to do  est. run-s")
    for (method, variant), (done, pending, seconds) in rows.items():
        print(f"{method + ' / ' + variant:<{width}}  {done:4d}  {pending:5d}  {seconds:10.1f}")
    workers = args.workers or default_workers()
    plural = "s" if workers != 1 else ""
    print(
        f"{len(plan.grid.runs)} runs ({plan.profile.name} profile, {plan.dataset.name}-{plan.dataset.hash[:8]}, "
        f"studies: {', '.join(plan.grid.studies) or 'none'}): {len(plan.done)} done, {len(to_do)} to do"
    )
    print(
        f"estimated wall time: {_duration(wall_s)} on {workers} worker{plural} "
        f"(smoke runs timed on this machine with each budget field doubled in turn, extrapolated to each run's "
        f"budget and starting views, times the method's ratio of measured to extrapolated seconds over its "
        f"finished configurations; a configuration's own finished runs by their CPU time, else wall time)"
    )
    if corrections:
        ratios = ", ".join(
            f"{method} x{ratio:.2f} ({count} configuration{'s' if count != 1 else ''})"
            for (method, variant), (ratio, count) in sorted(corrections.items(), key=str)
            if variant is None
        )
        print(f"extrapolations corrected by finished runs: {ratios}")
    if args.nodes > 1:
        print(
            f"estimated wall time on a cluster of {args.nodes} such machines (--executor ray): "
            f"{_duration(cluster_wall_s(estimates, workers, args.nodes))} on {args.nodes} nodes x {workers} "
            f"worker{plural}"
        )


def cluster_wall_s(estimates: dict[str, float], workers: int, nodes: int) -> float:
    """The wall time of ``estimates`` (seconds per run) on ``nodes`` machines of ``workers`` workers:
    the same longest-first simulation as on one machine, over ``nodes x workers`` slots (a Ray
    cluster hands each freed CPU the next run in submission order, longest first; the nodes are
    taken to be as fast as this machine)."""
    return makespan(list(estimates.values()), workers * nodes)


def _measured_seconds(runs_root: Path) -> dict[tuple[str, str, str], float]:
    runs = load_runs(runs_root)
    if runs.empty:
        return {}
    per_run = runs.drop_duplicates(subset=["method", "variant", "profile", "arm", "seed"]).copy()
    # A run's CPU time where it was recorded: its wall time on a shared machine measures the load.
    cpu = per_run["train_cpu_s"] + per_run["eval_cpu_s"]
    per_run["seconds"] = cpu.where(cpu.notna(), per_run["wall_time_s"])
    means = per_run.groupby(["method", "variant", "profile"])["seconds"].mean()
    return {key: float(value) for key, value in means.items()}


# Report ----------------------------------------------------------------------------------------------
def build_outputs(args: argparse.Namespace, runs_root: Path, profile: str) -> None:
    """Tidy tables of all runs, then the report of this profile's runs (if benchmarks.report is
    installed)."""
    for path in export_tables(runs_root):
        print(f"wrote {path}", file=sys.stderr)
    if args.no_report:
        return
    try:
        from benchmarks.report import build_report
    except ImportError as error:
        print(f"report skipped: benchmarks.report is not available ({error})", file=sys.stderr)
        return
    germs_dir = Path(args.germs_dir) if args.germs_dir else None
    out = report_dir(args)
    build_report(runs_root, out, profile=profile, germs_dir=germs_dir)
    print(f"report in {out}", file=sys.stderr)


def gymnasium_plan(args: argparse.Namespace, full: bool) -> gymnasium_studies.GymPlan | None:
    """The Gymnasium studies (thesis-reacher, validation) a full replicate (no --only, no --method)
    runs after the grid at its profile; None when left out (--no-gymnasium, or a partial grid)."""
    if not full or args.no_gymnasium:
        return None
    return gymnasium_studies.plan(args.profile, Path(args.results))


def run_cli(args: argparse.Namespace, studies: Sequence[Study], strict: bool, full: bool = False) -> int:
    logging.basicConfig(format="warning: %(message)s", level=logging.WARNING)
    set_threads(1)
    if args.dry_run:
        grid_plan, dataset = plan(args, studies, strict)
    else:
        validate_options(args)
        check_outputs(args)
        for line in preamble(args, studies, strict, full):
            print(line, flush=True)
        grid_plan, dataset = plan(args, studies, strict)
    gym_plan = gymnasium_plan(args, full)
    if args.dry_run:
        dry_run(grid_plan, dataset, args)
        for line in gym_plan.lines() if gym_plan else []:
            print(f"after the grid, {line}")
        return 0
    path = estimate_path(Path(args.results), grid_plan.dataset.name, grid_plan.dataset.hash, grid_plan.profile.name)
    estimates = estimated_runs(path)
    wall_s = None
    to_do_names = [spec.key.folder_name for spec in grid_plan.to_do]
    if grid_plan.profile.name in ESTIMATE_UP_FRONT and not all(name in estimates for name in to_do_names):
        print("estimating the grid's cost first (a short calibration)...", file=sys.stderr)
        estimates, _rows, wall_s, _corrections = estimate_runs(grid_plan, dataset, args)
    elif to_do_names and all(name in estimates for name in to_do_names):
        wall_s = makespan([estimates[name] for name in to_do_names], args.workers or default_workers())
    if grid_plan.to_do:
        print(announce(grid_plan, wall_s, args.workers or default_workers()), file=sys.stderr)
    for line in gym_plan.lines() if gym_plan and gym_plan.to_do else []:
        print(f"after the grid, {line}", file=sys.stderr)
    failures = run_plan(grid_plan, dataset, args, estimates)
    gym_status = gymnasium_studies.run(gym_plan, Path(args.results), report_dir(args)) if gym_plan else 0
    build_outputs(args, grid_plan.runs_root, grid_plan.profile.name)
    if failures:
        print(
            f"{len(failures)} runs failed (tracebacks in {Path(args.results) / 'failures'}); "
            f"running the same command again retries them",
            file=sys.stderr,
        )
        return 1
    return gym_status


def make_parser() -> OneLineParser:
    parser = OneLineParser(
        prog="python -m benchmarks.replicate", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--only",
        nargs="+",
        metavar="STUDY",
        help=f"run only these studies ({', '.join(STUDIES)}); default: all available",
    )
    add_grid_arguments(parser)
    parser.add_argument(
        "--no-gymnasium",
        action="store_true",
        help="leave out the Gymnasium studies (thesis-reacher, validation) a full replicate runs after the grid",
    )
    return parser


@cli_entry
def main(argv: list[str] | None = None) -> int:
    args = make_parser().parse_args(argv)
    if args.only:
        return run_cli(args, [get_study(name) for name in args.only], strict=True)
    if args.method:
        return run_cli(args, [], strict=True)
    return run_cli(args, list(STUDIES.values()), strict=False, full=True)


if __name__ == "__main__":
    sys.exit(main())
