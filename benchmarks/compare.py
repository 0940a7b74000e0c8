"""Compare two results folders of one data set: does a change move any accuracy or any verdict?

    python -m benchmarks.compare RESULTS_A RESULTS_B [--profile P] [--out FILE.md]

A is the reference (e.g. fp32), B the change (e.g. ``--precision bf16``, ``--set eval.boundary=wrap``,
another commit). For every configuration and arm stored in both: the mean accuracy over k = 1..T
(per seed, then over seeds) of A and of B, the change B - A with its 95% Welch t-interval (both
folders' seeds: each sample's variance counts), and whether the change is detectable: Welch's
two-sided test of B - A = 0 per configuration, the p-values Holm-adjusted across the configurations
compared, so that with no real change anywhere the probability that any configuration reads
"changed" is at most 5% (``tests/test_calibration.py`` simulates it). A configuration with one seed
in either folder has no test (its numbers are descriptive). For every claim: both verdicts. Nothing
is trained; both folders are read as the report reads them. The exit status is 0 whatever the
differences (they are the result, not an error).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from aorbench.errors import cli_entry
from benchmarks.reporting.comparison import CompareOptions, compare, to_markdown
from benchmarks.reporting.figures import report_curve_metrics
from benchmarks.store.results import read_results


def parse_args(argv: Sequence[str] | None) -> CompareOptions:
    """The command line as :class:`~benchmarks.reporting.comparison.CompareOptions`."""
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.compare", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("reference", type=Path, metavar="RESULTS_A", help="the reference results folder")
    parser.add_argument("change", type=Path, metavar="RESULTS_B", help="the results folder to compare with it")
    parser.add_argument("--profile", help="the profile to compare (default: the largest stored in A)")
    parser.add_argument("--out", type=Path, help="also write the comparison to this Markdown file")
    args = parser.parse_args(argv)
    return CompareOptions(reference=args.reference, change=args.change, profile=args.profile, out=args.out)


@cli_entry
def main(argv: Sequence[str] | None = None) -> int:
    options = parse_args(argv)
    reference = read_results(options.reference, options.profile, report_curve_metrics())
    change = read_results(options.change, reference.profile, report_curve_metrics())
    text = to_markdown(compare(reference, change))
    if options.out is not None:
        options.out.parent.mkdir(parents=True, exist_ok=True)
        options.out.write_text(text)
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
