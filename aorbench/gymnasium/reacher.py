"""The thesis's reaching task: Gymnasium's MuJoCo ``Reacher-v5`` in the thesis's form.

A 2-joint planar arm reaches for a target placed at random each episode. As the thesis sets it
up: 128 steps per episode (not Gymnasium's 50), reward = -distance - ||a||^2 (both weights 1).
:class:`ReacherConfig` picks the observation and action variants:

- ``feature``: the simulator's 10-D vector (cos and sin of both joints, target x and y, both
  joint velocities, fingertip minus target in x and y);
- ``detection``: the same vector with the target's x, y replaced by a position found in a
  top-down render (``detection_size`` square, a camera over the arena centre looking straight
  down) by OpenCV's ``SimpleBlobDetector`` with its default parameters on the grey image, the
  first keypoint taken, mapped to the workspace by a projective matrix (homography) that
  :func:`calibrate` computes once from renders of known target positions; fingertip minus target
  is recomputed from the estimate. When nothing is found the estimate is (0, 0) (the thesis
  code's fallback); :class:`DetectionStats` counts those steps;
- ``pixels``: one RGB frame (``frame_size`` square, the same camera) as a (3, H, W) float image
  in [0, 1], flattened (the bridge declares its shape for a CNN).

Actions are continuous (the Box [-1, 1]^2), or each joint takes one of ``bins`` evenly spaced
values and the joints combine into one ``Discrete`` of bins^2 actions (product space, index =
i0 * bins + i1). By default the values span the env's own action range (Reacher-v5: [-1, 1], its
motors' ``ctrlrange``), as the thesis's discretisation formula (sec. 4.3.2) spreads them over the
action space's bounds; ``discrete_range = 3.0`` is the thesis code's -3..3 (a named variant), of
which MuJoCo clips every value beyond 1 while the control penalty uses the raw value
(:func:`discrete_values`, :data:`INTERPRETATIONS`).

:class:`EpisodeQuality` records what a policy does in each episode (the return split into its
distance and control parts, the final fingertip-target distance, the mean absolute joint
velocity); :func:`episode_quality` is the same measure as a pure function of one trajectory.

Rendering uses MuJoCo's offscreen context; ``MUJOCO_GL`` defaults to ``egl`` here. Before the
first render of a process :func:`check_renderer` renders one frame in a child process, so that a
missing GL library is a one-line :class:`~aorbench.errors.AorError` naming the Debian packages,
never a crash of the caller.
"""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from aorbench.errors import AorError
from aorbench.gymnasium import gym_bridge

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium
from gymnasium import spaces

OBSERVATIONS = ("feature", "detection", "pixels")
SUCCESS_TOLERANCE = 0.019
"""Final fingertip-target distance (m) counted as a success: the fingertip sphere (radius 0.01)
touches the target sphere (radius 0.009) in Gymnasium's reacher.xml. The thesis's own tolerance,
0.0001 m (its Alg. 4), is almost never reached; its rate is reported beside this one."""
THESIS_TOLERANCE = 1e-4
"""The thesis's success tolerance (Alg. 4, Table 4.2)."""
INTERPRETATIONS: dict[str, str] = {
    "discrete_range": (
        "The thesis (sec. 4.3.2) discretises 'the continuous action space in each dimension' into N values "
        "{a_min + j (a_max - a_min)/(N - 1)}, j = 0..N-1, of the action's range; Reacher's action space is the "
        "Box [-1, 1]^2 (reacher.xml: ctrlrange -1.0 1.0 on both motors), so the default spreads the N values "
        "over [-1, 1]. The thesis's '-3.0 to 3.0 in radian' (same section) is joint 2's angle limit, not a "
        "torque range. The thesis's code spreads them over -3..3 (variant range-3): MuJoCo clips every torque "
        "beyond 1, so N = 5 and 7 act as {-1, 0, 1} per joint and 16 of 25, 40 of 49 and 96 of 121 product "
        "actions repeat another action's torque at a higher control penalty."
    ),
    "success": (
        f"Success: final fingertip-target distance below {SUCCESS_TOLERANCE} m (the two spheres touch); the "
        f"thesis's tolerance {THESIS_TOLERANCE:g} m is reported beside it. Spinning: the mean absolute velocity "
        "of the two arm joints (rad/s) over the episode's steps, the 'fast spinning' the control penalty exists "
        "to prevent (thesis sec. 6.1.1)."
    ),
}
ACTIONS = ("continuous", "discrete")
RENDER_PACKAGES = {
    "egl": "libegl1 and libgl1-mesa-dri (apt-get install -y libegl1 libgl1-mesa-dri)",
    "osmesa": "libosmesa6 (apt-get install -y libosmesa6)",
    "glfw": "a display and libglfw3",
}
#: Where the target's x, y and fingertip-minus-target sit in Reacher-v5's observation.
TARGET_XY = slice(4, 6)
TIP_MINUS_TARGET = slice(8, 10)


