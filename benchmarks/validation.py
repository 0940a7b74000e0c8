"""The suite's TD3, DDPG and PPO against Stable-Baselines3's on standard Gymnasium tasks.

    python -m benchmarks.validation --profile quick            # Pendulum-v1, 5 seeds, both sides
    python -m benchmarks.validation --profile smoke --cases pendulum-td3

A gap between our implementation and SB3's at the same budget, networks, hyper-parameters and
seeds is a bug in code the viewpoint-planning results rest on (the replay buffer, the TD3/DDPG
update, the PPO loss), so each case trains both on the same task through the same
evaluation: ours through :class:`aorbench.gym_bridge.GymVecEnv`, SB3 on the same Gymnasium env.
A case's hyper-parameters are one dict each side reads (SB3 scales action noise by the action
bound, ours takes it in action units: the case converts). What differs and cannot be matched is
in :data:`DIFFERENCES`.

Final return: the mean undiscounted return of the trained policy (deterministic: the actor, the
Gaussian mean, the greedy Q action) over ``eval_episodes`` episodes of a separately seeded env.
Verdict: ``ok`` when our mean over seeds is at least the lower end of the 95% t-interval of SB3's
mean, ``worse`` otherwise ("within SB3's 95% CI or better"). Each run also keeps its training
episode returns (the learning curve) and its wall time.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from aorbench.errors import AorError, cli_entry
from aorbench.gym_bridge import GymVecEnv
from aorbench.nn import set_threads
from aorbench.record import TrainingRecord

DIFFERENCES: dict[str, str] = {
    "warm-up": (
        "SB3's off-policy algorithms act uniformly at random for learning_starts steps; ours act with the "
        "(untrained) actor plus exploration noise from the first step (TD3-VTM's Algorithm 1 has no random warm-up)."
    ),
    "dqn": (
        "Both DQNs use Adam, the Huber loss, epsilon annealed linearly from 1 over the same fraction of the run, "
        "one update per step and hard target copies every 500 steps; SB3's gradient clipping (10) is switched "
        "off as ours has none. SB3 copies the target by its own step counter, ours by iterations: the same with "
        "one env."
    ),
    "initialisation": (
        "Ours and SB3 build the same layers in the same order from torch.manual_seed(seed), so at equal seeds the "
        "TD3/DDPG actors start from identical weights (checked: equal actions before training)."
    ),
}


@dataclass(frozen=True)
class Case:
    """One task and algorithm, with the hyper-parameters both sides use."""

    name: str
    env_id: str
    algo: str
    """td3, ddpg, ppo or dqn."""
    budgets: dict[str, int]
    """Profile -> environment steps."""
    params: dict[str, Any] = field(default_factory=dict)
    num_envs: int = 1
    discrete_bins: int = 0
    """> 0: each action dimension discretised into this many values (gymnasium DiscretizeAction)."""
    make_kwargs: dict[str, Any] = field(default_factory=dict)


#: SB3's TD3 defaults but 64-64 networks and batch 128 (5x cheaper updates on a shared 2-core machine).
OFF_POLICY = {
    "hidden": (64, 64),
    "lr": 1e-3,
    "batch_size": 128,
    "gamma": 0.99,
    "tau": 0.005,
    "learning_starts": 1000,
    "noise": 0.1,  # action noise std, in units of the action bound (SB3's scaled space)
    "target_noise": 0.2,
    "target_clip": 0.5,
}
PENDULUM_PPO = {
    "hidden": (64, 64),
    "lr": 1e-3,
    "rollout_steps": 1024,
    "minibatch_size": 64,
    "epochs": 10,
    "gamma": 0.9,
    "gae_lambda": 0.95,
    "clip": 0.2,
    "ent_coef": 0.0,
    "vf_coef": 0.5,
    "max_grad_norm": 0.5,
}

#: DQN on Pendulum's torque discretised into 5 values (on Reacher: 5 per joint, 25 joint actions as one
#: product space, gymnasium's DiscretizeAction): Adam, Huber loss, hard target copies.
PENDULUM_DQN = {
    "hidden": (64, 64),
    "lr": 1e-3,
    "batch_size": 64,
    "gamma": 0.99,
    "learning_starts": 1000,
    "target_update": 500,
    "exploration_fraction": 0.2,
    "final_eps": 0.05,
}

CASES: dict[str, Case] = {
    case.name: case
    for case in (
        Case("pendulum-td3", "Pendulum-v1", "td3", {"smoke": 400, "quick": 10_000, "paper": 20_000}, OFF_POLICY),
        Case("pendulum-ddpg", "Pendulum-v1", "ddpg", {"smoke": 400, "quick": 10_000, "paper": 20_000}, OFF_POLICY),
        Case(
            "pendulum-ppo", "Pendulum-v1", "ppo", {"smoke": 2048, "quick": 100_000, "paper": 200_000}, PENDULUM_PPO, 4
        ),
        Case(
            "pendulum-dqn",
            "Pendulum-v1",
            "dqn",
            {"smoke": 400, "quick": 20_000, "paper": 50_000},
            PENDULUM_DQN,
            discrete_bins=5,
        ),
        Case("reacher-td3", "Reacher-v5", "td3", {"smoke": 400, "quick": 30_000, "paper": 100_000}, OFF_POLICY),
        Case("reacher-ddpg", "Reacher-v5", "ddpg", {"smoke": 400, "quick": 30_000, "paper": 100_000}, OFF_POLICY),
        Case(
            "reacher-dqn",
            "Reacher-v5",
            "dqn",
            {"smoke": 400, "quick": 30_000, "paper": 100_000},
            PENDULUM_DQN,
            discrete_bins=5,
        ),
        Case(
            "reacher-ppo",
            "Reacher-v5",
            "ppo",
            {"smoke": 2048, "quick": 100_000, "paper": 500_000},
            {**PENDULUM_PPO, "gamma": 0.99, "lr": 3e-4, "rollout_steps": 512},
            4,
        ),
    )
}
PROFILES = ("smoke", "quick", "paper")
DEFAULT_CASES = ("pendulum-td3", "pendulum-ppo")
"""The command's default cases: the quick profile's check of TD3 and PPO, the algorithms every AOR
result of TD3-VTM and PPO-DE rests on."""
REPLICATE_CASES: dict[str, tuple[str, ...]] = {
    "smoke": DEFAULT_CASES,
    "quick": DEFAULT_CASES,
    "paper": tuple(CASES),
}
"""Cases a full ``benchmarks.replicate`` runs per profile. Every case at quick budgets costs hours on
2 cores (Reacher TD3 ~25 ms per update under load: ~2 h for its 5 seeds x 2 sides), so quick keeps
the default pair and paper runs them all."""


def make_env_fn(case: Case):
    import gymnasium

    def make() -> gymnasium.Env:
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
            critic_lr=p["lr"],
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
        from methods import ppo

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
            epsilon_start=1.0,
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
def train_sb3(case: Case, steps: int, seed: int):
    try:
        import stable_baselines3 as sb3
        from stable_baselines3.common.env_util import make_vec_env
        from stable_baselines3.common.noise import NormalActionNoise
    except ImportError:
        raise AorError("the validation needs Stable-Baselines3: pip install 'aorbench[peers]'") from None
    p = case.params
    vec = make_vec_env(make_env_fn(case), n_envs=case.num_envs, seed=seed)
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
            model = sb3.TD3(
                "MlpPolicy", vec, target_policy_noise=p["target_noise"], target_noise_clip=p["target_clip"], **common
            )
        else:
            model = sb3.DDPG("MlpPolicy", vec, **common)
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
        model = sb3.DQN(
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
            exploration_initial_eps=1.0,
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
    start = time.perf_counter()
    if side == "ours":
        env = GymVecEnv(make_env_fn(case), num_envs=case.num_envs, seed=seed)
        policy = train_ours(case, steps, seed, env)
        wall = time.perf_counter() - start
        generator = torch.Generator().manual_seed(seed)
        final = evaluate(lambda obs: policy.act(obs, None, generator), case, 10_000 + seed, eval_episodes)
        curve_returns, curve_steps = env.episodes.returns(), env.episodes.steps()
        env.close()
    else:
        model, curve_returns, curve_steps = train_sb3(case, steps, seed)
        wall = time.perf_counter() - start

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
        "final_return": final,
        "wall_s": wall,
        "steps_per_s": steps / wall,
        "curve_steps": [int(x) for x in curve_steps],
        "curve_returns": [float(x) for x in curve_returns],
    }


def t_interval(values: np.ndarray) -> tuple[float, float, float]:
    """(mean, low, high): the 95% t-interval of the mean (a single value: low = high = mean)."""
    from scipy import stats

    mean = float(values.mean())
    if values.size < 2:
        return mean, mean, mean
    half = float(stats.t.ppf(0.975, values.size - 1) * values.std(ddof=1) / math.sqrt(values.size))
    return mean, mean - half, mean + half


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One line per case: both sides' mean, 95% CI and wall time, and the verdict."""
    out = []
    for name in dict.fromkeys(r["case"] for r in rows):
        line: dict[str, Any] = {"case": name}
        for side in ("ours", "sb3"):
            picked = [r for r in rows if r["case"] == name and r["side"] == side]
            if not picked:
                continue
            mean, low, high = t_interval(np.array([r["final_return"] for r in picked]))
            line[side] = {
                "seeds": len(picked),
                "mean": mean,
                "ci": [low, high],
                "wall_s": float(np.mean([r["wall_s"] for r in picked])),
            }
        if "ours" in line and "sb3" in line:
            line["verdict"] = "ok" if line["ours"]["mean"] >= line["sb3"]["ci"][0] else "worse"
        out.append(line)
    return out


