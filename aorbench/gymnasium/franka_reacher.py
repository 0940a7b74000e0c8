"""FrankaReacher, RECONSTRUCTED: the thesis's 7-DOF Panda reaching task (its sec. 4.1.2, Alg. 5)
built from the Franka Panda MJCF that the ``gymnasium-robotics`` package ships (its Franka
Kitchen assets, Apache-licensed from Vikash Kumar's model). The thesis's own model was never
published, so this is not its environment: the arm's links, masses, joint limits and position
actuators are gymnasium-robotics', and everything the thesis does not state is a field of
:class:`FrankaReacherConfig`.

What the thesis states and this keeps [T]: a Panda arm standing at the middle of one edge of a
thin yellow platform reaches a blue ball; every episode starts from the same arm pose with the
target at the same place; reward (Alg. 5) R = -w_d d - w_c ||a||^2 with w_d = 2p = 1.8 and
w_c = 0.025 (1 - p) = 0.0025 (p = 0.9), d the distance between the end effector and the target;
the episode ends only at its time limit; actions are joint angles within the joint limits
(its sec. 5.1: "the limitations of joint angle are decided according to the technical
specifications").

Chosen here (fields): actions in [-1, 1]^7 mapped linearly onto each position actuator's control
range (the control penalty is taken on these normalised actions, as Reacher's is on its raw
ones); the fingers held closed; ``frame_skip`` physics steps of 2 ms per action; the feature
observation (joint angles, joint velocities, target position, end effector minus target: 20
numbers, Reacher's layout for 7 joints); the start pose (the middle of each joint's range) and the
target position; 128 steps per episode. Only the ``feature`` observation exists (no detection or
pixel variant).
"""

from __future__ import annotations

import importlib.util
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec

from aorbench.errors import AorError

RECONSTRUCTION = (
    "a reconstruction, not the thesis's model (never published): gymnasium-robotics' Franka Panda MJCF with the "
    "thesis's platform, ball target and Alg. 5 reward"
)
ASSETS = ("envs", "assets", "kitchen_franka", "franka_assets")
"""Where the Panda MJCF lies inside the gymnasium-robotics package."""
ARM_JOINTS = 7
ENV_ID = "FrankaReacherReconstruction-v0"


@dataclass(frozen=True)
class FrankaReacherConfig:
    """The reconstructed FrankaReacher (module docstring: what is the thesis's and what is chosen)."""

    distance_weight: float = 1.8
    """w_d = 2p, p = 0.9 (Alg. 5) [T]."""
    control_weight: float = 0.0025
    """w_c = 0.025 (1 - p), p = 0.9 (Alg. 5) [T]."""
    max_episode_steps: int = 128
    """Unstated for FrankaReacher (its PPO rollout is 2048 steps): Reacher's 128 chosen."""
    frame_skip: int = 10
    """Physics steps (2 ms each, the MJCF's timestep) per action: 20 ms, Reacher-v5's control period."""
    target: tuple[float, float, float] = (0.5, 0.2, 0.35)
    """The ball's fixed position (m, in the arm's base frame); unstated, chosen within the 855 mm reach."""
    start_pose: tuple[float, ...] | None = None
    """The 7 joint angles every episode starts from; None: the middle of each joint's range (unstated)."""
    platform_size: tuple[float, float, float] = (0.45, 0.6, 0.01)
    """Half sizes (m) of the thin yellow platform; the arm stands at the middle of its -x edge."""

    def __post_init__(self) -> None:
        if self.max_episode_steps < 1 or self.frame_skip < 1:
            raise AorError("max_episode_steps and frame_skip must be >= 1")
        if self.start_pose is not None and len(self.start_pose) != ARM_JOINTS:
            raise AorError(f"start_pose needs {ARM_JOINTS} joint angles, got {len(self.start_pose)}")


def assets_folder() -> Path:
    """The Panda MJCF folder of the installed gymnasium-robotics (found without importing it)."""
    spec = importlib.util.find_spec("gymnasium_robotics")
    if spec is None or not spec.submodule_search_locations:
        raise AorError("FrankaReacher needs the Panda model of gymnasium-robotics: pip install gymnasium-robotics")
    folder = Path(next(iter(spec.submodule_search_locations))).joinpath(*ASSETS)
    if not (folder / "chain.xml").exists():
        raise AorError(f"gymnasium-robotics has no Panda MJCF at {folder} (a version without Franka Kitchen?)")
    return folder


