"""The commands' doors: each turns its flags into a frozen options object, the flags' defaults are the
object's defaults, and what a flag says arrives in the field of its name."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from benchmarks import ablation, compare, replicate, report, thesis, validation
from benchmarks.jobs import grid
from benchmarks.reporting.builder import ReportOptions
from benchmarks.reporting.comparison import CompareOptions
from benchmarks.running.gymnasium.thesis_runner import ThesisOptions
from benchmarks.running.gymnasium.validation_runner import ValidationOptions
from benchmarks.running.planning import GridOptions


def test_no_flags_give_the_options_defaults():
    assert grid.grid_options(replicate.make_parser().parse_args([])) == GridOptions()
    assert grid.grid_options(ablation.make_parser().parse_args(["vtm"])) == GridOptions()
    assert report.parse_args([]) == ReportOptions()
    assert thesis.parse_args([]) == ThesisOptions()
    assert validation.parse_args([]) == ValidationOptions()


def test_each_flag_arrives_in_its_field():
    argv = ["--profile", "smoke", "--dataset", "synth", "--seeds", "2", "--arms", "left,right"]
    argv += ["--method", "dql", "--method", "td3_vtm:woBC", "--set", "dql.lr=0.1", "--set", "eval.repeats=2"]
    argv += ["--workers", "3", "--nodes", "4", "--results", "R", "--report-dir", "D", "--no-report", "--no-gymnasium"]
    options = grid.grid_options(replicate.make_parser().parse_args(argv))
    assert options == GridOptions(
        profile="smoke",
        dataset="synth",
        seeds=2,
        arms="left,right",
        method=("dql", "td3_vtm:woBC"),
        overrides=("dql.lr=0.1", "eval.repeats=2"),
        workers=3,
        nodes=4,
        results=Path("R"),
        report_dir=Path("D"),
        no_report=True,
        no_gymnasium=True,
    )
    assert report.parse_args(["--results", "R", "--out", "O", "--profile", "smoke"]) == ReportOptions(
        results=Path("R"), out=Path("O"), profile="smoke"
    )
    assert compare.parse_args(["A", "B", "--out", "c.md"]) == CompareOptions(Path("A"), Path("B"), out=Path("c.md"))
    assert thesis.parse_args(["--profile", "smoke", "--results", "R", "--cells", "ppo-*", "--workers", "2"]) == (
        ThesisOptions(profile="smoke", out=Path("R") / "thesis", cells="ppo-*", workers=2)
    )
    assert validation.parse_args(["--seeds", "3", "--sides", "ours", "--results", "R"]) == ValidationOptions(
        seeds=(0, 1, 2), sides=("ours",), out=Path("R") / "validation"
    )


def test_options_are_frozen():
    every = (GridOptions(), ReportOptions(), ThesisOptions(), ValidationOptions(), CompareOptions(Path("A"), Path("B")))
    for options in every:
        with pytest.raises(dataclasses.FrozenInstanceError):
            options.profile = "paper"  # type: ignore[misc]