@dataclass(frozen=True)
class ReacherConfig:
    """The thesis's Reacher (sec. 4.1.1, 4.3); every field a variant or a gap filled."""

    observation: str = "feature"
    """``feature``, ``detection`` or ``pixels`` (sec. 4.3.1)."""
    actions: str = "continuous"
    """``continuous`` or ``discrete`` (sec. 4.3.2)."""
    bins: int = 5
    """N, values per joint of the discrete variant (thesis: 5, 7, 11); N^2 actions."""
    discrete_range: float | None = None
    """Half-width of the N values per joint; None: the env's own action range (Reacher-v5:
    [-1, 1]), the thesis's sec. 4.3.2 formula {a_min + j (a_max - a_min) / (N - 1)} over the
    action space's bounds. 3.0 is the thesis code's -3..3 (a named variant, ``range-3``): MuJoCo
    clips the torque to [-1, 1], so N = 5 and 7 act as {-1, 0, 1} per joint while the control
    penalty charges the raw value (:data:`INTERPRETATIONS`)."""
    episode_steps: int = 128
    """Steps per episode: the thesis's rollout length (Tables 5.2/5.4/5.8) and its code's
    ``max_episode_steps=128``."""
    reward_dist_weight: float = 1.0
    """Weight of -distance (thesis: reward = -d - ||a||^2)."""
    reward_control_weight: float = 1.0
    """Weight of -||a||^2."""
    frame_size: int = 256
    """Side of the ``pixels`` frame (thesis: 256x256 RGB; smaller frames make the CNN cheaper)."""
    detection_size: int = 256
    """Side of the frame the detector sees (thesis: 256; 128 gave unstable detection)."""
    camera_distance: float = 0.65
    """Unstated: the top-down camera's height over the arena centre, so that every target
    (|goal| < 0.2) and the arm's reach (0.21) lie inside the 45-degree field of view."""
    calibration_grid: int = 5
    """Known target positions per axis of the calibration grid (within |x|, |y| <= 0.14)."""

    def __post_init__(self) -> None:
        if self.observation not in OBSERVATIONS:
            raise AorError(f"unknown observation variant {self.observation!r} (choose from {', '.join(OBSERVATIONS)})")
        if self.actions not in ACTIONS:
            raise AorError(f"unknown action variant {self.actions!r} (choose from {', '.join(ACTIONS)})")
        if self.actions == "discrete" and self.bins < 2:
            raise AorError(f"a discrete action space needs bins N >= 2 per joint, got {self.bins}")
        if self.discrete_range is not None and self.discrete_range <= 0:
            raise AorError(f"discrete_range must be positive, got {self.discrete_range}")
        if self.episode_steps < 1:
            raise AorError(f"episode_steps must be >= 1, got {self.episode_steps}")
        for name in ("frame_size", "detection_size"):
            if not 16 <= getattr(self, name) <= 1024:
                raise AorError(f"{name} must lie in 16..1024 pixels, got {getattr(self, name)}")
        if self.calibration_grid < 2:
            raise AorError(f"calibration_grid must be >= 2, got {self.calibration_grid}")

    @property
    def renders(self) -> bool:
        return self.observation != "feature"

    @property
    def render_size(self) -> int:
        return self.frame_size if self.observation == "pixels" else self.detection_size


def camera(config: ReacherConfig) -> dict[str, Any]:
    """MuJoCo's free camera over the arena centre, looking straight down (x right, y up)."""
    return {
        "distance": config.camera_distance,
        "elevation": -90.0,
        "azimuth": 90.0,
        "lookat": np.zeros(3),
        "trackbodyid": -1,
    }


