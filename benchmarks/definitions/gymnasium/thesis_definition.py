"""The thesis study's definition: its cells (algorithm x observation x N), profiles, the thesis's
published numbers and the interpretations of its gaps. Shared by the runner
(:mod:`benchmarks.running.gymnasium.thesis_runner`) and the report
(:mod:`benchmarks.reporting.gymnasium.thesis_report`), so that the report never imports what trains.
"""

from __future__ import annotations

from dataclasses import dataclass

THESIS_SEEDS = (1, 2, 4, 8, 10)
BINS = (5, 7, 11)
OBSERVATIONS = ("feature", "detection", "pixels")
FAILED_SUBFOLDER = "failed"
"""Where the runner stores a failed run's one-line error and traceback (``<cell>-seed<N>.json``) in its
runs folder, and the report reads it."""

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

#: Cells the suite cannot run, and why (the report lists them under "not run"). Every cell of
#: Tables 6.1-6.4 runs today: DQL and TD3-VTM's DDPG take a CNN trunk (``Config.trunk``).
NOT_RUNNABLE: dict[tuple[str, str], str] = {}

PAPER_NOT_RUN: dict[str, str] = {
    "pixels": (
        "needs a GPU or days of CPU: 1e5 steps of 256x256 frames cost about 6 (DQN) to 40 (DDPG) days per run on "
        "one CPU core, measured per update"
    ),
    "detection": (
        "needs about 0.7 core-hours per 1e5-step run (a 256x256 render and a blob detection every step, ~12 ms, "
        "plus training; PPO continuous 5e5 steps, 5x that): the 7 detection cells other than DDPG's x 5 seeds, "
        "about 35-50 core-hours, beyond a shared 2-core machine's session"
    ),
}
"""Why a paper-profile cell of an observation may be absent from its report (the feature cells and
DDPG with detection are the runs sized for a CPU)."""

EPISODE_STEPS = 128
"""Steps per Reacher episode (the thesis's rollout length, Tables 5.2/5.4/5.8)."""
STATED_BUDGETS: dict[str, int] = {"dqn": 10_000 * EPISODE_STEPS, "ddpg": 1_000_000, "ppo": 1_000_000}
"""The budgets the thesis's tables state, in environment steps: DDPG and PPO 1e6 steps (Tables 5.4,
5.8); DQN '1e4 training epochs' (Table 5.2) read as 1e4 rollouts of 128 steps (its target is
updated 'every epoch', its rollout length is 128), 1.28e6 steps (INTERPRETATIONS' ``dqn_budget``)."""

VARIANTS: dict[str, dict[str, object]] = {
    "env-range": {"discrete_range": None},
    "range-3": {"discrete_range": 3.0},
}
"""Protocol variants of the whole study (``--variant``): the discrete values over the env's own
action range (default), or over the thesis code's -3..3 (INTERPRETATIONS' ``discrete_range``)."""
DEFAULT_VARIANT = "env-range"
EVAL_SEED_OFFSET = 1_000_000
"""Greedy evaluation episodes run on envs seeded ``EVAL_SEED_OFFSET + seed``: targets the run never
trained on (training copies are seeded ``seed .. seed + copies - 1``)."""

