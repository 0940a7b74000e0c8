"""What the report shows of a data set: Table 1 statistics, a contact sheet, recognition numbers.

- :func:`statistics_table`: the papers' Table 1 (tracks, images per track mean and std, images per
  split), from any data set's frames table.
- :func:`contact_sheet`: example tracks of several objects for both arms (the analogue of the
  papers' GERMS figure 4), from the ``examples.npz`` a rendered build saves beside its data.
- :func:`recognition_summary`: how well the beliefs recognise objects from one view, after moves
  at random and after moves of a label-knowing greedy oracle; recorded in the rendered manifest to
  show that the nuisance calibration leaves room for viewpoint planning.
"""

from __future__ import annotations

import io

import numpy as np
import pandas as pd
import torch
from matplotlib.figure import Figure

from aorbench.dataset import ARMS, SPLITS, BeliefDataset
from aorbench.env import EnvConfig, ViewpointPlanningVecEnv, fuse, nearest_frames
from aorbench.errors import DataError
from aorbench.tracks import TrackSet
from data.cnn_classifier import torch_threads

EXAMPLES_FILE = "examples.npz"
ORACLE_MOVES = torch.arange(-512.0, 512.0 + 1.0, 32.0, dtype=torch.float64)
"""Moves the oracle chooses among: -45..45 degrees in steps of pi/64 (32 units)."""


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


@torch.no_grad()
def recognition_curves(tracks: TrackSet, horizon: int, n_starts: int, seed: int) -> dict[str, list[float]]:
    """Accuracy at k = 0..horizon moves, for random moves and for a greedy label-knowing oracle.

    Both start from the same seeded frames. Random moves are uniform in [-512, 512] units; the
    oracle takes, among :data:`ORACLE_MOVES`, the move that most raises the true object's fused
    belief (it cheats: an upper reference for what planning can gain, not a method).
    """
    generator = torch.Generator().manual_seed(seed)
    count = min(n_starts, tracks.n_frames)
    starts = torch.randperm(tracks.n_frames, generator=generator)[:count].sort().values
    n_moves = ORACLE_MOVES.numel()
    curves = {}
    for name in ("random", "oracle"):
        env = ViewpointPlanningVecEnv(tracks, EnvConfig(horizon=horizon), num_envs=count, seed=seed)
        env.reset(start_frames=starts)
        accuracy = [float((env.log_belief.argmax(-1) == env.label).float().mean())]
        for _ in range(horizon):
            if name == "random":
                moves = torch.rand(count, generator=generator, dtype=torch.float64) * 1024.0 - 512.0
            else:
                # Every candidate move of every episode at once: (n_moves * count) lookups.
                targets = (env.position[None, :] + ORACLE_MOVES[:, None]).reshape(-1)
                candidates = nearest_frames(tracks, env.track.repeat(n_moves), targets)
                fused = fuse(env.log_belief.repeat(n_moves, 1), tracks.log_beliefs[candidates]).log_belief
                true_belief = fused.gather(1, env.label.repeat(n_moves)[:, None]).reshape(n_moves, count)
                moves = ORACLE_MOVES[true_belief.argmax(0)]
            env.step(moves)
            accuracy.append(float((env.log_belief.argmax(-1) == env.label).float().mean()))
        curves[name] = accuracy
    return curves


def all_views_accuracy(tracks: TrackSet) -> float:
    """Accuracy of the belief fused over every frame of each track (one vote per track)."""
    summed = torch.zeros(tracks.n_tracks, tracks.n_classes).index_add_(0, tracks.frame_track, tracks.log_beliefs)
    return float((summed.argmax(1) == tracks.track_label).float().mean())


def recognition_summary(dataset: BeliefDataset, horizon: int = 12, n_starts: int = 2000, seed: int = 0) -> dict:
    """Per arm, on the test split: single-view accuracy, random-move and oracle curves, all-views accuracy."""
    summary = {}
    # Small tensors: more threads only spin-wait for each other (badly so on a shared machine).
    with torch_threads(1):
        for arm in ARMS:
            summary[arm] = _arm_summary(dataset, arm, horizon, n_starts, seed)
    return summary


def _arm_summary(dataset: BeliefDataset, arm: str, horizon: int, n_starts: int, seed: int) -> dict:
    tracks = TrackSet.from_dataset(dataset, arm, "test")
    curves = recognition_curves(tracks, horizon, n_starts, seed)
    return {
        "single_view": curves["random"][0],
        f"random_{horizon}_moves": curves["random"][-1],
        f"oracle_{horizon}_moves": curves["oracle"][-1],
        "all_views": all_views_accuracy(tracks),
        "curves": curves,
        "n_starts": min(n_starts, tracks.n_frames),
    }
