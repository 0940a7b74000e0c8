"""The thesis study's runner: each cell of Tables 6.1-6.4 (algorithm x observation x N) trained with
the suite's own methods on the thesis's Reacher (:func:`run_cell`), one JSON file per finished run
(:func:`train_study`, in parallel processes, resumable), the random policy's return per action set
(:func:`write_scales`), the detector's report, and the cost of what is left (:func:`dry_run`). The
cells are defined in :mod:`benchmarks.definitions.gymnasium.thesis_definition`; the report is
:mod:`benchmarks.reporting.gymnasium.thesis_report`; the command is ``python -m benchmarks.thesis``
(:class:`ThesisOptions` is what it hands over).
"""

from __future__ import annotations

import fnmatch
import json
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from aorbench.errors import AorError
from aorbench.gymnasium.gym_bridge import GymVecEnv
from aorbench.gymnasium.reacher import (
    DetectedTarget,
    EpisodeQuality,
    ReacherConfig,
    detection_report,
    find_wrapper,
    make_reacher,
    random_return,
)
from aorbench.nn import set_threads
from aorbench.record import TrainingRecord
from benchmarks.definitions.gymnasium.thesis_definition import (
    BINS,
    DEFAULT_VARIANT,
    EVAL_SEED_OFFSET,
    FAILED_SUBFOLDER,
    PROFILES,
    VARIANTS,
    Cell,
    Profile,
    all_cells,
    budget,
    warmup,
)
from benchmarks.running.estimation import total_line
from benchmarks.running.gymnasium.storage import store_run, worker_count

PROTOCOL_VERSION = 2
"""Bumped when what a run stores or how it is scored changes (2: greedy evaluation, policy quality)."""


