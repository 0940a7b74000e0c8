"""The doors never leak: every bad path, full disk, corrupt stored file, dead Ray address and signal
gives one ``error:`` line (or a clean stop) and a non-zero exit, checked before work where it can be."""

from __future__ import annotations

import errno
import fcntl
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from aorbench import errors
from aorbench.errors import AorError, check_output_folder, cli_entry
from benchmarks import ablation, replicate, report
from benchmarks.definitions.profiles import get_profile
from benchmarks.definitions.studies import get_study
from benchmarks.jobs import grid
from benchmarks.running import executors, planning, session
from benchmarks.running.grid import DatasetRef, build_grid
from benchmarks.store import results
from tests.conftest import SMALL_SYNTH
from tests.test_report import write_synthetic_runs

SMALL = [item for name, value in SMALL_SYNTH.items() for item in ("--set", f"data.{name}={value}")]
ROOT = Path(__file__).resolve().parents[1]


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err, err
    return err


def _grid(tmp_path, *extra: str) -> list[str]:
    return ["--profile", "smoke", "--dataset", "synth", *SMALL, "--method", "random", "--seeds", "1", *extra]


# Output folders --------------------------------------------------------------------------------------
@pytest.mark.parametrize("main", [replicate.main, ablation.main], ids=["replicate", "ablation"])
def test_a_results_folder_that_is_a_file_is_refused_before_any_work(main, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(planning, "load_dataset", lambda *a, **k: pytest.fail("the data set was loaded"))
    target = tmp_path / "results"
    target.write_text("not a folder")
    argv = ["--profile", "smoke", "--dataset", "synth", *SMALL, "--results", str(target)]
    assert main([*argv, "--method", "random"] if main is replicate.main else ["vtm", *argv]) == 2
    err = _one_error_line(capsys)
    assert f"--results {target} is a file" in err
    assert capsys.readouterr().out == ""  # not even the preamble: nothing was about to happen


def test_an_unwritable_results_folder_is_refused(tmp_path, capsys, monkeypatch):
    folder = tmp_path / "locked"
    folder.mkdir()
    real_access = os.access
    # The suite may run as root, whom a chmod does not stop: deny the access check for this folder alone.
    monkeypatch.setattr(errors.os, "access", lambda path, mode: Path(path) != folder and real_access(path, mode))
    monkeypatch.setattr(planning, "load_dataset", lambda *a, **k: pytest.fail("the data set was loaded"))
    assert replicate.main(_grid(tmp_path, "--results", str(folder / "results"))) == 2
    assert f"{folder} is not writable" in _one_error_line(capsys)


def test_check_output_folder_names_a_file_on_the_way():
    with pytest.raises(AorError, match="is a file, not a folder"):
        check_output_folder(Path(__file__) / "sub" / "folder", "--out")
    check_output_folder(Path(__file__).parent / "not-yet-there", "--out")  # creatable: fine, and not created
    assert not (Path(__file__).parent / "not-yet-there").exists()


def test_a_full_disk_is_one_line_naming_the_path_and_the_lock_is_released(tmp_path, capsys, monkeypatch, small_synth):
    where = tmp_path / "results" / "runs" / "some-run"

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(where))

    monkeypatch.setattr(session, "write_run", full)
    argv = _grid(tmp_path, "--results", str(tmp_path / "results"), "--workers", "1", "--no-report")
    assert replicate.main(argv) == 2
    err = capsys.readouterr().err  # the grid's progress lines, then one error line and no traceback
    errors_said = [line.split("]")[-1] for line in err.splitlines() if "error: " in line]
    assert errors_said == [f"error: {where}: No space left on device"] and "Traceback" not in err, err
    with open(tmp_path / "results" / "runs" / ".lock", "w") as handle:  # free again
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)


def test_any_oserror_reaching_a_command_is_one_line_with_its_paths(capsys):
    @cli_entry
    def main() -> int:
        raise PermissionError(errno.EACCES, "Permission denied", "/a/file", None, "/b/file")

    assert main() == 2
    assert _one_error_line(capsys) == "error: /a/file -> /b/file: Permission denied"


