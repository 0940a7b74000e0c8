"""The rendered data set: deterministic pixels, GERMS-shaped tracks, clean splits, a tiny build."""

from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np
import pytest
import torch

from aorbench.config import replace_checked
from aorbench.dataset import SPLITS
from aorbench.env import EnvConfig, ViewpointPlanningVecEnv
from aorbench.errors import ConfigError, DataError
from aorbench.tracks import TrackSet
from benchmarks.reporting.dataset_summary import recognition_summary
from data import rendered, rendered_report
from data.cnn_classifier import CNNConfig, train_cnn
from data.rendered import RenderedConfig, plan_tracks, render_cache_folder, render_images, select_meshes
from data.rendered_scene import UNITS_PER_TURN, SceneRenderer, inspect_mesh, mesh_candidates
from data.store import cached_build

# Its module fixtures are costly: under pytest-xdist (--dist loadgroup) its tests share one worker.
pytestmark = pytest.mark.xdist_group("test_rendered")


TINY = RenderedConfig(
    n_objects=3,
    tracks_train=2,
    tracks_val=1,
    tracks_test=1,
    frames_per_track=12,
    frames_per_track_std=1.0,
    image_size=32,
    example_objects=2,
    example_frames=3,
    classifier=CNNConfig(width=4, hidden=16, epochs=2, batch_size=64, threads=1),
)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("AORBENCH_DATA_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


@pytest.fixture(scope="module")
def tiny_build(tmp_path_factory):
    """One tiny build for the module (a few seconds), from an empty cache."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("AORBENCH_DATA_CACHE", str(tmp_path_factory.mktemp("cache")))
        captured = {}

        def spying_train_cnn(images, labels, train, val, *args, **kwargs):
            captured.update(train=train.copy(), val=val.copy())
            return train_cnn(images, labels, train, val, *args, **kwargs)

        patch.setattr(rendered, "train_cnn", spying_train_cnn)
        dataset = cached_build("rendered", TINY, lambda config: rendered.build(config, workers=1, progress=False))
        yield dataset, captured


def test_rendering_one_object_is_deterministic():
    config = dataclasses.replace(TINY, frames_per_track=5)
    meshes, _ = select_meshes(config)
    _, plans = plan_tracks(config, 1)
    first, second = SceneRenderer(32, config.field_of_view), SceneRenderer(32, config.field_of_view)
    try:
        images = first.render(meshes[0], plans[0][0])
        # A second track in between must not leak its lighting into a re-render of the first.
        first.render(meshes[0], plans[0][-1])
        again = first.render(meshes[0], plans[0][0])
        fresh = second.render(meshes[0], plans[0][0])
    finally:
        first.close()
        second.close()
    assert images.dtype == np.uint8 and images.shape == (plans[0][0].n_frames, 32, 32)
    np.testing.assert_array_equal(images, again)
    np.testing.assert_array_equal(images, fresh)
    assert images.std() > 5, "frames should show an object, not a flat image"
    assert not (images[0] == images[-1]).all(), "the object turns between the first and last frame"


def test_pool_renders_the_same_pixels_as_one_process(cache):
    config = dataclasses.replace(TINY, n_objects=2, frames_per_track=4, tracks_train=1)
    meshes, _ = select_meshes(config)
    frames, plans = plan_tracks(config, len(meshes))
    pooled, _ = render_images(config, meshes, plans, workers=2, progress=False)
    for path in render_cache_folder(config).iterdir():
        path.unlink()
    inline, cached = render_images(config, meshes, plans, workers=1, progress=False)
    assert cached == 0
    assert pooled.shape == (len(frames), 32, 32)
    np.testing.assert_array_equal(pooled, inline)


def test_tracks_have_the_declared_structure():
    config = dataclasses.replace(TINY, n_objects=4, frames_per_track=150, frames_per_track_std=12.0)
    frames, plans = plan_tracks(config, config.n_objects)
    per_track = frames.groupby("track")
    assert frames["track"].nunique() == config.n_objects * config.tracks_per_object
    assert per_track["label"].nunique().max() == 1 and per_track["split"].nunique().max() == 1
    assert per_track["arm"].nunique().max() == 1
    counts = frames.groupby(["label", "arm", "split"])["track"].nunique()
    for split in SPLITS:
        assert (counts.xs(split, level="split") == getattr(config, f"tracks_{split}")).all()
    sweep_low = (config.sweep_degrees - config.sweep_jitter_degrees) / 360 * UNITS_PER_TURN
    sweep_high = (config.sweep_degrees + config.sweep_jitter_degrees) / 360 * UNITS_PER_TURN
    for _, track in per_track:
        positions = track.sort_values("frame")["position"].to_numpy()
        assert (np.diff(positions) >= 0).all(), "positions are monotone in time"
        assert abs(positions[0]) <= config.start_position_spread + 1
        assert sweep_low - 1 <= positions[-1] - positions[0] <= sweep_high + 1
        assert 90 <= len(positions) <= 210
    lengths = per_track.size()
    assert 140 <= lengths.mean() <= 160
    # Uneven speed: the frame-to-frame step varies along a track.
    steps = np.diff(plans[0][0].positions)
    assert steps.std() / steps.mean() > 0.1
    assert abs(math.degrees((plans[0][0].positions[-1] - plans[0][0].positions[0]) * 2 * math.pi / 4096) - 180) <= 11


@pytest.mark.parametrize("n_scenes", [3, 8, 20])
def test_an_objects_tracks_go_through_the_shared_scenes(n_scenes):
    config = dataclasses.replace(TINY, n_scenes=n_scenes)
    _, plans = plan_tracks(config, 3)
    pool = {plan.background_seed for object_plans in plans for plan in object_plans}
    assert len(pool) <= n_scenes
    for object_plans in plans:
        uses = collections.Counter(plan.background_seed for plan in object_plans)
        # As evenly as the pool allows: 8 tracks over 3 scenes use each 2 or 3 times.
        assert max(uses.values()) == -(-config.tracks_per_object // n_scenes)


def test_tracks_are_deterministic_and_per_object():
    frames, plans = plan_tracks(TINY, 3)
    again, _ = plan_tracks(TINY, 3)
    _, fewer_plans = plan_tracks(TINY, 2)
    assert frames.equals(again)
    np.testing.assert_array_equal(plans[1][0].positions, fewer_plans[1][0].positions)
    other, _ = plan_tracks(dataclasses.replace(TINY, seed=1), 3)
    assert not frames["position"].equals(other["position"])


def test_broken_and_thin_meshes_are_skipped_with_a_reason(tmp_path):
    import pybullet

    client = pybullet.connect(pybullet.DIRECT)
    try:
        names = dict(mesh_candidates("random_urdfs"))
        assert "non-finite" in inspect_mesh("nan", names["random_urdfs/168"], 0.15, client)
        assert inspect_mesh("missing", tmp_path / "absent.obj", 0.15, client) == "file missing"
        sliver = tmp_path / "sliver.obj"
        sliver.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0.001\nf 1 2 3\nf 2 3 4\n")
        assert "thin sliver" in inspect_mesh("sliver", sliver, 0.15, client)
        garbage = tmp_path / "garbage.obj"
        garbage.write_text("v 0 zero 0\nf 1 2 3\n")
        assert "unreadable" in inspect_mesh("garbage", garbage, 0.15, client)
    finally:
        pybullet.disconnect(client)
    meshes, skipped = select_meshes(dataclasses.replace(TINY, n_objects=170))
    assert len(meshes) == 170 and "random_urdfs/168" in skipped
    assert "random_urdfs/168" not in {mesh.name for mesh in meshes}


def test_too_few_meshes_is_a_data_error():
    with pytest.raises(DataError, match="usable meshes"):
        select_meshes(dataclasses.replace(TINY, mesh_folder="no_such_folder"))


def test_bad_config_values_are_config_errors():
    with pytest.raises(ConfigError, match="n_objects"):
        replace_checked(TINY, {"n_objects": 1})
    with pytest.raises(ConfigError, match="ambient"):
        replace_checked(TINY, {"ambient": [0.8, 0.2]})
    with pytest.raises(ConfigError, match="image_size"):
        replace_checked(TINY, {"image_size": 40})


def test_a_damaged_render_cache_file_is_rendered_again(cache):
    config = dataclasses.replace(TINY, n_objects=2, frames_per_track=4, tracks_train=1)
    meshes, _ = select_meshes(config)
    _, plans = plan_tracks(config, len(meshes))
    images, _ = render_images(config, meshes, plans, workers=1, progress=False)
    folder = render_cache_folder(config)
    (folder / "object_001.npz").write_bytes(b"half a file")
    (folder / ".object_000.npz.partial.npz").write_bytes(b"left over by an interrupted worker")
    again, cached = render_images(config, meshes, plans, workers=1, progress=False)
    assert cached == 1
    np.testing.assert_array_equal(images, again)


def test_classifier_trains_on_train_tracks_only(tiny_build):
    dataset, captured = tiny_build
    frames = dataset.frames
    split = frames["split"].to_numpy()
    np.testing.assert_array_equal(captured["train"], split == "train")
    np.testing.assert_array_equal(captured["val"], split == "val")
    train_tracks = set(frames["track"][captured["train"]])
    held_out = set(frames["track"][split != "train"])
    assert train_tracks and held_out and not train_tracks & held_out
    with pytest.raises(ValueError, match="overlap"):
        train_cnn(np.zeros((4, 16, 16), np.uint8), np.zeros(4), np.ones(4, bool), np.ones(4, bool), 2, CNNConfig(), 0)


def test_tiny_build_is_a_valid_dataset_that_loads_into_the_environment(tiny_build):
    dataset, _ = tiny_build
    assert dataset.n_classes == TINY.n_objects
    np.testing.assert_allclose(dataset.beliefs.sum(1), 1.0, atol=1e-4)
    manifest = dataset.manifest
    assert manifest["source"] == "rendered" and len(manifest["objects"]) == TINY.n_objects
    assert set(manifest["single_view_accuracy"]) == set(SPLITS)
    assert np.array(manifest["test_confusion"]).sum() == (dataset.frames["split"] == "test").sum()
    assert len(manifest["classifier_curve"]) >= 1
    summary = recognition_summary(dataset)
    for arm in ("left", "right"):
        recognition = summary[arm]
        assert len(recognition["curves"]["oracle"]) == 13
        assert recognition["oracle_12_moves"] >= recognition["single_view"] - 1e-9
        tracks = TrackSet.from_dataset(dataset, arm, "test")
        env = ViewpointPlanningVecEnv(tracks, EnvConfig(), num_envs=4)
        step = env.step(torch.full((4,), 128.0))
        assert torch.isfinite(step.obs).all() and step.obs.shape == (4, TINY.n_objects)
    assert (dataset.folder / "contact_sheet.png").read_bytes().startswith(b"\x89PNG")


def test_second_build_is_a_cache_hit(tiny_build, monkeypatch):
    dataset, _ = tiny_build
    monkeypatch.setenv("AORBENCH_DATA_CACHE", str(dataset.folder.parent))

    def fail(config):
        raise AssertionError("a cached build must not rebuild")

    again = cached_build("rendered", TINY, fail)
    assert again.hash == dataset.hash
    np.testing.assert_array_equal(again.beliefs, dataset.beliefs)


def test_report_helpers(tiny_build):
    dataset, _ = tiny_build
    table = rendered_report.statistics_table(dataset.frames)
    assert list(table.index) == list(SPLITS)
    assert list(table.columns) == ["tracks", "images_per_track_mean", "images_per_track_std", "images"]
    assert table.loc["train", "tracks"] == TINY.n_objects * 2 * TINY.tracks_train
    assert table["images"].sum() == len(dataset.frames)
    by_arm = rendered_report.statistics_table(dataset.frames, by_arm=True)
    assert len(by_arm) == 6 and by_arm["images"].sum() == len(dataset.frames)
    examples = rendered_report.load_examples(dataset)
    assert examples["images"].shape == (2 * TINY.example_objects, TINY.example_frames, 32, 32)
    figure = rendered_report.contact_sheet(dataset)
    assert len(figure.axes) == 2 * TINY.example_objects * TINY.example_frames
