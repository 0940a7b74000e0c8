"""A small CNN trained from scratch on grey frames: the recogniser of the rendered data set.

It plays the part of GERMS's VGG-feature classifier: fitted on the train tracks only, it is
confident on views like those it has seen and less right on new tracks. Validation tracks choose
a softmax temperature (Guo et al. 2017, temperature scaling), so that beliefs fused over several
views are not dominated by a few confidently wrong frames, and the epoch (early stopping on the
validation loss at that temperature). Its softmax over every frame is the data set's belief table.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn
from tqdm.auto import tqdm

TEMPERATURE_GRID = np.exp(np.linspace(np.log(0.25), np.log(8.0), 61))
"""Candidate softmax temperatures, log-spaced; validation NLL picks one."""


@dataclass(frozen=True)
class CNNConfig:
    """Architecture and training of the CNN (three conv stages, then two linear layers)."""

    input_pool: int = 2
    """Frames are average-pooled by this factor before the network (64 to 32 pixels): a quarter of
    the arithmetic, which the 15-minute build needs on two cores."""
    width: int = 16
    """Channels of the first conv stage; each later stage doubles them."""
    hidden: int = 128
    """Units of the hidden linear layer."""
    epochs: int = 6
    """Most passes over the train frames (the build's time budget allows about this many)."""
    batch_size: int = 256
    shift: int = 4
    """Training frames are translated by up to this many pixels (random per frame, edges
    repeated), so that the network does not key on where in the image a shape sits."""
    learning_rate: float = 2e-3
    """Peak of a cosine-annealed Adam learning rate."""
    weight_decay: float = 1e-4
    patience: int = 2
    """Stop after this many epochs without a lower validation loss (after temperature scaling)."""
    calibrate_temperature: bool = True
    """Divide the logits by the temperature that minimises validation NLL before the softmax."""
    threads: int = 1
    """torch threads while training; fixed here because float sums can depend on it. One: on a
    shared 2-core machine two threads ran 2.6x slower than one (they spin-wait for each other)."""

    def __post_init__(self) -> None:
        if min(self.input_pool, self.width, self.hidden, self.epochs, self.batch_size, self.patience, self.threads) < 1:
            raise ValueError("input_pool, width, hidden, epochs, batch_size, patience and threads must be >= 1")
        if self.learning_rate <= 0 or self.weight_decay < 0:
            raise ValueError("learning_rate must be > 0 and weight_decay >= 0")
        if self.shift < 0:
            raise ValueError(f"shift must be >= 0, got {self.shift}")


@dataclass(frozen=True)
class CNNResult:
    """Beliefs of every frame and how the classifier got there."""

    beliefs: np.ndarray
    """(N, n_classes) float32 softmax of every frame, rows summing to 1."""
    curve: list[dict[str, float]]
    """One dict per epoch: train loss and accuracy, validation loss (at the epoch's fitted
    temperature) and accuracy, the temperature, seconds."""
    best_epoch: int
    temperature: float


@contextlib.contextmanager
def torch_threads(count: int) -> Iterator[None]:
    """Run the block with ``count`` torch threads, then restore the previous number."""
    previous = torch.get_num_threads()
    torch.set_num_threads(count)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


def build_network(image_size: int, n_classes: int, config: CNNConfig) -> nn.Module:
    """Input pooling, conv stages at 1/4, 1/8 and 1/16 of the pooled side, hidden and output layers."""
    if image_size % (16 * config.input_pool):
        raise ValueError(
            f"image_size must be a multiple of 16 x input_pool = {16 * config.input_pool}, got {image_size}"
        )
    width = config.width

    def stage(inputs: int, outputs: int, kernel: int, stride: int) -> list[nn.Module]:
        return [
            nn.Conv2d(inputs, outputs, kernel, stride=stride, padding=kernel // 2, bias=False),
            nn.BatchNorm2d(outputs),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(2),
        ]

    side = image_size // (16 * config.input_pool)
    return nn.Sequential(
        nn.AvgPool2d(config.input_pool),
        # A strided 5x5 first stage: most of the cost of a CNN is at full resolution.
        *stage(1, width, 5, 2),
        *stage(width, 2 * width, 3, 1),
        *stage(2 * width, 4 * width, 3, 1),
        nn.Flatten(),
        nn.Linear(4 * width * side * side, config.hidden),
        nn.ReLU(inplace=True),
        nn.Linear(config.hidden, n_classes),
    )


def standardise(images: np.ndarray) -> torch.Tensor:
    """uint8 (B, H, W) to float (B, 1, H, W), each image to zero mean and unit variance.

    Per-image standardisation removes the overall brightness and contrast of a frame, which the
    lighting and background nuisances vary, so the network spends no capacity on them.
    """
    x = torch.from_numpy(images).to(torch.float32)
    mean = x.mean(dim=(1, 2), keepdim=True)
    std = x.std(dim=(1, 2), keepdim=True).clamp_min(1.0)
    return ((x - mean) / std).unsqueeze(1).contiguous(memory_format=torch.channels_last)


def random_shift(x: torch.Tensor, shift: int, generator: torch.Generator) -> torch.Tensor:
    """Translate each image of ``x`` (B, 1, H, W) by its own offset in [-shift, shift]^2."""
    if shift == 0:
        return x
    batch, _, height, width = x.shape
    padded = nn.functional.pad(x, (shift, shift, shift, shift), mode="replicate")[:, 0]
    offsets = torch.randint(0, 2 * shift + 1, (2, batch), generator=generator)
    rows = (offsets[0][:, None] + torch.arange(height))[:, :, None]
    columns = (offsets[1][:, None] + torch.arange(width))[:, None, :]
    shifted = padded[torch.arange(batch)[:, None, None], rows, columns]
    return shifted.unsqueeze(1).contiguous(memory_format=torch.channels_last)


@torch.no_grad()
def predict_logits(model: nn.Module, images: np.ndarray, batch_size: int, progress: tqdm | None = None) -> torch.Tensor:
    """Logits (N, n_classes) of every image, in batches."""
    model.eval()
    chunks = []
    for begin in range(0, images.shape[0], batch_size):
        chunks.append(model(standardise(images[begin : begin + batch_size])))
        if progress is not None:
            progress.update(chunks[-1].shape[0])
    return torch.cat(chunks)


def fit_temperature(logits: torch.Tensor, labels: torch.Tensor) -> float:
    """The grid temperature with the lowest NLL of ``labels`` under ``softmax(logits / T)``."""
    losses = [nn.functional.cross_entropy(logits / t, labels).item() for t in TEMPERATURE_GRID]
    return float(TEMPERATURE_GRID[int(np.argmin(losses))])


def train_cnn(
    images: np.ndarray,
    labels: np.ndarray,
    train: np.ndarray,
    val: np.ndarray,
    n_classes: int,
    config: CNNConfig,
    seed: int,
    progress: bool = True,
) -> CNNResult:
    """Fit on frames ``train`` (bool mask), early-stop on ``val``; return the beliefs of all frames.

    ``images`` is uint8 (N, S, S); rows outside ``train`` never reach the optimiser.
    """
    if (train & val).any():
        raise ValueError("train and validation frames overlap")
    with torch_threads(config.threads):
        return _train(images, labels, train, val, n_classes, config, seed, progress)


def _train(
    images: np.ndarray,
    labels: np.ndarray,
    train: np.ndarray,
    val: np.ndarray,
    n_classes: int,
    config: CNNConfig,
    seed: int,
    progress: bool,
) -> CNNResult:
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    generator = torch.Generator().manual_seed(seed)
    model = build_network(images.shape[1], n_classes, config).to(memory_format=torch.channels_last)
    optimiser = torch.optim.Adam(model.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay)
    train_index = np.flatnonzero(train)
    val_index = np.flatnonzero(val)
    steps_per_epoch = -(-train_index.size // config.batch_size)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimiser, T_max=config.epochs * steps_per_epoch)
    all_labels = torch.from_numpy(labels.astype(np.int64))
    val_images, val_labels = images[val_index], all_labels[val_index]
    curve: list[dict[str, float]] = []
    best_loss, best_state, best_temperature, best_epoch, stale = float("inf"), None, 1.0, 0, 0
    for epoch in range(config.epochs):
        started = time.perf_counter()
        model.train()
        order = train_index[rng.permutation(train_index.size)]
        loss_sum, correct = 0.0, 0
        for begin in tqdm(
            range(0, order.size, config.batch_size),
            desc=f"classifier epoch {epoch + 1}/{config.epochs}",
            unit="batch",
            disable=not progress,
            leave=False,
        ):
            # Sorted indices read the image array in memory order; the batch is shuffled anyway.
            batch = np.sort(order[begin : begin + config.batch_size])
            logits = model(random_shift(standardise(images[batch]), config.shift, generator))
            target = all_labels[batch]
            loss = nn.functional.cross_entropy(logits, target)
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            optimiser.step()
            schedule.step()
            loss_sum += loss.item() * batch.size
            correct += int((logits.argmax(1) == target).sum())
        val_logits = predict_logits(model, val_images, 4 * config.batch_size)
        temperature = fit_temperature(val_logits, val_labels) if config.calibrate_temperature else 1.0
        val_loss = nn.functional.cross_entropy(val_logits / temperature, val_labels).item()
        curve.append(
            {
                "epoch": epoch,
                "train_loss": loss_sum / order.size,
                "train_accuracy": correct / order.size,
                "val_loss": val_loss,
                "temperature": temperature,
                "val_accuracy": float((val_logits.argmax(1) == val_labels).float().mean()),
                "seconds": time.perf_counter() - started,
            }
        )
        # The loss after temperature scaling: raw validation loss rises as soon as the network
        # grows overconfident, while accuracy and calibrated loss still improve (measured: raw
        # loss best at epoch 1 of 6, validation accuracy 26% there and 34% two epochs later).
        if val_loss < best_loss:
            best_loss, best_temperature, best_epoch, stale = val_loss, temperature, epoch, 0
            best_state = {name: value.clone() for name, value in model.state_dict().items()}
        else:
            stale += 1
            if stale >= config.patience:
                break
    model.load_state_dict(best_state)
    with tqdm(total=images.shape[0], desc="beliefs", unit="frame", disable=not progress, leave=False) as bar:
        logits = predict_logits(model, images, 4 * config.batch_size, bar)
    beliefs = torch.softmax(logits / best_temperature, dim=1).numpy().astype(np.float32)
    return CNNResult(beliefs=beliefs, curve=curve, best_epoch=best_epoch, temperature=best_temperature)
