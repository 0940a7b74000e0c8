"""The results seam: the one module that writes and reads stored runs.

The running wing (:mod:`benchmarks.running`, ``replicate``, ``ablation``) writes through it; the
reporting wing (:mod:`benchmarks.reporting`, ``report``, ``compare``) reads through it
(:func:`read_results` -> :class:`StoredResults` holding :class:`ResultTables`). No other module
opens a run folder's files.

Layout (``root`` is the runs folder, ``results/runs`` by default)::

    results/
      runs/
        synth-1a2b3c4d__quick__td3_vtm__ours__left__s03/
          config.json       key fields, resolved method config, training env, eval config, profile
          evaluation.csv    k, accuracy, entropy, n_starts (k = 0..T)
          curves.csv        the TrainingRecord frame: step + metric columns (empty for baselines)
          policy.pt         the trained policy (aorbench.policy.save_policy format)
          provenance.json   git commit, package versions, data set hash, machine, wall times
          checksums.json    sha256 of every other file; written last
      all_runs.parquet, all_runs.csv    (export_tables: every run, tidy, for users' own analysis)

A run folder is built under a temporary name beside its final place and renamed into place
(``os.replace``) only when complete, so a killed writer leaves either nothing or a temporary
folder that is ignored and cleaned up. A folder whose checksums are missing or do not match is
corrupt: :func:`is_complete` logs it and answers False, so the harness redoes the run.

The folder name is derived from the :class:`RunKey`; the true names (a variant such as
``BL+SSDN+ER(c=0.3)``) are kept in ``config.json``, which is what every loader reads
(:func:`stored_config`).

Grid sessions: What each grid session cost, beside what ``--dry-run`` predicted: the report's scheduling check.

Run folders hold each run's own compute time. Two more records live beside them:

- ``RESULTS/estimates/DATASET-HASH8-PROFILE.json``: the last ``--dry-run``'s estimate of every run
  still to do (seconds, by run folder name) and of the grid's wall time on its workers;
- ``RESULTS/sessions.jsonl``: one line per grid session that ran to its end (an interrupted
  session leaves none; its finished runs are in their folders): wall time, workers, the compute of
  its runs, and the dry run's estimate for exactly those runs where one was made.

From them the report shows, per session, the wall time against the ideal ``compute / workers``
(longest-first scheduling with no idle worker and no serial tail gives a ratio near 1) and against
the estimate.
"""

from __future__ import annotations

import gzip
import hashlib
import io
import json
import logging
import os
import re
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, Protocol

import pandas as pd

from aorbench.errors import AorError
from aorbench.policy import Policy, load_policy, save_policy
from benchmarks.definitions import settings
from benchmarks.definitions.catalog import import_policy_types
from benchmarks.definitions.profiles import PROFILES

log = logging.getLogger(__name__)

DEFAULT_RESULTS = Path("results")
"""The results folder; runs live in its ``runs`` subfolder, the tidy tables beside it."""
RUNS_SUBFOLDER = "runs"

CONFIG_FILE = "config.json"
EVALUATION_FILE = "evaluation.csv"
CURVES_FILE = "curves.csv"
POLICY_FILE = "policy.pt"
PROVENANCE_FILE = "provenance.json"
CHECKSUMS_FILE = "checksums.json"
RUN_FILES = (CONFIG_FILE, EVALUATION_FILE, CURVES_FILE, POLICY_FILE, PROVENANCE_FILE)
"""Every file of a run folder besides ``checksums.json``, which lists their sha256."""

EVALUATION_COLUMNS = ("k", "accuracy", "entropy", "n_starts")
TEMP_PREFIX = ".partial-"
"""Run folders under construction start with this (followed by the writer's pid)."""

_SAFE = re.compile(r"[^A-Za-z0-9.=+-]+")


def safe_name(name: str) -> str:
    """``name`` using only ``[A-Za-z0-9._=+-]`` and never ``__`` (the folder-name separator).

    Runs of other characters (and underscores) become one ``-`` (``_`` between alphanumerics
    is kept when single). If anything changed, 6 hex digits of the name's sha256 are appended,
    so two names that sanitise alike (``BL(c=1)`` and ``BL[c=1]``) still get different folders:
    ``BL+SSDN+ER(c=0.3)`` -> ``BL+SSDN+ER-c=0.3-2f1c9e``.
    """
    if not name:
        raise ValueError("a run key field must not be empty")
    pieces = [_SAFE.sub("-", piece) for piece in name.split("_")]
    cleaned = "_".join(pieces)
    cleaned = re.sub(r"_{2,}", "-", cleaned).strip("-_") or "x"
    if cleaned == name:
        return name
    return f"{cleaned}-{hashlib.sha256(name.encode()).hexdigest()[:6]}"


