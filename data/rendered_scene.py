"""The scene of the rendered data set: meshes, track plans and pybullet's CPU renderer.

This module is what a render worker process runs, so it imports only numpy and pybullet.
Everything random is decided beforehand, in the parent, as a :class:`TrackPlan` per track;
rendering a plan is a pure function of it, so any worker renders any object to the same pixels.

Geometry (right-handed, lengths in object radii): the object's bounding sphere has radius 1 and
turns about the wrist axis of the arm through the origin; the head camera looks at the origin
from ``-y`` with ``+z`` up, so image right is ``+x``. The hand is a box on the wrist axis that
grips the object from the side the axis comes from, and turns with it.
"""

from __future__ import annotations

import logging
import math
import os
import sys
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet
import pybullet_data

log = logging.getLogger(__name__)

UNITS_PER_TURN = 4096
"""GERMS joint units: a 12-bit encoder, 512 units = 45 degrees (as the GERMS release)."""

ARM_AXES = {"left": (1.0, 0.0, 0.0), "right": (0.0, 0.0, 1.0)}
"""Wrist axis of each arm: the left arm holds the object from the image's left and turns it about
the horizontal axis; the right arm holds it from below and turns it about the vertical axis."""

HAND_REST_AXIS = np.array([1.0, 0.0, 0.0])
"""The hand box is built with its long side along +x and then turned onto the wrist axis."""

LUMINANCE = (0.299, 0.587, 0.114)
"""Weights of red, green and blue in the grey level (ITU-R BT.601)."""


@dataclass(frozen=True)
class Mesh:
    """A usable mesh: file, and the transform that centres it and scales it to radius 1."""

    name: str
    path: str
    centre: tuple[float, float, float]
    scale: float


@dataclass(frozen=True)
class TrackPlan:
    """Everything needed to render one track; drawn in the parent from the build's seed.

    Per-frame arrays have one row per frame; the rest is constant over the track.
    """

    positions: np.ndarray
    """(n,) joint positions in GERMS units, non-decreasing; the turn angle is their offset."""
    arm: str
    start_rotation: tuple[float, float, float, float]
    """Quaternion (x, y, z, w) of the grasp: the object's pose at the track's first frame."""
    grasp_offset: tuple[float, float, float]
    """Object centre relative to the wrist axis (perpendicular to it): objects are held off-centre."""
    camera_distance: float
    camera_azimuth: float
    camera_elevation: float
    """Per-track head pose (radians) around the default view from -y."""
    camera_shake: np.ndarray
    """(n, 3) per-frame offset of the camera target (a head that is never quite still)."""
    light_direction: tuple[float, float, float]
    ambient: float
    diffuse: float
    specular: float
    albedo: float
    """Grey level of the object (the same palette for every object: colour carries no identity)."""
    hand_half_extents: tuple[float, float, float]
    """Half sizes of the hand box (long side first); all zero for no hand."""
    hand_grip: float
    """How far the hand reaches into the object's bounding sphere along the wrist axis."""
    hand_albedo: float
    background_seed: int
    """Seeds the direction of the background's gradient."""
    background_level: float
    background_gradient: float

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])


def mesh_candidates(folder: str) -> list[tuple[str, Path]]:
    """``(name, obj path)`` of every object in a ``pybullet_data`` folder, in sorted order."""
    root = Path(pybullet_data.getDataPath()) / folder
    if not root.is_dir():
        return []
    return [
        (f"{folder}/{entry.name}", entry / f"{entry.name}.obj") for entry in sorted(root.iterdir()) if entry.is_dir()
    ]


def read_obj_vertices(path: Path) -> np.ndarray:
    """Vertex positions (V, 3) of a Wavefront .obj file; raises ValueError if it has no faces."""
    vertices, n_faces = [], 0
    with open(path) as lines:
        for line in lines:
            if line.startswith("v "):
                vertices.append([float(value) for value in line.split()[1:4]])
            elif line.startswith("f "):
                n_faces += 1
    if n_faces == 0 or len(vertices) < 4:
        raise ValueError(f"{len(vertices)} vertices and {n_faces} faces")
    return np.array(vertices, dtype=np.float64)


def inspect_mesh(name: str, path: Path, min_thickness: float, client: int) -> Mesh | str:
    """The normalised :class:`Mesh`, or the reason why this mesh is skipped."""
    if not path.is_file():
        return "file missing"
    try:
        vertices = read_obj_vertices(path)
    except (OSError, ValueError) as error:
        return f"unreadable: {error}"
    if not np.isfinite(vertices).all():
        return "non-finite vertex coordinates"
    lows, highs = vertices.min(0), vertices.max(0)
    centre = (lows + highs) / 2
    radius = float(np.linalg.norm(vertices - centre, axis=1).max())
    if radius <= 0:
        return "all vertices coincide"
    # Principal spreads, not the bounding box, so a diagonal sliver is caught too.
    spreads = np.linalg.svd(vertices - vertices.mean(0), compute_uv=False)
    thickness = float(spreads[-1] / spreads[0])
    if thickness < min_thickness:
        return f"thin sliver (thickness ratio {thickness:.3f} < {min_thickness})"
    shape = pybullet.createVisualShape(pybullet.GEOM_MESH, fileName=str(path), physicsClientId=client)
    if shape < 0:
        return "pybullet cannot load it"
    return Mesh(name=name, path=str(path), centre=tuple(float(c) for c in centre), scale=1.0 / radius)