def model_xml(config: FrankaReacherConfig, folder: Path) -> str:
    """The scene: gymnasium-robotics' Panda (its meshes, defaults, arm chain and position actuators)
    on the thesis's platform, with the ball target."""
    actuators = ElementTree.parse(folder / "actuator.xml").getroot()
    lines = [ElementTree.tostring(a, encoding="unicode").strip() for a in actuators.iter("position")]
    px, py, pz = config.platform_size
    tx, ty, tz = config.target
    return f"""<mujoco model="franka_reacher_reconstruction">
  <include file="{folder / "assets.xml"}"/>
  <compiler angle="radian" meshdir="{folder / "meshes"}"/>
  <worldbody>
    <light directional="true" pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="3 3 0.1" pos="0 0 {-2 * pz}" rgba=".3 .3 .3 1"/>
    <geom name="platform" type="box" size="{px} {py} {pz}" pos="{px} 0 {-pz}" rgba="1 .85 0 1"/>
    <body name="panda_base" pos="0 0 0">
      <include file="{folder / "chain.xml"}"/>
    </body>
    <body name="target" pos="{tx} {ty} {tz}">
      <geom name="target" type="sphere" size=".03" rgba="0 .2 1 1" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator>
    {"".join(lines)}
  </actuator>
</mujoco>"""


class FrankaReacher(gymnasium.Env):
    """The reconstructed FrankaReacher (module docstring); make it with :func:`make_franka_reacher`."""

    metadata: ClassVar[dict] = {"render_modes": []}

    def __init__(self, config: FrankaReacherConfig | None = None) -> None:
        import mujoco

        self.config = config or FrankaReacherConfig()
        self._mujoco = mujoco
        self.model = mujoco.MjModel.from_xml_string(model_xml(self.config, assets_folder()))
        self.data = mujoco.MjData(self.model)
        if self.model.nu < ARM_JOINTS:
            raise AorError(f"the Panda MJCF has {self.model.nu} actuators, FrankaReacher needs {ARM_JOINTS}")
        ranges = self.model.actuator_ctrlrange[:ARM_JOINTS]
        self._ctrl_mid, self._ctrl_half = ranges.mean(axis=1), (ranges[:, 1] - ranges[:, 0]) / 2
        self._end_effector = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, "end_effector")
        self._target = np.asarray(self.config.target, dtype=np.float64)
        joint_ranges = self.model.jnt_range[:ARM_JOINTS]
        pose = self.config.start_pose
        self._start = joint_ranges.mean(axis=1) if pose is None else np.asarray(pose, dtype=np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, (ARM_JOINTS,), dtype=np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, (4 * ARM_JOINTS - 8,), dtype=np.float64)

    def _fingertip(self) -> np.ndarray:
        return self.data.site_xpos[self._end_effector].copy()

    def _obs(self) -> np.ndarray:
        q, v = self.data.qpos[:ARM_JOINTS], self.data.qvel[:ARM_JOINTS]
        return np.concatenate([q, v, self._target, self._fingertip() - self._target])

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:ARM_JOINTS] = self._start
        self.data.ctrl[:ARM_JOINTS] = self._start
        self._mujoco.mj_forward(self.model, self.data)
        return self._obs(), {}

    def step(self, action):
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(ARM_JOINTS), -1.0, 1.0)
        self.data.ctrl[:ARM_JOINTS] = self._ctrl_mid + a * self._ctrl_half
        self.data.ctrl[ARM_JOINTS:] = 0.0  # fingers closed
        self._mujoco.mj_step(self.model, self.data, nstep=self.config.frame_skip)
        distance = float(np.linalg.norm(self._fingertip() - self._target))
        control = float(np.square(a).sum())
        # Alg. 5: R = w_d R_distance + w_c R_control with R_distance = -d, R_control = -||a||^2.
        reward = -self.config.distance_weight * distance - self.config.control_weight * control
        info = {"distance": distance, "reward_dist": -distance, "reward_ctrl": -control}
        return self._obs(), reward, False, False, info


def make_franka_reacher(config: FrankaReacherConfig | None = None) -> gymnasium.Env:
    """The reconstructed FrankaReacher with its time limit (``max_episode_steps``)."""
    config = config or FrankaReacherConfig()
    env = FrankaReacher(config)
    # Unregistered, but with a spec that states its time limit (the bridge sizes rollouts by it).
    env.spec = EnvSpec(ENV_ID, entry_point=f"{__name__}:FrankaReacher", max_episode_steps=config.max_episode_steps)
    return gymnasium.wrappers.TimeLimit(env, config.max_episode_steps)
