"""``rendered``: real meshes turned by a simulated arm, imaged by pybullet, recognised by a CNN.

The default data set of aorbench (docs/design.md section 2, issue 3). GERMS-shaped: 136 objects; per
object and arm 3 train, 1 validation and 2 test tracks (GERMS: 816 train and 549 test tracks);
each track turns the object through about 180 degrees in about 150 frames at an uneven speed,
from a grasp of its own, with joint positions in GERMS units (4096 per turn).

Pipeline (:func:`build`):

1. **objects**: the first ``n_objects`` usable meshes of ``pybullet_data/random_urdfs`` in sorted
   order; a missing, unreadable, non-finite, sliver-thin or unloadable mesh is skipped with its
   reason logged and recorded in the manifest. Every object is scaled to a bounding radius of 1
   and painted grey, so neither size nor colour names it.
2. **tracks** (:func:`plan_tracks`): every random choice drawn from the build's seed. What is a
   track's own: length, speed profile, grasp (start pose, off-centre offset), head shake. What it
   shares with tracks of other objects: its scene (head pose, lighting, object grey, background,
   grip), from a pool of ``n_scenes``, so that no nuisance is a fingerprint of a track.
3. **rendering** (:func:`render_images`): pybullet's CPU renderer in DIRECT mode, one process per
   core (it holds the GIL). Each object's frames are cached under ``data/cache/rendered-images-*``
   (temporary name, then rename), so an interrupted build resumes with the objects already done
   and a classifier-only change does not re-render.
4. **beliefs**: a CNN (:mod:`data.cnn_classifier`) trained on train tracks, early-stopped on
   validation tracks; its softmax over every frame is the belief table.
5. **manifest**: objects and skipped meshes, classifier curve, single-view accuracies, the test
   confusion matrix and timings (recognition with more views is the reporting side's
   :func:`~benchmarks.reporting.dataset_summary.recognition_summary`). Example
   frames and a contact sheet are saved beside the data set (``examples.npz``,
   ``contact_sheet.png``; see :mod:`data.rendered_report`).
"""

from __future__ import annotations

import hashlib
import io
import json
import logging
import math
import multiprocessing
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pybullet
from tqdm.auto import tqdm

from aorbench.config import config_to_dict
from aorbench.dataset import ARMS, SPLITS, BeliefDataset
from aorbench.errors import DataError
from data.classifier import track_folds
from data.cnn_classifier import CNNConfig, train_cnn
from data.layout import check_track_layout
from data.rendered_report import EXAMPLES_FILE, contact_sheet_png
from data.rendered_scene import (
    ARM_AXES,
    UNITS_PER_TURN,
    Mesh,
    ObjectJob,
    SceneRenderer,
    TrackPlan,
    inspect_mesh,
    mesh_candidates,
    read_images,
    render_job,
    render_object,
    start_worker,
)
from data.store import KEY_OMITS_DEFAULT, cache_root

log = logging.getLogger(__name__)

RENDER_VERSION = 1
"""Part of the render-cache key: bump it when a change to the scene changes the pixels."""

OBJECT_STREAM, SCENE_STREAM = 0, 1
"""Second word of the generator seeds: object tracks and the scene pool draw apart."""

HAND_HALF_EXTENTS = (0.5, 0.16, 0.25)
"""Half sizes of the hand box (long side along the wrist axis), in object radii."""

CLASSIFIER_ONLY_FIELDS = ("classifier", "example_objects", "example_frames", "cross_fit_folds")
"""Config fields that do not change the rendered pixels (left out of the render-cache key)."""