@dataclass(frozen=True)
class RunKey:
    """What identifies one run: (data set, profile, method, variant, arm, seed).

    ``dataset_hash`` is the data set's full content hash; two runs on data sets that differ in a
    single belief have different keys and must never be compared.
    """

    dataset: str
    dataset_hash: str
    profile: str
    method: str
    variant: str
    arm: str
    seed: int

    @property
    def folder_name(self) -> str:
        """e.g. ``synth-1a2b3c4d__quick__td3_vtm__ours__left__s03`` (no timestamps)."""
        parts = (
            f"{safe_name(self.dataset)}-{safe_name(self.dataset_hash)[:8]}",
            safe_name(self.profile),
            safe_name(self.method),
            safe_name(self.variant),
            safe_name(self.arm),
            f"s{self.seed:02d}",
        )
        return "__".join(parts)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> RunKey:
        try:
            return cls(**{field.name: values[field.name] for field in fields(cls)})
        except (KeyError, TypeError) as error:
            raise AorError(f"malformed run key {values!r}: {error}") from None

    def __str__(self) -> str:
        return f"{self.method}/{self.variant} {self.arm} seed {self.seed} ({self.profile}, {self.dataset})"


KEY_FIELDS = tuple(field.name for field in fields(RunKey))


class CorruptRun(AorError):
    """A run folder exists but is partial, altered or unreadable."""


def run_folder(root: Path, key: RunKey) -> Path:
    return Path(root) / key.folder_name


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _write_json(path: Path, value: Any) -> None:
    path.write_text(json.dumps(value, indent=2, sort_keys=True, allow_nan=False) + "\n")


def _fsync_folder(folder: Path) -> None:
    for path in folder.iterdir():
        with open(path, "rb") as handle:
            os.fsync(handle.fileno())
    descriptor = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(descriptor)
    finally:
        os.close(descriptor)


def policy_bytes(policy: Policy) -> bytes:
    """The bytes :func:`~aorbench.policy.save_policy` writes for ``policy`` (so a worker can ship
    a trained policy to the driver without a shared file system)."""
    with tempfile.TemporaryDirectory(prefix="aorbench-policy-") as folder:
        path = Path(folder) / POLICY_FILE
        save_policy(policy, path)
        return path.read_bytes()


def policy_from_bytes(data: bytes) -> Policy:
    """The policy whose file holds ``data`` (the inverse of :func:`policy_bytes`)."""
    import_policy_types()
    with tempfile.TemporaryDirectory(prefix="aorbench-policy-") as folder:
        path = Path(folder) / POLICY_FILE
        path.write_bytes(data)
        return load_policy(path)


def write_run(
    root: Path,
    key: RunKey,
    *,
    config: dict[str, Any],
    evaluation: pd.DataFrame,
    curves: pd.DataFrame,
    policy: Policy | bytes,
    provenance: dict[str, Any],
) -> Path:
    """Write one run folder atomically and return its path.

    ``config`` is stored with the key fields added under ``"key"``; ``evaluation`` must have the
    columns ``k, accuracy, entropy, n_starts``; ``curves`` is the TrainingRecord frame (may be
    empty); ``policy`` is a Policy or the bytes of its policy file (:func:`policy_bytes`).
    An existing folder of the same key (a corrupt one being redone) is replaced.
    """
    root = Path(root)
    missing = [column for column in EVALUATION_COLUMNS if column not in evaluation.columns]
    if missing:
        raise ValueError(f"evaluation table lacks columns {missing}")
    if "key" in config:
        raise ValueError("config must not contain 'key': write_run adds the key fields itself")
    root.mkdir(parents=True, exist_ok=True)
    final = run_folder(root, key)
    staging = Path(tempfile.mkdtemp(prefix=f"{TEMP_PREFIX}{os.getpid()}-{final.name}.", dir=root))
    try:
        _write_json(staging / CONFIG_FILE, {"key": key.as_dict(), **config})
        evaluation.loc[:, list(EVALUATION_COLUMNS)].to_csv(staging / EVALUATION_FILE, index=False)
        if curves.columns.empty:  # a baseline logs nothing: keep the header of the step column
            curves = pd.DataFrame({"step": pd.Series(dtype="int64")})
        curves.to_csv(staging / CURVES_FILE, index=False)
        if isinstance(policy, bytes):
            (staging / POLICY_FILE).write_bytes(policy)
        else:
            save_policy(policy, staging / POLICY_FILE)
        _write_json(staging / PROVENANCE_FILE, provenance)
        _write_json(staging / CHECKSUMS_FILE, {name: _sha256(staging / name) for name in RUN_FILES})
        _fsync_folder(staging)
        if final.exists():
            # os.replace cannot replace a non-empty folder: move the old one aside first. A crash
            # between the two renames leaves no folder for this key, so the run is redone.
            doomed = Path(tempfile.mkdtemp(prefix=f"{TEMP_PREFIX}{os.getpid()}-old-{final.name}.", dir=root))
            os.replace(final, doomed / final.name)
            os.replace(staging, final)
            shutil.rmtree(doomed, ignore_errors=True)
        else:
            os.replace(staging, final)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return final


