"""Command-line bad input: one line naming the problem, exit status 2, no traceback."""

from __future__ import annotations

import subprocess
import sys

import pytest


def run(*args: str):
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("data.build", "germs"), "needs its folder"),
        (("data.build", "germs", "--germs-dir", "/nonexistent/germs"), "does not exist"),
        (("data.build", "synth", "--set", "ambiguity=2"), "ambiguity must lie in [0, 1)"),
        (("data.build", "synth", "--set", "colour=red"), "SynthConfig has no field 'colour'"),
        (("data.build", "synth", "--set", "n_objects"), "not of the form key=value"),
        (("baselines", "--arm", "middle", "--dataset", "germs", "--germs-dir", "/nonexistent"), "does not exist"),
    ],
)
def test_bad_input_gets_one_line(args, message):
    result = run(*args)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], result.stderr


def test_unknown_dataset_name_is_an_argparse_error():
    result = run("data.build", "imagenet")
    assert result.returncode == 2 and "invalid choice" in result.stderr and "Traceback" not in result.stderr