@dataclass(frozen=True)
class RenderedConfig:
    """Every knob of the rendered data set. Lengths are in object radii, angles in degrees.

    Ranges ``(low, high)`` are uniform draws per scene. The defaults are calibrated so that the
    task is about as hard as GERMS is described: single-view test accuracy between 30% and 60%,
    clearly higher after several views. Measured with seed 0 (left / right arm, test split):
    single view 35% / 37%, after 12 random moves 50% / 54%, after 12 moves of a label-knowing
    greedy oracle 84% / 84%, all views of a track fused 60% / 61%.
    """

    n_objects: int = 136
    mesh_folder: str = "random_urdfs"
    """Folder of ``pybullet_data`` whose sub-folders ``NNN/NNN.obj`` are the candidate objects."""
    min_thickness: float = 0.15
    """Skip meshes whose smallest principal spread is below this fraction of the largest
    (slivers that nearly vanish edge-on)."""
    tracks_train: int = 3
    """Train tracks per object and arm (GERMS: 816 train tracks = 136 objects x 6)."""
    tracks_val: int = 1
    """Validation tracks per object and arm (the classifier's early stopping)."""
    tracks_test: int = 2
    """Test tracks per object and arm (GERMS: 549 test tracks, about 136 x 4)."""
    frames_per_track: int = 150
    frames_per_track_std: float = 12.0
    """GERMS Table 1: 157 +- 12 train and 145 +- 19 test images per track."""
    sweep_degrees: float = 180.0
    sweep_jitter_degrees: float = 10.0
    """Each track turns by ``sweep_degrees`` plus a uniform draw in +-this."""
    speed_variation: float = 0.5
    """Relative amplitude of the uneven rotation speed along a track."""
    start_position_spread: float = 256.0
    """The first joint position of a track is uniform in +-this (GERMS units)."""
    start_pose_degrees: float = 20.0
    """The grasp turns the object about a random axis by up to this angle from its rest pose
    (180: any pose). Grasps in GERMS are alike; with any pose, 6 train sweeps cover too little of
    the object's views for a CNN to recognise a new track."""
    grasp_offset: float = 0.15
    """Std of the object's centre off the wrist axis (objects are not held at their centre)."""
    image_size: int = 64
    field_of_view: float = 40.0
    camera_shake: float = 0.04
    """Std of the per-frame wander of the camera target (a smooth AR(1) walk)."""
    n_scenes: int = 8
    """Scenes (head pose, lighting, background, albedo, grip) form a pool shared by all objects,
    like recording sessions; an object's tracks go through the pool in a shuffled order. A
    nuisance drawn afresh for every track would be a fingerprint of the track, and a CNN fitted to
    6 tracks per object recognises those instead of the object (measured: 99% train, 1%
    validation accuracy); shared scenes carry no label. With a pool much larger than the tracks
    per object, most test tracks show their object in a scene it was never trained in, which
    halved single-view accuracy (136 objects: 17% with 24 scenes)."""
    camera_distance: float = 4.0
    camera_distance_jitter: float = 0.1
    """Relative change of the camera distance per scene (uniform in +-this)."""
    camera_angle_jitter: float = 10.0
    """Head azimuth and elevation per scene, uniform in +-this."""
    light_spread: float = 30.0
    """Light azimuth uniform in +-this around the camera, elevation in -this/2..this."""
    ambient: tuple[float, float] = (0.4, 0.6)
    diffuse: tuple[float, float] = (0.4, 0.6)
    specular: tuple[float, float] = (0.0, 0.2)
    albedo: tuple[float, float] = (0.55, 0.9)
    """Grey level of the object: one palette for every object, so colour names none of them.
    Brighter than any background, as a flip of contrast between scenes is much harder to learn."""
    background_level: tuple[float, float] = (0.15, 0.45)
    """Mean grey of a background (never plain white)."""
    background_gradient: float = 0.15
    """Grey-level change of a background's linear gradient across the image."""
    hand_size: float = 1.0
    """Scale of the hand (occluder; the same box for every scene); 0 renders no hand."""
    hand_grip: tuple[float, float] = (0.2, 0.5)
    """How far the hand reaches into the object's bounding sphere along the wrist axis."""
    hand_albedo: tuple[float, float] = (0.15, 0.35)
    """Grey level of the hand (darker than any object)."""
    example_objects: int = 6
    """Objects shown in the contact sheet (one track per arm each)."""
    example_frames: int = 8
    """Frames per example track in the contact sheet."""
    classifier: CNNConfig = field(default_factory=CNNConfig)
    seed: int = 0
    cross_fit_folds: int = field(default=0, metadata={KEY_OMITS_DEFAULT: True})
    """0: every frame's belief comes from the one CNN fitted on the train tracks, so train-track
    beliefs are those of tracks it memorised (train accuracy far above test), and a policy meets
    other beliefs in training than in test. k >= 2: the train tracks are dealt into k folds
    (stratified by object and arm, as ``synth`` does, :func:`data.classifier.track_folds`) and each
    fold's beliefs come from a CNN fitted on the other folds (k more CNN fits; validation and test
    beliefs stay the full CNN's). Default 0 keeps the data set (and its hash) as before."""

    def __post_init__(self) -> None:
        check_track_layout(self)
        if not 0.0 <= self.sweep_jitter_degrees < self.sweep_degrees:
            raise ValueError("sweep_jitter_degrees must lie in [0, sweep_degrees)")
        multiple = 16 * self.classifier.input_pool
        if self.image_size < multiple or self.image_size % multiple:
            raise ValueError(f"image_size must be a positive multiple of 16 x classifier.input_pool = {multiple}")
        if not 0.0 < self.field_of_view < 180.0 or self.camera_distance <= 1.0:
            raise ValueError("field_of_view must lie in (0, 180) and camera_distance exceed 1 (the object's radius)")
        if not 0.0 <= self.camera_distance_jitter < 1.0 - 1.0 / self.camera_distance:
            raise ValueError("camera_distance_jitter must keep the camera outside the object")
        for name in ("ambient", "diffuse", "specular", "albedo", "background_level", "hand_grip", "hand_albedo"):
            low, high = getattr(self, name)
            if not 0.0 <= low <= high <= 1.0:
                raise ValueError(f"{name} must be a range (low, high) with 0 <= low <= high <= 1")
        nonnegative = (
            "min_thickness", "speed_variation", "start_position_spread", "start_pose_degrees", "grasp_offset",
            "camera_angle_jitter", "camera_shake", "light_spread", "background_gradient", "hand_size",
        )  # fmt: skip
        negative = [name for name in nonnegative if getattr(self, name) < 0]
        if negative:
            raise ValueError(f"{', '.join(negative)} must be >= 0")
        if self.n_scenes < 1:
            raise ValueError(f"n_scenes must be >= 1, got {self.n_scenes}")
        if self.example_objects < 1 or self.example_frames < 1:
            raise ValueError("example_objects and example_frames must be >= 1")
        if self.cross_fit_folds == 1 or self.cross_fit_folds < 0:
            raise ValueError(f"cross_fit_folds must be 0 or >= 2, got {self.cross_fit_folds}")

    @property
    def tracks_per_object(self) -> int:
        return len(ARMS) * (self.tracks_train + self.tracks_val + self.tracks_test)


