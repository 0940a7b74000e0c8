"""The Gymnasium studies as their commands (and a full replicate) run them: train, then report.
The glue above the two wings, which never import each other: :func:`run_thesis_study` trains the
thesis's cells (:mod:`benchmarks.running.gymnasium.thesis_runner`) and builds their report
(:mod:`benchmarks.reporting.gymnasium.thesis_report`); :func:`run_validation` trains the
validation's cases (:mod:`benchmarks.running.gymnasium.validation_runner`) and writes their
summary (:mod:`benchmarks.reporting.gymnasium.validation_summary`)."""

from __future__ import annotations

from pathlib import Path

from benchmarks.definitions.gymnasium.thesis_definition import DEFAULT_VARIANT
from benchmarks.reporting.gymnasium import thesis_report
from benchmarks.reporting.gymnasium.validation_summary import write_summary
from benchmarks.running.gymnasium.thesis_runner import train_study
from benchmarks.running.gymnasium.validation_runner import ValidationOptions, default_workers, run_cases, scales


def run_thesis_study(
    profile_name: str,
    out: Path,
    report_dir: Path,
    only: str | None = None,
    workers: int | None = None,
    variant: str = DEFAULT_VARIANT,
) -> int:
    """Train the profile's cells (:func:`~benchmarks.running.gymnasium.thesis_runner.train_study`),
    then build the report from every run stored for the profile and variant (the thesis folder
    ``out``) into ``report_dir/<runs folder's name>``; 1 if a run failed."""
    runs, failures = train_study(profile_name, out, only, workers, variant)
    thesis_report.build(runs, report_dir / runs.name)
    print(f"report: {report_dir / runs.name / 'report.md'}")
    return 1 if failures else 0


def run_validation(options: ValidationOptions) -> int:
    """Train what is left of the options' cases, then summarise every run stored for the profile
    (``summary-PROFILE.json`` and ``.md`` beside the runs) and print the table."""
    out, profile = options.out, options.profile
    workers = default_workers(profile, options.workers)
    rows = run_cases(
        list(options.cases), profile, list(options.seeds), list(options.sides), out, options.eval_episodes, workers
    )
    table = write_summary(out, profile, rows, scales(out, list(dict.fromkeys(r["case"] for r in rows))))
    print(table)
    return 0
