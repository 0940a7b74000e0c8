"""The track-layout checks every generated source shares (:class:`~data.synth.SynthConfig`,
:class:`~data.rendered.RenderedConfig`): objects, tracks per split, frames per track, sweep."""

from __future__ import annotations

from typing import Any


def check_track_layout(config: Any) -> None:
    """Raise ValueError unless ``config`` (with ``n_objects``, ``tracks_train/val/test``,
    ``frames_per_track``, ``frames_per_track_std`` and ``sweep_degrees``) describes a usable layout."""
    if config.n_objects < 2:
        raise ValueError(f"n_objects must be >= 2, got {config.n_objects}")
    if min(config.tracks_train, config.tracks_val, config.tracks_test) < 1:
        raise ValueError("every split needs at least one track per object and arm")
    if config.frames_per_track < 2 or config.frames_per_track_std < 0:
        raise ValueError("frames_per_track must be >= 2 and frames_per_track_std >= 0")
    if not 0.0 < config.sweep_degrees <= 360.0:
        raise ValueError(f"sweep_degrees must lie in (0, 360], got {config.sweep_degrees}")