def verify_folder(folder: Path) -> RunKey:
    """The key of a complete run folder; :class:`CorruptRun` naming what is wrong otherwise."""
    folder = Path(folder)
    try:
        checksums = json.loads((folder / CHECKSUMS_FILE).read_text())
    except FileNotFoundError:
        raise CorruptRun(f"run folder {folder} is partial: no {CHECKSUMS_FILE}") from None
    except (OSError, ValueError) as error:
        raise CorruptRun(f"run folder {folder} has an unreadable {CHECKSUMS_FILE}: {error}") from None
    if not isinstance(checksums, dict) or sorted(checksums) != sorted(RUN_FILES):
        raise CorruptRun(f"run folder {folder}: {CHECKSUMS_FILE} does not list exactly {', '.join(RUN_FILES)}")
    for name, expected in checksums.items():
        path = folder / name
        if not path.is_file():
            raise CorruptRun(f"run folder {folder} lacks {name}")
        if _sha256(path) != expected:
            raise CorruptRun(f"run folder {folder}: {name} does not match its checksum")
    try:
        key = RunKey.from_dict(stored_config(folder)["key"])
    except (ValueError, KeyError, TypeError) as error:
        raise CorruptRun(f"run folder {folder}: {CONFIG_FILE} has no valid key ({error})") from None
    try:  # it verifies, yet it must also parse: the report and the estimates read it
        provenance = json.loads((folder / PROVENANCE_FILE).read_text())
    except (OSError, ValueError) as error:
        raise CorruptRun(f"run folder {folder}: {PROVENANCE_FILE} does not parse ({error})") from None
    if not isinstance(provenance, dict):
        raise CorruptRun(f"run folder {folder}: {PROVENANCE_FILE} is not a JSON object")
    times = provenance.get("wall_time_s")
    if not isinstance(times, dict) or not all(isinstance(times.get(part), int | float) for part in ("train", "eval")):
        raise CorruptRun(f"run folder {folder}: {PROVENANCE_FILE} has no wall_time_s of train and eval")
    with open(folder / EVALUATION_FILE) as handle:
        header = handle.readline().strip().split(",")
    if not set(EVALUATION_COLUMNS) <= set(header):
        raise CorruptRun(f"run folder {folder}: {EVALUATION_FILE} lacks the columns {', '.join(EVALUATION_COLUMNS)}")
    if key.folder_name != folder.name:
        raise CorruptRun(f"run folder {folder} holds the run {key.folder_name}")
    return key


def is_complete(root: Path, key: RunKey) -> bool:
    """True if the run's folder exists and verifies; a corrupt folder is logged and gives False."""
    folder = run_folder(root, key)
    if not folder.exists():
        return False
    try:
        verify_folder(folder)
    except CorruptRun as error:
        log.warning("%s; it will be redone", error)
        return False
    return True


def run_folders(root: Path) -> list[Path]:
    """Every run folder under ``root`` (complete or not), sorted; temporary folders excluded."""
    root = Path(root)
    if not root.is_dir():
        return []
    return sorted(path for path in root.iterdir() if path.is_dir() and not path.name.startswith("."))


def list_runs(root: Path) -> list[RunKey]:
    """Keys of every complete run under ``root``; corrupt folders are logged and skipped."""
    keys = []
    for folder in run_folders(root):
        try:
            keys.append(verify_folder(folder))
        except CorruptRun as error:
            log.warning("skipping %s", error)
    return keys


def remove_stale_partials(root: Path) -> list[Path]:
    """Delete temporary folders left by writers that are no longer running; return them."""
    removed = []
    root = Path(root)
    if not root.is_dir():
        return removed
    for path in root.iterdir():
        if not path.name.startswith(TEMP_PREFIX):
            continue
        pid_text = path.name[len(TEMP_PREFIX) :].split("-", 1)[0]
        if pid_text.isdigit() and _process_alive(int(pid_text)):
            continue
        shutil.rmtree(path, ignore_errors=True)
        removed.append(path)
    return removed


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _checked_folder(root: Path, key: RunKey) -> Path:
    folder = run_folder(root, key)
    if not folder.exists():
        raise AorError(f"no stored run {key} under {root}")
    verify_folder(folder)
    return folder


def stored_config(folder: Path) -> dict[str, Any]:
    """The ``config.json`` of a run folder as stored (the one place it is read; not verified:
    :func:`load_run_config` verifies first)."""
    return json.loads((folder / CONFIG_FILE).read_text())


def load_run_config(root: Path, key: RunKey) -> dict[str, Any]:
    """The stored ``config.json`` of a complete run (with its ``key`` entry)."""
    return stored_config(_checked_folder(root, key))


@dataclass(frozen=True)
class StoredTraining:
    """What a complete run's training left: its stored config, curves, provenance and the bytes
    of its policy file (read after one verification of the folder)."""

    config: dict[str, Any]
    curves: pd.DataFrame
    provenance: dict[str, Any]
    policy: bytes