def test_report_out_at_a_file_fails_before_reading_any_run(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(report, "build_report", lambda *a, **k: pytest.fail("the report was built"))
    out = tmp_path / "out"
    out.write_text("a file")
    assert report.main(["--results", str(tmp_path), "--out", str(out)]) == 2
    assert f"--out {out} is a file" in _one_error_line(capsys)


# Stored files ----------------------------------------------------------------------------------------
def _rewrite_with_checksums(folder: Path, name: str, text: str) -> None:
    """Replace one file of a run folder and its checksum: the folder verifies, its content does not parse."""
    (folder / name).write_text(text)
    checksums = json.loads((folder / results.CHECKSUMS_FILE).read_text())
    checksums[name] = results._sha256(folder / name)
    (folder / results.CHECKSUMS_FILE).write_text(json.dumps(checksums))


def test_an_unparsable_provenance_is_a_corrupt_run_naming_its_folder(tmp_path):
    runs_root = tmp_path / "res" / "runs"
    write_synthetic_runs(runs_root, "aa" * 32, {("random", "default"): (("left",), 1, 0.5, 0.0, None)})
    (folder,) = results.run_folders(runs_root)
    _rewrite_with_checksums(folder, results.PROVENANCE_FILE, "{not json")
    with pytest.raises(results.CorruptRun, match=f"run folder {folder}: provenance.json does not parse"):
        results.verify_folder(folder)
    assert results.list_runs(runs_root) == []  # skipped as corrupt, so a grid redoes it


@pytest.mark.parametrize(
    ("name", "text", "message"),
    [
        (results.PROVENANCE_FILE, '{"wall_time_s": {"train": 1.0}}', "has no wall_time_s of train and eval"),
        (results.PROVENANCE_FILE, "[]", "is not a JSON object"),
        (results.EVALUATION_FILE, "step,acc\n0,1\n", "lacks the columns k, accuracy, entropy, n_starts"),
    ],
)
def test_a_stored_file_that_verifies_but_is_not_what_the_report_reads_is_corrupt(tmp_path, name, text, message):
    runs_root = tmp_path / "res" / "runs"
    write_synthetic_runs(runs_root, "aa" * 32, {("random", "default"): (("left",), 1, 0.5, 0.0, None)})
    (folder,) = results.run_folders(runs_root)
    _rewrite_with_checksums(folder, name, text)
    with pytest.raises(results.CorruptRun, match=f"run folder {folder}: {name} {message}"):
        results.verify_folder(folder)


def test_the_report_lists_every_corrupt_folder(tmp_path, capsys):
    runs_root = tmp_path / "res" / "runs"
    write_synthetic_runs(runs_root, "aa" * 32, {("random", "default"): (("left",), 3, 0.5, 0.0, None)})
    first, second, third = results.run_folders(runs_root)
    _rewrite_with_checksums(first, results.PROVENANCE_FILE, "[1, 2")
    (third / results.EVALUATION_FILE).write_text("k,accuracy\n0,1.0\n")
    assert report.main(["--results", str(tmp_path / "res"), "--out", str(tmp_path / "out")]) == 2
    err = _one_error_line(capsys)
    assert "2 corrupt run folders" in err and first.name in err and third.name in err and second.name not in err
    assert not (tmp_path / "out").exists()


# Ray --------------------------------------------------------------------------------------------------
def test_a_dead_ray_address_fails_fast_with_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(planning, "load_dataset", lambda *a, **k: pytest.fail("the data set was loaded"))
    started = time.monotonic()
    argv = _grid(tmp_path, "--results", str(tmp_path / "r"), "--executor", "ray", "--address", "127.0.0.1:1")
    assert replicate.main(argv) == 2
    assert time.monotonic() - started < 30
    err = _one_error_line(capsys)
    assert "--address 127.0.0.1:1: no Ray head answers there" in err
    assert not (tmp_path / "r").exists()


def test_an_address_that_never_answers_times_out(monkeypatch):
    asked = {}

    def silent(address, timeout):  # a head whose packets are dropped: connect gives up at the timeout
        asked.update(address=address, timeout=timeout)
        raise TimeoutError("timed out")

    monkeypatch.setattr(executors.socket, "create_connection", silent)
    with pytest.raises(AorError, match=r"no Ray head answers there within 10 s \(timed out\)"):
        executors.check_address("ray://head.example:6379")
    assert asked == {"address": ("head.example", 6379), "timeout": executors.ADDRESS_TIMEOUT_S}
    assert executors.ADDRESS_TIMEOUT_S <= 10


@pytest.mark.parametrize("address", ["head", "head:port", ":6379", "head:0"])
def test_a_malformed_address_is_refused(address):
    with pytest.raises(AorError, match="must be HOST:PORT"):
        executors.check_address(address)


# Signals ----------------------------------------------------------------------------------------------
def _lock_held(lock: Path) -> bool:
    if not lock.exists():
        return False
    with open(lock, "a") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        fcntl.flock(handle, fcntl.LOCK_UN)
        return False


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_signal_stops_the_driver_and_releases_the_lock(tmp_path, small_synth, isolated_cache, signum):
    folder = tmp_path / "results"
    argv = [*_grid(tmp_path), "--method", "dql", "--method", "td3_vtm", "--seeds", "3"]
    argv += ["--results", str(folder), "--workers", "2", "--no-report", "--no-gymnasium"]
    env = {**os.environ, "AORBENCH_DATA_CACHE": str(isolated_cache), "OMP_NUM_THREADS": "1"}
    process = subprocess.Popen(
        [sys.executable, "-m", "benchmarks.replicate", *argv],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    lock = folder / "runs" / ".lock"
    try:
        deadline = time.monotonic() + 300  # a loaded CI machine: imports and the data set load are slow
        while not _lock_held(lock):
            assert process.poll() is None, process.stderr.read()
            assert time.monotonic() < deadline, "the grid never took its lock"
            time.sleep(0.2)
        time.sleep(1.0)  # inside the runs
        process.send_signal(signum)
        status = process.wait(timeout=60)
    finally:
        if process.poll() is None:
            process.kill()
    expected = errors.EXIT_TERMINATED if signum == signal.SIGTERM else errors.EXIT_INTERRUPTED
    err = process.stderr.read()
    assert status == expected, err
    assert "Traceback" not in err, err
    assert not _lock_held(lock)


# Where a study's report goes -----------------------------------------------------------------------------
def test_a_grid_of_another_results_folder_reports_into_it(tmp_path):
    def parse(argv):
        return grid.grid_options(ablation.make_parser().parse_args(argv))

    assert planning.report_dir(parse(["vtm"])) == Path("paper_tables")
    assert planning.report_dir(parse(["vtm", "--results", "results"])) == Path("paper_tables")
    assert planning.report_dir(parse(["vtm", "--results", str(tmp_path / "R")])) == tmp_path / "R" / "paper_tables"
    chosen = parse(["vtm", "--results", str(tmp_path / "R"), "--report-dir", str(tmp_path / "elsewhere")])
    assert planning.report_dir(chosen) == tmp_path / "elsewhere"


def test_a_study_run_with_its_own_results_leaves_paper_tables_alone(tmp_path, capsys, monkeypatch, small_synth):
    monkeypatch.chdir(tmp_path)  # paper_tables/ would be created here if the report went to the default
    folder = tmp_path / "R"
    argv = ["--method", "random", "--profile", "smoke", "--dataset", "synth", *SMALL, "--seeds", "1"]
    assert replicate.main([*argv, "--results", str(folder), "--workers", "1"]) == 0
    assert (folder / "paper_tables" / "report.md").is_file()
    assert not (tmp_path / "paper_tables").exists()


# Saying what it will do -------------------------------------------------------------------------------
class Stop(Exception):
    pass


def test_the_main_job_says_what_it_will_do_before_building_the_data_set(tmp_path, capsys, monkeypatch):
    said: list[str] = []

    def load(*args, **kwargs):
        said.append(capsys.readouterr().out)
        raise Stop

    monkeypatch.setattr(planning, "load_dataset", load)
    argv = ["--profile", "paper", "--dataset", "synth", "--results", str(tmp_path / "r"), "--only", "vtm"]
    with pytest.raises(Stop):
        replicate.main(argv)
    (out,) = said
    grid = build_grid(
        [get_study("vtm")], get_profile("paper"), DatasetRef("synth", "0" * 64)
    )
    assert f"about to run the paper profile on synth: {len(grid.runs)} runs" in out
    assert "cost: unknown until calibrated" in out
    assert "the same command resumes where it stopped" in out
    assert "try the quick profile first: python -m benchmarks.replicate --profile quick" in out

    estimates = tmp_path / "r" / "estimates"
    estimates.mkdir(parents=True)
    (estimates / "synth-0123abcd-paper.json").write_text(
        json.dumps({"workers": 2, "wall_s": 1, "runs": {"a": 3600, "b": 9000}})
    )
    said.clear()
    with pytest.raises(Stop):
        replicate.main(argv)
    assert "cost: about 3.5 core-hours for the 2 runs" in said[0]


def test_a_bad_report_option_is_one_line(capsys):
    assert report.main(["--bogus"]) == 2
    assert "unrecognized arguments: --bogus" in _one_error_line(capsys)