# 1. Objects ----------------------------------------------------------------------------------
def select_meshes(config: RenderedConfig) -> tuple[list[Mesh], dict[str, str]]:
    """The first ``n_objects`` usable meshes in sorted order, and the reason each earlier one was skipped."""
    candidates = mesh_candidates(config.mesh_folder)
    meshes: list[Mesh] = []
    skipped: dict[str, str] = {}
    client = pybullet.connect(pybullet.DIRECT)
    try:
        for name, path in candidates:
            if len(meshes) == config.n_objects:
                break
            inspected = inspect_mesh(name, path, config.min_thickness, client)
            if isinstance(inspected, str):
                log.warning("skipping mesh %s: %s", name, inspected)
                skipped[name] = inspected
            else:
                meshes.append(inspected)
    finally:
        pybullet.disconnect(client)
    if len(meshes) < config.n_objects:
        raise DataError(
            f"pybullet_data/{config.mesh_folder} has {len(meshes)} usable meshes of {len(candidates)}, "
            f"fewer than n_objects={config.n_objects}"
        )
    return meshes, skipped


# 2. Tracks -----------------------------------------------------------------------------------
def track_positions(rng: np.random.Generator, n_frames: int, config: RenderedConfig) -> np.ndarray:
    """Joint positions of one track: a sweep at an uneven speed, read by an integer encoder."""
    phase = np.linspace(0.0, 2 * math.pi * rng.uniform(0.5, 2.0), n_frames - 1) + rng.uniform(0, 2 * math.pi)
    steps = (1.0 + config.speed_variation * np.sin(phase)) * rng.uniform(0.8, 1.2, n_frames - 1)
    steps = np.clip(steps, 0.05, None)
    sweep = config.sweep_degrees + rng.uniform(-config.sweep_jitter_degrees, config.sweep_jitter_degrees)
    offsets = np.concatenate([[0.0], np.cumsum(steps)]) / steps.sum() * (sweep / 360.0 * UNITS_PER_TURN)
    start = rng.uniform(-config.start_position_spread, config.start_position_spread)
    return np.round(start + offsets)


