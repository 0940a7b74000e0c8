"""The one on-disk form of every data set and the build cache.

The schema (:class:`~aorbench.dataset.BeliefDataset`, its validation and content hash) belongs to
the core, :mod:`aorbench.dataset`; it is re-exported here for the sources. A data set folder holds
``frames.parquet``, ``beliefs.npy`` and ``manifest.json``.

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
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from aorbench.config import config_to_dict
from aorbench.dataset import (  # noqa: F401  (re-exported: the sources import the schema from here)
    ARMS,
    FORMAT_VERSION,
    FRAME_COLUMNS,
    ROW_SUM_TOLERANCE,
    SPLITS,
    BeliefDataset,
    content_hash,
    validate,
)
from aorbench.errors import DataError

log = logging.getLogger(__name__)

CACHE_ENV_VAR = "AORBENCH_DATA_CACHE"


def cache_root() -> Path:
    """Where built data sets live: ``$AORBENCH_DATA_CACHE`` or ``data/cache`` of this checkout."""
    override = os.environ.get(CACHE_ENV_VAR)
    return Path(override) if override else Path(__file__).resolve().parent / "cache"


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
