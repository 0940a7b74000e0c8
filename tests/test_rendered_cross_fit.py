"""``rendered`` with cross-fitted train-track beliefs: an option that leaves the default build as it was."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from data import rendered
from data.cnn_classifier import train_cnn
from data.rendered import RenderedConfig, render_cache_folder
from data.store import cached_build, config_key
from tests.test_rendered import TINY


def test_the_default_keeps_the_cache_key_of_builds_made_before_the_option():
    # The keys of the default configs before cross_fit_folds existed (measured on that commit).
    assert config_key("rendered", RenderedConfig()) == "e06a3c4a3ce60fbf"
    assert config_key("rendered", RenderedConfig(cross_fit_folds=3)) != "e06a3c4a3ce60fbf"
    # The option does not change the pixels: the render cache is shared.
    assert render_cache_folder(RenderedConfig(cross_fit_folds=3)) == render_cache_folder(RenderedConfig())


def test_cross_fit_folds_is_checked():
    for folds in (1, -2):
        with pytest.raises(ValueError, match="cross_fit_folds"):
            RenderedConfig(cross_fit_folds=folds)


def test_cross_fitted_train_beliefs_come_from_cnns_that_never_saw_their_tracks(tmp_path, monkeypatch):
    monkeypatch.setenv("AORBENCH_DATA_CACHE", str(tmp_path / "cache"))
    masks = []

    def spying_train_cnn(images, labels, train, val, *args, **kwargs):
        masks.append(train.copy())
        return train_cnn(images, labels, train, val, *args, **kwargs)

    monkeypatch.setattr(rendered, "train_cnn", spying_train_cnn)

    def build(config):
        return rendered.build(config, workers=1, progress=False)

    plain = cached_build("rendered", TINY, build)
    crossed = cached_build("rendered", dataclasses.replace(TINY, cross_fit_folds=2), build)
    frames = crossed.frames
    split, track = frames["split"].to_numpy(), frames["track"].to_numpy()
    train = split == "train"
    full, *folds = masks[1:]  # masks[0] is the plain build's one CNN
    np.testing.assert_array_equal(full, train)
    assert len(folds) == 2
    held_out = [train & ~mask for mask in folds]
    np.testing.assert_array_equal(held_out[0] | held_out[1], train)  # every train row is held out once
    assert not (held_out[0] & held_out[1]).any()
    for rows in held_out:
        assert not set(track[rows]) & set(track[train & ~rows])  # whole tracks go to a fold
        # every object and arm keeps tracks in the other fold
        kept = frames[train & ~rows]
        assert len(kept.groupby(["label", "arm"])) == len(frames[train].groupby(["label", "arm"]))
    # Validation and test beliefs are the full CNN's, as in the plain build; train ones differ.
    np.testing.assert_array_equal(crossed.beliefs[~train], plain.beliefs[~train])
    assert not np.allclose(crossed.beliefs[train], plain.beliefs[train])
    assert crossed.hash != plain.hash
    assert [fold["fold"] for fold in crossed.manifest["classifier_folds"]] == [0, 1]
    assert "classifier_folds" not in plain.manifest
