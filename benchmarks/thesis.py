"""The thesis study: DQN, DDPG and PPO on the thesis's Reacher, by observation and action variant.

    python -m benchmarks.ablation thesis-reacher --profile quick
    python -m benchmarks.thesis --profile smoke            # the same entry point

Every cell of Tables 6.1-6.4 (algorithm x observation x N) is trained with the suite's own
methods through :class:`aorbench.gym_bridge.GymVecEnv` on :func:`aorbench.reacher.make_reacher`,
with the thesis's networks and hyper-parameters (its Tables 5.1-5.8; gaps filled as
:data:`INTERPRETATIONS` says): DQN is :mod:`methods.dql`, DDPG is :mod:`methods.td3_vtm`'s
``ddpg`` variant, PPO is :mod:`methods.ppo`. A run stores every training episode's return (the
learning curve), its wall time and, for ``detection``, the detector's counts; a finished run is
never redone. The report (:mod:`benchmarks.thesis_report`) then builds the tables beside the
thesis's numbers, the figures and the claims.

Profiles: ``smoke`` (CI: one seed, a few hundred steps, one cell per table plus one detection and
one pixel run), ``quick`` (every runnable cell, 2 seeds, 5,120 steps = 40 episodes, 64x64 frames;
under 30 minutes on 2 cores), ``paper`` (the thesis's 5 seeds 1, 2, 4, 8, 10, 1e5 steps as its
code's scripts and published curves support, PPO continuous 5e5, 256x256 frames).
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from aorbench.errors import AorError, cli_entry
from aorbench.gym_bridge import GymVecEnv
from aorbench.nn import set_threads
from aorbench.reacher import DetectedTarget, ReacherConfig, detection_report, make_reacher
from aorbench.record import TrainingRecord

THESIS_SEEDS = (1, 2, 4, 8, 10)
BINS = (5, 7, 11)
OBSERVATIONS = ("feature", "detection", "pixels")

#: table -> (algorithm, action kind, K of "the mean of the last K training episodes").
TABLES: dict[str, tuple[str, str, int]] = {
    "6.1": ("dqn", "discrete", 25),
    "6.2": ("ddpg", "continuous", 100),
    "6.3": ("ppo", "discrete", 50),
    "6.4": ("ppo", "continuous", 100),
}
#: The thesis's converged values (None: "not learned").
THESIS_NUMBERS: dict[tuple[str, str, int], float | None] = {
    ("6.1", "feature", 5): -77.39, ("6.1", "feature", 7): -70.64, ("6.1", "feature", 11): -85.22,
    ("6.1", "detection", 5): -77.30, ("6.1", "detection", 7): -70.54, ("6.1", "detection", 11): -196.03,
    ("6.1", "pixels", 5): -77.52, ("6.1", "pixels", 7): -73.52, ("6.1", "pixels", 11): -75.42,
    ("6.3", "feature", 5): -258.21, ("6.3", "feature", 7): -180.62, ("6.3", "feature", 11): -239.92,
    ("6.3", "detection", 5): -263.37, ("6.3", "detection", 7): -201.17, ("6.3", "detection", 11): -176.16,
    ("6.3", "pixels", 5): None, ("6.3", "pixels", 7): None, ("6.3", "pixels", 11): None,
    ("6.2", "feature", 0): -15.55, ("6.2", "detection", 0): -20.56, ("6.2", "pixels", 0): -29.10,
    ("6.4", "feature", 0): -32.69, ("6.4", "detection", 0): -34.99, ("6.4", "pixels", 0): None,
}  # fmt: skip

#: Cells the suite cannot run, and why (the report lists them under "not run").
NOT_RUNNABLE: dict[tuple[str, str], str] = {
    ("dqn", "pixels"): "the suite's DQL module builds an MLP Q network only (no CNN trunk)",
    ("ddpg", "pixels"): "TD3-VTM's actor and critics are MLPs only (no CNN trunk)",
}

INTERPRETATIONS: dict[str, str] = {
    "dqn": (
        "Table 5.1: Q network 64-32-16 ReLU, gamma 0.95, replay 1e6 (capped at the run's steps), batch 32, "
        "lr 1e-4, epsilon-greedy 0.1 throughout. Unstated, chosen: Adam (the thesis's Keras stack), the MSE "
        "loss, 'target updated every epoch' read as a hard copy every episode (128 steps), updates from 1,000 "
        "stored transitions (a quarter of the run if shorter), greedy evaluation."
    ),
    "ddpg": (
        "Table 5.3: actor 400-300 ReLU tanh, critic 400-300, gamma 0.99, replay 1e6 (capped), batch 64, actor "
        "lr 1e-4, critic 1e-3, tau 1e-3. Deviations: the critic takes the action at its input (TD3-VTM's critic), "
        "not at its second layer as the DDPG paper does; the noise is Gaussian (std 0.2 of the torque bound) "
        "because the thesis names an OU process without its parameters and the suite's DDPG adds Gaussian noise."
    ),
    "ppo": (
        "Tables 5.5-5.8: actor 64-64 tanh (continuous, Gaussian with a state-independent learned log sigma) or "
        "ReLU (discrete), critic 64-64 tanh, lr 2.5e-4 (Adam), 10 epochs, value coefficient 1, clip 0.2, "
        "gradient clip 5, entropy 0.01, gamma 0.99, rollouts of 128 steps. Unstated, chosen: GAE lambda 0.95; "
        "'batch 160' read as the minibatch, with 5 copies so that a rollout (640 steps) splits into 4 of them; "
        "images through the Nature-DQN CNN (the thesis code's PPO trunk)."
    ),
    "converged_value": (
        "The mean return of the last K training episodes (K per table: 25, 100, 50, 100). A run with fewer "
        "than 4K episodes (the quick and smoke profiles) uses its last quarter instead, and the table says so."
    ),
    "sample_efficiency": (
        "Undefined in the thesis. Used here: the area under the learning curve (the mean of all training "
        "episode returns, higher is better) and the environment steps until the running mean of 10 episodes "
        "first reaches the threshold (the midpoint between the cell's first-10 and best running mean, pooled "
        "per table)."
    ),
    "budgets": (
        "The thesis's tables say 1e6 steps; its text (pixels 'within 1e5 steps'), its code's scripts (DDPG 1e5, "
        "PPO discrete 1e5, PPO continuous 5e5) and published curves say 1e5: the paper profile uses those."
    ),
}


@dataclass(frozen=True)
class Cell:
    """One configuration of the thesis's tables."""

    table: str
    observation: str
    bins: int
    """N per joint; 0 for the continuous tables."""

    @property
    def algo(self) -> str:
        return TABLES[self.table][0]

    @property
    def name(self) -> str:
        return f"{self.algo}-{self.observation}-" + (f"N{self.bins}" if self.bins else "continuous")

    @property
    def runnable(self) -> bool:
        return (self.algo, self.observation) not in NOT_RUNNABLE


