"""The suite's TD3, DDPG and PPO against Stable-Baselines3's on standard Gymnasium tasks.

    python -m benchmarks.validation --profile quick            # Pendulum-v1, 10 seeds, both sides
    python -m benchmarks.validation --profile smoke --cases pendulum-td3
    python -m benchmarks.validation --profile paper --cases thesis-dqn,thesis-ddpg,thesis-ppo --dry-run

A gap between our implementation and SB3's at the same budget, networks, hyper-parameters and
seeds is a bug in code the viewpoint-planning results rest on (the replay buffer, the TD3/DDPG
update, the PPO loss), so each case trains both on the same task through the same
evaluation: ours through :class:`aorbench.gymnasium.gym_bridge.GymVecEnv`, SB3 on the same Gymnasium env.
A case's hyper-parameters are one dict each side reads (SB3 scales action noise by the action
bound, ours takes it in action units: the case converts). What differs and cannot be matched is
in :data:`DIFFERENCES`.

Both sides warm up the same way: SB3's off-policy algorithms act uniformly at random for
``learning_starts`` steps, ours act with the untrained actor plus noise (TD3-VTM's Algorithm 1),
so SB3's side here is subclassed to act as ours does (:class:`SameWarmUp`). The ``thesis-*``
cases are the thesis's own settings on its Reacher (Gymnasium's ``Reacher-v5``, 128 steps, both
reward weights 1: :func:`aorbench.gymnasium.reacher.make_reacher`): DQN 64-32-16 at lr 1e-4 on N = 5 values
per joint over [-1, 1], DDPG 400-300 with tau 1e-3 and its two learning rates, PPO with Table 5.8's
hyper-parameters.

Final return: the mean undiscounted return of the trained policy (deterministic: the actor, the
Gaussian mean, the greedy Q action) over ``eval_episodes`` (default 50) episodes of a separately
seeded env, per seed; 10 seeds by default. Verdict (:func:`verdicts`): equivalence by TOST of ours
- SB3 over seeds (the 90% Welch t-interval of the difference inside +-margin: ``equivalent``; wholly
outside: ``different``; else ``inconclusive``), the margin a tenth of the size of the uniformly
random policy's return on the task (:data:`RELATIVE_MARGIN`, measured once per case, 50 episodes).
Equivalence rather than non-inferiority because a validation asks whether two implementations of
one algorithm behave alike: ours doing much better than SB3 would point at a difference too (a
bug in the evaluation, a different network); the non-inferiority reading (ours >= SB3 - margin,
one-sided at 5%) is shown beside it. rl-baselines3-zoo's published score of the same algorithm and
task is a third column where it exists (:data:`ZOO`: its own tuned hyper-parameters and budget,
one run, so a yardstick, not a verdict). Each run also keeps its training episode returns (the
learning curve) and its wall time.

Results: ``--results R`` stores the runs in ``R/validation``; ``--out`` (that folder itself) is
deprecated. ``--dry-run`` lists the runs to do and their estimated core-hours.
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
from aorbench.gymnasium import gym_bridge
from aorbench.gymnasium.gym_bridge import GymVecEnv
from aorbench.nn import set_threads
from aorbench.record import TrainingRecord
from benchmarks.reporting import stats

WARM_UP = "actor-plus-noise"
"""Both sides' warm-up (stored in every run: runs of SB3's uniform warm-up are not mixed in)."""
RELATIVE_MARGIN = 0.1
"""The validation's equivalence margin: a tenth of the size of the random policy's return on the task."""
DEFAULT_SEEDS = 10
DEFAULT_EVAL_EPISODES = 50
ZOO_SOURCE = "DLR-RM/rl-baselines3-zoo benchmark.md at commit 22e3ff2450fd92033f7f032915e1f64894a09584"
ZOO: dict[str, dict[str, Any]] = {
    "pendulum-td3": {"mean": -151.855, "std": 90.227, "steps": "20k", "episodes": 750},
    "pendulum-ddpg": {"mean": -152.099, "std": 94.282, "steps": "20k", "episodes": 750},
    "pendulum-ppo": {"mean": -172.225, "std": 104.159, "steps": "100k", "episodes": 750},
}
"""rl-baselines3-zoo's published scores (its benchmark.md table: mean_reward, std_reward over episodes,
n_timesteps, eval_episodes; one trained agent each, the zoo's tuned hyper-parameters, deterministic
policy) where the same algorithm and task exist: Pendulum-v1 TD3, DDPG and PPO. It publishes no DQN
on Pendulum and, for Reacher, only PyBullet's ReacherBulletEnv-v0 (another env, another reward): no
Reacher-v5 score."""

DIFFERENCES: dict[str, str] = {
    "warm-up": (
        "SB3's off-policy algorithms act uniformly at random for learning_starts steps; ours act with the "
        "(untrained) actor plus exploration noise from the first step (TD3-VTM's Algorithm 1 has no random warm-up). "
        "The SB3 side is subclassed (SameWarmUp) to act with its actor plus noise (DQN: epsilon-greedy) during the "
        "warm-up too, so both sides store the same kind of warm-up transitions."
    ),
    "thesis-dqn": (
        "SB3's DQN has the Huber loss built in; the thesis's study uses MSE, so this case runs both with Huber "
        "(ours: dql.Config.loss='huber'); everything else is the thesis's Table 5.2."
    ),
    "thesis-ddpg": (
        "SB3's DDPG has one learning rate for actor and critic; the SB3 side is subclassed to give the actor 1e-4 "
        "and the critic 1e-3 (Table 5.4). The noise is Gaussian (std 0.2) on both sides."
    ),
    "thesis-ppo": (
        "SB3's Gaussian MlpPolicy has a linear mean (a Tanh-squashed output needs its gSDE); the case runs both with "
        "the linear mean, so Table 5.5's Tanh mean (ppo.Config.mean_activation, used by the thesis study) is "
        "validated only through the rest of the algorithm."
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
    """> 0: each action dimension discretised into this many values (gymnasium DiscretizeAction; on the
    thesis's Reacher, aorbench.gymnasium.reacher's product space over [-1, 1])."""
    make_kwargs: dict[str, Any] = field(default_factory=dict)


THESIS_ENV = "thesis-reacher"
"""The env id of the thesis cases: aorbench.gymnasium.reacher.make_reacher (Reacher-v5, 128 steps, weights 1)."""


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

#: The thesis's Table 5.2 (DQN), 5.3-5.4 (DDPG) and 5.5-5.8 (PPO), on its Reacher.
THESIS_DQN = {
    "hidden": (64, 32, 16),
    "lr": 1e-4,
    "batch_size": 32,
    "gamma": 0.95,
    "learning_starts": 1000,
    "target_update": 128,
    "exploration_fraction": 1e-9,
    "initial_eps": 0.1,
    "final_eps": 0.1,
}
THESIS_DDPG = {
    "hidden": (400, 300),
    "lr": 1e-4,
    "critic_lr": 1e-3,
    "batch_size": 64,
    "gamma": 0.99,
    "tau": 1e-3,
    "learning_starts": 1000,
    "noise": 0.2,
    "target_noise": 0.2,
    "target_clip": 0.5,
}
THESIS_PPO = {
    "hidden": (64, 64),
    "lr": 2.5e-4,
    "rollout_steps": 128,
    "minibatch_size": 160,
    "epochs": 10,
    "gamma": 0.99,
    "gae_lambda": 0.95,
    "clip": 0.2,
    "ent_coef": 0.01,
    "vf_coef": 1.0,
    "max_grad_norm": 5.0,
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
        Case(
            "thesis-dqn",
            THESIS_ENV,
            "dqn",
            {"smoke": 512, "quick": 30_000, "paper": 100_000},
            THESIS_DQN,
            discrete_bins=5,
        ),
        Case("thesis-ddpg", THESIS_ENV, "ddpg", {"smoke": 512, "quick": 30_000, "paper": 100_000}, THESIS_DDPG),
        Case("thesis-ppo", THESIS_ENV, "ppo", {"smoke": 1280, "quick": 100_000, "paper": 500_000}, THESIS_PPO, 5),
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


def t_interval(values: np.ndarray) -> tuple[float, float, float]:
    """(mean, low, high): the 95% t-interval of the mean (a single value: low = high = mean)."""
    from scipy import stats as scipy_stats

    mean = float(values.mean())
    if values.size < 2:
        return mean, mean, mean
    half = float(scipy_stats.t.ppf(0.975, values.size - 1) * values.std(ddof=1) / math.sqrt(values.size))
    return mean, mean - half, mean + half


def random_return(case: Case, episodes: int = 50, seed: int = 123_456) -> float:
    """Mean return of the uniformly random policy on the case's task (its return scale)."""
    return gym_bridge.random_return(make_env_fn(case)(), episodes, seed)