def make_base(config: ReacherConfig) -> gymnasium.Env:
    """``Reacher-v5`` with the thesis's episode length and reward weights (rendering if needed)."""
    kwargs: dict[str, Any] = {
        "max_episode_steps": config.episode_steps,
        "reward_dist_weight": config.reward_dist_weight,
        "reward_control_weight": config.reward_control_weight,
    }
    if config.renders:
        kwargs.update(
            render_mode="rgb_array",
            width=config.render_size,
            height=config.render_size,
            default_camera_config=camera(config),
        )
    return gymnasium.make("Reacher-v5", **kwargs)


# Rendering -------------------------------------------------------------------------------------------
_RENDER_CHECKED: set[str] = set()

_PROBE = (
    "import gymnasium as g; e = g.make('Reacher-v5', render_mode='rgb_array', width=32, height=32); "
    "e.reset(seed=0); f = e.render(); assert f.shape == (32, 32, 3) and f.any(); print('ok')"
)


def check_renderer() -> None:
    """Render one frame in a child process; a failure is one line naming the missing package."""
    backend = os.environ.get("MUJOCO_GL", "egl")
    if backend in _RENDER_CHECKED:
        return
    try:
        probe = subprocess.run(
            [sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=120, env=dict(os.environ)
        )
        ok = probe.returncode == 0 and probe.stdout.strip().endswith("ok")
        detail = (probe.stderr.strip().splitlines() or ["exit status " + str(probe.returncode)])[-1]
    except subprocess.TimeoutExpired:
        ok, detail = False, "timed out"
    if not ok:
        package = RENDER_PACKAGES.get(backend, "an OpenGL library for MuJoCo")
        raise AorError(f"MuJoCo cannot render offscreen with MUJOCO_GL={backend} ({detail[:160]}): install {package}")
    _RENDER_CHECKED.add(backend)


# Detection -------------------------------------------------------------------------------------------
def _detector():
    import cv2

    return cv2.SimpleBlobDetector_create()


def detect_pixel(frame: np.ndarray, detector) -> np.ndarray | None:
    """(u, v) of the first blob SimpleBlobDetector finds in the grey frame, or None."""
    import cv2

    keypoints = detector.detect(cv2.cvtColor(np.ascontiguousarray(frame), cv2.COLOR_RGB2GRAY))
    return np.array(keypoints[0].pt) if keypoints else None


def _set_target(env: gymnasium.Env, xy: np.ndarray) -> None:
    base = env.unwrapped
    qpos, qvel = base.data.qpos.copy(), base.data.qvel.copy()
    qpos[-2:] = xy
    base.set_state(qpos, qvel)


def calibrate(config: ReacherConfig, seed: int = 0) -> np.ndarray:
    """The 3x3 homography from pixels to workspace x, y, fitted to renders of a grid of known
    target positions (the arm folded away from each). Raises if too few targets are found."""
    import cv2

    env = make_base(config)
    env.reset(seed=seed)
    detector = _detector()
    pixels, world = [], []
    grid = np.linspace(-0.14, 0.14, config.calibration_grid)
    for x in grid:
        for y in grid:
            xy = np.array([x, y])
            _set_target(env, xy)
            found = detect_pixel(env.render(), detector)
            if found is not None:
                pixels.append(found)
                world.append(xy)
    env.close()
    if len(pixels) < 4:
        raise AorError(f"calibration found the target in only {len(pixels)} of {grid.size**2} renders (needs 4)")
    matrix, _ = cv2.findHomography(np.array(pixels), np.array(world))
    if matrix is None:
        raise AorError("calibration: no homography fits the detected target positions")
    return matrix


def to_world(matrix: np.ndarray, pixel: np.ndarray) -> np.ndarray:
    u, v, w = matrix @ np.array([pixel[0], pixel[1], 1.0])
    return np.array([u / w, v / w])


@dataclass
class DetectionStats:
    """Detection counts and errors of one :class:`DetectedTarget` env."""

    steps: int = 0
    missed: int = 0
    errors: list[float] = field(default_factory=list)
    """Distance (m) between the estimate and the true target on every step where one was found."""

    @property
    def rate(self) -> float:
        return 1.0 - self.missed / self.steps if self.steps else float("nan")

    @property
    def mean_error(self) -> float:
        return float(np.mean(self.errors)) if self.errors else float("nan")


class DetectedTarget(gymnasium.ObservationWrapper):
    """The ``detection`` variant: target x, y (and fingertip minus target) from the detector."""

    def __init__(self, env: gymnasium.Env, matrix: np.ndarray) -> None:
        super().__init__(env)
        self.matrix = matrix
        self.detector = _detector()
        self.stats = DetectionStats()
        self.observation_space = spaces.Box(-np.inf, np.inf, (10,), np.float32)

    def estimate(self) -> np.ndarray:
        pixel = detect_pixel(self.env.render(), self.detector)
        self.stats.steps += 1
        if pixel is None:
            self.stats.missed += 1
            return np.zeros(2)  # the thesis code's fallback
        estimate = to_world(self.matrix, pixel)
        self.stats.errors.append(float(np.linalg.norm(estimate - self.env.unwrapped.data.qpos[-2:])))
        return estimate

    def observation(self, observation: np.ndarray) -> np.ndarray:
        out = np.asarray(observation, dtype=np.float32).copy()
        estimate = self.estimate()
        tip = self.env.unwrapped.get_body_com("fingertip")[:2]
        out[TARGET_XY] = estimate
        out[TIP_MINUS_TARGET] = tip - estimate
        return out


class PixelObservation(gymnasium.ObservationWrapper):
    """The ``pixels`` variant: the rendered RGB frame as (3, H, W) float32 in [0, 1]."""

    def __init__(self, env: gymnasium.Env, size: int) -> None:
        super().__init__(env)
        self.observation_space = spaces.Box(0.0, 1.0, (3, size, size), np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        frame = self.env.render()
        return np.ascontiguousarray(frame.transpose(2, 0, 1), dtype=np.float32) / 255.0


def discrete_values(config: ReacherConfig, low: float = -1.0, high: float = 1.0) -> np.ndarray:
    """The N values per joint: ``bins`` evenly spaced over [low, high] (the env's action range) or,
    with ``discrete_range`` set, over [-discrete_range, discrete_range]."""
    if config.discrete_range is not None:
        low, high = -config.discrete_range, config.discrete_range
    return np.linspace(low, high, config.bins)


class ProductDiscreteActions(gymnasium.ActionWrapper):
    """N values per joint, the joints' product as one Discrete(N^2) (index = i0 * N + i1)."""

    def __init__(self, env: gymnasium.Env, bins: int, values: np.ndarray) -> None:
        super().__init__(env)
        self.values = np.asarray(values, dtype=np.float64)
        self.bins = bins
        self.action_space = spaces.Discrete(bins * bins)

    def action(self, action: Any) -> np.ndarray:
        index = int(action)
        return np.array([self.values[index // self.bins], self.values[index % self.bins]])


_CALIBRATIONS: dict[tuple, np.ndarray] = {}


def make_reacher(config: ReacherConfig, calibration: np.ndarray | None = None) -> gymnasium.Env:
    """One env of the thesis's Reacher in the variant ``config`` names (calibrating if needed)."""
    if config.renders:
        check_renderer()
    env = EpisodeQuality(make_base(config))
    if config.observation == "detection":
        if calibration is None:
            key = (config.detection_size, config.camera_distance, config.calibration_grid)
            if key not in _CALIBRATIONS:
                _CALIBRATIONS[key] = calibrate(config)
            calibration = _CALIBRATIONS[key]
        env = DetectedTarget(env, calibration)
    elif config.observation == "pixels":
        env = PixelObservation(env, config.frame_size)
    else:
        env = gymnasium.wrappers.TransformObservation(
            env, lambda o: np.asarray(o, dtype=np.float32), spaces.Box(-np.inf, np.inf, (10,), np.float32)
        )
    if config.actions == "discrete":
        box = env.action_space
        values = discrete_values(config, float(box.low.min()), float(box.high.max()))
        env = ProductDiscreteActions(env, config.bins, values)
    return env


# What the policy does ------------------------------------------------------------------------------
QUALITY_FIELDS = ("distance_return", "control_return", "final_distance", "joint_speed")


def episode_quality(
    reward_dist: np.ndarray, reward_ctrl: np.ndarray, final_distance: float, joint_velocity: np.ndarray
) -> dict[str, float]:
    """What one episode's policy did: its return split into the distance part (sum of -d) and the
    control part (sum of -||a||^2), the fingertip-target distance after its last step, and its
    spinning (mean over steps of the mean absolute velocity of the two arm joints, rad/s)."""
    speed = np.abs(np.asarray(joint_velocity, dtype=np.float64)).reshape(len(reward_dist), -1)
    return {
        "distance_return": float(np.sum(reward_dist)),
        "control_return": float(np.sum(reward_ctrl)),
        "final_distance": float(final_distance),
        "joint_speed": float(speed.mean()) if speed.size else float("nan"),
    }


def quality_summary(episodes: list[dict[str, float]], tolerance: float = SUCCESS_TOLERANCE) -> dict[str, float]:
    """Means of :func:`episode_quality` over episodes, and the success rates (final distance below
    ``tolerance`` and below the thesis's 0.0001 m)."""
    if not episodes:
        return {name: float("nan") for name in (*QUALITY_FIELDS, "success", "success_thesis")}
    out = {name: float(np.mean([e[name] for e in episodes])) for name in QUALITY_FIELDS}
    finals = np.array([e["final_distance"] for e in episodes])
    out["success"] = float(np.mean(finals < tolerance))
    out["success_thesis"] = float(np.mean(finals < THESIS_TOLERANCE))
    return out


class EpisodeQuality(gymnasium.Wrapper):
    """Records :func:`episode_quality` of every finished episode in :attr:`episodes` (it changes
    nothing the agent sees). Sits right on ``Reacher-v5``, which reports both reward parts in
    ``info`` (the control part on the raw action, before MuJoCo clips it)."""

    def __init__(self, env: gymnasium.Env) -> None:
        super().__init__(env)
        self.episodes: list[dict[str, float]] = []
        self._dist: list[float] = []
        self._ctrl: list[float] = []
        self._speed: list[np.ndarray] = []

    def reset(self, **kwargs):
        self._dist, self._ctrl, self._speed = [], [], []
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        base = self.env.unwrapped
        self._dist.append(float(info["reward_dist"]))
        self._ctrl.append(float(info["reward_ctrl"]))
        self._speed.append(np.array(base.data.qvel[:2], dtype=np.float64))
        if terminated or truncated:
            final = float(np.linalg.norm(base.get_body_com("fingertip") - base.get_body_com("target")))
            self.episodes.append(
                episode_quality(np.array(self._dist), np.array(self._ctrl), final, np.array(self._speed))
            )
        return obs, reward, terminated, truncated, info


def find_wrapper(env: Any, kind: type) -> Any:
    """The first wrapper of type ``kind`` in ``env``'s chain (None if there is none)."""
    while env is not None:
        if isinstance(env, kind):
            return env
        env = getattr(env, "env", None)
    return None


def random_return(config: ReacherConfig, episodes: int = 20, seed: int = 0) -> float:
    """Mean return of the uniformly random policy on ``config``'s action set (feature observations:
    the observation does not change a random policy's return): the return scale the thesis claims'
    margins are relative to."""
    config = ReacherConfig(**{**config.__dict__, "observation": "feature"})
    return gym_bridge.random_return(make_reacher(config), episodes, seed)


def detection_report(config: ReacherConfig, resets: int = 1000, seed: int = 0) -> dict[str, float]:
    """Detection rate and mean position error (m) over ``resets`` random targets (first view each)."""
    if config.observation != "detection":
        config = ReacherConfig(**{**config.__dict__, "observation": "detection"})
    env = make_reacher(config)
    wrapper = env
    while not isinstance(wrapper, DetectedTarget):
        wrapper = wrapper.env
    for i in range(resets):
        env.reset(seed=seed + i)
    stats = wrapper.stats
    env.close()
    return {
        "resets": resets,
        "detection_rate": stats.rate,
        "fallbacks": stats.missed,
        "mean_error_m": stats.mean_error,
        "max_error_m": float(np.max(stats.errors)) if stats.errors else float("nan"),
    }
