"""``germs``: the real GERMS release, read from a folder the user names (never downloaded).

The release folder ("VGG-Beliefs") holds six Python-2 pickles ``{train,val,test}-{left,right}.pickle``,
each a tuple ``(x, p, y, t, obj2label)`` (the release's format): x the belief rows (frames x 136),
p the joint position of each frame, y its object label, t its track id, obj2label a dict whose
keys come back as ``bytes`` under Python 3. Track ids are made unique over the six files; frame
numbers follow the order of the rows within a track.
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from aorbench.dataset import ARMS, SPLITS, BeliefDataset
from aorbench.errors import DataError
from data.store import cached_build


def _read_pickle(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
    try:
        with path.open("rb") as handle:
            content = pickle.load(handle, encoding="bytes")
    except FileNotFoundError:
        raise DataError(f"GERMS file {path} is missing") from None
    except (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError, ImportError) as error:
        raise DataError(f"GERMS file {path} is not a readable pickle: {error}") from None
    if not isinstance(content, (tuple, list)) or len(content) != 5:
        raise DataError(f"GERMS file {path} should hold a tuple (x, p, y, t, obj2label)")
    x, p, y, t, obj2label = content
    try:
        x = np.asarray(x, dtype=np.float64)
        p, y, t = (np.asarray(v).reshape(-1) for v in (p, y, t))
    except (TypeError, ValueError) as error:
        raise DataError(f"GERMS file {path}: fields are not numeric arrays ({error})") from None
    if x.ndim != 2:
        raise DataError(f"GERMS file {path}: x should be frames x objects, got shape {x.shape}")
    n = x.shape[0]
    for name, values in (("p", p), ("y", y), ("t", t)):
        if values.shape[0] != n:
            raise DataError(f"GERMS file {path}: {name} has {values.shape[0]} entries for {n} belief rows")
    if not isinstance(obj2label, dict):
        raise DataError(f"GERMS file {path}: obj2label should be a dict, got {type(obj2label).__name__}")
    return x, p.astype(np.float64), y.astype(np.int64), t, obj2label


def read_germs(folder: Path) -> BeliefDataset:
    """Read and validate the six pickles of ``folder`` into one :class:`BeliefDataset`."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DataError(f"GERMS folder {folder} does not exist")
    tables, beliefs, names = [], [], {}
    n_classes = None
    next_track = 0
    for arm in ARMS:
        for split in SPLITS:
            path = folder / f"{split}-{arm}.pickle"
            x, p, y, t, obj2label = _read_pickle(path)
            if n_classes is None:
                n_classes = x.shape[1]
            elif x.shape[1] != n_classes:
                raise DataError(f"GERMS file {path}: {x.shape[1]} objects per belief row, other files have {n_classes}")
            if not np.isfinite(x).all():
                raise DataError(f"GERMS file {path}: beliefs contain NaN or infinite values")
            if (x < 0).any():
                raise DataError(f"GERMS file {path}: beliefs contain negative values")
            off = np.abs(x.sum(axis=1) - 1.0)
            if off.max() > 1e-3:
                raise DataError(
                    f"GERMS file {path}: {int((off > 1e-3).sum())} belief row(s) do not sum to 1 "
                    f"(worst off by {off.max():.3g})"
                )
            _, track_index = np.unique(t, return_inverse=True)
            order = np.argsort(track_index, kind="stable")
            track_index = track_index[order]
            frame = np.arange(len(order)) - np.searchsorted(track_index, track_index)
            tables.append(
                pd.DataFrame(
                    {
                        "track": next_track + track_index,
                        "frame": frame,
                        "position": p[order],
                        "label": y[order],
                        "arm": arm,
                        "split": split,
                    }
                )
            )
            beliefs.append(x[order])
            next_track += int(track_index.max()) + 1
            for key, value in obj2label.items():
                names[key.decode() if isinstance(key, bytes) else str(key)] = int(value)
    frames = pd.concat(tables, ignore_index=True)
    try:
        dataset = BeliefDataset(frames, np.concatenate(beliefs).astype(np.float32), {"object_names": names})
    except DataError as error:
        raise DataError(f"GERMS folder {folder}: {error}") from None
    return dataset


@dataclass(frozen=True)
class GermsSource:
    """Cache key of a GERMS folder: name, size and modification time of each pickle."""

    files: tuple[tuple[str, int, int], ...] = ()


def load_germs(folder: Path) -> BeliefDataset:
    """The GERMS release in ``folder``, stored in the cache keyed by the content of its pickles."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DataError(f"GERMS folder {folder} does not exist")
    stats = []
    for arm in ARMS:
        for split in SPLITS:
            path = folder / f"{split}-{arm}.pickle"
            if not path.is_file():
                raise DataError(f"GERMS file {path} is missing")
            stat = path.stat()
            stats.append((path.name, stat.st_size, stat.st_mtime_ns))
    return cached_build("germs", GermsSource(tuple(stats)), lambda _: read_germs(folder))