def random_unit_vector(rng: np.random.Generator) -> np.ndarray:
    vector = rng.standard_normal(3)
    return vector / np.linalg.norm(vector)


def draw_scene(rng: np.random.Generator, config: RenderedConfig) -> dict[str, Any]:
    """The :class:`TrackPlan` fields of one scene: head pose, lighting, object grey, hand, background."""
    light_azimuth = math.radians(rng.uniform(-config.light_spread, config.light_spread))
    light_elevation = math.radians(rng.uniform(-config.light_spread / 2, config.light_spread))
    angle_jitter = math.radians(config.camera_angle_jitter)
    distance_jitter = rng.uniform(-config.camera_distance_jitter, config.camera_distance_jitter)
    return {
        "camera_distance": config.camera_distance * (1.0 + distance_jitter),
        "camera_azimuth": rng.uniform(-angle_jitter, angle_jitter),
        "camera_elevation": rng.uniform(-angle_jitter, angle_jitter),
        "light_direction": (
            math.sin(light_azimuth) * math.cos(light_elevation),
            -math.cos(light_azimuth) * math.cos(light_elevation),
            math.sin(light_elevation),
        ),
        "ambient": rng.uniform(*config.ambient),
        "diffuse": rng.uniform(*config.diffuse),
        "specular": rng.uniform(*config.specular),
        "albedo": rng.uniform(*config.albedo),
        "hand_half_extents": tuple(config.hand_size * extent for extent in HAND_HALF_EXTENTS),
        "hand_grip": rng.uniform(*config.hand_grip),
        "hand_albedo": rng.uniform(*config.hand_albedo),
        "background_seed": int(rng.integers(2**63)),
        "background_level": rng.uniform(*config.background_level),
        "background_gradient": config.background_gradient,
    }


def scene_pool(config: RenderedConfig) -> list[dict[str, Any]]:
    """The ``n_scenes`` scenes shared by all objects."""
    rng = np.random.default_rng([config.seed, SCENE_STREAM])
    return [draw_scene(rng, config) for _ in range(config.n_scenes)]


def plan_track(rng: np.random.Generator, arm: str, scene: dict[str, Any], config: RenderedConfig) -> TrackPlan:
    """Draw what is the track's own (frames, speed, grasp, head shake) and set it in ``scene``."""
    n_frames = max(2, round(rng.normal(config.frames_per_track, config.frames_per_track_std)))
    positions = track_positions(rng, n_frames, config)
    pose_axis = random_unit_vector(rng)
    pose_angle = math.radians(rng.uniform(0.0, config.start_pose_degrees))
    start_rotation = np.concatenate([pose_axis * math.sin(pose_angle / 2), [math.cos(pose_angle / 2)]])
    wrist = np.array(ARM_AXES[arm])
    offset = rng.normal(0.0, config.grasp_offset, 3)
    offset -= (offset @ wrist) * wrist
    # A smooth wander (AR(1), correlation 0.8 between frames) rather than independent jumps.
    shake = np.zeros((n_frames, 3))
    kicks = rng.normal(0.0, config.camera_shake * math.sqrt(1 - 0.8**2), (n_frames, 3))
    shake[0] = rng.normal(0.0, config.camera_shake, 3)
    for index in range(1, n_frames):
        shake[index] = 0.8 * shake[index - 1] + kicks[index]
    return TrackPlan(
        positions=positions,
        arm=arm,
        start_rotation=tuple(float(v) for v in start_rotation),
        grasp_offset=tuple(float(v) for v in offset),
        camera_shake=shake,
        **scene,
    )


