"""Rendering speed of the rendered data set: frames per second of one pybullet process.

Run with ``pytest benchmarks/perf/test_rendered_perf.py --benchmark-enable``. The full build
renders about 245,000 frames split over one process per core, so its render time is roughly
245,000 / (cores x the frames per second measured here).
"""

from __future__ import annotations

import dataclasses

import pytest

from data.rendered import RenderedConfig, plan_tracks, select_meshes
from data.rendered_scene import SceneRenderer

FRAMES = 150


@pytest.fixture(scope="module")
def one_track():
    config = dataclasses.replace(RenderedConfig(), n_objects=2, frames_per_track=FRAMES, frames_per_track_std=0.0)
    meshes, _ = select_meshes(config)
    _, plans = plan_tracks(config, 1)
    renderer = SceneRenderer(config.image_size, config.field_of_view)
    yield renderer, meshes[0], plans[0][0]
    renderer.close()


def test_render_one_track(benchmark, one_track):
    renderer, mesh, plan = one_track
    images = benchmark.pedantic(renderer.render, args=(mesh, plan), rounds=5, warmup_rounds=1)
    assert images.shape[0] == FRAMES
    benchmark.extra_info["frames"] = FRAMES