def load_run_training(root: Path, key: RunKey) -> StoredTraining | None:
    """The training of a complete run, or None if it has no folder or its folder is corrupt (logged,
    as :func:`is_complete` does): the folder is verified once, then its files are read."""
    folder = run_folder(root, key)
    if not is_complete(root, key):
        return None
    return StoredTraining(
        config=stored_config(folder),
        curves=pd.read_csv(folder / CURVES_FILE),
        provenance=json.loads((folder / PROVENANCE_FILE).read_text()),
        policy=(folder / POLICY_FILE).read_bytes(),
    )


def load_run_policy(root: Path, key: RunKey) -> Policy:
    """The trained policy of a complete run (its policy type must be importable: the harness's
    catalog imports every registered method and the baselines)."""
    folder = _checked_folder(root, key)
    import_policy_types()
    return load_policy(folder / POLICY_FILE)


def load_runs(root: Path) -> pd.DataFrame:
    """Every complete run as a tidy table, one row per run and k.

    Columns: the :class:`RunKey` fields (``dataset, dataset_hash, profile, method, variant, arm,
    seed``), then ``k, accuracy, entropy, n_starts``, then ``train_time_s, eval_time_s,
    wall_time_s`` (train + eval) and ``train_cpu_s, eval_cpu_s`` (the process's CPU time; NaN for
    runs stored before it was recorded). Rows are sorted by the key fields and k. Runs of several data
    set hashes are returned as they are; :func:`require_one_dataset` refuses such a mix.
    """
    frames = []
    for key in list_runs(root):
        folder = run_folder(root, key)
        table = pd.read_csv(folder / EVALUATION_FILE)
        provenance = json.loads((folder / PROVENANCE_FILE).read_text())
        for name, value in key.as_dict().items():
            table[name] = value
        table["train_time_s"] = float(provenance["wall_time_s"]["train"])
        table["eval_time_s"] = float(provenance["wall_time_s"]["eval"])
        cpu = provenance.get("cpu_time_s", {})
        table["train_cpu_s"] = float(cpu.get("train", float("nan")))
        table["eval_cpu_s"] = float(cpu.get("eval", float("nan")))
        frames.append(table)
    columns = [
        *KEY_FIELDS,
        *EVALUATION_COLUMNS,
        "train_time_s",
        "eval_time_s",
        "wall_time_s",
        "train_cpu_s",
        "eval_cpu_s",
    ]
    if not frames:
        return pd.DataFrame({column: pd.Series(dtype=_DTYPES.get(column, "float64")) for column in columns})
    table = pd.concat(frames, ignore_index=True)
    table["wall_time_s"] = table["train_time_s"] + table["eval_time_s"]
    return table.loc[:, columns].sort_values([*KEY_FIELDS, "k"], kind="stable").reset_index(drop=True)


_DTYPES = {
    "dataset": "object",
    "dataset_hash": "object",
    "profile": "object",
    "method": "object",
    "variant": "object",
    "arm": "object",
    "seed": "int64",
    "k": "int64",
    "n_starts": "int64",
    "step": "int64",
    "metric": "object",
}


def load_curves(root: Path) -> pd.DataFrame:
    """Every complete run's training curves in LONG form.

    Columns: the :class:`RunKey` fields, ``step``, ``metric`` (a TrainingRecord column name, e.g.
    ``episode_reward``), ``value``. Missing values (a metric not logged at a step) are dropped.
    Runs without curves (baselines) contribute no rows.
    """
    frames = []
    for key in list_runs(root):
        wide = pd.read_csv(run_folder(root, key) / CURVES_FILE)
        if wide.empty or len(wide.columns) < 2:
            continue
        long = _long_curve(wide)
        for name, value in key.as_dict().items():
            long[name] = value
        frames.append(long)
    columns = [*KEY_FIELDS, "step", "metric", "value"]
    if not frames:
        return pd.DataFrame({column: pd.Series(dtype=_DTYPES.get(column, "float64")) for column in columns})
    table = pd.concat(frames, ignore_index=True).loc[:, columns]
    return table.sort_values([*KEY_FIELDS, "metric", "step"], kind="stable").reset_index(drop=True)


def _long_curve(wide: pd.DataFrame) -> pd.DataFrame:
    """One run's wide curve (a ``step`` column, one column per metric) as long rows (step, metric,
    value), the unlogged (NaN) values dropped: the form of :func:`load_curves` and a report's data."""
    return wide.melt(id_vars="step", var_name="metric", value_name="value").dropna(subset=["value"])


def require_one_dataset(runs: pd.DataFrame, where: str = "the results") -> tuple[str, str]:
    """The single (data set, hash) of a :func:`load_runs` table; AorError if several are mixed."""
    pairs = runs.loc[:, ["dataset", "dataset_hash"]].drop_duplicates()
    if len(pairs) == 0:
        raise AorError(f"{where} hold no complete runs")
    if len(pairs) > 1:
        counts = runs.groupby(["dataset", "dataset_hash"]).size()
        listing = ", ".join(f"{name}-{digest[:8]}" for name, digest in counts.index)
        raise AorError(f"{where} mix results of different data sets ({listing}); keep one data set per results folder")
    dataset, digest = pairs.iloc[0]
    return str(dataset), str(digest)


