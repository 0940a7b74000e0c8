"""Rebuild every table, figure and the report from stored results alone, without training.

    python -m benchmarks.report [--results DIR] [--out DIR] [--profile NAME] [--germs-dir PATH]
    python -m benchmarks.report --docs     # rewrite the generated blocks of README.md and docs/*.md

reads the run folders of ``DIR/runs`` (default ``results/runs``; every folder verified against its
checksums), keeps one profile (default: the largest one stored), and writes into ``--out``
(default ``paper_tables/``):

- ``report.html``: one self-contained page (figures embedded), readable offline;
- ``report.md``: the same report in Markdown, with the figures beside it;
- ``figures/<study>.png|.svg|.csv``: every paper figure and the numbers it plots;
- ``tables/<name>.md|.csv|.tex``: every table (leaderboard, claims, data set, hyper-parameters,
  deviations, provenance, cost, performance).

Studies whose runs are missing are listed as not run, with the command that produces them.
Nothing is written when the input is bad (no results, results of several data sets, a corrupt run
folder, an unknown profile): a one-line error and exit status 2. The same results give the same
bytes: no dates or paths in the output, fixed figure metadata.

``--docs`` trains and reads nothing of a results folder: it rewrites the marked blocks of README.md
and docs/*.md (under the current folder) from the committed reference reports
(:mod:`benchmarks.reporting.docs_blocks`).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from pathlib import Path

from aorbench.errors import OneLineParser, check_output_folder, cli_entry
from benchmarks.definitions.profiles import PROFILES
from benchmarks.reporting import docs_blocks
from benchmarks.reporting.builder import DEFAULT_OUT, ReportOptions, build_report
from benchmarks.store import results


def parse_args(argv: Sequence[str] | None) -> ReportOptions:
    """The command line as :class:`~benchmarks.reporting.builder.ReportOptions`."""
    parser = OneLineParser(prog="python -m benchmarks.report", description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--results",
        type=Path,
        default=results.DEFAULT_RESULTS,
        help="results folder (runs in RESULTS/runs; default results)",
    )
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="report folder (default paper_tables)")
    parser.add_argument("--profile", help=f"the profile to report ({', '.join(PROFILES)}; default: the largest stored)")
    parser.add_argument("--germs-dir", type=Path, help="GERMS release folder, for the data set table of germs results")
    parser.add_argument(
        "--docs",
        action="store_true",
        help="instead: rewrite the generated blocks of README.md and docs/*.md from the committed references",
    )
    args = parser.parse_args(argv)
    return ReportOptions(
        results=Path(args.results), out=Path(args.out), profile=args.profile, germs_dir=args.germs_dir, docs=args.docs
    )


@cli_entry
def main(argv: Sequence[str] | None = None) -> int:
    options = parse_args(argv)
    if options.docs:
        for path in docs_blocks.write_docs(Path.cwd()):
            print(f"rewrote {path}", file=sys.stderr)
        return 0
    check_output_folder(options.out, "--out")  # before the work, not after it
    started = time.perf_counter()
    path = build_report(options.results, options.out, options.profile, options.germs_dir)
    print(f"report in {path} ({time.perf_counter() - started:.1f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
