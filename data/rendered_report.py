"""What a data set shows of itself: Table 1 statistics and a contact sheet of example frames.

- :func:`statistics_table`: the papers' Table 1 (tracks, images per track mean and std, images per
  split), from any data set's frames table.
- :func:`contact_sheet`: example tracks of several objects for both arms (the analogue of the
  papers' GERMS figure 4), from the ``examples.npz`` a rendered build saves beside its data.

How well the beliefs recognise objects after random or oracle moves is not part of a build: the
reporting side computes it with the evaluator and the baselines
(:func:`benchmarks.reporting.dataset_summary.recognition_summary`).
"""

from __future__ import annotations

import io

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from aorbench.dataset import ARMS, SPLITS, BeliefDataset
from aorbench.errors import DataError

EXAMPLES_FILE = "examples.npz"


def statistics_table(frames: pd.DataFrame, by_arm: bool = False) -> pd.DataFrame:
    """Table 1 of the papers: per split, tracks, images per track (mean, std) and images.

    Both arms together by default, as in the papers; ``by_arm`` gives one row per (arm, split).
    Columns: ``tracks``, ``images_per_track_mean``, ``images_per_track_std``, ``images``.
    """
    keys = ["arm", "split"] if by_arm else ["split"]
    lengths = frames.groupby([*keys, "track"]).size().rename("images").reset_index()
    table = lengths.groupby(keys)["images"].agg(
        tracks="size", images_per_track_mean="mean", images_per_track_std="std", images="sum"
    )
    order = [(arm, split) for arm in ARMS for split in SPLITS] if by_arm else list(SPLITS)
    return table.reindex([key for key in order if key in table.index])


def load_examples(dataset: BeliefDataset) -> dict[str, np.ndarray]:
    """The example frames saved with a rendered data set (in memory or beside it on disk)."""
    if EXAMPLES_FILE in dataset.extras:
        content = dataset.extras[EXAMPLES_FILE]
    elif dataset.folder is not None and (dataset.folder / EXAMPLES_FILE).is_file():
        content = (dataset.folder / EXAMPLES_FILE).read_bytes()
    else:
        raise DataError(f"data set {dataset.name} has no {EXAMPLES_FILE} (only rendered builds keep example frames)")
    with np.load(io.BytesIO(content), allow_pickle=False) as stored:
        return {name: stored[name] for name in stored.files}


def contact_sheet(source: BeliefDataset | dict[str, np.ndarray]) -> Figure:
    """Example tracks, one row per (object, arm), frames left to right in time (GERMS figure 4).

    ``source`` is a rendered data set or the example arrays of a build (:func:`load_examples`).
    """
    examples = load_examples(source) if isinstance(source, BeliefDataset) else source
    # Imported here: the scene module imports pybullet (and prints its build banner), which a
    # report without a rendered data set's example frames should not pay for.
    from data.rendered_scene import UNITS_PER_TURN

    images = examples["images"]
    n_rows, n_columns = images.shape[:2]
    figure = Figure(figsize=(1.0 + 0.9 * n_columns, 1.05 * n_rows), layout="constrained")
    axes = figure.subplots(n_rows, n_columns, squeeze=False)
    for row in range(n_rows):
        for column in range(n_columns):
            axis = axes[row, column]
            axis.imshow(images[row, column], cmap="gray", vmin=0, vmax=255, interpolation="nearest")
            axis.set_xticks([])
            axis.set_yticks([])
            turned = examples["positions"][row, column] - examples["positions"][row, 0]
            axis.set_xlabel(f"{turned * 360 / UNITS_PER_TURN:.0f}°", fontsize=6, labelpad=1)
        axes[row, 0].set_ylabel(f"object {examples['labels'][row]}\n{examples['arms'][row]} arm", fontsize=7)
    figure.suptitle("rendered data set: example tracks (under each frame: degrees turned since the first)", fontsize=9)
    return figure


def contact_sheet_png(examples: dict[str, np.ndarray]) -> bytes:
    """:func:`contact_sheet` as PNG bytes."""
    buffer = io.BytesIO()
    contact_sheet(examples).savefig(buffer, format="png", dpi=120)
    return buffer.getvalue()
