"""``synth``: a fast, seeded parametric data set with GERMS's shape, through a trained classifier.

Each object has, per arm, a smooth appearance ``x(theta)`` over the viewing angle, in a feature
space of ``feature_dim`` dimensions:

    x(theta) = g_group(theta) + d_object(theta) * u_object(theta) + track nuisance + frame noise

- ``g_group`` is shared by the ``group_size`` objects of a similarity group, so where the
  object-specific part ``u_object`` is faint the views are ambiguous between similar objects;
- ``d_object(theta)`` in [0, 1] is the view's discriminability, a smooth random gate: a fraction
  ``ambiguity`` of the views are nearly uninformative, the rest discriminative;
- every field is a random Fourier series with correlation length ``correlation_degrees``, so
  nearby views are correlated and views far apart nearly independent;
- each track adds a constant nuisance offset (lighting, pose of the grasp) and per-frame noise.

A track turns the object through ``sweep_degrees`` from a random start at an uneven speed, with
joint positions in GERMS units (4096 per turn). A softmax classifier (:mod:`data.classifier`)
trained on the train tracks only turns features into the belief table (train tracks cross-fitted).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from aorbench.dataset import ARMS, BeliefDataset
from data.classifier import ClassifierConfig, train_classifier
from data.layout import check_track_layout

UNITS_PER_TURN = 4096


@dataclass(frozen=True)
class SynthConfig:
    """Every knob of the synthetic data set. Defaults give GERMS's shape and a GERMS-like difficulty."""

    n_objects: int = 136
    tracks_train: int = 3
    """Train tracks per object and arm (GERMS: 816 train tracks over 136 objects and 2 arms)."""
    tracks_val: int = 1
    """Validation tracks per object and arm (for the classifier's early stopping)."""
    tracks_test: int = 2
    """Test tracks per object and arm (GERMS: 549 test tracks)."""
    frames_per_track: int = 150
    frames_per_track_std: float = 12.0
    sweep_degrees: float = 180.0
    speed_variation: float = 0.5
    """Relative amplitude of the uneven rotation speed along a track."""
    feature_dim: int = 32
    group_size: int = 4
    """Objects per similarity group (they share the group appearance)."""
    ambiguity: float = 0.5
    """Fraction of views where the object-specific appearance is nearly absent."""
    correlation_degrees: float = 25.0
    """Correlation length of the appearance along the viewing angle."""
    object_strength: float = 1.0
    """Scale of the object-specific appearance relative to the group appearance."""
    track_noise: float = 0.35
    """Std of the per-track constant nuisance offset."""
    frame_noise: float = 0.7
    """Std of the independent per-frame noise."""
    classifier: ClassifierConfig = field(default_factory=ClassifierConfig)
    seed: int = 0

    def __post_init__(self) -> None:
        check_track_layout(self)
        if not 0.0 <= self.ambiguity < 1.0:
            raise ValueError(f"ambiguity must lie in [0, 1), got {self.ambiguity}")
        if self.correlation_degrees <= 0 or self.feature_dim < 1 or self.group_size < 1:
            raise ValueError("correlation_degrees, feature_dim and group_size must be positive")
        if min(self.track_noise, self.frame_noise, self.speed_variation) < 0 or self.object_strength <= 0:
            raise ValueError("noise levels and speed_variation must be >= 0, object_strength > 0")


class _SmoothField:
    """Random periodic functions of the angle with a Gaussian spectrum (correlation length ell)."""

    def __init__(self, rng: np.random.Generator, correlation_rad: float, n_outputs: int) -> None:
        n_harmonics = max(2, math.ceil(3.0 / correlation_rad))
        harmonics = np.arange(n_harmonics + 1)
        amplitude = np.exp(-0.5 * (harmonics * correlation_rad) ** 2)
        amplitude /= np.sqrt((amplitude**2).sum() - 0.5 * amplitude[0] ** 2)
        self.harmonics = harmonics
        self.cos = rng.standard_normal((n_harmonics + 1, n_outputs)) * amplitude[:, None]
        self.sin = rng.standard_normal((n_harmonics + 1, n_outputs)) * amplitude[:, None]
        self.cos[0] *= math.sqrt(0.5)
        self.sin[0] = 0.0

    def __call__(self, theta: np.ndarray) -> np.ndarray:
        phase = theta[:, None] * self.harmonics[None, :]
        return np.cos(phase) @ self.cos + np.sin(phase) @ self.sin


