"""A small softmax classifier on feature vectors, trained on train frames only.

Its softmax over every frame is a data set's belief table, so test beliefs are miscalibrated the
way a real classifier's are (confident on the tracks it was fitted to, less right on new ones).
Validation frames choose the epoch (early stopping on validation loss).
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

    def __post_init__(self) -> None:
        if min(self.hidden, self.epochs, self.batch_size, self.patience) < 1:
            raise ValueError("hidden, epochs, batch_size and patience must be >= 1")
        if self.learning_rate <= 0 or self.weight_decay < 0:
            raise ValueError("learning_rate must be > 0 and weight_decay >= 0")


def train_classifier(
    features: np.ndarray,
    labels: np.ndarray,
    train: np.ndarray,
    val: np.ndarray,
    n_classes: int,
    config: ClassifierConfig,
    seed: int,
) -> tuple[np.ndarray, list[dict[str, float]]]:
    """Fit on rows ``train``, early-stop on rows ``val``; return softmax of all rows and the curve."""
    generator = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)
    x = torch.from_numpy(np.ascontiguousarray(features, dtype=np.float32))
    mean, std = x[train].mean(0), x[train].std(0).clamp_min(1e-6)
    x = (x - mean) / std
    y = torch.from_numpy(labels.astype(np.int64))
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
    with torch.no_grad():
        probabilities = torch.cat([model(chunk).softmax(-1) for chunk in x.split(65536)])
    return probabilities.numpy(), curve
