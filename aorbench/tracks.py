"""The frames of one arm and split as flat torch tensors, ready for vectorised lookups.

Frames of a track are stored contiguously and sorted by joint position, so that the nearest frame
to a target position is one ``searchsorted`` over the whole table: each frame's key is
``track_index * KEY_STRIDE + position`` in float64, which keeps tracks apart and stays exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from aorbench.dataset import BeliefDataset

#: Separates tracks in the flat search key; larger than any track's span of positions.
KEY_STRIDE = 1.0e7


@dataclass(frozen=True)
class TrackSet:
    """Frames of one (arm, split), grouped by track and sorted by position within each track.

    Attributes (F frames, N tracks, M objects):
        log_beliefs: (F, M) float32, log of each frame's belief, floored so a zero stays finite.
        positions: (F,) float64 joint positions (GERMS units).
        frame_track: (F,) int64 index of the frame's track (0..N-1).
        track_start: (N,) int64 first flat index of each track; track_length: (N,) int64.
        track_label: (N,) int64 true object of each track.
        track_id, frame_id: original ids, for reports.
        search_keys: (F,) float64 ``track * KEY_STRIDE + position`` (sorted).
    """

    log_beliefs: torch.Tensor
    positions: torch.Tensor
    frame_track: torch.Tensor
    track_start: torch.Tensor
    track_length: torch.Tensor
    track_label: torch.Tensor
    track_id: np.ndarray
    frame_id: np.ndarray
    search_keys: torch.Tensor
    arm: str
    split: str
    dataset_hash: str

    @property
    def n_frames(self) -> int:
        return self.positions.shape[0]

    @property
    def n_tracks(self) -> int:
        return self.track_start.shape[0]

    @property
    def n_classes(self) -> int:
        return self.log_beliefs.shape[1]

    def first_frames(self) -> torch.Tensor:
        """(N,) flat index of each track's first frame in time (smallest frame id), in track order."""
        order = np.lexsort((self.frame_id, self.frame_track.numpy()))
        return torch.from_numpy(order[self.track_start.numpy()].astype(np.int64))

    @property
    def track_min(self) -> torch.Tensor:
        return self.positions[self.track_start]

    @property
    def track_max(self) -> torch.Tensor:
        return self.positions[self.track_start + self.track_length - 1]

    @classmethod
    def from_dataset(cls, dataset: BeliefDataset, arm: str, split: str, belief_floor: float = 1e-18) -> TrackSet:
        """Select one arm and split; ``belief_floor`` bounds log(0) (see EnvConfig.belief_floor)."""
        rows = dataset.rows(arm, split)
        frames = dataset.frames.iloc[rows]
        track_ids = frames["track"].to_numpy()
        positions = frames["position"].to_numpy()
        # Group by track (first appearance order is already track order) and sort by position
        # within the track; a stable sort keeps time order among equal positions.
        unique_tracks, track_index = np.unique(track_ids, return_inverse=True)
        order = np.lexsort((frames["frame"].to_numpy(), positions, track_index))
        track_index = track_index[order]
        positions = positions[order]
        rows = rows[order]
        lengths = np.bincount(track_index, minlength=unique_tracks.size)
        starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
        labels = frames["label"].to_numpy()[order][starts]
        beliefs = np.maximum(dataset.beliefs[rows], belief_floor)
        return cls(
            log_beliefs=torch.from_numpy(np.log(beliefs).astype(np.float32)),
            positions=torch.from_numpy(positions.astype(np.float64)),
            frame_track=torch.from_numpy(track_index.astype(np.int64)),
            track_start=torch.from_numpy(starts.astype(np.int64)),
            track_length=torch.from_numpy(lengths.astype(np.int64)),
            track_label=torch.from_numpy(labels.astype(np.int64)),
            track_id=unique_tracks,
            frame_id=frames["frame"].to_numpy()[order],
            search_keys=torch.from_numpy(track_index * KEY_STRIDE + positions),
            arm=arm,
            split=split,
            dataset_hash=dataset.hash,
        )