def verdicts(ours: np.ndarray, sb3: np.ndarray, margin: float) -> dict[str, Any]:
    """Ours - SB3 over seeds (Welch): the TOST equivalence verdict within +-``margin`` (``equivalent``
    when the 90% t-interval lies inside, ``different`` when it lies wholly outside, ``inconclusive``
    otherwise, and with fewer than two seeds a side) and the non-inferiority verdict (ours >= SB3 -
    margin, one-sided at 5% as each of TOST's two tests: ``non-inferior`` when the 90% t-interval's
    lower end is above -margin, ``inferior`` when its upper end is below it, else ``inconclusive``;
    so equivalent implies non-inferior). Pure: arrays in, verdicts out."""
    estimate = stats.contrast([ours, sb3], [1.0, -1.0])
    low, high = stats.t_interval(estimate.value, estimate.se, estimate.df, confidence=1.0 - 2.0 * stats.ALPHA)
    equivalent = stats.equivalence(estimate, margin)
    inferior = "holds" if low > -margin else "fails" if high < -margin else "inconclusive"
    return {
        "value": estimate.value,
        "ci90": [float(low), float(high)],
        "ci95": [estimate.ci_low, estimate.ci_high],
        "verdict": {"holds": "equivalent", "fails": "different"}.get(str(equivalent), "inconclusive"),
        "non_inferiority": {"holds": "non-inferior", "fails": "inferior"}.get(inferior, "inconclusive"),
    }


