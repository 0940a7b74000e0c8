"""The validation's runner: each case trained by ours (through
:class:`aorbench.gymnasium.gym_bridge.GymVecEnv`) and by Stable-Baselines3 on the same Gymnasium env,
warmed up the same way (:func:`same_warm_up`), evaluated the same way (:func:`evaluate`), one JSON
file per finished run (:func:`run_cases`, resumable), the random policy's return per case as the
margin's scale (:func:`scales`), and the cost of what is left (:func:`dry_run`). The command is
``python -m benchmarks.validation`` (:class:`ValidationOptions` is what it hands over).
"""

from __future__ import annotations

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
from aorbench.gymnasium import gym_bridge
from aorbench.gymnasium.gym_bridge import GymVecEnv
from aorbench.nn import set_threads
from aorbench.record import TrainingRecord
from benchmarks.definitions.gymnasium.validation_definition import (
    CASES,
    DEFAULT_CASES,
    DEFAULT_EVAL_EPISODES,
    DEFAULT_SEEDS,
    THESIS_ENV,
    WARM_UP,
    Case,
)
from benchmarks.running.estimation import total_line
from benchmarks.running.gymnasium.storage import store_run, worker_count


def make_env_fn(case: Case):
    import gymnasium

    def make() -> gymnasium.Env:
        if case.env_id == THESIS_ENV:
            from aorbench.gymnasium.reacher import ReacherConfig, make_reacher

            kind = "discrete" if case.discrete_bins else "continuous"
            return make_reacher(ReacherConfig(actions=kind, bins=case.discrete_bins or 5))
        env = gymnasium.make(case.env_id, **case.make_kwargs)
        if case.discrete_bins:
            env = gymnasium.wrappers.DiscretizeAction(env, case.discrete_bins)
        return env

    return make