def _track_positions(rng: np.random.Generator, n_frames: int, config: SynthConfig) -> np.ndarray:
    """Joint positions of one track: a sweep of ``sweep_degrees`` at an uneven speed."""
    steps = 1.0 + config.speed_variation * np.sin(
        np.linspace(0.0, 2 * math.pi * rng.uniform(0.5, 2.0), n_frames - 1) + rng.uniform(0, 2 * math.pi)
    )
    steps = np.clip(steps * rng.uniform(0.8, 1.2, n_frames - 1), 0.05, None)
    sweep = config.sweep_degrees / 360.0 * UNITS_PER_TURN
    offsets = np.concatenate([[0.0], np.cumsum(steps)]) / steps.sum() * sweep
    return np.round(rng.uniform(-256, 256) + offsets)


def generate_features(config: SynthConfig) -> tuple[pd.DataFrame, np.ndarray]:
    """The frames table and the raw features (before the classifier)."""
    rng = np.random.default_rng(config.seed)
    correlation = math.radians(config.correlation_degrees)
    n_groups = math.ceil(config.n_objects / config.group_size)
    splits = ["train"] * config.tracks_train + ["val"] * config.tracks_val + ["test"] * config.tracks_test
    gate_shift = float(np.quantile(rng.standard_normal(100_000), config.ambiguity))
    tables, features = [], []
    next_track = 0
    for arm in ARMS:
        groups = [_SmoothField(rng, correlation, config.feature_dim) for _ in range(n_groups)]
        for obj in range(config.n_objects):
            own = _SmoothField(rng, correlation, config.feature_dim)
            gate = _SmoothField(rng, correlation, 1)
            for split in splits:
                n_frames = max(2, round(rng.normal(config.frames_per_track, config.frames_per_track_std)))
                positions = _track_positions(rng, n_frames, config)
                start = rng.uniform(0, 2 * math.pi)
                theta = start + (positions - positions[0]) * 2 * math.pi / UNITS_PER_TURN
                discriminability = 1.0 / (1.0 + np.exp(-(gate(theta)[:, 0] * math.sqrt(2) - gate_shift) / 0.15))
                specific = config.object_strength * discriminability[:, None] * own(theta)
                x = groups[obj // config.group_size](theta) + specific
                x += config.track_noise * rng.standard_normal(config.feature_dim)
                x += config.frame_noise * rng.standard_normal(x.shape)
                features.append(x.astype(np.float32))
                tables.append(
                    pd.DataFrame(
                        {
                            "track": next_track,
                            "frame": np.arange(n_frames),
                            "position": positions,
                            "label": obj,
                            "arm": arm,
                            "split": split,
                        }
                    )
                )
                next_track += 1
    return pd.concat(tables, ignore_index=True), np.concatenate(features)


def build(config: SynthConfig) -> BeliefDataset:
    """Generate features, train the classifier on the train tracks, return the belief data set."""
    frames, features = generate_features(config)
    split = frames["split"].to_numpy()
    beliefs, classifier_record = train_classifier(
        features,
        frames["label"].to_numpy(),
        frames["track"].to_numpy(),
        frames["label"].to_numpy() * len(ARMS) + (frames["arm"].to_numpy() == ARMS[1]),
        split == "train",
        split == "val",
        config.n_objects,
        config.classifier,
        config.seed,
    )
    predicted = beliefs.argmax(1)
    accuracy = {
        name: float((predicted[split == name] == frames["label"].to_numpy()[split == name]).mean())
        for name in ("train", "val", "test")
    }
    manifest = {
        "classifier_curve": classifier_record["curve"],
        "classifier_folds": classifier_record["folds"],
        "single_view_accuracy": accuracy,
        "n_classes": config.n_objects,
    }
    return BeliefDataset(frames, beliefs, manifest)