INTERPRETATIONS: dict[str, str] = {
    "dqn": (
        "Table 5.1: Q network 64-32-16 ReLU, gamma 0.95, replay 1e6 (capped at the run's steps), batch 32, "
        "lr 1e-4, epsilon-greedy 0.1 throughout. Unstated, chosen: Adam (the thesis's Keras stack), the MSE "
        "loss, 'target updated every epoch' read as a hard copy every episode (128 steps), updates from 1,000 "
        "stored transitions (a quarter of the run if shorter), greedy evaluation. Pixels: the thesis names no "
        "DQN CNN; the Nature-DQN CNN (Mnih et al. 2015, the thesis code's PPO trunk: 32 8x8/4, 64 4x4/2, "
        "64 3x3/1, FC 512 ReLU) feeds the same 64-32-16 head, so the observation is the only difference "
        "between the cells of a row; frames /255, no stacking, kept as uint8 in the replay."
    ),
    "ddpg": (
        "Table 5.3: actor 400-300 ReLU tanh, critic 400-300, gamma 0.99, replay 1e6 (capped), batch 64, actor "
        "lr 1e-4, critic 1e-3, tau 1e-3. Deviations: the critic takes the action at its input (TD3-VTM's critic), "
        "not at its second layer as the DDPG paper does; the noise is Gaussian (std 0.2 of the torque bound) "
        "because the thesis names an OU process without its parameters and the suite's DDPG adds Gaussian noise. "
        "Pixels: the thesis code's DDPG CNN (32 7x7/3, 64 3x3/2, 64 3x3/1, FC 512 ReLU), one per network (actor, "
        "critic and their targets), then the 400-300 layers; the critic's action joins the CNN's 512 features. "
        "Frames kept as uint8 in the replay."
    ),
    "ppo": (
        "Tables 5.5-5.8: actor 64-64 tanh (continuous, Gaussian with a state-independent learned log sigma, "
        "its mean through Table 5.5's Tanh output: ppo.Config.mean_activation = 'tanh') or ReLU (discrete), "
        "critic 64-64 tanh, lr 2.5e-4 (Adam), 10 epochs, value coefficient 1, clip 0.2, "
        "gradient clip 5, entropy 0.01, gamma 0.99, rollouts of 128 steps. Unstated, chosen: GAE lambda 0.95; "
        "'batch 160' read as the minibatch, with 5 copies so that a rollout (640 steps) splits into 4 of them; "
        "images through the Nature-DQN CNN (the thesis code's PPO trunk)."
    ),
    "discrete_range": (
        "Default: the N values per joint span the env's own action range, [-1, 1] on Reacher-v5 (its motors' "
        "ctrlrange), as the thesis's sec. 4.3.2 formula {a_min + j (a_max - a_min)/(N - 1)} spreads them over "
        "'the continuous action space in each dimension'. The '-3.0 to 3.0 in radian' of the same section is "
        "joint 2's angle limit. Variant range-3 (--variant range-3) spreads them over -3..3 as the thesis's "
        "code does: MuJoCo clips the torque to [-1, 1], so N = 5 and 7 both act as {-1, 0, 1} per joint and "
        "16 of 25, 40 of 49 and 96 of 121 product actions repeat another's torque at a higher control penalty."
    ),
    "dqn_budget": (
        "Table 5.2 gives DQN '1e4 training epochs', a target update 'every epoch' and a rollout length of 128; "
        "an epoch read as one 128-step rollout makes 1.28e6 steps, in line with the 1e6 steps of Tables 5.4 "
        "and 5.8. The thesis author's public code trains the other "
        "algorithms 1e5 steps (PPO continuous 5e5), and the text says pixels learn 'within 1e5 steps': the "
        "paper profile gives DQN 1e5 steps as well (781 epochs), and the claims' budget column reads each run "
        "against the stated budget (DQN 1.28e6, DDPG and PPO 1e6) with the code's 1e5 beside it."
    ),
    "converged_value": (
        "The mean return of the last K training episodes (K per table: 25, 100, 50, 100), the thesis's measure: "
        "it includes the exploration (DQN's epsilon 0.1, DDPG's noise, PPO's sampling). A run with fewer "
        "than 4K episodes (the quick and smoke profiles) uses its last quarter instead, and the table says so. "
        "Beside it: the greedy return (no exploration: DQN argmax Q, DDPG's actor, PPO's mean or most probable "
        "action) of Profile.eval_episodes episodes on held-out targets (envs seeded 1e6 + seed)."
    ),
    "policy_quality": (
        "Per cell, on the greedy episodes and on the last K training episodes: the return split into its "
        "distance part (sum of -d) and control part (sum of -||a||^2), the final fingertip-target distance, "
        "the success rate (final distance < 0.019 m, the two spheres touching; the thesis's 0.0001 m beside "
        "it), and the mean absolute joint velocity (rad/s), the 'fast spinning' of sec. 6.1.1. The detector's "
        "fallback rate is counted over every training step, not only at reset."
    ),
    "sample_efficiency": (
        "Undefined in the thesis. Used here: the area under the learning curve (the mean of all training "
        "episode returns, higher is better), which decides the claims, and the environment steps until the "
        "running mean of 10 episodes first reaches the threshold (the midpoint between the table's mean first-10 "
        "running mean and its best running mean, pooled over the table's runs), shown as the share of the budget "
        "left then (0: never reached)."
    ),
    "budgets": (
        "The thesis's tables say 1e6 steps; its text (pixels 'within 1e5 steps'), its code's scripts (DDPG 1e5, "
        "PPO discrete 1e5, PPO continuous 5e5) and published curves say 1e5: the paper profile uses those. "
        "The quick profile gives the pixel cells fewer steps (Profile.pixel_steps: DQN 1,280, DDPG 640, PPO "
        "1,280) so that the whole study fits 30 minutes on 2 cores: a CNN update costs 10-20x an MLP update "
        "(measured under load, 64x64 frames: DQN 50 ms, DDPG 300 ms per update). The updates of every cell of "
        "a table start after the same warm-up (a quarter of the table's shortest run, at most 1,000 steps), and "
        "claims C2 and C5 compare the areas under the curves over the steps all compared cells reached."
    ),
    "pixel_buffer": (
        "The thesis's replay of 1e6 transitions would hold 2e6 frames; the pixel cells of DQN and DDPG keep "
        "at most Profile.pixel_buffer transitions (paper: 20,000, 7.9 GB of 256x256x3 uint8 frames with their "
        "next frames; quick: every transition of the run)."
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
    pixel_steps: dict[str, int] | None = None
    """Algorithm -> environment steps of its ``pixels`` cells where they differ from ``steps``
    (a CNN update costs 20-100x an MLP's: the quick profile's time limit)."""
    pixel_buffer: int = 1_000_000
    """Replay capacity (transitions) of the DQN and DDPG pixel cells, each an obs and a next-obs
    uint8 frame: 1e5 transitions of 256x256x3 frames would hold 39 GB."""
    workers: int | None = None
    """Runs trained at once, one process each (None: one per CPU core); results do not depend on it."""
    eval_episodes: int = 50
    """Greedy evaluation episodes per run, on held-out targets (:data:`EVAL_SEED_OFFSET`)."""


PROFILES: dict[str, Profile] = {
    "smoke": Profile(
        seeds=(1,),
        steps={"dqn": 256, "ddpg": 256, "ppo": 640, "ppo-continuous": 640},
        frame_size=40,
        detection_resets=20,
        workers=1,
        eval_episodes=4,
        cells=(
            "dqn-feature-N5",
            "dqn-detection-N5",
            "dqn-pixels-N5",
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
        pixel_steps={"dqn": 1_280, "ddpg": 640, "ppo": 1_280, "ppo-continuous": 1_280},
        eval_episodes=20,
    ),
    "paper": Profile(
        seeds=THESIS_SEEDS,
        steps={"dqn": 100_000, "ddpg": 100_000, "ppo": 100_000, "ppo-continuous": 500_000},
        frame_size=256,
        detection_resets=1_000,
        pixel_buffer=20_000,
    ),
}


def stated_budget(cell: Cell) -> int:
    """The budget the thesis's tables state for ``cell`` (:data:`STATED_BUDGETS`)."""
    return STATED_BUDGETS[cell.algo]


def budget(cell: Cell, profile: Profile) -> int:
    """Environment steps of one run of ``cell`` (its pixel budget where the profile has one)."""
    key = "ppo-continuous" if cell.algo == "ppo" and not cell.bins else cell.algo
    if cell.observation == "pixels" and profile.pixel_steps and key in profile.pixel_steps:
        return profile.pixel_steps[key]
    return profile.steps[key]


def warmup(cell: Cell, profile: Profile) -> int:
    """Stored transitions before DQN's and DDPG's first update: a quarter of the shortest run of
    the cell's table (at most 1,000), the same for every observation, so that the cells of a row
    follow one protocol over the steps they share (DQN at least 32, DDPG at least 64)."""
    shortest = min(budget(Cell(cell.table, o, cell.bins), profile) for o in OBSERVATIONS)
    return min(1_000, max(shortest // 4, 32 if cell.algo == "dqn" else 64))