def export_tables(root: Path, out_dir: Path | None = None) -> list[Path]:
    """Write ``all_runs.parquet`` / ``all_runs.csv`` (:func:`load_runs`) and ``all_curves.parquet``
    / ``all_curves.csv`` (:func:`load_curves`) into ``out_dir`` (default: beside ``root``, i.e.
    ``results/``); return the paths. Each file is written under a temporary name, then renamed."""
    root = Path(root)
    out_dir = Path(out_dir) if out_dir is not None else root.parent
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for stem, table in (("all_runs", load_runs(root)), ("all_curves", load_curves(root))):
        for suffix in (".parquet", ".csv"):
            path = out_dir / f"{stem}{suffix}"
            staging = path.with_name(f".{path.name}.tmp")
            if suffix == ".parquet":
                table.to_parquet(staging, index=False)
            else:
                table.to_csv(staging, index=False)
            os.replace(staging, path)
            written.append(path)
    return written


# Grid sessions and dry-run estimates -----------------------------------------------------------------
ESTIMATES_SUBFOLDER = "estimates"
SESSIONS_FILE = "sessions.jsonl"
SESSION_COLUMNS = (
    "started_utc",
    "dataset",
    "dataset_hash",
    "profile",
    "executor",
    "workers",
    "runs",
    "failed",
    "wall_s",
    "compute_s",
    "longest_run_s",
    "estimated_wall_s",
)


def estimate_path(results: Path, dataset: str, dataset_hash: str, profile: str) -> Path:
    return Path(results) / ESTIMATES_SUBFOLDER / f"{dataset}-{dataset_hash[:8]}-{profile}.json"


def write_estimate(path: Path, workers: int, per_run_s: dict[str, float], wall_s: float) -> None:
    """Store a dry run's estimate (a temporary name, then rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    staging = path.with_name(f".{path.name}.tmp")
    staging.write_text(json.dumps({"workers": workers, "wall_s": wall_s, "runs": per_run_s}, indent=2, sort_keys=True))
    os.replace(staging, path)


def estimated_runs(path: Path) -> dict[str, float]:
    """Per-run estimates of the last dry run (folder name -> seconds); empty if there was none."""
    try:
        return {str(name): float(seconds) for name, seconds in json.loads(path.read_text())["runs"].items()}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return {}


def append_session(results: Path, record: dict[str, Any]) -> None:
    """Append one session line (a single write of one line, flushed to disk)."""
    unknown = set(record) - set(SESSION_COLUMNS)
    if unknown:
        raise ValueError(f"unknown session fields {sorted(unknown)}")
    path = Path(results) / SESSIONS_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    line = json.dumps({name: record.get(name) for name in SESSION_COLUMNS}, sort_keys=True) + "\n"
    with open(path, "a") as handle:
        handle.write(line)
        handle.flush()
        os.fsync(handle.fileno())


SCHEDULING_GOAL = 1.1
"""A grid session's wall time should stay within this factor of its floor (:func:`scheduling_ratio`)."""


def scheduling_floor(session: Mapping[str, Any]) -> float | None:
    """The least wall time a session's runs allow: max(compute_s / workers, longest_run_s), the
    runs' own seconds spread evenly over the workers, or the longest run where it is longer; None
    without a worker count."""
    workers = session.get("workers")
    if not workers or pd.isna(workers) or workers <= 0:
        return None
    return max(float(session["compute_s"]) / float(workers), float(session["longest_run_s"]))


def scheduling_ratio(session: Mapping[str, Any]) -> float | None:
    """A finished session's wall time over its :func:`scheduling_floor` (1.0 is perfect; idle
    workers, a serial tail and the executor's own overhead push it up); None without a floor."""
    floor = scheduling_floor(session)
    return float(session["wall_s"]) / floor if floor else None


def load_sessions(results: Path) -> pd.DataFrame:
    """Every recorded session, oldest first; lines that do not parse (a torn last line) are skipped."""
    path = Path(results) / SESSIONS_FILE
    rows = []
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                row = json.loads(line)
            except ValueError:
                continue
            if isinstance(row, dict):
                rows.append({name: row.get(name) for name in SESSION_COLUMNS})
    return pd.DataFrame(rows, columns=list(SESSION_COLUMNS))


# The data model of stored runs ----------------------------------------------------------------------
class Configuration(Protocol):
    """Anything naming one resolved configuration (a study entry, a claim's group)."""

    method: str
    variant: str


CurvesByRun = dict[tuple[str, str, str], dict[int, pd.DataFrame]]
"""(method, variant, arm) -> seed -> that run's training curve (index: step; one column per metric)."""