def markdown(summary: list[dict[str, Any]]) -> str:
    lines = [
        "| case | ours: mean [95% CI] | SB3: mean [95% CI] | seeds | wall s (ours / SB3) | verdict |",
        "|---|---|---|---|---|---|",
    ]
    for line in summary:
        cells = []
        for side in ("ours", "sb3"):
            s = line.get(side)
            cells.append(f"{s['mean']:.1f} [{s['ci'][0]:.1f}, {s['ci'][1]:.1f}]" if s else "not run")
        seeds = "/".join(str(line[s]["seeds"]) for s in ("ours", "sb3") if s in line)
        walls = " / ".join(f"{line[s]['wall_s']:.0f}" for s in ("ours", "sb3") if s in line)
        lines.append(f"| {line['case']} | {cells[0]} | {cells[1]} | {seeds} | {walls} | {line.get('verdict', '-')} |")
    return "\n".join(lines) + "\n"


def main_run(cases: list[str], profile: str, seeds: list[int], sides: list[str], out: Path, eval_episodes: int) -> int:
    out.mkdir(parents=True, exist_ok=True)
    # torch imports the optimisers' machinery on the first Adam (seconds): not inside a run's wall time.
    torch.optim.Adam([torch.nn.Parameter(torch.zeros(1))])
    rows = []
    for name in cases:
        if name not in CASES:
            raise AorError(f"unknown validation case {name!r} (choose from {', '.join(CASES)})")
        for seed in seeds:
            for side in sides:
                path = out / f"{name}-{side}-{profile}-seed{seed}.json"
                if path.exists():
                    rows.append(json.loads(path.read_text()))
                    continue
                row = run_one(CASES[name], side, profile, seed, eval_episodes)
                staging = path.with_suffix(".tmp")
                staging.write_text(json.dumps(row))
                staging.replace(path)
                rows.append(row)
                final, wall = row["final_return"], row["wall_s"]
                print(f"{name} {side} seed {seed}: final {final:.1f} in {wall:.0f} s", flush=True)
    # The summary covers every case stored for this profile, not only this invocation's.
    names = {(r["case"], r["side"], r["seed"]) for r in rows}
    for path in sorted(out.glob(f"*-{profile}-seed*.json")):
        row = json.loads(path.read_text())
        if (row["case"], row["side"], row["seed"]) not in names:
            rows.append(row)
    summary = summarise(rows)
    (out / f"summary-{profile}.json").write_text(json.dumps(summary, indent=1))
    table = markdown(summary)
    (out / f"summary-{profile}.md").write_text(table)
    print(table)
    return 0


@cli_entry
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.validation", description=__doc__.split("\n\n")[0])
    parser.add_argument("--profile", choices=PROFILES, default="quick")
    parser.add_argument("--cases", default=",".join(DEFAULT_CASES), help=f"comma-separated: {', '.join(CASES)}")
    parser.add_argument("--seeds", type=int, default=5, help="seeds 0..n-1")
    parser.add_argument("--sides", default="ours,sb3")
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--out", type=Path, default=Path("results/validation"))
    args = parser.parse_args(argv)
    if args.seeds < 1:
        parser.error("--seeds must be >= 1")
    sides = args.sides.split(",")
    if not set(sides) <= {"ours", "sb3"}:
        parser.error("--sides takes ours and/or sb3")
    return main_run(args.cases.split(","), args.profile, list(range(args.seeds)), sides, args.out, args.eval_episodes)


if __name__ == "__main__":
    sys.exit(main())