def summarise(rows: list[dict[str, Any]], scales: dict[str, float] | None = None) -> list[dict[str, Any]]:
    """One line per case: both sides' mean, 95% CI and wall time, rl-zoo's published score, and the
    verdicts (:func:`verdicts`) with the margin (a tenth of ``scales[case]``, the random return)."""
    out = []
    for name in dict.fromkeys(r["case"] for r in rows):
        line: dict[str, Any] = {"case": name}
        samples = {}
        for side in ("ours", "sb3"):
            picked = [r for r in rows if r["case"] == name and r["side"] == side]
            if not picked:
                continue
            samples[side] = np.array([r["final_return"] for r in picked])
            mean, low, high = t_interval(samples[side])
            line[side] = {
                "seeds": len(picked),
                "mean": mean,
                "ci": [low, high],
                "wall_s": float(np.mean([r["wall_s"] for r in picked])),
                "eval_episodes": sorted({r.get("eval_episodes", 10) for r in picked}),
            }
        if name in ZOO:
            line["zoo"] = {**ZOO[name], "source": ZOO_SOURCE}
        if scales and name in scales:
            line["random_return"] = scales[name]
            line["margin"] = RELATIVE_MARGIN * abs(scales[name])
        if "ours" in samples and "sb3" in samples and "margin" in line:
            judged = verdicts(samples["ours"], samples["sb3"], line["margin"])
            line["difference"] = {key: judged[key] for key in ("value", "ci90", "ci95")}
            line["verdict"], line["non_inferiority"] = judged["verdict"], judged["non_inferiority"]
        out.append(line)
    return out