@dataclass(frozen=True)
class ResultTables:
    """The runs of one data set and profile: the :func:`~benchmarks.store.results.load_runs` table (one
    row per run and k) and each run's training curve, wide (:meth:`from_long` takes the long form
    of :func:`~benchmarks.store.results.load_curves`)."""

    runs: pd.DataFrame
    curves: CurvesByRun
    _runs_by: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        by = {key: frame for key, frame in self.runs.groupby(["method", "variant", "arm"], sort=False)}
        object.__setattr__(self, "_runs_by", by)

    @classmethod
    def from_long(cls, runs: pd.DataFrame, curves: pd.DataFrame) -> ResultTables:
        """From long curves (columns method, variant, arm, seed, step, metric, value)."""
        wide: CurvesByRun = {}
        for (method, variant, arm, seed), frame in curves.groupby(["method", "variant", "arm", "seed"], sort=True):
            table = frame.pivot_table(index="step", columns="metric", values="value", aggfunc="first")
            wide.setdefault((method, variant, arm), {})[int(seed)] = table.rename_axis(columns=None)
        return cls(runs, wide)

    def runs_of(self, config: Configuration, arm: str) -> pd.DataFrame:
        """Rows of one resolved configuration (anything with ``method`` and ``variant``) on ``arm``."""
        return self._runs_by.get((config.method, config.variant, arm), self.runs.iloc[:0])

    def curves_of(self, config: Configuration, arm: str) -> dict[int, pd.DataFrame]:
        """Seed -> training curve of one resolved configuration on ``arm`` ({} if none is stored)."""
        return self.curves.get((config.method, config.variant, arm), {})

    @property
    def arms(self) -> list[str]:
        return sorted(set(self.runs["arm"]))


# Reading a results folder (what the report and compare read) -------------------------------------------------------
@dataclass(frozen=True)
class StoredResults:
    """The verified runs of one data set and one profile, and what they were made with."""

    runs_root: Path
    results_folder: Path
    dataset: str
    dataset_hash: str
    profile: str
    other_profiles: tuple[str, ...]
    tables: ResultTables
    configs: dict[RunKey, dict[str, Any]] = field(repr=False)
    provenance: pd.DataFrame = field(repr=False)
    """One row per run: commit, dirty, machine, package:<name> columns."""

    @property
    def arms(self) -> list[str]:
        return self.tables.arms


def _runs_root(results_root: Path) -> Path:
    """``results_root/runs`` if it exists (a results folder), else ``results_root`` (a runs folder)."""
    nested = Path(results_root) / RUNS_SUBFOLDER
    return nested if nested.is_dir() else Path(results_root)


def _provenance_row(provenance: dict[str, Any]) -> dict[str, Any]:
    code = provenance.get("code", {})
    machine = provenance.get("machine", {})
    row = {
        "commit": code.get("commit") or "unknown",
        "dirty": code.get("dirty"),
        "machine": f"{machine.get('node', '?')}: {machine.get('platform', '?')}, {machine.get('cpu_count', '?')} CPUs",
    }
    for package, version in sorted(provenance.get("packages", {}).items()):
        row[f"package:{package}"] = version
    return row


def read_curves(runs_root: Path, keys: Sequence[RunKey], metrics: Sequence[str]) -> CurvesByRun:
    """The columns ``metrics`` of the (verified) runs' training curves, wide, by run. Reading only
    what the report uses keeps a rebuild of paper-sized results (thousands of logged iterations
    per run) to seconds."""
    wanted = set(metrics)
    curves: CurvesByRun = {}
    for key in keys:
        text = (run_folder(runs_root, key) / CURVES_FILE).read_text()
        columns = [column for column in text.split("\n", 1)[0].split(",") if column in wanted]
        if columns:
            frame = pd.read_csv(io.StringIO(text), usecols=["step", *columns], index_col="step")
            curves.setdefault((key.method, key.variant, key.arm), {})[key.seed] = frame
    return curves


def read_results(results_root: Path, profile: str | None = None, curve_metrics: Sequence[str] = ()) -> StoredResults:
    """Verify every run folder and load one profile's runs (with the training-curve columns
    ``curve_metrics``); AorError (one line) on bad input."""
    data = reference_data_folder(results_root)
    if data is not None and not (Path(results_root) / RUNS_SUBFOLDER).is_dir():
        return read_reference_data(data, profile)  # a report folder: rebuilt from the data beside it
    runs_root = _runs_root(results_root)
    folders = run_folders(runs_root)
    if not folders:
        raise AorError(f"no stored runs under {runs_root} (run python -m benchmarks.replicate first)")
    keys, corrupt = [], []
    for folder in folders:
        try:
            keys.append(verify_folder(folder))
        except CorruptRun as error:
            corrupt.append(str(error))
    if corrupt:
        listing = "; ".join(corrupt)
        raise AorError(
            f"{len(corrupt)} corrupt run folder{'s' if len(corrupt) != 1 else ''} under {runs_root}: {listing}; "
            "rerun python -m benchmarks.replicate to redo them"
        )
    runs = load_runs(runs_root)
    dataset, digest = require_one_dataset(runs, where=str(runs_root))
    present = set(runs["profile"])
    known = [name for name in PROFILES if name in present]
    stored = known + sorted(present - set(known))
    if profile is None:
        profile = (known or stored)[-1]
    elif profile not in stored:
        raise AorError(f"no runs of profile {profile!r} under {runs_root} (stored: {', '.join(stored)})")
    keys = [key for key in keys if key.profile == profile]
    configs, provenance_rows = {}, []
    for key in keys:
        folder = run_folder(runs_root, key)
        configs[key] = stored_config(folder)
        provenance_rows.append(_provenance_row(json.loads((folder / PROVENANCE_FILE).read_text())))
    return StoredResults(
        runs_root=runs_root,
        results_folder=runs_root.parent if runs_root.name == RUNS_SUBFOLDER else runs_root,
        dataset=dataset,
        dataset_hash=digest,
        profile=profile,
        other_profiles=tuple(name for name in stored if name != profile),
        tables=ResultTables(
            runs[runs["profile"] == profile].reset_index(drop=True),
            read_curves(runs_root, keys, curve_metrics),
        ),
        configs=configs,
        provenance=pd.DataFrame(provenance_rows),
    )


