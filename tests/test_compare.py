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
    assert "of 2 configurations changed their mean accuracy detectably (Welch's test of B - A" in text
    assert "Holm-adjusted across the 2 configurations" in text
    rows = {line.split(" | ")[1]: line.split(" | ") for line in text.splitlines() if line.startswith("| left |")}
    assert set(rows) == {"random/default", "cem_linear/default"}
    random = rows["random/default"]
    assert random[5] == "0.000" and random[7] == "1.000" and random[8] == "no |"  # the same seeded runs
    assert rows["cem_linear/default"][5] != "0.000"  # another initial std: other numbers


def test_each_change_is_tested_with_both_samples_and_holm_across_configurations():
    """The rule by hand: Welch on B - A with both variances, Holm over the configurations."""
    import numpy as np

    from benchmarks.reporting import stats

    a = [np.array([0.70, 0.71, 0.69]), np.array([0.50, 0.52, 0.51])]
    b = [np.array([0.78, 0.80, 0.79]), np.array([0.52, 0.55, 0.51])]
    estimates = [stats.contrast([y, x], [1, -1]) for x, y in zip(a, b, strict=True)]
    p = [stats.p_value(e) for e in estimates]
    codes, adjusted = stats.change_decisions(
        np.array([e.value for e in estimates]), np.array([e.se for e in estimates]), np.array([e.df for e in estimates])
    )
    assert p[0] < p[1]
    assert adjusted.tolist() == pytest.approx([2 * p[0], max(2 * p[0], p[1])])
    assert codes.tolist() == [1, 0]  # the second change is well inside its noise
    # The old rule, "B's mean outside A's 95% CI", ignores B's variance: here B's mean 0.730 lies
    # above A's CI [0.675, 0.725], yet B is so noisy that Welch's test sees no change.
    noisy = np.array([0.69, 0.77, 0.73])
    assert noisy.mean() > stats.mean_ci(a[0])[1]
    assert stats.p_value(stats.contrast([noisy, a[0]], [1, -1])) > 0.05


def test_folders_of_different_data_sets_are_refused(tmp_path, capsys):
    _replicate(tmp_path / "a")
    _replicate(tmp_path / "b", "--set", "data.seed=7")
    capsys.readouterr()
    assert compare.main([str(tmp_path / "a"), str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: the folders hold different data sets") and "\n" not in err
