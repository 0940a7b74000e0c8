"""The harness end to end: smoke replicate, kill -9 and resume, corrupted runs, Ray (a local
instance, and a cluster of two nodes started as separate processes)."""

from __future__ import annotations

import contextlib
import dataclasses
import importlib.util
import json
import os
import random
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

import methods
from benchmarks import replicate
from benchmarks.definitions.studies import STUDIES, get_study, resolve
from benchmarks.jobs import grid as grid_job
from benchmarks.running import planning, session
from benchmarks.store import results
from tests.conftest import SMALL_SYNTH

# small_synth: built once, the CLIs load it from the cache; one xdist worker for the whole module (its
# module-scoped reference grid, and the Ray tests, which must not start two Ray instances at once).
pytestmark = [pytest.mark.usefixtures("small_synth"), pytest.mark.xdist_group("test_harness_grid")]

REPO = Path(__file__).resolve().parent.parent
EXAMPLE = ("cem_linear", "methods.examples.cem_linear")
SMALL = [item for name, value in SMALL_SYNTH.items() for item in ("--set", f"data.{name}={value}")]
# A small grid of the example method (two variants) and two baselines, 3 seeds: a dozen runs.
SMALL_GRID = [
    "--method",
    "cem_linear",
    "--method",
    "cem_linear:tie-positive",
    "--method",
    "random",
    "--method",
    "oracle",
    "--seeds",
    "3",
    "--set",
    "cem_linear.iterations=6",
]
# The same CLI in a fresh interpreter, with the example method registered the way a user would.
DRIVER = (
    "import sys, methods; methods.METHOD_MODULES.setdefault({!r}, {!r}); "
    "from benchmarks.replicate import main; sys.exit(main(sys.argv[1:]))"
).format(*EXAMPLE)


@pytest.fixture(autouse=True)
def example_registered(monkeypatch):
    monkeypatch.setitem(methods.METHOD_MODULES, *EXAMPLE)


def _args(results_dir: Path, *extra: str) -> list[str]:
    return ["--profile", "smoke", "--dataset", "synth", *SMALL, "--results", str(results_dir), "--no-report", *extra]


def _run_files(results_dir: Path) -> dict[str, dict[str, bytes]]:
    """Every run's files except provenance (wall times differ between runs of the same key)."""
    runs = results_dir / results.RUNS_SUBFOLDER
    return {
        folder.name: {
            name: (folder / name).read_bytes() for name in results.RUN_FILES if name != results.PROVENANCE_FILE
        }
        for folder in results.run_folders(runs)
    }


VARYING_PROVENANCE = (("wall_time_s",), ("cpu_time_s",), ("finished_utc",), ("machine", "ray_node_id"))
"""Provenance fields that differ between two runs of the same key: when and how long it ran, and on
Ray the node it ran on. Everything else (code, packages, data set, host, threads) must agree."""


def _provenance(results_dir: Path) -> dict[str, dict]:
    """Every run's provenance without :data:`VARYING_PROVENANCE`."""
    stored = {}
    for folder in results.run_folders(results_dir / results.RUNS_SUBFOLDER):
        provenance = json.loads((folder / results.PROVENANCE_FILE).read_text())
        for *parents, name in VARYING_PROVENANCE:
            section = provenance
            for parent in parents:
                section = section.get(parent, {})
            section.pop(name, None)
        stored[folder.name] = provenance
    return stored


def _ray_nodes(results_dir: Path) -> set[str]:
    runs = results.run_folders(results_dir / results.RUNS_SUBFOLDER)
    return {json.loads((run / results.PROVENANCE_FILE).read_text())["machine"]["ray_node_id"] for run in runs}


def _children(pid: int) -> list[int]:
    """Processes whose parent is ``pid`` (Linux /proc)."""
    children = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        with contextlib.suppress(OSError):
            if int(stat.read_text().rsplit(")", 1)[1].split()[1]) == pid:
                children.append(int(stat.parent.name))
    return children


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """SMALL_GRID run uninterrupted in this process (one worker)."""
    folder = tmp_path_factory.mktemp("reference") / "results"
    with pytest.MonkeyPatch.context() as patch:
        patch.setitem(methods.METHOD_MODULES, *EXAMPLE)
        assert replicate.main(_args(folder, *SMALL_GRID, "--workers", "1")) == 0
    return folder


