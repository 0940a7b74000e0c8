"""python -m benchmarks.compare: two results folders of one data set, configuration by configuration."""

from __future__ import annotations

import pytest

import methods
from benchmarks import compare, replicate
from tests.conftest import SMALL_SYNTH

pytestmark = pytest.mark.usefixtures("small_synth")

SMALL = [item for name, value in SMALL_SYNTH.items() for item in ("--set", f"data.{name}={value}")]


@pytest.fixture(autouse=True)
def example_registered(monkeypatch):
    monkeypatch.setitem(methods.METHOD_MODULES, "cem_linear", "methods.examples.cem_linear")


def _replicate(results, *extra: str) -> None:
    argv = ["--profile", "smoke", "--dataset", "synth", *SMALL, "--results", str(results), "--no-report"]
    argv += ["--method", "random", "--method", "cem_linear", "--seeds", "2", *extra]
    assert replicate.main(argv) == 0


def test_a_change_is_shown_beside_the_reference(tmp_path, capsys):
    _replicate(tmp_path / "a")
    _replicate(tmp_path / "b", "--set", "cem_linear.initial_std=5.0")
    out = tmp_path / "comparison.md"
    capsys.readouterr()
    assert compare.main([str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert text == out.read_text()
    assert "of 2 configurations have B's mean accuracy outside A's 95% CI" in text
    rows = {line.split(" | ")[1]: line for line in text.splitlines() if line.startswith("| left |")}
    assert set(rows) == {"random/default", "cem_linear/default"}
    assert "| 0.000 | no |" in rows["random/default"]  # the same seeded runs: identical numbers
    assert "| 0.000 |" not in rows["cem_linear/default"]  # another initial std: other numbers


def test_folders_of_different_data_sets_are_refused(tmp_path, capsys):
    _replicate(tmp_path / "a")
    _replicate(tmp_path / "b", "--set", "data.seed=7")
    capsys.readouterr()
    assert compare.main([str(tmp_path / "a"), str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: the folders hold different data sets") and "\n" not in err
