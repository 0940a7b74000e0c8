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
run per core at once: the thesis study on Reacher (thesis-reacher, results in RESULTS/thesis, its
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
import sys

from aorbench.errors import OneLineParser, cli_entry
from benchmarks.definitions.studies import STUDIES, get_study
from benchmarks.jobs.grid import add_grid_arguments, grid_options, run_cli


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
    options = grid_options(args)
    if args.only:
        return run_cli(options, [get_study(name) for name in args.only], strict=True)
    if options.method:
        return run_cli(options, [], strict=True)
    return run_cli(options, list(STUDIES.values()), strict=False, full=True)


if __name__ == "__main__":
    sys.exit(main())