# A report's own data: the per-seed tables it was built from ---------------------------------------
REFERENCE_DATA = "data"
"""``REPORT/data/``: what a report was built from, compressed, so that it can be rebuilt (and any
verdict recomputed) on a machine that never had the run folders: ``runs.csv.gz`` (the
:func:`load_runs` table of the reported profile), ``curves.csv.gz`` (the training-curve columns the
report reads, long: key fields, step, metric, value), ``configs.jsonl.gz`` (one line per run: its
key and stored config) and ``provenance.jsonl.gz`` (one line per run: commit, machine, packages),
with ``sessions.jsonl`` copied where the results folder has one. The trained policies are not in
it: a rebuild from it reads TD3 fig. 7 as not run and leaves out DQL's Q diagnostics (both read a
stored policy); the Gymnasium studies' runs are not in it either."""
_DATA_FILES = ("runs.csv.gz", "curves.csv.gz", "configs.jsonl.gz", "provenance.jsonl.gz")


def _gzip(text: str) -> bytes:
    return gzip.compress(text.encode(), mtime=0)  # mtime 0: the same data give the same bytes


def reference_data(stored: StoredResults) -> dict[str, bytes]:
    """The files of :data:`REFERENCE_DATA` (relative path -> bytes) for ``stored``."""
    runs = stored.tables.runs.to_csv(index=False, lineterminator="\n")
    long = [
        _long_curve(frame.reset_index()).assign(method=method, variant=variant, arm=arm, seed=seed)
        for (method, variant, arm), by_seed in sorted(stored.tables.curves.items())
        for seed, frame in sorted(by_seed.items())
    ]
    columns = ["method", "variant", "arm", "seed", "step", "metric", "value"]
    curves = pd.concat(long, ignore_index=True).loc[:, columns] if long else pd.DataFrame(columns=columns)
    curves = curves.sort_values(["method", "variant", "arm", "seed", "metric", "step"], kind="stable")
    keys = list(stored.configs)
    configs = "".join(
        json.dumps({"key": key.as_dict(), "config": stored.configs[key]}, sort_keys=True) + "\n" for key in keys
    )
    provenance = "".join(json.dumps(row, sort_keys=True) + "\n" for row in stored.provenance.to_dict("records"))
    files = {
        f"{REFERENCE_DATA}/runs.csv.gz": _gzip(runs),
        f"{REFERENCE_DATA}/curves.csv.gz": _gzip(curves.to_csv(index=False, lineterminator="\n")),
        f"{REFERENCE_DATA}/configs.jsonl.gz": _gzip(configs),
        f"{REFERENCE_DATA}/provenance.jsonl.gz": _gzip(provenance),
    }
    sessions = stored.results_folder / SESSIONS_FILE
    if sessions.is_file():
        files[f"{REFERENCE_DATA}/{SESSIONS_FILE}"] = sessions.read_bytes()
    return files


def reference_data_folder(root: Path) -> Path | None:
    """``root/data`` (a report folder) or ``root`` itself when it holds a report's data; else None."""
    for folder in (Path(root) / REFERENCE_DATA, Path(root)):
        if all((folder / name).is_file() for name in _DATA_FILES):
            return folder
    return None


def _read_lines(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in gzip.decompress(path.read_bytes()).decode().splitlines() if line]


def read_reference_data(folder: Path, profile: str | None = None) -> StoredResults:
    """A report's :data:`REFERENCE_DATA` read back as the :class:`StoredResults` it was built from
    (no run folders: ``runs_root`` is the data folder, where no policy is stored)."""
    folder = Path(folder)
    try:
        runs = pd.read_csv(folder / "runs.csv.gz", dtype=_DTYPES)
        curves = pd.read_csv(folder / "curves.csv.gz", dtype=_DTYPES)
        configs = {RunKey.from_dict(line["key"]): line["config"] for line in _read_lines(folder / "configs.jsonl.gz")}
        provenance = pd.DataFrame(_read_lines(folder / "provenance.jsonl.gz"))
        dataset, digest = require_one_dataset(runs, where=str(folder))
        (stored_profile,) = set(runs["profile"])
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise AorError(f"the report data under {folder} cannot be read ({error!r}); rebuild it from the runs") from None
    if profile is not None and profile != stored_profile:
        raise AorError(f"no runs of profile {profile!r} in the report data under {folder} (stored: {stored_profile})")
    return StoredResults(
        runs_root=folder,
        results_folder=folder,
        dataset=dataset,
        dataset_hash=digest,
        profile=stored_profile,
        other_profiles=(),
        tables=ResultTables.from_long(runs, curves),
        configs=configs,
        provenance=provenance,
    )


