"""A small softmax classifier on feature vectors, trained on train frames only.

Its softmax over every frame is a data set's belief table, so test beliefs are miscalibrated the
way a real classifier's are (confident on the tracks it was fitted to, less right on new ones).
Validation frames choose the epoch (early stopping on validation loss).

Train-track beliefs are cross-fitted by default (``ClassifierConfig.cross_fit_folds``): the
train tracks are split into folds, and each fold's beliefs come from a classifier fitted on the
other folds. A policy trained on the train split then meets beliefs as calibrated as those of the
test split; with beliefs from the classifier that memorised those very tracks (train accuracy
~0.8 against ~0.45 on test) policies learned on train do not transfer to test. ``0`` gives the
plain scheme (every frame scored by the one classifier).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn


@dataclass(frozen=True)
class ClassifierConfig:
    """An MLP (one hidden ReLU layer) trained with Adam on cross-entropy."""

    hidden: int = 128
    epochs: int = 12
    batch_size: int = 512
    learning_rate: float = 3e-3
    weight_decay: float = 1e-4
    patience: int = 3
    """Stop after this many epochs without a better validation loss."""
    cross_fit_folds: int = 3
    """Train-track beliefs from classifiers fitted on the other folds of train tracks (>= 2),
    or 0: from the classifier fitted on all of them (see the module docstring)."""

    def __post_init__(self) -> None:
        if min(self.hidden, self.epochs, self.batch_size, self.patience) < 1:
            raise ValueError("hidden, epochs, batch_size and patience must be >= 1")
        if self.cross_fit_folds == 1 or self.cross_fit_folds < 0:
            raise ValueError(f"cross_fit_folds must be 0 or >= 2, got {self.cross_fit_folds}")
        if self.learning_rate <= 0 or self.weight_decay < 0:
            raise ValueError("learning_rate must be > 0 and weight_decay >= 0")


def train_classifier(
    features: np.ndarray,
    labels: np.ndarray,
    tracks: np.ndarray,
    strata: np.ndarray,
    train: np.ndarray,
    val: np.ndarray,
    n_classes: int,
    config: ClassifierConfig,
    seed: int,
) -> tuple[np.ndarray, dict]:
    """Beliefs (softmax) of every row: val/test rows from the classifier fitted on all ``train``
    rows, train rows cross-fitted by track (see the module docstring). Folds are stratified by
    ``strata`` (one value per row, constant within a track, e.g. object and arm), so every fold's
    classifier still sees every object from every arm. Returns the beliefs and a record: the full
    classifier's training curve and each fold's validation accuracy."""
    x = torch.from_numpy(np.ascontiguousarray(features, dtype=np.float32))
    mean, std = x[train].mean(0), x[train].std(0).clamp_min(1e-6)
    x = (x - mean) / std
    y = torch.from_numpy(labels.astype(np.int64))
    model, curve = _fit(x, y, train, val, n_classes, config, seed)
    beliefs = _predict(model, x)
    record = {"curve": curve, "folds": []}
    if config.cross_fit_folds:
        fold = track_folds(tracks, strata, train, config.cross_fit_folds, seed)
        for index in range(config.cross_fit_folds):
            held_out = fold == index
            fold_model, fold_curve = _fit(x, y, train & ~held_out, val, n_classes, config, seed + 1 + index)
            beliefs[held_out] = _predict(fold_model, x[torch.from_numpy(held_out)])
            record["folds"].append({"fold": index, "val_accuracy": fold_curve[-1]["val_accuracy"]})
    return beliefs, record


def track_folds(tracks: np.ndarray, strata: np.ndarray, train: np.ndarray, folds: int, seed: int) -> np.ndarray:
    """Fold (0..folds-1) of every train row, -1 elsewhere: whole tracks are dealt to folds, within
    each stratum in a seeded random order, so every fold holds every stratum (object and arm)."""
    train_tracks, first_row = np.unique(tracks[train], return_index=True)
    track_strata = strata[train][first_row]
    order = np.lexsort((np.random.default_rng(seed).random(train_tracks.size), track_strata))
    rank = np.empty(train_tracks.size, dtype=np.int64)
    sorted_strata = track_strata[order]
    starts = np.searchsorted(sorted_strata, sorted_strata)
    rank[order] = np.arange(train_tracks.size) - starts
    fold_of_track = rank % folds
    fold = np.full(tracks.shape, -1)
    fold[train] = fold_of_track[np.searchsorted(train_tracks, tracks[train])]
    return fold


def _predict(model: nn.Module, x: torch.Tensor) -> np.ndarray:
    with torch.no_grad():
        return torch.cat([model(chunk).softmax(-1) for chunk in x.split(65536)]).numpy()


def _fit(
    x: torch.Tensor,
    y: torch.Tensor,
    train: np.ndarray,
    val: np.ndarray,
    n_classes: int,
    config: ClassifierConfig,
    seed: int,
) -> tuple[nn.Module, list[dict[str, float]]]:
    """Fit on rows ``train`` with early stopping on rows ``val``; the best epoch's model."""
    generator = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)
    model = nn.Sequential(nn.Linear(x.shape[1], config.hidden), nn.ReLU(), nn.Linear(config.hidden, n_classes))
    optimiser = torch.optim.Adam(model.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay)
    train_index = torch.from_numpy(np.flatnonzero(train))
    val_index = torch.from_numpy(np.flatnonzero(val))
    curve: list[dict[str, float]] = []
    best_loss, best_state, stale = float("inf"), None, 0
    for epoch in range(config.epochs):
        model.train()
        order = train_index[torch.randperm(train_index.numel(), generator=generator)]
        total = 0.0
        for begin in range(0, order.numel(), config.batch_size):
            batch = order[begin : begin + config.batch_size]
            loss = nn.functional.cross_entropy(model(x[batch]), y[batch])
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            total += loss.item() * batch.numel()
        model.eval()
        with torch.no_grad():
            val_logits = model(x[val_index])
            val_loss = nn.functional.cross_entropy(val_logits, y[val_index]).item()
            val_accuracy = (val_logits.argmax(1) == y[val_index]).float().mean().item()
        curve.append(
            {"epoch": epoch, "train_loss": total / order.numel(), "val_loss": val_loss, "val_accuracy": val_accuracy}
        )
        if val_loss < best_loss:
            best_loss, best_state, stale = val_loss, {k: v.clone() for k, v in model.state_dict().items()}, 0
        else:
            stale += 1
            if stale >= config.patience:
                break
    model.load_state_dict(best_state)
    model.eval()
    return model, curve