def test_smoke_replicate_end_to_end(tmp_path, capsys):
    """Every registered method's default variant, the baselines and the example, report included."""
    report_dir = tmp_path / "report"
    argv = _args(tmp_path / "results", "--only", "leaderboard", "--workers", "2", "--report-dir", str(report_dir))
    argv.remove("--no-report")
    assert replicate.main(argv) == 0
    runs = results.load_runs(tmp_path / "results" / "runs")
    expected = {(entry.method, entry.variant) for entry in resolve(get_study("leaderboard"))}
    assert set(zip(runs["method"], runs["variant"], strict=True)) == expected
    assert {"cem_linear", "oracle", "single_view", "sequential"} <= set(runs["method"])
    assert (runs.groupby(["method", "variant"]).size() == 13).all()  # k = 0..12, one seed, one arm
    single = runs[runs["method"] == "single_view"]
    assert single["accuracy"].nunique() == 1  # never moves
    assert (tmp_path / "results" / "all_runs.parquet").exists()
    if importlib.util.find_spec("benchmarks.reporting.builder") is not None:
        assert report_dir.is_dir() and any(report_dir.iterdir())
    # A second invocation finds everything done and trains nothing.
    capsys.readouterr()
    assert replicate.main([*argv, "--no-report"]) == 0
    assert f"{runs.groupby(['method', 'variant', 'arm', 'seed']).ngroups} done, 0 to do" in capsys.readouterr().err


def test_kill_9_at_a_random_point_then_resume_gives_the_uninterrupted_results(tmp_path, reference):
    folder = tmp_path / "results"
    total = len(_run_files(reference))
    # A random point: after a random number of finished runs, plus a random fraction of a run.
    finished_before_kill = random.randint(1, total - 4)  # at least one: the pool is up
    delay = random.uniform(0.0, 0.2)
    process = subprocess.Popen(
        [sys.executable, "-c", DRIVER, *_args(folder, *SMALL_GRID, "--workers", "2")],
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    runs = folder / results.RUNS_SUBFOLDER
    try:
        deadline = time.monotonic() + 120
        while len(results.run_folders(runs)) < finished_before_kill and time.monotonic() < deadline:
            assert process.poll() is None, "the grid ended before it could be killed"
            time.sleep(0.01)
        time.sleep(delay)
        workers = _children(process.pid)
        assert workers, "the driver has no worker processes to orphan"
        os.kill(process.pid, signal.SIGKILL)  # the driver only, mid-flight, as the OOM killer would
        process.wait()
        deadline = time.monotonic() + 30
        while any(_alive(pid) for pid in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not [pid for pid in workers if _alive(pid)], "the driver's workers outlived it"
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
    where = f"killed {delay:.2f} s after {finished_before_kill} runs"
    assert len(results.run_folders(runs)) < total, f"{where}: the grid had finished"
    assert replicate.main(_args(folder, *SMALL_GRID, "--workers", "1")) == 0
    assert _run_files(folder) == _run_files(reference), where
    assert not [path for path in runs.iterdir() if path.name.startswith(results.TEMP_PREFIX)]


def test_a_corrupted_run_folder_is_reported_and_redone(tmp_path, reference, capsys):
    folder = tmp_path / "results"
    shutil.copytree(reference, folder)
    runs = folder / results.RUNS_SUBFOLDER
    edited, partial, untouched = results.run_folders(runs)[:3]
    (edited / results.EVALUATION_FILE).write_text("k,accuracy,entropy,n_starts\n0,1.0,0.0,256\n")
    (partial / results.CHECKSUMS_FILE).unlink()
    stale = runs / f"{results.TEMP_PREFIX}999999999-{untouched.name}.x"
    stale.mkdir()
    untouched_stamp = (untouched / results.CHECKSUMS_FILE).stat().st_mtime_ns
    capsys.readouterr()
    assert replicate.main(_args(folder, *SMALL_GRID, "--workers", "1")) == 0
    err = capsys.readouterr().err
    assert f"{edited}: {results.EVALUATION_FILE} does not match its checksum; redoing it" in err
    assert f"{partial} is partial: no {results.CHECKSUMS_FILE}; redoing it" in err
    assert "2 to do" in err
    assert _run_files(folder) == _run_files(reference)
    assert (untouched / results.CHECKSUMS_FILE).stat().st_mtime_ns == untouched_stamp
    assert not stale.exists()


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray is not installed (optional extra)")
def test_ray_executor_on_a_local_instance_gives_the_local_results(tmp_path, reference):
    folder = tmp_path / "results"
    assert replicate.main(_args(folder, *SMALL_GRID, "--executor", "ray", "--workers", "2")) == 0
    assert _run_files(folder) == _run_files(reference)
    assert _provenance(folder) == _provenance(reference)


RAY_CLI = [sys.executable, "-m", "ray.scripts.scripts"]
"""The ``ray`` command of this interpreter's Ray."""
SOCKET_ROOT_MAX = 40
"""Longest temporary folder for a Ray node: its AF_UNIX sockets (at most 107 bytes) lie ~62 below it."""


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _environ_has(pid: int, marker: bytes) -> bool:
    try:
        return marker in Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
    except OSError:
        return False


@dataclass(frozen=True)
class RayCluster:
    address: str
    env: dict[str, str]
    """What a driver needs to join: the cluster's token, the project on the path."""


@pytest.fixture
def ray_cluster(tmp_path_factory) -> Iterator[RayCluster]:
    """A Ray head and a second node of one CPU each, started with ``ray start`` as separate process
    groups, as a user starts a cluster; killed afterwards by their process groups and by the
    cluster's token in their environment, whatever happened (``ray stop`` would also stop any
    other Ray instance on this machine).

    Addresses are 127.0.0.1; Ray 2.61 itself replaces a loopback ``--node-ip-address`` by the host's
    address and its servers listen on every interface, so the cluster has its own token (Ray's
    token authentication): nothing else can join it. No dashboard, a small object store, every
    port that would default to a fixed number chosen free, temporary folders of its own.
    """
    temp = tmp_path_factory.mktemp("ray")
    own_temp = len(str(temp)) > SOCKET_ROOT_MAX
    if own_temp:
        temp = Path(tempfile.mkdtemp(prefix="aorray-"))
    token = secrets.token_hex(32)
    env = {name: value for name, value in os.environ.items() if name != "RAY_ADDRESS"}
    path = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))  # the project on every node
    env.update(RAY_AUTH_TOKEN=token, RAY_USAGE_STATS_ENABLED="0", PYTHONPATH=path, OMP_NUM_THREADS="1")
    port = _free_port()
    address = f"127.0.0.1:{port}"
    node_options = [
        "--node-ip-address=127.0.0.1",
        "--num-cpus=1",
        "--object-store-memory=100000000",
        "--include-log-monitor=false",
        "--disable-usage-stats",
    ]
    head = ["--head", f"--port={port}", "--include-dashboard=false", f"--dashboard-port={_free_port()}"]
    groups: list[int] = []

    def start(name: str, options: list[str]) -> None:
        log = temp / f"{name}.log"
        with open(log, "w") as output:
            per_node = [f"--dashboard-agent-listen-port={_free_port()}", f"--temp-dir={temp / name}"]
            process = subprocess.Popen(
                [*RAY_CLI, "start", *options, *node_options, *per_node],
                env=env,
                stdout=output,
                stderr=subprocess.STDOUT,
                start_new_session=True,  # its daemons keep this process group: the finalizer kills it
            )
            groups.append(process.pid)
            assert process.wait(timeout=180) == 0, f"ray start ({name}) failed:\n{log.read_text()[-3000:]}"

    try:
        start("h", head)
        start("n", [f"--address={address}"])
        yield RayCluster(address, env)
    finally:
        marker = f"RAY_AUTH_TOKEN={token}".encode()
        for group in groups:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(group, signal.SIGTERM)
        deadline = time.monotonic() + 5  # the GCS server may not exit on SIGTERM at all
        while time.monotonic() < deadline and _cluster_processes(marker):
            time.sleep(0.2)
        for pid in _cluster_processes(marker):  # stragglers, by the token in their environment
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        for group in groups:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(group, signal.SIGKILL)
        if own_temp:
            shutil.rmtree(temp, ignore_errors=True)


