"""Training and evaluating runs: the worker function and the executors that call it.

:func:`execute_run` trains one :class:`~benchmarks.running.grid.RunSpec` and evaluates it, seeding every
generator from the run key, and returns a :class:`RunResult` (tables, policy bytes, provenance).
Workers never write results: the driver does (:func:`benchmarks.store.results.write_run`), so the Ray
executor needs no file system shared with its workers.

- :class:`LocalExecutor`: a process pool (``spawn``), one torch thread per worker, since two
  threads per process are 2-5x slower when another process holds the other core; with one worker
  it runs in the driver process.
- :class:`RayExecutor`: Ray tasks of one CPU each (optional extra ``ray``); the data set is put
  in Ray's object store once, so workers need neither the data cache nor the GERMS folder. The
  workers must import this project (same commit): on a cluster, install it on every node. Each
  run's provenance records the Ray node it ran on (``machine.ray_node_id``).

Both yield results as runs finish, in any order; a run that raises is yielded as a
:class:`RunFailure` and the others go on.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import dataclasses
import multiprocessing
import os
import platform
import random
import socket
import subprocess
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch

from aorbench.config import config_from_dict
from aorbench.dataset import BeliefDataset
from aorbench.env import EnvConfig, ViewpointPlanningVecEnv
from aorbench.errors import AorError, one_line
from aorbench.evaluate import EvalConfig, evaluate
from aorbench.nn import set_threads
from aorbench.policy import Policy
from aorbench.record import TrainingRecord
from aorbench.tracks import TrackSet
from benchmarks.definitions.catalog import get_entry
from benchmarks.running.grid import DatasetRef, RunSpec
from benchmarks.store.results import RunKey, policy_bytes, policy_from_bytes

PACKAGES = ("torch", "numpy", "pandas", "scipy", "gymnasium", "aorbench")


@dataclass(frozen=True)
class RunResult:
    """What a worker sends back: everything :func:`benchmarks.store.results.write_run` needs."""

    key: RunKey
    evaluation: pd.DataFrame
    curves: pd.DataFrame
    policy: bytes
    provenance: dict[str, Any]


@dataclass(frozen=True)
class RunFailure:
    """A run that raised: its key, the one-line error and the traceback."""

    key: RunKey
    error: str
    traceback: str


def git_commit() -> dict[str, Any]:
    """The commit of the code the driver runs and whether the work tree has changes."""
    repo = Path(__file__).resolve().parent.parent
    try:
        commit = subprocess.run(
            ["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True, text=True, check=True, timeout=30
        ).stdout.strip()
        status = subprocess.run(
            ["git", "-C", str(repo), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            check=True,
            timeout=30,
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}
    return {"commit": commit, "dirty": bool(status.strip())}


def _versions() -> dict[str, str | None]:
    versions: dict[str, str | None] = {"python": platform.python_version()}
    for package in PACKAGES:
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = None
    return versions


def _machine() -> dict[str, Any]:
    return {
        "node": platform.node(),
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "torch_threads": torch.get_num_threads(),
    }


# Worker side ---------------------------------------------------------------------------------------
_DATASETS: dict[str, BeliefDataset] = {}
"""The data set this worker process loaded, by content hash (one at a time)."""
_TRACKS: dict[tuple[str, str, str, float], TrackSet] = {}


def _dataset(ref: DatasetRef, given: BeliefDataset | None) -> BeliefDataset:
    if given is not None:
        dataset = given
    elif ref.hash in _DATASETS:
        dataset = _DATASETS[ref.hash]
    else:
        from data.registry import load_dataset

        dataset = load_dataset(ref.name, germs_dir=ref.germs_dir, **dict(ref.options))
        _DATASETS.clear()
        _DATASETS[dataset.hash] = dataset
    if dataset.hash != ref.hash:
        raise AorError(f"worker loaded data set {ref.name} with hash {dataset.hash[:8]}, the grid has {ref.hash[:8]}")
    return dataset


def _tracks(dataset: BeliefDataset, arm: str, split: str, belief_floor: float) -> TrackSet:
    key = (dataset.hash, arm, split, belief_floor)
    if key not in _TRACKS:
        if len(_TRACKS) > 8:
            _TRACKS.clear()
        _TRACKS[key] = TrackSet.from_dataset(dataset, arm, split, belief_floor=belief_floor)
    return _TRACKS[key]


def seed_everything(seed: int) -> None:
    """Seed the global generators too, for code that (wrongly) draws from them."""
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def execute_run(
    spec: RunSpec, dataset_ref: DatasetRef, code: dict[str, Any], dataset: BeliefDataset | None = None
) -> RunResult:
    """Train and evaluate one run, deterministically from its key; nothing is written. A run with
    an attached :attr:`~benchmarks.running.grid.RunSpec.trained` policy is only evaluated."""
    set_threads(1)
    key = spec.key
    dataset = _dataset(dataset_ref, dataset)
    entry = get_entry(key.method, spec.module)
    config = config_from_dict(entry.config_cls, spec.method_config)
    seed_everything(key.seed)
    eval_config = config_from_dict(EvalConfig, spec.eval_config)
    if spec.trained is not None:
        return _evaluate_trained(spec, dataset_ref, code, dataset, eval_config)
    record = TrainingRecord(show_progress=False)
    # An evaluation-only setting's run is validated as the run that trains its policy (common protocol).
    validation = eval_config if spec.validation_config is None else config_from_dict(EvalConfig, spec.validation_config)
    if eval_config.validate_every > 0 and entry.training_env is not None:
        record.set_validation(_validator(dataset, key.arm, validation), eval_config.validate_every)
    # CPU time beside wall time: on a shared machine a run's wall time measures the load as much as
    # the run; its process CPU time (one torch thread) is what an idle worker would take.
    started, started_cpu = time.perf_counter(), time.process_time()
    env = None
    if entry.training_env is not None:
        training = entry.training_env(config)
        env_config = dataclasses.replace(training.env, **spec.env_overrides)  # a setting's fields, if any
        tracks = _tracks(dataset, key.arm, "train", env_config.belief_floor)
        env = ViewpointPlanningVecEnv(tracks, env_config, num_envs=training.num_envs, seed=key.seed)
    policy = entry.train(env, config, key.seed, record)
    stored = policy_bytes(policy)
    if not entry.baseline:
        # The why-studies pick a planner on its final policy's validation score, never on the test
        # split: every learned run measures it once (an evaluation pass, about 1% of a run's time),
        # on the policy as stored (a copy: nothing it does can reach the test evaluation below).
        record.validate_final(_validator(dataset, key.arm, validation), policy_from_bytes(stored))
    record.close()
    train_time = time.perf_counter() - started - record.validation_seconds
    train_cpu = time.process_time() - started_cpu - record.validation_cpu_seconds
    started, started_cpu = time.perf_counter(), time.process_time()
    evaluation = evaluate(policy, _tracks(dataset, key.arm, "test", EnvConfig().belief_floor), eval_config).table
    eval_time = time.perf_counter() - started
    eval_cpu = time.process_time() - started_cpu
    provenance = _provenance(
        code,
        dataset_ref,
        dataset,
        wall={"train": train_time, "eval": eval_time, "validation": record.validation_seconds},
        cpu={"train": train_cpu, "eval": eval_cpu, "validation": record.validation_cpu_seconds},
    )
    return RunResult(key, evaluation, record.frame(), stored, provenance)


def _evaluate_trained(
    spec: RunSpec, dataset_ref: DatasetRef, code: dict[str, Any], dataset: BeliefDataset, eval_config: EvalConfig
) -> RunResult:
    """Evaluate the policy another run trained (:attr:`RunSpec.trained`) under this run's protocol.

    Nothing is trained, so the training times are 0 and the provenance names the run that trained
    the policy; the curves are that run's (its validation, if any, under the common protocol)."""
    assert spec.trained is not None and spec.trained_as is not None
    policy = policy_from_bytes(spec.trained.policy)
    started, started_cpu = time.perf_counter(), time.process_time()
    evaluation = evaluate(policy, _tracks(dataset, spec.key.arm, "test", EnvConfig().belief_floor), eval_config).table
    eval_time, eval_cpu = time.perf_counter() - started, time.process_time() - started_cpu
    provenance = _provenance(
        code,
        dataset_ref,
        dataset,
        wall={"train": 0.0, "eval": eval_time, "validation": 0.0},
        cpu={"train": 0.0, "eval": eval_cpu, "validation": 0.0},
    )
    provenance["trained_as"] = {"run": spec.trained_as.folder_name, "train_cpu_s": spec.trained.train_cpu_s}
    return RunResult(spec.key, evaluation, spec.trained.curves, spec.trained.policy, provenance)


