"""The thesis study: DQN, DDPG and PPO on the thesis's Reacher, by observation and action variant.

    python -m benchmarks.ablation thesis-reacher --profile quick
    python -m benchmarks.thesis --profile smoke            # the same entry point
    python -m benchmarks.thesis --profile paper --cells 'dqn-feature-*,ddpg-*-continuous' --dry-run

Every cell of Tables 6.1-6.4 (algorithm x observation x N) is trained with the suite's own
methods through :class:`aorbench.gymnasium.gym_bridge.GymVecEnv` on
:func:`aorbench.gymnasium.reacher.make_reacher`, with the thesis's networks and hyper-parameters (its
Tables 5.1-5.8; gaps filled as :data:`~benchmarks.definitions.gymnasium.thesis_definition.INTERPRETATIONS`
says): DQN is :mod:`methods.dql`, DDPG is :mod:`methods.td3_vtm`'s ``ddpg`` variant, PPO is
:mod:`methods.gymnasium.ppo`. A run stores every training episode's return (the learning curve) with
what the policy did in each (:class:`aorbench.gymnasium.reacher.EpisodeQuality`), the greedy return
of ``Profile.eval_episodes`` episodes on held-out targets with the same measures, its wall time
and, for ``detection``, the detector's counts over every training step; a finished run is never
redone. Each run stores its protocol
(:func:`~benchmarks.running.gymnasium.thesis_runner.protocol`: the variant's action values,
the evaluation); a runs folder holding runs of another protocol is refused, so a changed protocol
never mixes with stored runs.

Results: ``--results R`` stores the runs in ``R/thesis/<profile>`` (``R/thesis/<profile>-<variant>``
for a named variant, e.g. ``--variant range-3``, the thesis code's -3..3 action values) and writes
the report to ``--report-dir``; ``--out`` (the thesis folder itself, ``R/thesis``) is deprecated.
``--dry-run`` lists the runs to do with their estimated core-seconds (from stored runs' measured
seconds per step) and trains nothing. The report (:mod:`benchmarks.reporting.gymnasium.thesis_report`)
builds the tables beside the thesis's numbers, the figures and the claims; the runner is
:mod:`benchmarks.running.gymnasium.thesis_runner`.

Profiles: ``smoke`` (CI: one seed, a few hundred steps, one cell per table plus one detection run
and two pixel runs, DQN's and PPO's, on 40x40 frames), ``quick`` (every cell, 2 seeds, 5,120 steps
= 40 episodes, 64x64 frames; the pixel cells fewer steps, ``Profile.pixel_steps``: DQN 1,280, DDPG
640, PPO 1,280, so that the study fits 30 minutes on 2 cores: about 41 CPU-minutes, estimated from
CPU time per step measured under load on 2026-12-17, 20 minutes with its two workers), ``paper``
(the thesis's 5 seeds 1, 2, 4, 8, 10, 1e5 steps as its code's scripts and published curves support,
PPO continuous 5e5, 256x256 frames, a pixel replay of 20,000 transitions). DQN and DDPG update
from the same warm-up in every cell of a table
(:func:`~benchmarks.definitions.gymnasium.thesis_definition.warmup`). Runs
train in parallel processes (``--workers``, default one per core; smoke: 1), each single-threaded.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from aorbench.errors import AorError, cli_entry
from benchmarks.definitions.gymnasium.thesis_definition import DEFAULT_VARIANT, PROFILES, VARIANTS
from benchmarks.jobs.gymnasium import run_thesis_study
from benchmarks.running.gymnasium.thesis_runner import ThesisOptions, dry_run


def parse_args(argv: list[str] | None) -> ThesisOptions:
    """The command line as :class:`ThesisOptions` (checked: a bad value is one error line)."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.thesis", description=__doc__.split("\n\n")[0])
    parser.add_argument("--profile", default="quick", help=f"one of {', '.join(PROFILES)}")
    parser.add_argument(
        "--results", type=Path, default=Path("results"), help="results folder: runs in RESULTS/thesis/<profile>"
    )
    parser.add_argument("--out", type=Path, help="deprecated: the thesis folder itself (RESULTS/thesis); use --results")
    parser.add_argument("--report-dir", type=Path, default=Path("paper_tables/thesis"))
    parser.add_argument("--cells", help="only these cells: comma-separated patterns, e.g. 'ppo-*,dqn-feature-*'")
    parser.add_argument("--workers", type=int, help="runs trained at once (default: smoke 1, else one per core)")
    parser.add_argument(
        "--variant",
        default=DEFAULT_VARIANT,
        help=f"protocol variant: {', '.join(VARIANTS)} (default {DEFAULT_VARIANT})",
    )
    parser.add_argument(
        "--dry-run", action="store_true", help="list the runs to do and their estimated cost; train nothing"
    )
    args = parser.parse_args(argv)
    if args.workers is not None and args.workers < 1:
        raise AorError(f"--workers must be >= 1, got {args.workers}")
    if args.profile not in PROFILES:
        raise AorError(f"unknown profile {args.profile!r} (choose from {', '.join(PROFILES)})")
    if args.variant not in VARIANTS:
        raise AorError(f"unknown variant {args.variant!r} (choose from {', '.join(VARIANTS)})")
    out = args.results / "thesis"
    if args.out is not None:
        print("note: --out is deprecated, use --results (its thesis/ subfolder is the old --out)", file=sys.stderr)
        out = args.out
    return ThesisOptions(
        profile=args.profile,
        out=out,
        report_dir=args.report_dir,
        cells=args.cells,
        workers=args.workers,
        variant=args.variant,
        dry_run=args.dry_run,
    )


@cli_entry
def main(argv: list[str] | None = None) -> int:
    options = parse_args(argv)
    if options.dry_run:
        return dry_run(options.profile, options.out, options.cells, options.variant, options.workers)
    return run_thesis_study(
        options.profile, options.out, options.report_dir, options.cells, options.workers, options.variant
    )


if __name__ == "__main__":
    sys.exit(main())