def train_cell(
    cell: Cell, env: GymVecEnv, steps: int, seed: int, pixel_buffer: int = 1_000_000, warm: int | None = None
):
    """Train the cell's method (the thesis's settings, :data:`INTERPRETATIONS`) on ``env``: a pixel
    cell's replay holds at most ``pixel_buffer`` transitions, DQN and DDPG update from ``warm``
    stored transitions on (default: a quarter of ``steps``, at most 1,000; a profile passes
    :func:`~benchmarks.definitions.gymnasium.thesis_definition.warmup`)."""
    record = TrainingRecord()
    pixels = cell.observation == "pixels"
    capacity = min(1_000_000, pixel_buffer) if pixels else 1_000_000
    if cell.algo == "dqn":
        from methods import dql

        warm = min(1_000, max(steps // 4, 32)) if warm is None else warm
        config = dql.Config(
            hidden_sizes=(64, 32, 16),
            trunk="nature" if pixels else "mlp",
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
            buffer_capacity=max(min(capacity, steps), warm),
            learning_starts=warm,
            target_update_every=128,
            bootstrap_at_horizon=True,
            log_every=max(steps // 10, 1),
        )
        return dql.train(env, config, seed, record)
    if cell.algo == "ddpg":
        from methods import td3_vtm

        warm = min(1_000, max(steps // 4, 64)) if warm is None else warm
        config = td3_vtm.Config(
            **td3_vtm.VARIANTS["ddpg"],
            hidden_sizes=(400, 300),
            trunk="ddpg" if pixels else "mlp",
            gamma=0.99,
            batch_size=64,
            actor_lr=1e-4,
            critic_lr=1e-3,
            tau=1e-3,
            buffer_capacity=max(min(capacity, steps), 64),
            learning_starts=warm,
            exploration_noise=0.2 * env.action_high,
            horizon=env.horizon,
            threshold=None,
            bootstrap_at_horizon=True,
            total_steps=steps,
            log_every=max(steps // 10, 1),
        )
        return td3_vtm.train(env, config, seed, record)
    from methods.gymnasium import ppo

    config = ppo.Config(
        actor_activation="relu" if cell.bins else "tanh",
        mean_activation="tanh",  # Table 5.5: the continuous actor's output layer is Tanh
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


def reacher_config(cell: Cell, profile: Profile, variant: str = DEFAULT_VARIANT) -> ReacherConfig:
    """The cell's Reacher under the study's protocol variant."""
    return ReacherConfig(
        observation=cell.observation,
        actions="discrete" if cell.bins else "continuous",
        bins=cell.bins or 5,
        frame_size=profile.frame_size,
        **VARIANTS[variant],
    )


def protocol(profile: Profile, variant: str = DEFAULT_VARIANT) -> dict[str, Any]:
    """What a stored run of the study was trained and scored under (stored in every run)."""
    return {
        "version": PROTOCOL_VERSION,
        "variant": variant,
        **VARIANTS[variant],
        "eval_episodes": profile.eval_episodes,
        "eval_seed_offset": EVAL_SEED_OFFSET,
    }


def greedy_act(policy: Any):
    """``obs -> actions`` of the trained policy without exploration: DQN's argmax Q (whatever its
    epsilon), DDPG's actor (no noise), PPO's mean or most probable action."""
    from methods import dql
    from methods.gymnasium import ppo

    if isinstance(policy, dql.EpsilonGreedyPolicy):
        return lambda obs: policy.q(obs).argmax(-1)
    if isinstance(policy, ppo.PPOPolicy):
        if policy.action != "mean":
            raise AorError(f"greedy evaluation needs PPO's mean action, the policy plays {policy.action!r}")
        return lambda obs: policy.act(obs, None, torch.Generator())
    return lambda obs: policy.act(obs, None, torch.Generator())  # td3_vtm's actor: deterministic


EVAL_BATCH = 10
"""Greedy episodes run side by side at most (each copy of a rendering variant holds a GL context)."""


def evaluate_greedy(act, make_env, episodes: int, seed: int) -> dict[str, Any]:
    """``episodes`` episodes under ``act`` (episode j on an env seeded ``seed + j``, at most
    :data:`EVAL_BATCH` side by side): their returns and what the policy did in each
    (:class:`~aorbench.gymnasium.reacher.EpisodeQuality`), and the detector's counts where it runs."""
    out: dict[str, Any] = {"returns": [], "quality": []}
    counts = {"steps": 0, "fallbacks": 0}
    detects = False
    for first in range(0, episodes, EVAL_BATCH):
        n = min(EVAL_BATCH, episodes - first)
        env = GymVecEnv(make_env, num_envs=n, seed=seed + first)
        obs = env.reset()
        with torch.no_grad():
            for _ in range(env.horizon):
                obs = env.step(act(obs)).obs
                if bool(env.done.all()):
                    break
        if len(env.episodes) != n:
            raise AorError(f"greedy evaluation: {len(env.episodes)} of {n} episodes ended within the horizon")
        out["returns"] += [float(x) for x in env.episodes.returns()]
        out["quality"] += [q for e in env.vec.envs for q in find_wrapper(e, EpisodeQuality).episodes]
        for wrapper in (find_wrapper(e, DetectedTarget) for e in env.vec.envs):
            if wrapper is not None:
                detects = True
                counts["steps"] += wrapper.stats.steps
                counts["fallbacks"] += wrapper.stats.missed
        env.close()
    if detects:
        out["detection"] = counts
    return out


def run_cell(cell: Cell, profile: Profile, seed: int, variant: str = DEFAULT_VARIANT) -> dict[str, Any]:
    """One training run; its episodes (return and policy quality), greedy evaluation, wall time and
    detection counts."""
    set_threads(1)
    # The methods draw from their own generators; torch's global one is seeded per run too, so that
    # no library draw makes a run's numbers depend on what the process ran before it.
    torch.manual_seed(seed)
    steps = budget(cell, profile)
    reacher = reacher_config(cell, profile, variant)
    env = GymVecEnv(lambda: make_reacher(reacher), num_envs=num_copies(cell), seed=seed)
    start, cpu_start = time.perf_counter(), time.process_time()
    policy = train_cell(cell, env, steps, seed, profile.pixel_buffer, warmup(cell, profile))
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    row: dict[str, Any] = {
        "cell": cell.name,
        "table": cell.table,
        "observation": cell.observation,
        "bins": cell.bins,
        "seed": seed,
        "steps": env.env_steps,
        "wall_s": wall,
        "cpu_s": cpu,
        "steps_per_s": env.env_steps / wall,
        "frame_size": profile.frame_size if cell.observation == "pixels" else None,
        "episode_steps": [int(x) for x in env.episodes.steps()],
        "episode_returns": [float(x) for x in env.episodes.returns()],
        "protocol": protocol(profile, variant),
    }
    # Each copy's episodes in the order they ended, merged by when they ended (the copies step together).
    quality = [find_wrapper(e, EpisodeQuality).episodes for e in env.vec.envs]
    row["episode_quality"] = _merge_by_end(quality, len(env.episodes))
    if cell.observation == "detection":
        found = [w for w in (find_wrapper(e, DetectedTarget) for e in env.vec.envs) if w is not None]
        row["detection"] = {
            "steps": sum(w.stats.steps for w in found),
            "fallbacks": sum(w.stats.missed for w in found),
            "mean_error_m": float(np.mean([e for w in found for e in w.stats.errors] or [np.nan])),
        }
    env.close()
    start, cpu_start = time.perf_counter(), time.process_time()
    row["greedy"] = evaluate_greedy(
        greedy_act(policy), lambda: make_reacher(reacher), profile.eval_episodes, EVAL_SEED_OFFSET + seed
    )
    row["greedy"]["wall_s"] = time.perf_counter() - start
    row["greedy"]["cpu_s"] = time.process_time() - cpu_start
    return row


def _merge_by_end(per_copy: list[list[dict[str, float]]], expected: int) -> list[dict[str, float]]:
    """The copies' episode records in the order the episodes ended (copies step in lock step, so
    copy i's j-th episode ends at its j-th truncation: Reacher's episodes all last 128 steps)."""
    merged = [c[j] for j in range(max(map(len, per_copy), default=0)) for c in per_copy if j < len(c)]
    return merged[:expected]


def _train_and_store(
    cell: Cell, profile: Profile, seed: int, runs: Path, variant: str = DEFAULT_VARIANT
) -> dict[str, Any]:
    """One run, written atomically to ``runs``; its row, or for a run that raised, its failure record
    (cell, seed, one-line error, traceback): one run's failure never stops the others."""
    path = runs / f"{cell.name}-seed{seed}.json"
    return store_run(path, lambda: run_cell(cell, profile, seed, variant), {"cell": cell.name, "seed": seed})


def _report(outcome: dict[str, Any], failed_dir: Path) -> None:
    """Print a finished run; record a failed one under ``failed_dir`` (the claims read "failed run"),
    and forget an earlier failure of a run that now succeeded."""
    name = f"{outcome['cell']}-seed{outcome['seed']}.json"
    if "error" in outcome:
        failed_dir.mkdir(exist_ok=True)
        (failed_dir / name).write_text(json.dumps(outcome))
        print(f"{outcome['cell']} seed {outcome['seed']}: FAILED ({outcome['error']}); rerun the same command to retry")
        return
    (failed_dir / name).unlink(missing_ok=True)
    steps, seconds = outcome["steps"], outcome["wall_s"]
    print(f"{outcome['cell']} seed {outcome['seed']}: {steps} steps in {seconds:.0f} s", flush=True)


def runs_folder(out: Path, profile_name: str, variant: str = DEFAULT_VARIANT) -> Path:
    """Where a profile's runs of a protocol variant are stored inside the thesis folder ``out``."""
    return out / (profile_name if variant == DEFAULT_VARIANT else f"{profile_name}-{variant}")


def check_protocol(runs: Path, expected: dict[str, Any]) -> None:
    """Refuse a runs folder holding a run trained under another protocol (one line naming it)."""
    for path in sorted(runs.glob("*-seed*.json")):
        stored = json.loads(path.read_text()).get("protocol")
        if stored != expected:
            raise AorError(
                f"{path} was trained under another protocol ({stored or 'before protocol 2'}, now {expected}): "
                "give the study a new --results folder, or delete that folder's runs"
            )


def select_cells(profile_name: str, only: str | None) -> list[Cell]:
    profile = PROFILES[profile_name]
    cells = [c for c in all_cells() if c.runnable and (profile.cells is None or c.name in profile.cells)]
    if only:
        patterns = only.split(",")
        cells = [c for c in cells if any(fnmatch.fnmatch(c.name, p) for p in patterns)]
        if not cells:
            raise AorError(f"--cells {only!r} matches no cell of profile {profile_name!r}")
    return cells


def write_scales(runs: Path, variant: str = DEFAULT_VARIANT) -> dict[str, float]:
    """The return of the uniformly random policy per action set (continuous, N = 5, 7, 11) under the
    variant, measured once per runs folder on 20 episodes (``scales.json``): the return scale the
    claims' margins are relative to."""
    path = runs / "scales.json"
    if path.exists():
        return json.loads(path.read_text())
    base = VARIANTS[variant]
    scales = {"continuous": random_return(ReacherConfig(actions="continuous", **base))}
    for bins in BINS:
        scales[f"N{bins}"] = random_return(ReacherConfig(actions="discrete", bins=bins, **base))
    path.write_text(json.dumps(scales, indent=1))
    return scales


def estimate_cell_seconds(cell: Cell, profile_name: str, out: Path) -> float | None:
    """Estimated core-seconds of one run of ``cell`` at the profile, single-threaded: the mean
    measured CPU seconds per step of its stored runs in any folder of ``out`` (training and greedy
    evaluation; the wall seconds of a run stored without them; a pixel run timed at another frame
    size scaled by the pixel counts), times the profile's steps; None if the cell never ran here.
    CPU seconds do not grow with the machine's load as wall seconds do; the renderer's EGL work
    outside the process is not counted."""
    profile = PROFILES[profile_name]
    rates = []
    for path in sorted(out.glob(f"*/{cell.name}-seed*.json")):
        row = json.loads(path.read_text())
        if "cpu_s" in row:
            seconds = row["cpu_s"] + row.get("greedy", {}).get("cpu_s", 0.0)
        else:
            seconds = row["wall_s"] + row.get("greedy", {}).get("wall_s", 0.0)
        rate = seconds / max(row["steps"], 1)
        if cell.observation == "pixels" and row.get("frame_size"):
            rate *= (profile.frame_size / row["frame_size"]) ** 2
        rates.append(rate)
    return float(np.mean(rates)) * budget(cell, profile) if rates else None


def dry_run(profile_name: str, out: Path, only: str | None, variant: str, workers: int | None) -> int:
    """List the runs left to do and their estimated core-seconds; train nothing."""
    profile = PROFILES[profile_name]
    runs = runs_folder(out, profile_name, variant)
    total, untimed, lines = 0.0, 0, []
    for cell in select_cells(profile_name, only):
        todo = [s for s in profile.seeds if not (runs / f"{cell.name}-seed{s}.json").exists()]
        seconds = estimate_cell_seconds(cell, profile_name, out)
        cost = "never timed here" if seconds is None else f"est. {seconds / 3600:.2f} core-h each"
        done = len(profile.seeds) - len(todo)
        lines.append(f"{cell.name}: {done} done, {len(todo)} to do ({budget(cell, profile)} steps; {cost})")
        if seconds is None:
            untimed += len(todo)
        else:
            total += seconds * len(todo)
    print("\n".join(lines))
    cores = worker_count(workers, profile.workers)
    print(total_line(total, untimed, cores))
    if untimed:
        print("a cell is timed by the runs of any profile under the same --results (the quick profile's take minutes)")
    print(f"runs folder: {runs}")
    return 0


def train_study(
    profile_name: str,
    out: Path,
    only: str | None = None,
    workers: int | None = None,
    variant: str = DEFAULT_VARIANT,
) -> tuple[Path, int]:
    """Train the profile's cells (``only``: comma-separated shell patterns of cell names) with
    ``workers`` processes (default: the profile's, else one per CPU core) into the thesis folder
    ``out``; return the runs folder of the profile and variant and the number of runs that failed."""
    if profile_name not in PROFILES:
        raise AorError(f"unknown profile {profile_name!r} (choose from {', '.join(PROFILES)})")
    if variant not in VARIANTS:
        raise AorError(f"unknown variant {variant!r} (choose from {', '.join(VARIANTS)})")
    profile = PROFILES[profile_name]
    runs = runs_folder(out, profile_name, variant)
    cells = select_cells(profile_name, only)
    runs.mkdir(parents=True, exist_ok=True)
    check_protocol(runs, protocol(profile, variant))
    write_scales(runs, variant)
    detection_path = runs / "detection.json"
    if not detection_path.exists():
        start = time.perf_counter()
        report = detection_report(ReacherConfig(observation="detection"), resets=profile.detection_resets)
        report["wall_s"] = time.perf_counter() - start
        detection_path.write_text(json.dumps(report))
        print(f"detection: {report['detection_rate']:.3f} found, mean error {report['mean_error_m'] * 1000:.2f} mm")
    failed_dir = runs / FAILED_SUBFOLDER
    pending = [(c, s) for c in cells for s in profile.seeds if not (runs / f"{c.name}-seed{s}.json").exists()]
    # The costly runs first, so that the last ones to finish are short (pixels, then detection).
    pending.sort(key=lambda run: (run[0].observation != "pixels", run[0].observation != "detection"))
    workers = min(worker_count(workers, profile.workers), len(pending) or 1)
    outcomes = []
    if workers == 1:
        for cell, seed in pending:  # each reported as it finishes (a long study shows its progress)
            outcomes.append(_train_and_store(cell, profile, seed, runs, variant))
            _report(outcomes[-1], failed_dir)
    else:
        # One process per run at a time (spawned: no renderer state is inherited); every run is
        # seeded and single-threaded, so its numbers do not depend on the number of workers.
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            for done in as_completed([pool.submit(_train_and_store, c, profile, s, runs, variant) for c, s in pending]):
                outcomes.append(done.result())
                _report(outcomes[-1], failed_dir)
    return runs, sum("error" in outcome for outcome in outcomes)


@dataclass(frozen=True)
class ThesisOptions:
    """What ``python -m benchmarks.thesis`` asks for (its flags, typed and checked at the door)."""

    profile: str = "quick"
    out: Path = Path("results") / "thesis"
    """The thesis folder (``RESULTS/thesis``): runs in ``out/<profile>[-<variant>]``."""
    report_dir: Path = Path("paper_tables/thesis")
    """The report goes to ``report_dir/<runs folder's name>``."""
    cells: str | None = None
    """Only these cells: comma-separated shell patterns of cell names."""
    workers: int | None = None
    variant: str = DEFAULT_VARIANT
    dry_run: bool = False
