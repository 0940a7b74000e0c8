"""What a grid will cost: each method timed on the smoke profile here (:func:`calibrate`),
extrapolated to every run to do and corrected by the finished runs (:func:`estimate_runs`), the wall
time of running them longest first on a number of workers (:func:`makespan`, :func:`cluster_wall_s`),
and the dry run that prints it (:func:`dry_run`). Estimates are stored under ``RESULTS/estimates/``
through the results seam.
"""

from __future__ import annotations

import heapq
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm.auto import tqdm

from aorbench.dataset import BeliefDataset
from benchmarks.definitions import catalog, settings
from benchmarks.definitions.profiles import get_profile
from benchmarks.running.executors import (
    default_workers,
    execute_run,
    git_commit,
)
from benchmarks.running.grid import (
    RunSpec,
    budget_fields,
    resolve_run,
)
from benchmarks.running.planning import GridOptions, Plan
from benchmarks.store.results import (
    estimate_path,
    is_complete,
    load_runs,
    write_estimate,
)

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


def duration(seconds: float) -> str:
    seconds = round(seconds)
    hours, rest = divmod(seconds, 3600)
    minutes, seconds = divmod(rest, 60)
    return f"{hours} h {minutes:02d} min" if hours else f"{minutes} min {seconds:02d} s"


def total_line(core_seconds: float, untimed: int, workers: int) -> str:
    """A dry run's total (the Gymnasium studies'): the estimated core-hours and wall hours on ``workers``, and how many
    runs it could not time (all of them: the total is not known, rather than 0)."""
    if untimed and not core_seconds:
        return f"total: not known ({untimed} run(s) never timed here)"
    extra = f" + {untimed} run(s) never timed here" if untimed else ""
    hours = core_seconds / 3600
    return f"total: est. {hours:.2f} core-hours{extra}; about {hours / workers:.2f} h on {workers} worker(s)"


def estimate_runs(
    plan: Plan, dataset: BeliefDataset, options: GridOptions
) -> tuple[
    dict[str, float], dict[tuple[str, str], list[int | float]], float, dict[tuple[str, str | None], tuple[float, int]]
]:
    """Estimated seconds of every run still to do (folder name -> s), the per-(method, variant)
    rows [done, to do, seconds], the makespan on ``options.workers`` and the per-method corrections; stored under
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
    workers = options.workers or default_workers()
    wall_s = makespan(list(estimates.values()), workers)
    if estimates:
        path = estimate_path(Path(options.results), plan.dataset.name, plan.dataset.hash, plan.profile.name)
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


def dry_run(plan: Plan, dataset: BeliefDataset, options: GridOptions) -> None:
    """Print the grid per (method, variant): runs done and to do, and the estimated wall time."""
    to_do = plan.to_do
    for line in plan.corrupt:
        print(f"corrupt (will be redone): {line}")
    for reason in plan.grid.unavailable.values():
        print(f"unavailable: {reason}")
    estimates, rows, wall_s, corrections = estimate_runs(plan, dataset, options)
    width = max([len("method / variant"), *(len(f"{m} / {v}") for m, v in rows)])
    print(f"{'method / variant':<{width}}  done  to do  est. run-s")
    for (method, variant), (done, pending, seconds) in rows.items():
        print(f"{method + ' / ' + variant:<{width}}  {done:4d}  {pending:5d}  {seconds:10.1f}")
    workers = options.workers or default_workers()
    plural = "s" if workers != 1 else ""
    print(
        f"{len(plan.grid.runs)} runs ({plan.profile.name} profile, {plan.dataset.name}-{plan.dataset.hash[:8]}, "
        f"studies: {', '.join(plan.grid.studies) or 'none'}): {len(plan.done)} done, {len(to_do)} to do"
    )
    print(
        f"estimated wall time: {duration(wall_s)} on {workers} worker{plural} "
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
    if options.nodes > 1:
        print(
            f"estimated wall time on a cluster of {options.nodes} such machines (--executor ray): "
            f"{duration(cluster_wall_s(estimates, workers, options.nodes))} on {options.nodes} nodes x {workers} "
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