def plan_tracks(config: RenderedConfig, n_objects: int) -> tuple[pd.DataFrame, list[tuple[TrackPlan, ...]]]:
    """The frames table and, per object, the plans of its tracks (frames in the same order).

    Object ``label``'s tracks draw from a generator seeded by ``(seed, OBJECT_STREAM, label)``, so
    an object's tracks do not depend on how many objects are built. Track ids are
    ``label * tracks_per_object + k``, unique over the data set.
    """
    splits = [(split, getattr(config, f"tracks_{split}")) for split in SPLITS]
    columns: dict[str, list[np.ndarray]] = {
        name: [] for name in ("track", "frame", "position", "label", "arm", "split")
    }
    plans: list[tuple[TrackPlan, ...]] = []
    scenes = scene_pool(config)
    for label in range(n_objects):
        rng = np.random.default_rng([config.seed, OBJECT_STREAM, label])
        # The object's tracks go through the pool in a shuffled order, so they take different
        # scenes and, if the pool is smaller than the number of tracks, each scene about equally often.
        n_rounds = -(-config.tracks_per_object // len(scenes))
        scene_order = np.concatenate([rng.permutation(len(scenes)) for _ in range(n_rounds)])
        object_plans = []
        for arm in ARMS:
            for split, count in splits:
                for _ in range(count):
                    plan = plan_track(rng, arm, scenes[scene_order[len(object_plans)]], config)
                    n = plan.n_frames
                    columns["track"].append(np.full(n, label * config.tracks_per_object + len(object_plans)))
                    columns["frame"].append(np.arange(n))
                    columns["position"].append(plan.positions)
                    columns["label"].append(np.full(n, label))
                    columns["arm"].append(np.full(n, arm))
                    columns["split"].append(np.full(n, split))
                    object_plans.append(plan)
        plans.append(tuple(object_plans))
    frames = pd.DataFrame({name: np.concatenate(parts) for name, parts in columns.items()})
    return frames, plans


# 3. Rendering --------------------------------------------------------------------------------
def render_cache_folder(config: RenderedConfig) -> Path:
    """Where this config's rendered frames are cached; the key ignores classifier-only fields."""
    fields = {name: value for name, value in config_to_dict(config).items() if name not in CLASSIFIER_ONLY_FIELDS}
    payload = json.dumps({"version": RENDER_VERSION, "config": fields}, sort_keys=True)
    return cache_root() / f"rendered-images-{hashlib.sha256(payload.encode()).hexdigest()[:16]}"


def render_images(
    config: RenderedConfig,
    meshes: list[Mesh],
    plans: list[tuple[TrackPlan, ...]],
    workers: int | None = None,
    progress: bool = True,
) -> tuple[np.ndarray, int]:
    """Grey frames (N, S, S) uint8 of every object in label order, and how many objects were cached.

    Objects already in the render cache are read back; the rest are rendered by ``workers``
    processes (default: one per core) and cached one object per file.
    """
    folder = render_cache_folder(config)
    folder.mkdir(parents=True, exist_ok=True)
    size = config.image_size
    shapes = [(sum(plan.n_frames for plan in object_plans), size, size) for object_plans in plans]
    outputs = [folder / f"object_{label:03d}.npz" for label in range(len(meshes))]
    todo = [
        (ObjectJob(mesh=mesh, plans=object_plans, output=output), shape[0])
        for mesh, object_plans, output, shape in zip(meshes, plans, outputs, shapes, strict=True)
        if read_images(output, shape) is None
    ]
    jobs = [job for job, _ in todo]
    cached = len(meshes) - len(todo)
    workers = min(workers or os.cpu_count() or 1, max(len(todo), 1))
    with tqdm(
        total=sum(n_frames for _, n_frames in todo), desc="rendering", unit="frame", disable=not progress or not todo
    ) as bar:
        if workers == 1:
            renderer = SceneRenderer(size, config.field_of_view)
            try:
                for job in jobs:
                    bar.update(render_object(renderer, job))
            finally:
                renderer.close()
        else:
            # spawn, not fork: the parent may hold torch's thread pools, which do not survive a fork.
            context = multiprocessing.get_context("spawn")
            with context.Pool(workers, initializer=start_worker, initargs=(size, config.field_of_view)) as pool:
                for n_frames in pool.imap_unordered(render_job, jobs):
                    bar.update(n_frames)
    images = np.empty((sum(shape[0] for shape in shapes), size, size), dtype=np.uint8)
    begin = 0
    for output, shape in zip(outputs, shapes, strict=True):
        stored = read_images(output, shape)
        if stored is None:
            raise DataError(f"rendered frames {output} vanished or broke while building; build again")
        images[begin : begin + shape[0]] = stored
        begin += shape[0]
    return images, cached


# 4-5. Beliefs and manifest -------------------------------------------------------------------
def example_frames(frames: pd.DataFrame, images: np.ndarray, config: RenderedConfig) -> dict[str, np.ndarray]:
    """Frames for the contact sheet: per example object and arm, its first train track, evenly sampled."""
    n_objects = int(frames["label"].max()) + 1
    labels = np.unique(np.linspace(0, n_objects - 1, min(config.example_objects, n_objects)).round().astype(int))
    rows, row_labels, row_arms, row_positions = [], [], [], []
    for label in labels:
        for arm in ARMS:
            track = frames[(frames["label"] == label) & (frames["arm"] == arm) & (frames["split"] == "train")]
            track = track[track["track"] == track["track"].iloc[0]]
            picks = np.linspace(0, len(track) - 1, config.example_frames).round().astype(int)
            rows.append(images[track.index.to_numpy()[picks]])
            row_labels.append(label)
            row_arms.append(arm)
            row_positions.append(track["position"].to_numpy()[picks])
    return {
        "images": np.stack(rows),
        "labels": np.array(row_labels),
        "arms": np.array(row_arms),
        "positions": np.stack(row_positions),
    }


def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    return buffer.getvalue()


def cross_fit_beliefs(
    images: np.ndarray, frames: pd.DataFrame, beliefs: np.ndarray, config: RenderedConfig, progress: bool
) -> tuple[np.ndarray, list[dict[str, Any]]]:
    """``beliefs`` with the train rows cross-fitted (``config.cross_fit_folds``; 0: unchanged), and
    one record per fold: its CNN's validation accuracy and best epoch."""
    if not config.cross_fit_folds:
        return beliefs, []
    split, labels = frames["split"].to_numpy(), frames["label"].to_numpy()
    train = split == "train"
    strata = labels * len(ARMS) + (frames["arm"].to_numpy() == ARMS[1])
    fold = track_folds(frames["track"].to_numpy(), strata, train, config.cross_fit_folds, config.seed)
    beliefs = beliefs.copy()
    record = []
    for index in range(config.cross_fit_folds):
        held_out = fold == index
        seed = config.seed + 1 + index
        result = train_cnn(
            images, labels, train & ~held_out, split == "val", beliefs.shape[1], config.classifier, seed, progress
        )
        beliefs[held_out] = result.beliefs[held_out]
        best = result.curve[result.best_epoch]["val_accuracy"]
        record.append({"fold": index, "val_accuracy": best, "best_epoch": result.best_epoch})
    return beliefs, record


def build(config: RenderedConfig, workers: int | None = None, progress: bool = True) -> BeliefDataset:
    """Render, train the classifier and return the belief data set (uncached; see ``data.registry``)."""
    started = time.perf_counter()
    meshes, skipped = select_meshes(config)
    frames, plans = plan_tracks(config, len(meshes))
    images, cached_objects = render_images(config, meshes, plans, workers, progress)
    rendered = time.perf_counter()
    split = frames["split"].to_numpy()
    labels = frames["label"].to_numpy()
    result = train_cnn(
        images, labels, split == "train", split == "val", len(meshes), config.classifier, config.seed, progress
    )
    beliefs, folds = cross_fit_beliefs(images, frames, result.beliefs, config, progress)
    classified = time.perf_counter()
    predicted = beliefs.argmax(1)
    test = split == "test"
    confusion = np.zeros((len(meshes), len(meshes)), dtype=np.int64)
    np.add.at(confusion, (labels[test], predicted[test]), 1)
    examples = example_frames(frames, images, config)
    manifest = {
        "n_classes": len(meshes),
        "objects": [mesh.name for mesh in meshes],
        "skipped_meshes": skipped,
        "image_size": config.image_size,
        "classifier_curve": result.curve,
        "classifier_best_epoch": result.best_epoch,
        "classifier_temperature": result.temperature,
        "single_view_accuracy": {
            name: float((predicted[split == name] == labels[split == name]).mean()) for name in SPLITS
        },
        "test_confusion": confusion.tolist(),
        "render_cache": render_cache_folder(config).name,
        "render_cached_objects": cached_objects,
    }
    if folds:
        manifest["classifier_folds"] = folds
    manifest["seconds"] = {
        "render": rendered - started,
        "classifier": classified - rendered,
        "total": time.perf_counter() - started,
    }
    extras = {EXAMPLES_FILE: npz_bytes(examples), "contact_sheet.png": contact_sheet_png(examples)}
    return BeliefDataset(frames, beliefs, manifest, extras=extras)
