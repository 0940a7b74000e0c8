"""The viewpoint-planning grid as a command runs it, end to end: the flags ``replicate`` and
``ablation`` share (:func:`add_grid_arguments`, parsed into :class:`GridOptions` by
:func:`grid_options`), then :func:`run_cli`: plan, print what is about to happen, run the grid
(:mod:`benchmarks.running.session`), the Gymnasium studies of a full replicate
(:mod:`benchmarks.jobs.gymnasium`), the tidy tables and the report
(:mod:`benchmarks.reporting.builder`)."""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

from aorbench.nn import set_threads
from benchmarks.definitions.profiles import PROFILES
from benchmarks.definitions.studies import Study
from benchmarks.jobs.gymnasium import run_thesis_study, run_validation
from benchmarks.running.estimation import dry_run
from benchmarks.running.gymnasium import studies_runner
from benchmarks.running.planning import (
    GridOptions,
    check_outputs,
    plan,
    preamble,
    report_dir,
    validate_options,
)
from benchmarks.running.session import run_grid, write_tables
from benchmarks.store.results import DEFAULT_RESULTS
from data.registry import DATASETS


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


def grid_options(args: argparse.Namespace) -> GridOptions:
    """The parsed flags of :func:`add_grid_arguments` (and ``--no-gymnasium``) as :class:`GridOptions`."""
    return GridOptions(
        profile=args.profile,
        dataset=args.dataset,
        germs_dir=args.germs_dir,
        seeds=args.seeds,
        arms=args.arms,
        method=tuple(args.method),
        overrides=tuple(args.overrides),
        precision=args.precision,
        executor=args.executor,
        workers=args.workers,
        address=args.address,
        nodes=args.nodes,
        results=Path(args.results),
        report_dir=None if args.report_dir is None else Path(args.report_dir),
        no_report=args.no_report,
        dry_run=args.dry_run,
        no_gymnasium=getattr(args, "no_gymnasium", False),
    )


def build_outputs(options: GridOptions, runs_root: Path, profile: str) -> None:
    """Tidy tables of all runs, then the report of this profile's runs (if benchmarks.reporting is
    installed)."""
    write_tables(runs_root)
    if options.no_report:
        return
    try:
        from benchmarks.reporting.builder import build_report
    except ImportError as error:
        print(f"report skipped: benchmarks.reporting is not available ({error})", file=sys.stderr)
        return
    germs_dir = Path(options.germs_dir) if options.germs_dir else None
    out = report_dir(options)
    build_report(runs_root, out, profile=profile, germs_dir=germs_dir)
    print(f"report in {out}", file=sys.stderr)


def gymnasium_plan(options: GridOptions, full: bool) -> studies_runner.GymPlan | None:
    """The Gymnasium studies (thesis-reacher, validation) a full replicate (no --only, no --method)
    runs after the grid at its profile; None when left out (--no-gymnasium, or a partial grid)."""
    if not full or options.no_gymnasium:
        return None
    return studies_runner.plan(options.profile, Path(options.results))


def run_cli(options: GridOptions, studies: Sequence[Study], strict: bool, full: bool = False) -> int:
    logging.basicConfig(format="warning: %(message)s", level=logging.WARNING)
    set_threads(1)
    if options.dry_run:
        grid_plan, dataset = plan(options, studies, strict)
    else:
        validate_options(options)
        check_outputs(options)
        for line in preamble(options, studies, strict, full):
            print(line, flush=True)
        grid_plan, dataset = plan(options, studies, strict)
    gym_plan = gymnasium_plan(options, full)
    if options.dry_run:
        dry_run(grid_plan, dataset, options)
        for line in gym_plan.lines() if gym_plan else []:
            print(f"after the grid, {line}")
        return 0
    after = [f"after the grid, {line}" for line in (gym_plan.lines() if gym_plan and gym_plan.to_do else [])]
    failures = run_grid(grid_plan, dataset, options, after)
    gym_status = (
        studies_runner.run(gym_plan, Path(options.results), report_dir(options), run_thesis_study, run_validation)
        if gym_plan
        else 0
    )
    build_outputs(options, grid_plan.runs_root, grid_plan.profile.name)
    if failures:
        print(
            f"{len(failures)} runs failed (tracebacks in {Path(options.results) / 'failures'}); "
            f"running the same command again retries them",
            file=sys.stderr,
        )
        return 1
    return gym_status