def _provenance(
    code: dict[str, Any],
    dataset_ref: DatasetRef,
    dataset: BeliefDataset,
    *,
    wall: dict[str, float],
    cpu: dict[str, float],
) -> dict[str, Any]:
    return {
        "code": code,
        "packages": _versions(),
        "dataset": {"name": dataset_ref.name, "hash": dataset.hash},
        "machine": _machine(),
        "wall_time_s": wall,
        "cpu_time_s": cpu,
        "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


def _validator(dataset: BeliefDataset, arm: str, eval_config: EvalConfig) -> Callable[[Policy], dict[str, float]]:
    """Scores a policy on the validation split of ``arm`` under the run's protocol (its seeded
    starts and generator): accuracy at k = T and the mean over k = 1..T."""
    tracks = _tracks(dataset, arm, "val", EnvConfig().belief_floor)

    def validate(policy: Policy) -> dict[str, float]:
        table = evaluate(policy, tracks, eval_config).table
        return {"val_accuracy": table["accuracy"].iloc[-1], "val_mean_accuracy": table["accuracy"].iloc[1:].mean()}

    return validate


def _guarded(spec: RunSpec, dataset_ref: DatasetRef, code: dict[str, Any], dataset: BeliefDataset | None = None):
    try:
        return execute_run(spec, dataset_ref, code, dataset)
    except Exception as error:  # a failing run is reported; the rest of the grid goes on
        return RunFailure(spec.key, one_line(error), traceback.format_exc())


def _guarded_on_ray_node(spec: RunSpec, dataset_ref: DatasetRef, code: dict[str, Any], dataset: BeliefDataset):
    """:func:`_guarded` in a Ray task, with the Ray node it ran on in the provenance: the host name
    alone cannot tell the nodes of a cluster apart when several share a machine."""
    import ray

    outcome = _guarded(spec, dataset_ref, code, dataset)
    if isinstance(outcome, RunResult):
        machine = {**outcome.provenance["machine"], "ray_node_id": ray.get_runtime_context().get_node_id()}
        outcome = dataclasses.replace(outcome, provenance={**outcome.provenance, "machine": machine})
    return outcome


def _init_worker(driver_pid: int | None = None) -> None:
    """One torch thread; and in a pool worker, exit when the driver is gone (a SIGKILLed driver
    cannot shut its pool down, and an orphaned worker would wait for work forever)."""
    os.environ["OMP_NUM_THREADS"] = "1"
    set_threads(1)
    if driver_pid is not None:
        threading.Thread(target=_exit_with_driver, args=(driver_pid,), daemon=True).start()


def _exit_with_driver(driver_pid: int) -> None:
    while os.getppid() == driver_pid:
        time.sleep(1.0)
    os._exit(1)


# Executors -------------------------------------------------------------------------------------------
WORKER_STOP_S = 5.0
"""How long an interrupted grid waits for a terminated worker before it kills it."""


class LocalExecutor:
    """A process pool of ``workers`` processes (in the driver process when ``workers == 1``)."""

    name = "local"

    def __init__(self, workers: int) -> None:
        if workers < 1:
            raise AorError(f"--workers must be >= 1, got {workers}")
        self.workers = workers
        self.slots: int | None = workers
        """Runs that can go at once (the scheduling check's ``workers``)."""

    def run(
        self, specs: Sequence[RunSpec], dataset_ref: DatasetRef, dataset: BeliefDataset, code: dict[str, Any]
    ) -> Iterator[RunResult | RunFailure]:
        if self.workers == 1 or len(specs) <= 1:
            _init_worker()
            _DATASETS[dataset.hash] = dataset
            for spec in specs:
                yield _guarded(spec, dataset_ref, code)
            return
        context = multiprocessing.get_context("spawn")
        pool = concurrent.futures.ProcessPoolExecutor(
            max_workers=min(self.workers, len(specs)),
            mp_context=context,
            initializer=_init_worker,
            initargs=(os.getpid(),),
        )
        try:
            futures = [pool.submit(_guarded, spec, dataset_ref, code) for spec in specs]
            for future in concurrent.futures.as_completed(futures):
                yield future.result()
        except BaseException:
            # Interrupted (Ctrl-C, SIGTERM) or abandoned: drop the queued runs instead of finishing them,
            # and stop the running ones (their results would be thrown away; the grid redoes them), so the
            # driver exits, and releases the results folder's lock, at once.
            processes = list((getattr(pool, "_processes", None) or {}).values())
            pool.shutdown(wait=False, cancel_futures=True)
            for process in processes:
                with contextlib.suppress(OSError, ValueError, AttributeError):
                    process.terminate()
            for process in processes:  # a worker deaf to SIGTERM (inside a native call) is killed
                with contextlib.suppress(OSError, ValueError, AttributeError, AssertionError):
                    process.join(timeout=WORKER_STOP_S)
                    if process.is_alive():
                        process.kill()
            raise
        pool.shutdown()


class RayExecutor:
    """Ray tasks of one CPU each; ``address`` None starts a local instance of ``workers`` CPUs,
    otherwise the driver joins the cluster at ``address`` (``HOST:PORT`` of its head, as printed by
    ``ray start --head``) and every CPU of the cluster is a worker."""

    name = "ray"

    def __init__(self, workers: int | None, address: str | None) -> None:
        try:
            import ray
        except ImportError:
            raise AorError("--executor ray needs Ray: pip install 'aorbench[ray]'") from None
        if address and workers is not None:
            raise AorError("--workers sets a local Ray instance's CPUs; a cluster's are its nodes' --num-cpus")
        self.ray = ray
        self.workers = workers
        self.address = address
        self.slots: int | None = None
        """The cluster's CPUs, once connected: one run each (the scheduling check's ``workers``)."""

    def run(
        self, specs: Sequence[RunSpec], dataset_ref: DatasetRef, dataset: BeliefDataset, code: dict[str, Any]
    ) -> Iterator[RunResult | RunFailure]:
        ray = self.ray
        started_here = not ray.is_initialized()
        if started_here:
            options: dict[str, Any] = {
                "include_dashboard": False,
                "logging_level": "ERROR",
                "log_to_driver": False,
                "runtime_env": {"env_vars": {"OMP_NUM_THREADS": "1"}},
            }
            if self.address:
                check_address(self.address)  # ray.init would wait for minutes on an address nobody answers
                options["address"] = self.address
            elif self.workers:
                options["num_cpus"] = self.workers
            ray.init(**options)
        try:
            self.slots = int(ray.cluster_resources().get("CPU", 0)) or None
            remote = ray.remote(num_cpus=1, max_retries=0)(_guarded_on_ray_node)
            dataset_handle = ray.put(dataset)
            spec_of = {remote.remote(spec, dataset_ref, code, dataset_handle): spec for spec in specs}
            pending = list(spec_of)
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                try:
                    yield ray.get(ready[0])
                except Exception as error:  # the task's process died (e.g. out of memory)
                    message = f"ray task lost: {error}".splitlines()[0]
                    yield RunFailure(spec_of[ready[0]].key, message, traceback.format_exc())
        finally:
            if started_here:
                ray.shutdown()


ADDRESS_TIMEOUT_S = 10.0
"""How long ``--address`` may take to accept a TCP connection before the grid gives up (``ray.init``
itself would wait for minutes, holding the results folder's lock)."""


def check_address(address: str, timeout_s: float = ADDRESS_TIMEOUT_S) -> None:
    """Refuse (one line) a Ray ``--address`` that is malformed or where nothing accepts a TCP
    connection within ``timeout_s``. ``auto`` (Ray's own lookup of a local cluster) is left to Ray."""
    if address == "auto":
        return
    where = address.removeprefix("ray://")
    host, sep, port_text = where.rpartition(":")
    if not sep or not host or not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise AorError(f"--address {address!r} must be HOST:PORT (the head's, from ray start --head --port=PORT)")
    try:
        with socket.create_connection((host.strip("[]"), int(port_text)), timeout=timeout_s):
            pass
    except OSError as error:
        reason = "timed out" if isinstance(error, TimeoutError) else (error.strerror or str(error))
        raise AorError(
            f"--address {address}: no Ray head answers there within {timeout_s:g} s ({reason}); "
            "start one with ray start --head --port=PORT"
        ) from None


def make_executor(name: str, workers: int | None, address: str | None) -> LocalExecutor | RayExecutor:
    if name == "local":
        if address:
            raise AorError("--address applies to --executor ray only")
        return LocalExecutor(workers or default_workers())
    if name == "ray":
        return RayExecutor(workers, address)
    raise AorError(f"unknown executor {name!r} (choose from local, ray)")


def default_workers() -> int:
    """One worker per CPU this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1
