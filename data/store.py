"""The one on-disk form of every data set, its content hash and the build cache.

A data set is a frames table (one row per frame: track, frame, position, label, arm, split), a
float32 belief matrix (frames x M, each row a classifier's softmax) and a JSON manifest. The
content hash is a SHA-256 over a canonical byte form of the table and the matrix, so it does not
depend on how the files were encoded; every result records it.

Builds are cached under ``data/cache/<source>-<key>/`` where the key hashes the source name and
its config; a folder is written under a temporary name and renamed into place only when complete,
and its content hash is verified on load, so an interrupted build never loads as valid.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from aorbench.config import config_to_dict
from aorbench.errors import DataError

log = logging.getLogger(__name__)

FORMAT_VERSION = 1
FRAME_COLUMNS = ("track", "frame", "position", "label", "arm", "split")
ARMS = ("left", "right")
SPLITS = ("train", "val", "test")
ROW_SUM_TOLERANCE = 1e-3
CACHE_ENV_VAR = "AORBENCH_DATA_CACHE"


def cache_root() -> Path:
    """Where built data sets live: ``$AORBENCH_DATA_CACHE`` or ``data/cache`` of this checkout."""
    override = os.environ.get(CACHE_ENV_VAR)
    return Path(override) if override else Path(__file__).resolve().parent / "cache"


@dataclass(frozen=True)
class BeliefDataset:
    """Frames, their classifier beliefs and a manifest; validated on construction.

    ``frames`` is sorted by (track, frame); ``beliefs[i]`` belongs to ``frames.iloc[i]``. Track
    ids are unique over the whole data set (a track belongs to one arm and one split).
    """

    frames: pd.DataFrame
    beliefs: np.ndarray
    manifest: dict[str, Any] = field(default_factory=dict)
    #: Files saved beside the data set but outside its hash (e.g. a contact-sheet PNG).
    extras: dict[str, bytes] = field(default_factory=dict, repr=False, compare=False)
    #: The folder it was loaded from, if any (extras are read from there).
    folder: Path | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        frames, beliefs = validate(self.frames, self.beliefs)
        object.__setattr__(self, "frames", frames)
        object.__setattr__(self, "beliefs", beliefs)
        manifest = dict(self.manifest)
        manifest.setdefault("hash", content_hash(frames, beliefs))
        object.__setattr__(self, "manifest", manifest)

    @property
    def hash(self) -> str:
        return self.manifest["hash"]

    @property
    def name(self) -> str:
        return self.manifest.get("source", "unnamed")

    @property
    def n_classes(self) -> int:
        return self.beliefs.shape[1]

    def rows(self, arm: str, split: str) -> np.ndarray:
        """Indices of the frames of one arm and split, in (track, frame) order."""
        if arm not in ARMS:
            raise DataError(f"unknown arm {arm!r} (choose from {', '.join(ARMS)})")
        if split not in SPLITS:
            raise DataError(f"unknown split {split!r} (choose from {', '.join(SPLITS)})")
        mask = (self.frames["arm"].to_numpy() == arm) & (self.frames["split"].to_numpy() == split)
        index = np.flatnonzero(mask)
        if index.size == 0:
            raise DataError(f"data set {self.name} has no frames for arm={arm} split={split}")
        return index


def validate(frames: pd.DataFrame, beliefs: np.ndarray) -> tuple[pd.DataFrame, np.ndarray]:
    """Check a frames table and belief matrix; return them in canonical form or raise DataError."""
    missing = [c for c in FRAME_COLUMNS if c not in frames.columns]
    if missing:
        raise DataError(f"frames table lacks column(s) {', '.join(missing)}")
    beliefs = np.asarray(beliefs)
    if beliefs.ndim != 2:
        raise DataError(f"belief matrix must be 2-D (frames x objects), got shape {beliefs.shape}")
    if len(frames) != beliefs.shape[0]:
        raise DataError(f"{len(frames)} frames but {beliefs.shape[0]} belief rows")
    if len(frames) == 0:
        raise DataError("data set has no frames")
    beliefs = np.ascontiguousarray(beliefs, dtype=np.float32)
    if not np.isfinite(beliefs).all():
        bad = int((~np.isfinite(beliefs)).any(axis=1).sum())
        raise DataError(f"belief matrix has NaN or infinite values in {bad} row(s)")
    if (beliefs < 0).any():
        bad = int((beliefs < 0).any(axis=1).sum())
        raise DataError(f"belief matrix has negative values in {bad} row(s)")
    row_error = np.abs(beliefs.sum(axis=1, dtype=np.float64) - 1.0)
    if row_error.max() > ROW_SUM_TOLERANCE:
        worst = int(row_error.argmax())
        raise DataError(
            f"{int((row_error > ROW_SUM_TOLERANCE).sum())} belief row(s) do not sum to 1 "
            f"(worst: row {worst} is off by {row_error[worst]:.3g}; tolerance {ROW_SUM_TOLERANCE})"
        )
    table = pd.DataFrame(
        {
            "track": frames["track"].to_numpy().astype(np.int64),
            "frame": frames["frame"].to_numpy().astype(np.int64),
            "position": frames["position"].to_numpy().astype(np.float64),
            "label": frames["label"].to_numpy().astype(np.int64),
            "arm": frames["arm"].astype(str).to_numpy(),
            "split": frames["split"].astype(str).to_numpy(),
        }
    )
    if not np.isfinite(table["position"]).all():
        raise DataError("joint positions contain NaN or infinite values")
    unknown_arms = set(table["arm"]) - set(ARMS)
    if unknown_arms:
        raise DataError(f"unknown arm(s) {sorted(unknown_arms)} (allowed: {', '.join(ARMS)})")
    unknown_splits = set(table["split"]) - set(SPLITS)
    if unknown_splits:
        raise DataError(f"unknown split(s) {sorted(unknown_splits)} (allowed: {', '.join(SPLITS)})")
    labels = table["label"].to_numpy()
    if labels.min() < 0 or labels.max() >= beliefs.shape[1]:
        raise DataError(f"labels must lie in 0..{beliefs.shape[1] - 1}, found {labels.min()}..{labels.max()}")
    per_track = table.groupby("track").agg(
        n=("frame", "size"), labels=("label", "nunique"), arms=("arm", "nunique"), splits=("split", "nunique")
    )
    short = per_track.index[per_track["n"] < 2]
    if len(short):
        raise DataError(f"{len(short)} track(s) have a single frame (first: track {short[0]}); a move needs two")
    for column, what in (("labels", "label"), ("arms", "arm"), ("splits", "split")):
        mixed = per_track.index[per_track[column] > 1]
        if len(mixed):
            raise DataError(f"track {mixed[0]} has frames of more than one {what}")
    order = np.lexsort((table["frame"].to_numpy(), table["track"].to_numpy()))
    if not (order == np.arange(len(order))).all():
        table = table.iloc[order].reset_index(drop=True)
        beliefs = np.ascontiguousarray(beliefs[order])
    if table.duplicated(["track", "frame"]).any():
        raise DataError("frames table has duplicate (track, frame) pairs")
    return table, beliefs


def content_hash(frames: pd.DataFrame, beliefs: np.ndarray) -> str:
    """SHA-256 over a canonical byte form of the validated table and matrix."""
    digest = hashlib.sha256()
    digest.update(f"aorbench-dataset-v{FORMAT_VERSION}".encode())
    for column in ("track", "frame", "label"):
        digest.update(frames[column].to_numpy(np.int64).tobytes())
    digest.update(frames["position"].to_numpy(np.float64).tobytes())
    for column in ("arm", "split"):
        digest.update("\n".join(frames[column]).encode())
    digest.update(np.ascontiguousarray(beliefs, dtype=np.float32).tobytes())
    return digest.hexdigest()


def save(dataset: BeliefDataset, path: Path) -> None:
    """Write ``dataset`` to folder ``path`` atomically (temporary folder, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
    try:
        dataset.frames.to_parquet(staging / "frames.parquet", index=False)
        np.save(staging / "beliefs.npy", dataset.beliefs)
        manifest = dict(dataset.manifest, format_version=FORMAT_VERSION)
        (staging / "manifest.json").write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
        for name, content in dataset.extras.items():
            (staging / name).write_bytes(content)
        staging.chmod(0o755)  # mkdtemp makes it owner-only; a data set is for every user
        if path.exists():
            shutil.rmtree(path)
        os.replace(staging, path)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise


def load(path: Path) -> BeliefDataset:
    """Read a data set folder and verify its content hash."""
    path = Path(path)
    manifest_path = path / "manifest.json"
    if not manifest_path.is_file():
        raise DataError(f"{path} is not a data set folder (no manifest.json)")
    try:
        manifest = json.loads(manifest_path.read_text())
        frames = pd.read_parquet(path / "frames.parquet")
        beliefs = np.load(path / "beliefs.npy", allow_pickle=False)
    except (OSError, ValueError) as error:
        raise DataError(f"data set at {path} cannot be read: {error}") from None
    stored_hash = manifest.get("hash")
    dataset = BeliefDataset(frames, beliefs, {k: v for k, v in manifest.items() if k != "hash"}, folder=path)
    if dataset.hash != stored_hash:
        raise DataError(
            f"data set at {path} is corrupt: content hash {dataset.hash[:12]} != manifest {str(stored_hash)[:12]}"
        )
    dataset.manifest.update(manifest)
    return dataset


KEY_OMITS_DEFAULT = "cache_key_omits_default"
"""Field metadata of a config field added after builds were cached: at its default it is left out
of the cache key, so adding the field leaves every cached build (and its key) as it was."""


def config_key(source: str, config: Any) -> str:
    """Cache key of a build: hash of the source name, format version and config."""
    values = config_to_dict(config)
    for item in dataclasses.fields(config):
        if item.metadata.get(KEY_OMITS_DEFAULT) and getattr(config, item.name) == item.default:
            del values[item.name]
    payload = json.dumps({"source": source, "format": FORMAT_VERSION, "config": values}, sort_keys=True)
    return hashlib.sha256(payload.encode()).hexdigest()[:16]


def cached_build(source: str, config: Any, build: Callable[[Any], BeliefDataset]) -> BeliefDataset:
    """Load ``source`` built with ``config`` from the cache, building and storing it on a miss.

    A cache folder that fails to load (corrupt, partial) is reported, removed and rebuilt.
    """
    if not dataclasses.is_dataclass(config):
        raise TypeError("a data set config must be a dataclass instance")
    path = cache_root() / f"{source}-{config_key(source, config)}"
    if path.exists():
        try:
            return load(path)
        except DataError as error:
            log.warning("rebuilding %s: %s", path.name, error)
    dataset = build(config)
    manifest = dict(dataset.manifest, source=source, config=config_to_dict(config), cache_key=path.name)
    dataset = dataclasses.replace(dataset, manifest=manifest)
    save(dataset, path)
    return dataclasses.replace(dataset, folder=path)