def _cluster_processes(marker: bytes) -> list[int]:
    """Live processes whose environment holds ``marker`` (the cluster's token)."""
    pids = [int(entry.name) for entry in Path("/proc").iterdir() if entry.name.isdigit()]
    return [pid for pid in pids if pid != os.getpid() and _alive(pid) and _environ_has(pid, marker)]


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray is not installed (optional extra)")
@pytest.mark.skipif(not Path("/proc").is_dir(), reason="the cluster's processes are found through /proc")
def test_a_ray_cluster_of_two_nodes_gives_the_local_results(tmp_path, reference, ray_cluster):
    """The grid submitted with ``--executor ray --address`` to a head and a second node: the stored
    runs are the local executor's byte for byte (provenance less :data:`VARYING_PROVENANCE`), and
    runs went to both nodes (one CPU each, so neither can take them all at once)."""
    folder = tmp_path / "results"
    argv = _args(folder, *SMALL_GRID, "--executor", "ray", "--address", ray_cluster.address)
    driver = subprocess.run(
        [sys.executable, "-c", DRIVER, *argv],  # python -m benchmarks.replicate, with the example method
        cwd=REPO,
        env=ray_cluster.env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert driver.returncode == 0, driver.stderr[-3000:]
    assert _run_files(folder) == _run_files(reference)
    assert _provenance(folder) == _provenance(reference)
    assert len(_ray_nodes(folder)) == 2, "every run went to one node"
    (session,) = results.load_sessions(folder).itertuples(index=False)
    assert session.executor == "ray" and session.workers == 2 and session.runs == len(_run_files(reference))
    assert "x the floor max(compute / workers, longest run)" in driver.stderr


@pytest.mark.slow
def test_the_whole_smoke_grid(tmp_path):
    """Every available study on the smoke profile, as CI's `replicate --profile smoke` runs it."""
    argv = _args(tmp_path / "results", "--report-dir", str(tmp_path / "report"))
    argv.remove("--no-report")
    assert replicate.main(argv) == 0
    runs = results.load_runs(tmp_path / "results" / "runs")
    options = grid_job.grid_options(replicate.make_parser().parse_args(argv))
    grid = planning.plan(options, list(STUDIES.values()), False)[0].grid
    assert len(runs.groupby(list(results.KEY_FIELDS))) == len(grid.runs)


def test_an_evaluation_only_setting_evaluates_the_common_runs_policy(tmp_path):
    """``default@first-frame`` changes only the evaluation: in a grid with its common twin it trains
    nothing and evaluates the twin's policy (two rounds through a process pool); alone it trains its
    own. Both give the same policy file and the same evaluation, so the reuse is the retraining."""
    both = tmp_path / "both"
    grid = ["--method", "cem_linear", "--method", "cem_linear:default@first-frame", "--seeds", "2"]
    assert replicate.main(_args(both, *grid, "--set", "cem_linear.iterations=6", "--workers", "2")) == 0
    alone = tmp_path / "alone"
    grid = ["--method", "cem_linear:default@first-frame", "--seeds", "2", "--set", "cem_linear.iterations=6"]
    assert replicate.main(_args(alone, *grid, "--workers", "1")) == 0
    reused, retrained = _run_files(both), _run_files(alone)
    assert len(retrained) == 2 and len(reused) == 4
    for folder, files in retrained.items():
        assert reused[folder] == files  # config, evaluation, curves, policy: byte for byte
        key = results.verify_folder(alone / results.RUNS_SUBFOLDER / folder)
        twin = dataclasses.replace(key, variant="default").folder_name
        assert reused[twin][results.POLICY_FILE] == files[results.POLICY_FILE]
        assert reused[twin][results.EVALUATION_FILE] != files[results.EVALUATION_FILE]  # another protocol
        provenance = json.loads((both / results.RUNS_SUBFOLDER / folder / results.PROVENANCE_FILE).read_text())
        assert provenance["trained_as"]["run"] == twin
        assert provenance["cpu_time_s"]["train"] == 0.0
        assert provenance["trained_as"]["train_cpu_s"] > 0.0
        alone_provenance = json.loads((alone / results.RUNS_SUBFOLDER / folder / results.PROVENANCE_FILE).read_text())
        assert "trained_as" not in alone_provenance and alone_provenance["cpu_time_s"]["train"] > 0.0


def test_a_twin_stored_before_cpu_times_were_recorded_is_reused(tmp_path):
    """A stored twin whose provenance has no CPU times (runs before 2026-12-17) is still reused, and
    the reusing run's provenance stays valid JSON (no NaN)."""
    import pandas as pd

    from baselines import RandomContinuous
    from benchmarks.definitions import catalog
    from benchmarks.definitions.profiles import get_profile
    from benchmarks.running.grid import DatasetRef, resolve_run

    data = DatasetRef("synth", "0" * 64)
    entry, smoke = catalog.get_entry("td3_vtm"), get_profile("smoke")
    twin = resolve_run(entry, "ours", smoke, "left", 0, data, {})
    reusing = resolve_run(entry, "ours@first-frame", smoke, "left", 0, data, {})
    evaluation = pd.DataFrame({"k": [0], "accuracy": [0.5], "entropy": [1.0], "n_starts": [4]})
    results.write_run(
        tmp_path,
        twin.key,
        config=twin.stored_config(data),
        evaluation=evaluation,
        curves=pd.DataFrame({"step": [1]}),
        policy=RandomContinuous(),
        provenance={"wall_time_s": {"train": 3.0, "eval": 1.0}},
    )
    trained = session.trained_policy(tmp_path, reusing)
    assert trained is not None and trained.train_cpu_s is None
    json.dumps({"train_cpu_s": trained.train_cpu_s}, allow_nan=False)
    assert session.trained_policy(tmp_path, twin) is None  # the common run reuses nothing