# Failed runs and the evaluation protocol (read by the report) ---------------------------------------
FAILURES_SUBFOLDER = "failures"
"""``RESULTS/failures/<run folder name>.log``: the grid's record of a run that raised: the key as
``str(RunKey)`` ("method/variant arm seed N (profile, dataset)") on the first line, then the
traceback. The file name carries the data set hash's first 8 characters."""
_FAILED_KEY = re.compile(
    r"^(?P<method>[^/\s]+)/(?P<variant>.+) (?P<arm>\S+) seed (?P<seed>\d+) \((?P<profile>[^,]+), (?P<dataset>[^)]*)\)$"
)


@dataclass(frozen=True)
class RunFailureRecord:
    """A run that failed and has not succeeded since."""

    key: RunKey
    """Its key; ``dataset_hash`` holds only the hash's first 8 characters (all the log keeps)."""
    error: str
    """The last line of the traceback (the exception and its message)."""
    log: Path

    def of(self, dataset_hash: str, profile: str) -> bool:
        """Whether the failed run belongs to the results of this data set and profile."""
        return (
            bool(self.key.dataset_hash)
            and dataset_hash.startswith(self.key.dataset_hash)
            and self.key.profile == profile
        )


def _failed_key(log: Path, first_line: str) -> RunKey:
    """The key of a failure log, from its first line and its file name ("?" fields where unreadable)."""
    match = _FAILED_KEY.match(first_line.strip())
    digest = log.stem.split("__", 1)[0].rsplit("-", 1)[-1] if "__" in log.stem else ""
    if match is None:
        return RunKey("?", digest, "?", "?", log.stem, "?", -1)
    return RunKey(
        match["dataset"], digest, match["profile"], match["method"], match["variant"], match["arm"], int(match["seed"])
    )


def read_failures(results_folder: Path, runs_root: Path | None = None) -> list[RunFailureRecord]:
    """Every failure log under ``results_folder/failures`` whose run has no complete folder (the
    grid retries a failed run on its next call; once it succeeds its old log no longer counts),
    sorted by file name. An unreadable log is kept, under "?" fields, rather than dropped."""
    folder = Path(results_folder) / FAILURES_SUBFOLDER
    runs_root = Path(runs_root) if runs_root is not None else Path(results_folder) / RUNS_SUBFOLDER
    records = []
    for log in sorted(folder.glob("*.log")) if folder.is_dir() else []:
        stored = runs_root / log.stem
        if stored.is_dir():
            try:
                verify_folder(stored)
                continue
            except CorruptRun:
                pass
        lines = log.read_text(errors="replace").splitlines()
        error = next((line.strip() for line in reversed(lines[1:]) if line.strip()), "no traceback stored")
        records.append(RunFailureRecord(_failed_key(log, lines[0] if lines else ""), error, log))
    return records


PROTOCOL_FREE_FIELDS = ("seed", "repeats", "validate_every")
"""Fields of a stored ``eval_config`` that may differ between runs of one protocol: the run's
seed, the passes a stochastic baseline is averaged over (``repeats``: the random baselines take
20) and the validation curve's period during training (the test evaluation does not see it)."""


def require_one_protocol(configs: dict[RunKey, dict[str, Any]], where: str = "the results") -> None:
    """AorError (one line) if the runs' stored evaluation configs differ beyond the run seed: a
    report over runs scored under different protocols (``--set eval.*``) would compare apples
    with oranges."""
    by_setting: dict[str, dict[str, list[RunKey]]] = {}
    for key, config in configs.items():
        protocol = {k: v for k, v in (config.get("eval_config") or {}).items() if k not in PROTOCOL_FREE_FIELDS}
        # A protocol-study setting (``ours@first-frame``) changes the protocol on purpose: its runs
        # are held to their own setting's protocol, the common runs to the common one.
        setting = key.variant.partition(settings.MARK)[2]
        by_setting.setdefault(setting, {}).setdefault(json.dumps(protocol, sort_keys=True), []).append(key)
    seen = next((group for group in by_setting.values() if len(group) > 1), None)
    if seen is None:
        return
    protocols = [json.loads(text) for text in seen]
    differing = sorted({name for p in protocols for name in p if len({json.dumps(q.get(name)) for q in protocols}) > 1})
    first, second = (keys[0] for keys in list(seen.values())[:2])
    raise AorError(
        f"{where} mix {len(seen)} evaluation protocols (eval.{', eval.'.join(differing)} differ, e.g. "
        f"{first.folder_name} and {second.folder_name}): report each from its own --results folder"
    )