def all_cells() -> list[Cell]:
    cells = []
    for table, (_, kind, _) in TABLES.items():
        for observation in OBSERVATIONS:
            for bins in BINS if kind == "discrete" else (0,):
                cells.append(Cell(table, observation, bins))
    return cells


@dataclass(frozen=True)
class Profile:
    """How much of the study runs: seeds, steps per algorithm, frame size, which cells."""

    seeds: tuple[int, ...]
    steps: dict[str, int]
    """Algorithm (dqn, ddpg, ppo, ppo-continuous) -> environment steps per run."""
    frame_size: int
    detection_resets: int
    cells: tuple[str, ...] | None = None
    """Cell names to run; None: every runnable cell."""


PROFILES: dict[str, Profile] = {
    "smoke": Profile(
        seeds=(1,),
        steps={"dqn": 256, "ddpg": 256, "ppo": 640, "ppo-continuous": 640},
        frame_size=40,
        detection_resets=20,
        cells=(
            "dqn-feature-N5",
            "dqn-detection-N5",
            "ddpg-feature-continuous",
            "ppo-feature-N5",
            "ppo-feature-continuous",
            "ppo-pixels-continuous",
        ),
    ),
    "quick": Profile(
        seeds=(1, 2),
        steps={"dqn": 5_120, "ddpg": 5_120, "ppo": 5_120, "ppo-continuous": 5_120},
        frame_size=64,
        detection_resets=1_000,
    ),
    "paper": Profile(
        seeds=THESIS_SEEDS,
        steps={"dqn": 100_000, "ddpg": 100_000, "ppo": 100_000, "ppo-continuous": 500_000},
        frame_size=256,
        detection_resets=1_000,
    ),
}