def axis_quaternions(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Quaternions (n, 4), x-y-z-w, of turns by ``angles`` (n,) about the unit vector ``axis``."""
    half = np.asarray(angles, dtype=np.float64)[:, None] / 2
    return np.concatenate([np.sin(half) * np.asarray(axis)[None, :], np.cos(half)], axis=1)


def quaternion_products(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """Row-wise rotation ``second`` followed by ``first`` (Hamilton product, (n, 4) x-y-z-w)."""
    x1, y1, z1, w1 = np.moveaxis(np.atleast_2d(first), 1, 0)
    x2, y2, z2, w2 = np.moveaxis(np.atleast_2d(second), 1, 0)
    return np.stack(
        [
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        ],
        axis=1,
    )


def rotate(quaternions: np.ndarray, vector: np.ndarray) -> np.ndarray:
    """``vector`` (3,) turned by each unit quaternion (n, 4): (n, 3)."""
    u, w = quaternions[:, :3], quaternions[:, 3:]
    return vector + 2.0 * np.cross(u, np.cross(u, vector) + w * vector)


def hand_rest_quaternion(axis: np.ndarray) -> np.ndarray:
    """The turn that lays the hand box's long side (+x) onto the wrist ``axis``."""
    cross = np.cross(HAND_REST_AXIS, axis)
    if np.linalg.norm(cross) < 1e-9:
        return np.array([0.0, 0.0, 0.0, 1.0])
    angle = math.acos(float(np.clip(HAND_REST_AXIS @ axis, -1.0, 1.0)))
    return axis_quaternions(cross / np.linalg.norm(cross), np.array([angle]))[0]


def background_image(plan: TrackPlan, size: int) -> np.ndarray:
    """The track's static grey background (size, size), float in [0, 1]: a level and a gradient.

    No texture: blotched backgrounds, even from a shared pool, let the CNN learn scene-object
    combinations instead of shapes (measured on 40 objects: 22% validation accuracy with blotches,
    43% without).
    """
    ys, xs = np.mgrid[0:size, 0:size] / max(size - 1, 1) - 0.5
    angle = np.random.default_rng(plan.background_seed).uniform(0, 2 * math.pi)
    gradient = math.cos(angle) * xs + math.sin(angle) * ys
    return np.clip(plan.background_level + plan.background_gradient * gradient, 0.0, 1.0)


class SceneRenderer:
    """One pybullet DIRECT client that renders tracks of one object at a time."""

    def __init__(self, image_size: int, field_of_view: float) -> None:
        self.client = pybullet.connect(pybullet.DIRECT)
        self.image_size = image_size
        self.field_of_view = field_of_view

    def close(self) -> None:
        pybullet.disconnect(self.client)

    def _bodies(self, mesh: Mesh, plan: TrackPlan) -> tuple[int, int | None]:
        """Create the object (and hand) bodies for one track, visual shapes only (no physics)."""
        scale = mesh.scale
        shape = pybullet.createVisualShape(
            pybullet.GEOM_MESH,
            fileName=mesh.path,
            meshScale=[scale] * 3,
            visualFramePosition=[-c * scale for c in mesh.centre],
            rgbaColor=[plan.albedo, plan.albedo, plan.albedo, 1.0],
            physicsClientId=self.client,
        )
        if shape < 0:
            raise RuntimeError(f"pybullet cannot load {mesh.path}")
        body = pybullet.createMultiBody(baseMass=0, baseVisualShapeIndex=shape, physicsClientId=self.client)
        if not any(plan.hand_half_extents):
            return body, None
        hand_shape = pybullet.createVisualShape(
            pybullet.GEOM_BOX,
            halfExtents=list(plan.hand_half_extents),
            rgbaColor=[plan.hand_albedo, plan.hand_albedo, plan.hand_albedo, 1.0],
            physicsClientId=self.client,
        )
        hand = pybullet.createMultiBody(baseMass=0, baseVisualShapeIndex=hand_shape, physicsClientId=self.client)
        return body, hand

    def render(self, mesh: Mesh, plan: TrackPlan) -> np.ndarray:
        """The track's frames as grey uint8 images (n, size, size)."""
        pybullet.resetSimulation(physicsClientId=self.client)
        body, hand = self._bodies(mesh, plan)
        size = self.image_size
        background = background_image(plan, size)
        axis = np.array(ARM_AXES[plan.arm])
        start = np.array(plan.start_rotation)
        hand_rest = hand_rest_quaternion(axis)
        # The hand sits on the wrist axis, outside the object, reaching ``hand_grip`` into it.
        hand_centre = -axis * (1.0 + plan.hand_half_extents[0] - plan.hand_grip)
        direction = np.array(
            [
                math.sin(plan.camera_azimuth) * math.cos(plan.camera_elevation),
                -math.cos(plan.camera_azimuth) * math.cos(plan.camera_elevation),
                math.sin(plan.camera_elevation),
            ]
        )
        projection = pybullet.computeProjectionMatrixFOV(
            self.field_of_view, 1.0, 0.1, plan.camera_distance + 10.0, physicsClientId=self.client
        )
        angles = (plan.positions - plan.positions[0]) * (2 * math.pi / UNITS_PER_TURN)
        turns = axis_quaternions(axis, angles)
        object_positions = rotate(turns, np.array(plan.grasp_offset)).tolist()
        object_rotations = quaternion_products(turns, start).tolist()
        hand_rotations = quaternion_products(turns, hand_rest).tolist()
        targets = plan.camera_shake
        eyes = targets + plan.camera_distance * direction
        rgba_frames = np.empty((plan.n_frames, size * size * 4), dtype=np.uint8)
        segmentation_frames = np.empty((plan.n_frames, size * size), dtype=np.int32)
        for index in range(plan.n_frames):
            pybullet.resetBasePositionAndOrientation(
                body, object_positions[index], object_rotations[index], physicsClientId=self.client
            )
            if hand is not None:
                pybullet.resetBasePositionAndOrientation(
                    hand, hand_centre.tolist(), hand_rotations[index], physicsClientId=self.client
                )
            view = pybullet.computeViewMatrix(
                eyes[index].tolist(), targets[index].tolist(), [0, 0, 1], physicsClientId=self.client
            )
            # Every lighting argument on every call: the tiny renderer keeps the last values otherwise.
            _, _, rgba, _, segmentation = pybullet.getCameraImage(
                size,
                size,
                view,
                projection,
                lightDirection=list(plan.light_direction),
                lightColor=[1.0, 1.0, 1.0],
                lightDistance=10.0,
                # Shadows double the render time (measured 0.43 to 0.84 ms a frame).
                shadow=0,
                lightAmbientCoeff=plan.ambient,
                lightDiffuseCoeff=plan.diffuse,
                lightSpecularCoeff=plan.specular,
                renderer=pybullet.ER_TINY_RENDERER,
                physicsClientId=self.client,
            )
            rgba_frames[index] = np.reshape(rgba, -1)
            segmentation_frames[index] = np.reshape(segmentation, -1)
        rgb = np.reshape(rgba_frames, (plan.n_frames, size, size, 4)).astype(np.float32)
        grey = sum(weight * rgb[..., channel] for channel, weight in enumerate(LUMINANCE))
        empty = np.reshape(segmentation_frames, (plan.n_frames, size, size)) < 0
        # No sensor noise: it would make the cached frames incompressible (about 10x larger)
        # while the CNN averages it away; the track-level nuisances are what make views hard.
        image = np.where(empty, (background * 255.0).astype(np.float32)[None], grey)
        return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def write_images_atomically(path: Path, images: np.ndarray) -> None:
    """Save ``images`` to ``path`` (.npz): written under a temporary name, then renamed."""
    descriptor, staging = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".npz", dir=path.parent)
    try:
        with os.fdopen(descriptor, "wb") as handle:
            np.savez_compressed(handle, images=images)
        os.replace(staging, path)
    except BaseException:
        Path(staging).unlink(missing_ok=True)
        raise