def warm_up(params: dict[str, Any], steps: int) -> int:
    """Steps before the first update: the case's, or a quarter of a shorter (smoke) run."""
    return min(params["learning_starts"], steps // 4)


# Ours ------------------------------------------------------------------------------------------------
def train_ours(case: Case, steps: int, seed: int, env: GymVecEnv):
    p = case.params
    if case.algo in ("td3", "ddpg"):
        from methods import td3_vtm

        bound = env.action_high
        variant = "uniform" if case.algo == "td3" else "ddpg"
        config = td3_vtm.Config(
            **td3_vtm.VARIANTS[variant],
            hidden_sizes=tuple(p["hidden"]),
            actor_lr=p["lr"],
            critic_lr=p.get("critic_lr", p["lr"]),
            batch_size=p["batch_size"],
            gamma=p["gamma"],
            tau=p["tau"],
            buffer_capacity=max(steps, p["batch_size"]),
            learning_starts=warm_up(p, steps),
            exploration_noise=p["noise"] * bound,
            policy_noise=p["target_noise"] * bound,
            noise_clip=p["target_clip"] * bound,
            horizon=env.horizon,
            threshold=None,
            bootstrap_at_horizon=True,
            total_steps=steps,
            log_every=max(steps // 20, 1),
        )
        return td3_vtm.train(env, config, seed, TrainingRecord())
    if case.algo == "ppo":
        from methods.gymnasium import ppo

        config = ppo.Config(
            actor_hidden=tuple(p["hidden"]),
            critic_hidden=tuple(p["hidden"]),
            lr=p["lr"],
            rollout_steps=min(p["rollout_steps"], max(steps // case.num_envs, 1)),
            minibatch_size=p["minibatch_size"],
            epochs=p["epochs"],
            gamma=p["gamma"],
            gae_lambda=p["gae_lambda"],
            clip_eps=p["clip"],
            entropy_coef=p["ent_coef"],
            value_coef=p["vf_coef"],
            max_grad_norm=p["max_grad_norm"],
            num_envs=case.num_envs,
            total_steps=steps,
        )
        return ppo.train(env, config, seed, TrainingRecord())
    if case.algo == "dqn":
        from methods import dql

        config = dql.Config(
            hidden_sizes=tuple(p["hidden"]),
            gamma=p["gamma"],
            horizon=env.horizon,
            num_envs=env.num_envs,
            iterations=steps // env.num_envs,
            batch_size=p["batch_size"],
            epsilon_start=p.get("initial_eps", 1.0),
            epsilon_end=p["final_eps"],
            epsilon_anneal_fraction=p["exploration_fraction"],
            test_epsilon=0.0,
            lr=p["lr"],
            lr_decay=1.0,
            lr_floor=p["lr"],
            optimizer_kind="adam",
            weight_decay=0.0,
            loss="huber",
            buffer_capacity=max(steps, warm_up(p, steps)),
            learning_starts=warm_up(p, steps),
            target_update_every=p["target_update"],
            bootstrap_at_horizon=True,
            log_every=max(steps // 20, 1),
        )
        return dql.train(env, config, seed, TrainingRecord())
    raise AorError(f"unknown algorithm {case.algo!r}")


# Stable-Baselines3 -----------------------------------------------------------------------------------
_SAME_WARM_UP: dict[type, type] = {}


def same_warm_up(cls: type) -> type:
    """``cls`` (an SB3 off-policy algorithm) acting during its warm-up as ours does: its actor plus
    noise (DQN: epsilon-greedy) instead of uniform random actions; updates still start after
    ``learning_starts``. With a ``critic_lr`` attribute set, its critic gets that learning rate and
    its actor the schedule's (SB3 gives both one)."""
    if cls not in _SAME_WARM_UP:

        class SameWarmUp(cls):  # type: ignore[misc, valid-type]
            critic_lr: float | None = None

            def _sample_action(self, learning_starts, action_noise=None, n_envs=1):
                return super()._sample_action(0, action_noise, n_envs)  # never the uniform warm-up

            def _update_learning_rate(self, optimizers):
                super()._update_learning_rate(optimizers)
                if self.critic_lr is not None:
                    for group in self.critic.optimizer.param_groups:
                        group["lr"] = self.critic_lr

        SameWarmUp.__name__ = f"SameWarmUp{cls.__name__}"
        _SAME_WARM_UP[cls] = SameWarmUp
    return _SAME_WARM_UP[cls]


def train_sb3(case: Case, steps: int, seed: int):
    try:
        import stable_baselines3 as sb3
        from stable_baselines3.common.env_util import make_vec_env
        from stable_baselines3.common.noise import NormalActionNoise
    except ImportError:
        raise AorError("the validation needs Stable-Baselines3: pip install 'aorbench[peers]'") from None
    p = case.params
    vec = make_vec_env(make_env_fn(case), n_envs=case.num_envs, seed=seed)
    td3_cls, ddpg_cls, dqn_cls = (same_warm_up(cls) for cls in (sb3.TD3, sb3.DDPG, sb3.DQN))
    if case.algo in ("td3", "ddpg"):
        dim = vec.action_space.shape[0]
        # SB3 adds the noise in its scaled [-1, 1] action space.
        noise = NormalActionNoise(np.zeros(dim), p["noise"] * np.ones(dim))
        common = dict(
            learning_rate=p["lr"],
            buffer_size=max(steps, p["batch_size"]),
            learning_starts=warm_up(p, steps),
            batch_size=p["batch_size"],
            tau=p["tau"],
            gamma=p["gamma"],
            train_freq=1,
            gradient_steps=1,
            action_noise=noise,
            policy_kwargs={"net_arch": list(p["hidden"])},
            seed=seed,
            device="cpu",
            verbose=0,
        )
        if case.algo == "td3":
            model = td3_cls(
                "MlpPolicy", vec, target_policy_noise=p["target_noise"], target_noise_clip=p["target_clip"], **common
            )
        else:
            model = ddpg_cls("MlpPolicy", vec, **common)
            model.critic_lr = p.get("critic_lr", p["lr"])
    elif case.algo == "ppo":
        model = sb3.PPO(
            "MlpPolicy",
            vec,
            learning_rate=p["lr"],
            n_steps=min(p["rollout_steps"], max(steps // case.num_envs, 1)),
            batch_size=p["minibatch_size"],
            n_epochs=p["epochs"],
            gamma=p["gamma"],
            gae_lambda=p["gae_lambda"],
            clip_range=p["clip"],
            ent_coef=p["ent_coef"],
            vf_coef=p["vf_coef"],
            max_grad_norm=p["max_grad_norm"],
            policy_kwargs={
                "net_arch": {"pi": list(p["hidden"]), "vf": list(p["hidden"])},
                "activation_fn": torch.nn.Tanh,
            },
            seed=seed,
            device="cpu",
            verbose=0,
        )
    elif case.algo == "dqn":
        model = dqn_cls(
            "MlpPolicy",
            vec,
            learning_rate=p["lr"],
            buffer_size=max(steps, warm_up(p, steps)),
            learning_starts=warm_up(p, steps),
            batch_size=p["batch_size"],
            gamma=p["gamma"],
            train_freq=1,
            gradient_steps=1,
            target_update_interval=p["target_update"],
            exploration_fraction=p["exploration_fraction"],
            exploration_initial_eps=p.get("initial_eps", 1.0),
            exploration_final_eps=p["final_eps"],
            max_grad_norm=1e9,  # ours clips no gradient
            policy_kwargs={"net_arch": list(p["hidden"])},
            seed=seed,
            device="cpu",
            verbose=0,
        )
    else:
        raise AorError(f"unknown algorithm {case.algo!r}")
    model.learn(total_timesteps=steps)
    returns, lengths = [], []
    for monitor in vec.envs:
        returns.append(np.asarray(monitor.get_episode_rewards()))
        lengths.append(np.asarray(monitor.get_episode_lengths()))
    # Interleave the copies' episodes by when they ended (copies run in lock step).
    ends = np.concatenate([np.cumsum(length) * case.num_envs for length in lengths])
    order = np.argsort(ends, kind="stable")
    return model, np.concatenate(returns)[order], ends[order]


# Evaluation ------------------------------------------------------------------------------------------
def evaluate(act, case: Case, seed: int, episodes: int) -> float:
    """Mean return of ``act(obs) -> actions`` over ``episodes`` episodes run side by side."""
    env = GymVecEnv(make_env_fn(case), num_envs=episodes, seed=seed)
    obs = env.reset()
    for _ in range(env.horizon):
        step = env.step(act(obs))
        obs = step.obs
        if bool(env.done.all()):
            break
    env.close()
    returns = env.episodes.returns()
    if returns.size != episodes:
        raise AorError(f"evaluation: {returns.size} of {episodes} episodes ended within the horizon")
    return float(returns.mean())


def run_one(case: Case, side: str, profile: str, seed: int, eval_episodes: int) -> dict[str, Any]:
    steps = case.budgets[profile]
    set_threads(1)
    start, cpu_start = time.perf_counter(), time.process_time()
    if side == "ours":
        env = GymVecEnv(make_env_fn(case), num_envs=case.num_envs, seed=seed)
        policy = train_ours(case, steps, seed, env)
        wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
        generator = torch.Generator().manual_seed(seed)
        final = evaluate(lambda obs: policy.act(obs, None, generator), case, 10_000 + seed, eval_episodes)
        curve_returns, curve_steps = env.episodes.returns(), env.episodes.steps()
        env.close()
    else:
        model, curve_returns, curve_steps = train_sb3(case, steps, seed)
        wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start

        def act(obs: torch.Tensor) -> torch.Tensor:
            action, _ = model.predict(obs.numpy(), deterministic=True)
            return torch.as_tensor(action)

        final = evaluate(act, case, 10_000 + seed, eval_episodes)
    return {
        "case": case.name,
        "side": side,
        "profile": profile,
        "seed": seed,
        "steps": steps,
        "eval_episodes": eval_episodes,
        "warm_up": WARM_UP,
        "final_return": final,
        "wall_s": wall,
        "cpu_s": cpu,
        "steps_per_s": steps / wall,
        "curve_steps": [int(x) for x in curve_steps],
        "curve_returns": [float(x) for x in curve_returns],
    }


def random_return(case: Case, episodes: int = 50, seed: int = 123_456) -> float:
    """Mean return of the uniformly random policy on the case's task (its return scale)."""
    return gym_bridge.random_return(make_env_fn(case)(), episodes, seed)


def scales(out: Path, cases: list[str]) -> dict[str, float]:
    """The random return of every case, measured once per results folder (``scales.json``)."""
    path = out / "scales.json"
    measured = json.loads(path.read_text()) if path.exists() else {}
    missing = [name for name in cases if name not in measured]
    for name in missing:
        measured[name] = random_return(CASES[name])
    if missing:
        path.write_text(json.dumps(measured, indent=1))
    return measured


def estimate_seconds(case: Case, side: str, profile: str, out: Path) -> float | None:
    """Core-seconds of one run's training at ``profile``: the measured CPU seconds per step (wall
    seconds where not stored) of stored runs of the case and side (any profile) times the profile's
    steps; None if never run here."""
    rates = []
    for path in sorted(out.glob(f"{case.name}-{side}-*-seed*.json")):
        row = json.loads(path.read_text())
        rates.append(row.get("cpu_s", row["wall_s"]) / max(row["steps"], 1))
    return float(np.mean(rates)) * case.budgets[profile] if rates else None


def default_workers(profile: str, workers: int | None = None) -> int:
    """``workers``, or by default one per core (smoke: 1), like the thesis study."""
    return worker_count(workers, smoke=profile == "smoke")


def dry_run(
    cases: list[str], profile: str, seeds: list[int], sides: list[str], out: Path, workers: int | None = None
) -> int:
    """List the runs left to do and their estimated core-hours; train nothing."""
    total, untimed = 0.0, 0
    for name in cases:
        for side in sides:
            todo = [s for s in seeds if not (out / f"{name}-{side}-{profile}-seed{s}.json").exists()]
            seconds = estimate_seconds(CASES[name], side, profile, out)
            cost = "never timed here" if seconds is None else f"est. {seconds / 3600:.2f} core-h each"
            print(f"{name} {side}: {len(seeds) - len(todo)} done, {len(todo)} to do ({cost})")
            if seconds is None:
                untimed += len(todo)
            else:
                total += seconds * len(todo)
    print(total_line(total, untimed, default_workers(profile, workers)))
    if untimed:
        print("a case is timed by the runs of any profile in the same folder (the smoke profile's take seconds)")
    return 0


def _warm_torch() -> None:
    """Torch imports the optimisers' machinery on the first Adam (seconds): done once per process,
    before any run, so that it is not inside a run's wall time."""
    torch.optim.Adam([torch.nn.Parameter(torch.zeros(1))])


def _run_and_store(name: str, side: str, profile: str, seed: int, eval_episodes: int, path: Path) -> dict[str, Any]:
    """One run, written atomically to ``path``; its row, or for a run that raised, a failure record
    (case, side, seed, one-line error, traceback): one run's failure never stops the others."""
    identity = {"case": name, "side": side, "seed": seed}
    return store_run(path, lambda: run_one(CASES[name], side, profile, seed, eval_episodes), identity)


def run_cases(
    cases: list[str],
    profile: str,
    seeds: list[int],
    sides: list[str],
    out: Path,
    eval_episodes: int = DEFAULT_EVAL_EPISODES,
    workers: int = 1,
) -> list[dict[str, Any]]:
    """Train every (case, seed, side) not stored in ``out`` yet with ``workers`` processes, each run
    stored as it finishes; return the rows of every run stored for ``profile`` (this invocation's
    and the others': the summary covers them all). Every run is seeded and single-threaded, so its
    numbers do not depend on ``workers``. A run that raises is reported and the others go on; the
    call then raises :class:`AorError` naming them (rerun the same command to retry them)."""
    out.mkdir(parents=True, exist_ok=True)
    for name in cases:
        if name not in CASES:
            raise AorError(f"unknown validation case {name!r} (choose from {', '.join(CASES)})")
    rows, pending = [], []
    for name in cases:
        for seed in seeds:
            for side in sides:
                path = out / f"{name}-{side}-{profile}-seed{seed}.json"
                if not path.exists():
                    pending.append((name, side, profile, seed, eval_episodes, path))
                    continue
                row = json.loads(path.read_text())
                if row.get("eval_episodes", 10) != eval_episodes or row.get("warm_up") != WARM_UP:
                    raise AorError(
                        f"{path} was evaluated on {row.get('eval_episodes', 10)} episodes with warm-up "
                        f"{row.get('warm_up', 'sb3-uniform')} (now {eval_episodes}, {WARM_UP}): "
                        "give a new --results"
                    )
                rows.append(row)
    failed = []

    def report(outcome: dict[str, Any]) -> None:
        name, side, seed = outcome["case"], outcome["side"], outcome["seed"]
        if "error" in outcome:
            failed.append(f"{name} {side} seed {seed}")
            print(f"{name} {side} seed {seed}: FAILED ({outcome['error']})\n{outcome['traceback']}", flush=True)
            return
        rows.append(outcome)
        final, wall = outcome["final_return"], outcome["wall_s"]
        print(f"{name} {side} seed {seed}: final {final:.1f} in {wall:.0f} s", flush=True)

    workers = max(1, min(workers, len(pending) or 1))
    if workers == 1:
        _warm_torch()
        for run in pending:
            report(_run_and_store(*run))
    else:
        # Spawned processes (no inherited renderer or torch state), each warmed once.
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(workers, mp_context=context, initializer=_warm_torch) as pool:
            for done in as_completed([pool.submit(_run_and_store, *run) for run in pending]):
                report(done.result())
    if failed:
        raise AorError(f"{len(failed)} validation run(s) failed ({'; '.join(failed)}): rerun the same command to retry")
    # The summary covers every case stored for this profile, not only this invocation's.
    names = {(r["case"], r["side"], r["seed"]) for r in rows}
    for path in sorted(out.glob(f"*-{profile}-seed*.json")):
        row = json.loads(path.read_text())
        if (row["case"], row["side"], row["seed"]) not in names:
            rows.append(row)
    return rows


@dataclass(frozen=True)
class ValidationOptions:
    """What ``python -m benchmarks.validation`` asks for (its flags, typed and checked at the door)."""

    profile: str = "quick"
    cases: tuple[str, ...] = DEFAULT_CASES
    seeds: tuple[int, ...] = tuple(range(DEFAULT_SEEDS))
    sides: tuple[str, ...] = ("ours", "sb3")
    eval_episodes: int = DEFAULT_EVAL_EPISODES
    out: Path = Path("results") / "validation"
    """The validation folder (``RESULTS/validation``)."""
    workers: int | None = None
    """Runs trained at once, each in its own single-threaded process (None: smoke 1, else one per
    core: :func:`default_workers`)."""
    dry_run: bool = False