def budget(cell: Cell, profile: Profile) -> int:
    key = "ppo-continuous" if cell.algo == "ppo" and not cell.bins else cell.algo
    return profile.steps[key]


def train_cell(cell: Cell, env: GymVecEnv, steps: int, seed: int):
    """Train the cell's method (the thesis's settings, :data:`INTERPRETATIONS`) on ``env``."""
    record = TrainingRecord()
    if cell.algo == "dqn":
        from methods import dql

        warm = min(1_000, max(steps // 4, 32))
        config = dql.Config(
            hidden_sizes=(64, 32, 16),
            gamma=0.95,
            horizon=env.horizon,
            num_envs=env.num_envs,
            iterations=steps // env.num_envs,
            batch_size=32,
            epsilon_start=0.1,
            epsilon_end=0.1,
            test_epsilon=0.0,
            lr=1e-4,
            lr_decay=1.0,
            lr_floor=1e-4,
            optimizer_kind="adam",
            weight_decay=0.0,
            loss="mse",
            buffer_capacity=max(min(1_000_000, steps), warm),
            learning_starts=warm,
            target_update_every=128,
            bootstrap_at_horizon=True,
            log_every=max(steps // 10, 1),
        )
        return dql.train(env, config, seed, record)
    if cell.algo == "ddpg":
        from methods import td3_vtm

        config = td3_vtm.Config(
            **td3_vtm.VARIANTS["ddpg"],
            hidden_sizes=(400, 300),
            gamma=0.99,
            batch_size=64,
            actor_lr=1e-4,
            critic_lr=1e-3,
            tau=1e-3,
            buffer_capacity=max(min(1_000_000, steps), 64),
            learning_starts=min(1_000, max(steps // 4, 64)),
            exploration_noise=0.2 * env.action_high,
            horizon=env.horizon,
            threshold=None,
            bootstrap_at_horizon=True,
            total_steps=steps,
            log_every=max(steps // 10, 1),
        )
        return td3_vtm.train(env, config, seed, record)
    from methods import ppo

    config = ppo.Config(
        actor_activation="relu" if cell.bins else "tanh",
        critic_activation="tanh",
        num_envs=env.num_envs,
        rollout_steps=128,
        minibatch_size=160,
        epochs=10,
        lr=2.5e-4,
        gamma=0.99,
        gae_lambda=0.95,
        clip_eps=0.2,
        entropy_coef=0.01,
        value_coef=1.0,
        max_grad_norm=5.0,
        cnn="nature",
        total_steps=steps,
    )
    return ppo.train(env, config, seed, record)


def num_copies(cell: Cell) -> int:
    return 5 if cell.algo == "ppo" else 1


def run_cell(cell: Cell, profile: Profile, seed: int) -> dict[str, Any]:
    """One training run; its episodes, wall time and detection counts."""
    set_threads(1)
    steps = budget(cell, profile)
    reacher = ReacherConfig(
        observation=cell.observation,
        actions="discrete" if cell.bins else "continuous",
        bins=cell.bins or 5,
        frame_size=profile.frame_size,
    )
    env = GymVecEnv(lambda: make_reacher(reacher), num_envs=num_copies(cell), seed=seed)
    start = time.perf_counter()
    train_cell(cell, env, steps, seed)
    wall = time.perf_counter() - start
    row: dict[str, Any] = {
        "cell": cell.name,
        "table": cell.table,
        "observation": cell.observation,
        "bins": cell.bins,
        "seed": seed,
        "steps": env.env_steps,
        "wall_s": wall,
        "steps_per_s": env.env_steps / wall,
        "frame_size": profile.frame_size if cell.observation == "pixels" else None,
        "episode_steps": [int(x) for x in env.episodes.steps()],
        "episode_returns": [float(x) for x in env.episodes.returns()],
    }
    if cell.observation == "detection":
        found = [w for w in (_find(e, DetectedTarget) for e in env.vec.envs) if w is not None]
        row["detection"] = {
            "steps": sum(w.stats.steps for w in found),
            "fallbacks": sum(w.stats.missed for w in found),
            "mean_error_m": float(np.mean([e for w in found for e in w.stats.errors] or [np.nan])),
        }
    env.close()
    return row


def _find(env, kind):
    while env is not None:
        if isinstance(env, kind):
            return env
        env = getattr(env, "env", None)
    return None


def run_study(profile_name: str, out: Path, report_dir: Path, only: str | None = None) -> int:
    """Train the profile's cells (``only``: comma-separated shell patterns of cell names), then
    build the report from every run stored for the profile."""
    if profile_name not in PROFILES:
        raise AorError(f"unknown profile {profile_name!r} (choose from {', '.join(PROFILES)})")
    profile = PROFILES[profile_name]
    runs = out / profile_name
    runs.mkdir(parents=True, exist_ok=True)
    cells = [c for c in all_cells() if c.runnable and (profile.cells is None or c.name in profile.cells)]
    if only:
        patterns = only.split(",")
        cells = [c for c in cells if any(fnmatch.fnmatch(c.name, p) for p in patterns)]
        if not cells:
            raise AorError(f"--cells {only!r} matches no cell of profile {profile_name!r}")
    detection_path = runs / "detection.json"
    if not detection_path.exists():
        start = time.perf_counter()
        report = detection_report(ReacherConfig(observation="detection"), resets=profile.detection_resets)
        report["wall_s"] = time.perf_counter() - start
        detection_path.write_text(json.dumps(report))
        print(f"detection: {report['detection_rate']:.3f} found, mean error {report['mean_error_m'] * 1000:.2f} mm")
    for cell in cells:
        for seed in profile.seeds:
            path = runs / f"{cell.name}-seed{seed}.json"
            if path.exists():
                continue
            row = run_cell(cell, profile, seed)
            staging = path.with_suffix(".tmp")
            staging.write_text(json.dumps(row))
            staging.replace(path)
            print(f"{cell.name} seed {seed}: {row['steps']} steps in {row['wall_s']:.0f} s", flush=True)
    from benchmarks import thesis_report

    thesis_report.build(runs, report_dir / profile_name)
    print(f"report: {report_dir / profile_name / 'report.md'}")
    return 0


@cli_entry
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.thesis", description=__doc__.split("\n\n")[0])
    parser.add_argument("--profile", default="quick", help=f"one of {', '.join(PROFILES)}")
    parser.add_argument("--out", type=Path, default=Path("results/thesis"))
    parser.add_argument("--report-dir", type=Path, default=Path("paper_tables/thesis"))
    parser.add_argument("--cells", help="only these cells: comma-separated patterns, e.g. 'ppo-*,dqn-feature-*'")
    args = parser.parse_args(argv)
    return run_study(args.profile, args.out, args.report_dir, args.cells)


if __name__ == "__main__":
    sys.exit(main())
