"""Running a planned grid: one session holds the results folder's lock (:func:`exclusive`), hands
the runs still to do to an executor longest first (reusing a finished policy where a run only
evaluates it, :func:`trained_policy`), writes each result through the results seam as it arrives,
records the session's cost against its floor (:func:`scheduling_line`) and the failures, and exports
the tidy tables of every run (:func:`write_tables`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from tqdm.auto import tqdm

from aorbench.dataset import BeliefDataset
from aorbench.errors import AorError
from benchmarks.running.estimation import duration, estimate_runs, makespan
from benchmarks.running.executors import (
    RunFailure,
    default_workers,
    git_commit,
    make_executor,
)
from benchmarks.running.grid import (
    RunSpec,
    TrainedPolicy,
)
from benchmarks.running.planning import ESTIMATE_UP_FRONT, GridOptions, Plan
from benchmarks.store.results import (
    SCHEDULING_GOAL,
    append_session,
    estimate_path,
    estimated_runs,
    export_tables,
    load_run_training,
    remove_stale_partials,
    scheduling_floor,
    scheduling_ratio,
    write_run,
)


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
    cost = f"estimated {duration(wall_s)} on {workers} worker{'s' if workers != 1 else ''}; " if wall_s else ""
    return (
        f"{cost}interrupt at any time (Ctrl-C, a crash, kill -9): the same command resumes where it stopped, "
        f"finished runs are never redone (results in {plan.runs_root})"
    )


def run_plan(
    plan: Plan, dataset: BeliefDataset, options: GridOptions, estimates: dict[str, float] | None = None
) -> list[RunFailure]:
    """Run every run still to do; the driver writes each result as it arrives. ``estimates``
    (folder name -> estimated seconds) weight the progress bar, so its ETA is one of time."""
    executor = make_executor(options.executor, options.workers, options.address)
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
                _write_failure(Path(options.results), outcome)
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
            plan, options, started_utc, time.monotonic() - started, run_seconds, len(failures), executor.slots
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
    line = f"wall time {duration(session['wall_s'])} for {duration(session['compute_s'])} of runs"
    if ratio is None:
        return line
    workers = f"{session['workers']} worker{'s' if session['workers'] != 1 else ''}"
    return (
        f"{line} on {workers}: {ratio:.2f} x the floor max(compute / workers, longest run) "
        f"= {duration(scheduling_floor(session))} (goal <= {SCHEDULING_GOAL})"
    )


def _record_session(
    plan: Plan,
    options: GridOptions,
    started_utc: str,
    wall_s: float,
    run_seconds: dict[str, float],
    failed: int,
    workers: int | None,
) -> dict[str, Any]:
    """Append the session's cost, with the last dry run's estimate of exactly these runs if it made one.
    ``workers``: the runs the executor could run at once (a Ray cluster's CPUs)."""
    results = Path(options.results)
    estimates = estimated_runs(estimate_path(results, plan.dataset.name, plan.dataset.hash, plan.profile.name))
    estimated = None
    if run_seconds and workers and all(name in estimates for name in run_seconds):
        estimated = makespan([estimates[name] for name in run_seconds], workers)
    session = {
        "started_utc": started_utc,
        "dataset": plan.dataset.name,
        "dataset_hash": plan.dataset.hash,
        "profile": plan.profile.name,
        "executor": options.executor,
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


def write_tables(runs_root: Path) -> None:
    """The tidy tables of every run under ``runs_root`` (``all_runs`` and ``all_curves``, beside it)."""
    for path in export_tables(runs_root):
        print(f"wrote {path}", file=sys.stderr)


def run_grid(plan: Plan, dataset: BeliefDataset, options: GridOptions, after: Sequence[str] = ()) -> list[RunFailure]:
    """Run a planned grid: its cost first (the stored estimate of these runs; for a profile of
    :data:`~benchmarks.running.planning.ESTIMATE_UP_FRONT` a short calibration when none covers
    them), then how to resume and the lines ``after`` (what follows the grid), then every run still
    to do (:func:`run_plan`). Returns the failures."""
    path = estimate_path(Path(options.results), plan.dataset.name, plan.dataset.hash, plan.profile.name)
    estimates = estimated_runs(path)
    wall_s = None
    to_do_names = [spec.key.folder_name for spec in plan.to_do]
    if plan.profile.name in ESTIMATE_UP_FRONT and not all(name in estimates for name in to_do_names):
        print("estimating the grid's cost first (a short calibration)...", file=sys.stderr)
        estimates, _rows, wall_s, _corrections = estimate_runs(plan, dataset, options)
    elif to_do_names and all(name in estimates for name in to_do_names):
        wall_s = makespan([estimates[name] for name in to_do_names], options.workers or default_workers())
    if plan.to_do:
        print(announce(plan, wall_s, options.workers or default_workers()), file=sys.stderr)
    for line in after:
        print(line, file=sys.stderr)
    return run_plan(plan, dataset, options, estimates)
