"""The synth generator: GERMS's shape, determinism, and views a policy can exploit."""

from __future__ import annotations

import numpy as np
import pytest

from aorbench.config import replace_checked
from aorbench.errors import ConfigError
from data.registry import load_dataset
from data.synth import SynthConfig, generate_features
from tests.conftest import SMALL_SYNTH


def test_default_shape_is_germs_like():
    frames, features = generate_features(SynthConfig())
    per_track = frames.groupby("track").agg(n=("frame", "size"), label=("label", "first"),
                                            arm=("arm", "first"), split=("split", "first"),
                                            span=("position", lambda p: p.max() - p.min()))
    assert frames["label"].nunique() == 136
    counts = per_track.groupby(["arm", "split"]).size()
    assert counts[("left", "train")] == 136 * 3 and counts[("right", "test")] == 136 * 2
    assert 140 <= per_track["n"].mean() <= 160
    assert np.allclose(per_track["span"], 2048, atol=1)  # 180 degrees in GERMS units
    assert features.shape == (len(frames), 32)


def test_positions_increase_along_each_track():
    frames, _ = generate_features(SynthConfig(n_objects=4))
    assert (frames.groupby("track")["position"].diff().dropna() > 0).all()


def test_same_config_same_hash_and_cache(small_synth):
    again = load_dataset("synth", **SMALL_SYNTH)
    assert again.hash == small_synth.hash
    fresh = replace_checked(SynthConfig(), SMALL_SYNTH)
    from data.synth import build

    assert build(fresh).hash == small_synth.hash  # rebuilt from scratch: identical content
    other = load_dataset("synth", **{**SMALL_SYNTH, "seed": 1})
    assert other.hash != small_synth.hash


def test_nearby_views_correlated_far_views_not():
    frames, features = generate_features(SynthConfig(n_objects=8, frame_noise=0.0, track_noise=0.0))
    features = features - features.mean(0)
    tracks = [features[frames["track"].to_numpy() == t] for t in frames["track"].unique()]

    def correlation(lag):
        """Pooled over every track: features ``lag`` frames apart."""
        a = np.concatenate([x[:-lag].ravel() for x in tracks])
        b = np.concatenate([x[lag:].ravel() for x in tracks])
        return np.corrcoef(a, b)[0, 1]

    assert correlation(1) > 0.95  # ~1.2 degrees apart
    assert abs(correlation(100)) < 0.2  # ~120 degrees apart


def test_beliefs_are_overconfident_and_train_tracks_cross_fitted(small_synth):
    accuracy = small_synth.manifest["single_view_accuracy"]
    assert 0.25 < accuracy["test"] < 0.75
    # Cross-fitted train beliefs are about as right as test ones (not memorised: ~0.8).
    assert abs(accuracy["train"] - accuracy["test"]) < 0.1
    assert len(small_synth.manifest["classifier_folds"]) == 3
    # Test beliefs are miscalibrated the way a real classifier's are: more confident than right.
    rows = small_synth.rows("left", "test")
    confidence = small_synth.beliefs[rows].max(axis=1).mean()
    assert confidence > accuracy["test"] + 0.05


def test_bad_config_values():
    with pytest.raises(ConfigError, match="ambiguity"):
        load_dataset("synth", ambiguity=1.5)
    with pytest.raises(ConfigError, match="no field 'objects'"):
        load_dataset("synth", objects=3)
    with pytest.raises(ConfigError, match="expected an integer"):
        load_dataset("synth", n_objects="many")
