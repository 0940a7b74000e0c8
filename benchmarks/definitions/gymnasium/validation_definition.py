"""The validation's definition: each case (a Gymnasium task and algorithm with the hyper-parameters
both sides use, :data:`CASES`), its budgets per profile, the cases a full replicate runs
(:data:`REPLICATE_CASES`), the equivalence margin (:data:`RELATIVE_MARGIN`), rl-baselines3-zoo's
published scores (:data:`ZOO`) and what differs between ours and Stable-Baselines3 and cannot be
matched (:data:`DIFFERENCES`). Pure data: :mod:`benchmarks.running.gymnasium.validation_runner`
trains the cases, :mod:`benchmarks.reporting.gymnasium.validation_summary` judges them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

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
