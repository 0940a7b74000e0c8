"""The recognition summary of a data set: what its beliefs give from one view, after moves at
random and after the (cheating) oracle's moves, and with every view of a track fused.

It shows that a data set leaves room for viewpoint planning (the gap between single view and the
oracle). It reuses the one evaluator (:func:`aorbench.evaluate.evaluate`) with the real
baselines (:class:`baselines.RandomContinuous`, :class:`baselines.Oracle`) under the evaluation
protocol's rules, from a seeded subsample of test-split starting views.
"""

from __future__ import annotations

import torch

from aorbench.dataset import ARMS, BeliefDataset
from aorbench.evaluate import EvalConfig, evaluate
from aorbench.tracks import TrackSet
from baselines import Oracle, RandomContinuous


def all_views_accuracy(tracks: TrackSet) -> float:
    """Accuracy of the belief fused over every frame of each track (one vote per track)."""
    summed = torch.zeros(tracks.n_tracks, tracks.n_classes).index_add_(0, tracks.frame_track, tracks.log_beliefs)
    return float((summed.argmax(1) == tracks.track_label).float().mean())


def recognition_summary(dataset: BeliefDataset, horizon: int = 12, n_starts: int = 2000, seed: int = 0) -> dict:
    """Per arm, on the test split: single-view accuracy, random-move and oracle curves (accuracy at
    k = 0..horizon), all-views accuracy."""
    summary = {}
    config = EvalConfig(horizon=horizon, max_starts=n_starts, seed=seed)
    for arm in ARMS:
        tracks = TrackSet.from_dataset(dataset, arm, "test")
        curves = {
            name: evaluate(policy, tracks, config).table["accuracy"].tolist()
            for name, policy in (("random", RandomContinuous()), ("oracle", Oracle()))
        }
        summary[arm] = {
            "single_view": curves["random"][0],
            f"random_{horizon}_moves": curves["random"][-1],
            f"oracle_{horizon}_moves": curves["oracle"][-1],
            "all_views": all_views_accuracy(tracks),
            "curves": curves,
            "n_starts": min(n_starts, tracks.n_frames),
        }
    return summary
