"""The suite's TD3, DDPG and PPO against Stable-Baselines3's on standard Gymnasium tasks.

    python -m benchmarks.validation --profile quick            # Pendulum-v1, 10 seeds, both sides
    python -m benchmarks.validation --profile smoke --cases pendulum-td3
    python -m benchmarks.validation --profile paper --cases thesis-dqn,thesis-ddpg,thesis-ppo --dry-run

A gap between our implementation and SB3's at the same budget, networks, hyper-parameters and
seeds is a bug in code the viewpoint-planning results rest on (the replay buffer, the TD3/DDPG
update, the PPO loss), so each case trains both on the same task through the same
evaluation: ours through :class:`aorbench.gymnasium.gym_bridge.GymVecEnv`, SB3 on the same Gymnasium env.
A case's hyper-parameters are one dict each side reads (SB3 scales action noise by the action
bound, ours takes it in action units: the case converts). What differs and cannot be matched is
in :data:`~benchmarks.definitions.gymnasium.validation_definition.DIFFERENCES`.

Both sides warm up the same way: SB3's off-policy algorithms act uniformly at random for
``learning_starts`` steps, ours act with the untrained actor plus noise (TD3-VTM's Algorithm 1),
so SB3's side here is subclassed to act as ours does
(:func:`~benchmarks.running.gymnasium.validation_runner.same_warm_up`). The ``thesis-*``
cases are the thesis's own settings on its Reacher (Gymnasium's ``Reacher-v5``, 128 steps, both
reward weights 1: :func:`aorbench.gymnasium.reacher.make_reacher`): DQN 64-32-16 at lr 1e-4 on N = 5 values
per joint over [-1, 1], DDPG 400-300 with tau 1e-3 and its two learning rates, PPO with Table 5.8's
hyper-parameters.

Final return: the mean undiscounted return of the trained policy (deterministic: the actor, the
Gaussian mean, the greedy Q action) over ``eval_episodes`` (default 50) episodes of a separately
seeded env, per seed; 10 seeds by default. Verdict
(:func:`~benchmarks.reporting.gymnasium.validation_summary.verdicts`): equivalence by TOST of ours
- SB3 over seeds (the 90% Welch t-interval of the difference inside +-margin: ``equivalent``; wholly
outside: ``different``; else ``inconclusive``), the margin a tenth of the size of the uniformly
random policy's return on the task
(:data:`~benchmarks.definitions.gymnasium.validation_definition.RELATIVE_MARGIN`, measured once per
case, 50 episodes). Equivalence rather than non-inferiority because a validation asks whether two implementations of
one algorithm behave alike: ours doing much better than SB3 would point at a difference too (a
bug in the evaluation, a different network); the non-inferiority reading (ours >= SB3 - margin,
one-sided at 5%) is shown beside it. rl-baselines3-zoo's published score of the same algorithm and
task is a third column where it exists
(:data:`~benchmarks.definitions.gymnasium.validation_definition.ZOO`: its own tuned hyper-parameters
and budget, one run, so a yardstick, not a verdict). Each run also keeps its training episode returns (the
learning curve) and its wall time.

Results: ``--results R`` stores the runs in ``R/validation``; ``--out`` (that folder itself) is
deprecated. ``--workers`` trains that many runs at once, each in its own single-threaded process
(default: smoke 1, else one per core; a run's numbers do not depend on it). ``--dry-run`` lists the
runs to do and their estimated core-hours.

The cases are defined in :mod:`benchmarks.definitions.gymnasium.validation_definition`, trained by
:mod:`benchmarks.running.gymnasium.validation_runner` and judged by
:mod:`benchmarks.reporting.gymnasium.validation_summary`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from aorbench.errors import AorError, cli_entry
from benchmarks.definitions.gymnasium.validation_definition import (
    CASES,
    DEFAULT_CASES,
    DEFAULT_EVAL_EPISODES,
    DEFAULT_SEEDS,
    PROFILES,
)
from benchmarks.jobs.gymnasium import run_validation
from benchmarks.running.gymnasium.validation_runner import ValidationOptions, dry_run


def parse_args(argv: list[str] | None) -> ValidationOptions:
    """The command line as :class:`ValidationOptions` (checked: a bad value is one error line)."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.validation", description=__doc__.split("\n\n")[0])
    parser.add_argument("--profile", choices=PROFILES, default="quick")
    parser.add_argument("--cases", default=",".join(DEFAULT_CASES), help=f"comma-separated: {', '.join(CASES)}")
    parser.add_argument("--seeds", type=int, default=DEFAULT_SEEDS, help="seeds 0..n-1")
    parser.add_argument("--sides", default="ours,sb3")
    parser.add_argument("--eval-episodes", type=int, default=DEFAULT_EVAL_EPISODES)
    parser.add_argument(
        "--results", type=Path, default=Path("results"), help="results folder: runs in RESULTS/validation"
    )
    parser.add_argument("--out", type=Path, help="deprecated: the validation folder itself (RESULTS/validation)")
    parser.add_argument("--workers", type=int, help="runs trained at once (default: smoke 1, else one per core)")
    parser.add_argument("--dry-run", action="store_true", help="list the runs to do and their estimated cost")
    args = parser.parse_args(argv)
    if args.seeds < 1:
        parser.error("--seeds must be >= 1")
    if args.eval_episodes < 1:
        parser.error("--eval-episodes must be >= 1")
    if args.workers is not None and args.workers < 1:
        raise AorError(f"--workers must be >= 1, got {args.workers}")
    sides = args.sides.split(",")
    if not set(sides) <= {"ours", "sb3"}:
        parser.error("--sides takes ours and/or sb3")
    cases = args.cases.split(",")
    unknown = [name for name in cases if name not in CASES]
    if unknown:
        raise AorError(f"unknown validation case {unknown[0]!r} (choose from {', '.join(CASES)})")
    out = args.results / "validation"
    if args.out is not None:
        print("note: --out is deprecated, use --results (its validation/ subfolder is the old --out)", file=sys.stderr)
        out = args.out
    return ValidationOptions(
        profile=args.profile,
        cases=tuple(cases),
        seeds=tuple(range(args.seeds)),
        sides=tuple(sides),
        eval_episodes=args.eval_episodes,
        out=out,
        workers=args.workers,
        dry_run=args.dry_run,
    )


@cli_entry
def main(argv: list[str] | None = None) -> int:
    options = parse_args(argv)
    if options.dry_run:
        return dry_run(
            list(options.cases), options.profile, list(options.seeds), list(options.sides), options.out, options.workers
        )
    return run_validation(options)


if __name__ == "__main__":
    sys.exit(main())