def markdown(summary: list[dict[str, Any]]) -> str:
    lines = [
        "| case | ours: mean [95% CI] | SB3: mean [95% CI] | rl-zoo (published) | seeds | wall s (ours / SB3) | "
        "ours - SB3 [90% CI] | margin | equivalent (TOST) | non-inferior |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for line in summary:
        cells = []
        for side in ("ours", "sb3"):
            s = line.get(side)
            cells.append(f"{s['mean']:.1f} [{s['ci'][0]:.1f}, {s['ci'][1]:.1f}]" if s else "not run")
        zoo = line.get("zoo")
        zoo_text = f"{zoo['mean']:.1f} ({zoo['steps']})" if zoo else "not published"
        seeds = "/".join(str(line[s]["seeds"]) for s in ("ours", "sb3") if s in line)
        walls = " / ".join(f"{line[s]['wall_s']:.0f}" for s in ("ours", "sb3") if s in line)
        d = line.get("difference")
        diff = f"{d['value']:.1f} [{d['ci90'][0]:.1f}, {d['ci90'][1]:.1f}]" if d else "-"
        margin = f"{line['margin']:.1f}" if "margin" in line else "-"
        lines.append(
            f"| {line['case']} | {cells[0]} | {cells[1]} | {zoo_text} | {seeds} | {walls} | {diff} | {margin} | "
            f"{line.get('verdict', '-')} | {line.get('non_inferiority', '-')} |"
        )
    lines.append("")
    lines.append(f"rl-zoo: {ZOO_SOURCE} (one agent, the zoo's tuned hyper-parameters and budget, 750 episodes).")
    return "\n".join(lines) + "\n"


def _scales(out: Path, cases: list[str]) -> dict[str, float]:
    """The random return of every case, measured once per results folder (``scales.json``)."""
    path = out / "scales.json"
    scales = json.loads(path.read_text()) if path.exists() else {}
    missing = [name for name in cases if name not in scales]
    for name in missing:
        scales[name] = random_return(CASES[name])
    if missing:
        path.write_text(json.dumps(scales, indent=1))
    return scales


def estimate_seconds(case: Case, side: str, profile: str, out: Path) -> float | None:
    """Core-seconds of one run's training at ``profile``: the measured CPU seconds per step (wall
    seconds where not stored) of stored runs of the case and side (any profile) times the profile's
    steps; None if never run here."""
    rates = []
    for path in sorted(out.glob(f"{case.name}-{side}-*-seed*.json")):
        row = json.loads(path.read_text())
        rates.append(row.get("cpu_s", row["wall_s"]) / max(row["steps"], 1))
    return float(np.mean(rates)) * case.budgets[profile] if rates else None


def dry_run(cases: list[str], profile: str, seeds: list[int], sides: list[str], out: Path) -> int:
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
    extra = f" + {untimed} run(s) never timed here" if untimed else ""
    print(f"total: est. {total / 3600:.2f} core-hours{extra} (one run after another)")
    return 0


def main_run(
    cases: list[str],
    profile: str,
    seeds: list[int],
    sides: list[str],
    out: Path,
    eval_episodes: int = DEFAULT_EVAL_EPISODES,
) -> int:
    out.mkdir(parents=True, exist_ok=True)
    for name in cases:
        if name not in CASES:
            raise AorError(f"unknown validation case {name!r} (choose from {', '.join(CASES)})")
    # torch imports the optimisers' machinery on the first Adam (seconds): not inside a run's wall time.
    torch.optim.Adam([torch.nn.Parameter(torch.zeros(1))])
    rows = []
    for name in cases:
        for seed in seeds:
            for side in sides:
                path = out / f"{name}-{side}-{profile}-seed{seed}.json"
                if path.exists():
                    row = json.loads(path.read_text())
                    if row.get("eval_episodes", 10) != eval_episodes or row.get("warm_up") != WARM_UP:
                        raise AorError(
                            f"{path} was evaluated on {row.get('eval_episodes', 10)} episodes with warm-up "
                            f"{row.get('warm_up', 'sb3-uniform')} (now {eval_episodes}, {WARM_UP}): "
                            "give a new --results"
                        )
                    rows.append(row)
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
    summary = summarise(rows, _scales(out, list(dict.fromkeys(r["case"] for r in rows))))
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
    parser.add_argument("--seeds", type=int, default=DEFAULT_SEEDS, help="seeds 0..n-1")
    parser.add_argument("--sides", default="ours,sb3")
    parser.add_argument("--eval-episodes", type=int, default=DEFAULT_EVAL_EPISODES)
    parser.add_argument(
        "--results", type=Path, default=Path("results"), help="results folder: runs in RESULTS/validation"
    )
    parser.add_argument("--out", type=Path, help="deprecated: the validation folder itself (RESULTS/validation)")
    parser.add_argument("--dry-run", action="store_true", help="list the runs to do and their estimated cost")
    args = parser.parse_args(argv)
    if args.seeds < 1:
        parser.error("--seeds must be >= 1")
    if args.eval_episodes < 1:
        parser.error("--eval-episodes must be >= 1")
    sides = args.sides.split(",")
    if not set(sides) <= {"ours", "sb3"}:
        parser.error("--sides takes ours and/or sb3")
    cases = args.cases.split(",")
    unknown = [name for name in cases if name not in CASES]
    if unknown:
        raise AorError(f"unknown validation case {unknown[0]!r} (choose from {', '.join(CASES)})")
    out = args.results / "validation"
    if args.out is not None:
        print("note: --out is deprecated, use --results (its validation/ subfolder is the old --out)", file=sys.stderr)
        out = args.out
    if args.dry_run:
        return dry_run(cases, args.profile, list(range(args.seeds)), sides, out)
    return main_run(cases, args.profile, list(range(args.seeds)), sides, out, args.eval_episodes)


if __name__ == "__main__":
    sys.exit(main())