def read_images(path: Path, expected_shape: tuple[int, ...]) -> np.ndarray | None:
    """Images cached at ``path`` if they are there, readable and of the expected shape; else None."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as stored:
            images = stored["images"]
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as error:
        log.warning("re-rendering %s: cannot read it (%s)", path.name, error)
        return None
    if images.shape != expected_shape or images.dtype != np.uint8:
        log.warning("re-rendering %s: shape %s, expected %s", path.name, images.shape, expected_shape)
        return None
    return images


@dataclass(frozen=True)
class ObjectJob:
    """One worker task: render every track of one object into one cache file."""

    mesh: Mesh
    plans: tuple[TrackPlan, ...]
    output: Path


def render_object(renderer: SceneRenderer, job: ObjectJob) -> int:
    """Render one object's tracks and cache them; return the number of frames."""
    images = np.concatenate([renderer.render(job.mesh, plan) for plan in job.plans])
    write_images_atomically(job.output, images)
    return int(images.shape[0])


_worker_renderer: SceneRenderer | None = None


def start_worker(image_size: int, field_of_view: float) -> None:
    """Pool initializer: one renderer (pybullet client) per worker process, kept for all jobs."""
    global _worker_renderer
    # A spawned worker re-imports the parent's main module, which may pull in torch: keep it to
    # one thread so that the workers do not oversubscribe the cores they share.
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)
    _worker_renderer = SceneRenderer(image_size, field_of_view)


def render_job(job: ObjectJob) -> int:
    """Pool task: :func:`render_object` with this worker's renderer."""
    return render_object(_worker_renderer, job)
