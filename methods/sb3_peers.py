"""Stable-Baselines3 as peers: any SB3 algorithm (TD3, SAC, PPO, DQN) trained on our environment.

Users will ask how our implementations compare with the ones they already trust. This module is
a method like any other (the contract of :mod:`methods`): ``train`` hands the vectorised
environment the harness built to a Stable-Baselines3 algorithm through a thin SB3 ``VecEnv``
(:class:`EpisodeBatchAdapter`: the same episodes, the same reward and stop rule, stepped as one
batch), and returns a :class:`~aorbench.policy.Policy` that the one evaluator scores, so each
algorithm becomes a row of the leaderboard. The variants keep the paper methods' networks and
hyper-parameters wherever SB3 has the same knob, and SB3's own defaults elsewhere:

- ``td3``: TD3 with TD3-VTM's actor 136-512-512-1 (tanh) and twin critics 137-512-512-1 (ReLU),
  batch 128, gamma 0.95, tau 0.01, noise sigma_1 = 128, sigma_2 = 32, clip 512 joint units,
  policy delay 2, one gradient step per transition, the 0.99 threshold (TD3-VTM sec. 4.2);
- ``sac``: SAC with exactly the ``td3`` settings (networks, rates, budget), its automatic entropy;
- ``ppo``: PPO with PPO-DE's 1024-unit policy and value networks (ReLU), N = 128 trajectories of
  T = 12 moves per iteration, minibatch 128, 10 epochs, gamma 0.96, lambda 0.95, clip 0.2,
  bootstrapping at the horizon (PPO-DE sec. 5.1); SB3's state-independent log sigma;
- ``dqn``: DQN on the 10 discrete moves with the original DQL network 136-512-512-10, gamma 0.9
  and epsilon annealed from 1 to 0.1 over 20,000 moves (the original DQL code), Adam.

Stable-Baselines3 is the optional ``peers`` extra: it is imported only when a peer trains or a
peer policy is built, so the rest of aorbench works without it, and asking for a peer without it
is a one-line :class:`~aorbench.errors.AorError`. A trained peer is stored like every policy, as
its constructor arguments and the state dict of the SB3 network that acts (TD3 and SAC: the
actor; PPO: the actor-critic; DQN: the Q network); no SB3 zip file is written.
"""

from __future__ import annotations

import functools
import importlib
from dataclasses import dataclass
from types import ModuleType
from typing import Any, ClassVar, Literal

import numpy as np
import torch
from gymnasium import spaces
from torch import nn

from aorbench.env import EnvConfig
from aorbench.errors import AorError
from aorbench.policy import Policy, register_policy
from aorbench.record import TrainingRecord
from methods import TrainingEnv

PAPER = "Stable-Baselines3 (Raffin et al. 2021, JMLR 22(268)) as peers: TD3, SAC, PPO and DQN on the same environment"

INSTALL_HINT = "pip install 'aorbench[peers]'"

#: Redraws of starting views at or above the threshold before giving up (see EpisodeBatchAdapter).
MAX_START_REDRAWS = 100

Algorithm = Literal["td3", "sac", "ppo", "dqn"]


@dataclass(frozen=True)
class Config:
    """One SB3 peer; defaults are the ``td3`` variant (TD3-VTM's values, sec. 4.2, where SB3 has the knob)."""

    algorithm: Algorithm = "td3"
    """The Stable-Baselines3 algorithm: TD3, SAC, PPO (continuous moves) or DQN (the 10 discrete moves)."""
    hidden_sizes: tuple[int, ...] = (512, 512)
    """Hidden layers (ReLU) of every network: TD3/SAC actor and critics 512-512 (TD3-VTM sec. 4.2.1),
    PPO policy and value 1024 each (PPO-DE sec. 5.1), DQN 512-512 (original DQL)."""

    # The training environment ------------------------------------------------------------------
    horizon: int = 12
    """T, moves per episode (TD3-VTM sec. 4.2.3, PPO-DE sec. 5.1); PPO's rollout is T moves long."""
    threshold: float | None = 0.99
    """Episodes stop once the top belief reaches this (TD3-VTM sec. 2, 4.2.3); None: never (PPO, DQN)."""
    bootstrap_at_horizon: bool = False
    """True reports the T-th move to SB3 as a time-limit truncation (SB3 bootstraps from the last
    state, as PPO-DE does); False as the end of the return (TD3-VTM's eq. 1)."""
    num_envs: int = 1
    """Episodes stepped together: 1 for the off-policy algorithms (Algorithm 1 of TD3-VTM), N = 128
    for PPO (PPO-DE sec. 5.1)."""

    # Shared hyper-parameters -----------------------------------------------------------------------
    gamma: float = 0.95
    """Reward discount (TD3-VTM 0.95, PPO-DE 0.96, DQL 0.9)."""
    learning_rate: float = 1e-3
    """Adam learning rate of every network (SB3 has one per algorithm; see INTERPRETATIONS)."""
    batch_size: int = 128
    """Transitions per minibatch (TD3-VTM N, PPO-DE M, DQL: 128)."""

    # Off-policy algorithms (td3, sac, dqn) ------------------------------------------------------------
    total_timesteps: int = 60_000
    """Off-policy budget: transitions collected, one gradient step each (TD3-VTM's default)."""
    learning_starts: int = 1_000
    """Off-policy: transitions stored before the first gradient step (TD3-VTM's default)."""
    buffer_size: int = 1_000_000
    """Off-policy: replay capacity K (TD3-VTM sec. 4.2.2)."""
    tau: float = 0.01
    """TD3, SAC: soft target update rate (TD3-VTM sec. 4.2.3)."""
    exploration_noise: float = 128.0
    """TD3: std of the Gaussian behaviour noise, joint units (sigma_1, TD3-VTM sec. 4.2.3)."""
    policy_noise: float = 32.0
    """TD3: std of the target smoothing noise, joint units (sigma_2, TD3-VTM sec. 4.2.3)."""
    noise_clip: float = 512.0
    """TD3: the smoothing noise is clipped to this many joint units (c, TD3-VTM sec. 4.2.3)."""
    policy_delay: int = 2
    """TD3: critic updates per actor and target update (d, TD3-VTM sec. 4.2.3)."""
    exploration_steps: int = 20_000
    """DQN: moves over which epsilon anneals linearly from 1 to ``final_epsilon`` (DQL: 20,000)."""
    final_epsilon: float = 0.1
    """DQN: epsilon after the annealing (DQL: 0.1)."""

    # PPO -----------------------------------------------------------------------------------------------
    iterations: int = 4_200
    """PPO budget: iterations of N x T moves each (PPO-DE's L = 4200)."""
    n_epochs: int = 10
    """PPO: passes over each iteration's batch (PPO-DE's K_C = 10; SB3 updates policy and value together)."""
    gae_lambda: float = 0.95
    """PPO: GAE lambda (PPO-DE eq. 11, sec. 5.1)."""
    clip_range: float = 0.2
    """PPO: clipping epsilon (PPO-DE eq. 3, sec. 5.1)."""
    entropy_coef: float = 0.0
    """PPO: constant entropy coefficient (SB3's default 0; PPO-DE's baseline without ER)."""

    # Evaluation and record ------------------------------------------------------------------------------
    eval_action: Literal["deterministic", "sample"] = "deterministic"
    """The trained policy plays its mode (SB3's ``deterministic=True``), or samples its Gaussian
    (PPO, SAC: the stochastic policies), with the evaluator's generator."""
    log_every: int = 1_000
    """Transitions between rows of the training record."""

    def __post_init__(self) -> None:
        if not self.hidden_sizes or min(self.hidden_sizes) < 1:
            raise ValueError(f"hidden_sizes must be positive, got {self.hidden_sizes}")
        for name in (
            "horizon",
            "num_envs",
            "batch_size",
            "total_timesteps",
            "buffer_size",
            "policy_delay",
            "exploration_steps",
            "iterations",
            "n_epochs",
            "log_every",
        ):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.threshold is not None and not 0.0 < self.threshold <= 1.0:
            raise ValueError(f"threshold must lie in (0, 1], got {self.threshold}")
        if self.learning_starts < 0:
            raise ValueError(f"learning_starts must be >= 0, got {self.learning_starts}")
        if self.buffer_size < self.batch_size:
            raise ValueError(f"buffer_size ({self.buffer_size}) must hold a batch ({self.batch_size})")
        if not 0.0 <= self.gamma <= 1.0 or not 0.0 <= self.gae_lambda <= 1.0:
            raise ValueError("gamma and gae_lambda must lie in [0, 1]")
        if not 0.0 < self.tau <= 1.0:
            raise ValueError(f"tau must lie in (0, 1], got {self.tau}")
        if not 0.0 <= self.final_epsilon <= 1.0:
            raise ValueError(f"final_epsilon must lie in [0, 1], got {self.final_epsilon}")
        if not 0.0 < self.clip_range < 1.0:
            raise ValueError(f"clip_range must lie in (0, 1), got {self.clip_range}")
        for name in ("learning_rate", "exploration_noise", "policy_noise", "noise_clip", "entropy_coef"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be non-negative, got {getattr(self, name)}")
        if self.eval_action == "sample" and self.algorithm not in ("ppo", "sac"):
            raise ValueError(f"eval_action='sample' needs a stochastic policy (ppo, sac), not {self.algorithm}")

    @property
    def timesteps(self) -> int:
        """The budget in moves: ``total_timesteps``, or PPO's iterations x T x N."""
        if self.algorithm == "ppo":
            return self.iterations * self.horizon * self.num_envs
        return self.total_timesteps


VARIANTS: dict[str, dict[str, Any]] = {
    "td3": {},
    "sac": {"algorithm": "sac"},
    "ppo": {
        "algorithm": "ppo",
        "hidden_sizes": (1024,),
        "threshold": None,
        "bootstrap_at_horizon": True,
        "num_envs": 128,
        "gamma": 0.96,
        "learning_rate": 1e-4,
    },
    "dqn": {"algorithm": "dqn", "threshold": None, "gamma": 0.9, "learning_rate": 1e-4},
}
DEFAULT_VARIANT = "td3"

#: The budgets of the paper methods the peers stand beside (TD3-VTM's and PPO-DE's profiles).
PROFILE_BUDGETS: dict[str, dict[str, Any]] = {
    "smoke": {"total_timesteps": 300, "learning_starts": 128, "iterations": 2, "log_every": 100},
    "quick": {"total_timesteps": 1_000, "learning_starts": 300, "iterations": 30},
}

INTERPRETATIONS: dict[str, str] = {
    "learning_rate": (
        "SB3 gives one learning rate to all networks of an algorithm, where TD3-VTM uses 1e-4 for the "
        "actor and 1e-3 for the critics and PPO-DE 1e-4 for the policy and 2e-4 for the value network. "
        "td3 and sac take 1e-3 (the critics' rate and SB3's TD3 default), ppo 1e-4 (the policy's), dqn "
        "SB3's default 1e-4 (Adam; the original DQL used SGD with momentum at 0.01)."
    ),
    "hidden_sizes": (
        "The paper methods' layer sizes with ReLU. SB3's PPO has separate policy and value networks "
        "of 1024 units like PPO-DE, but its sigma is one state-independent parameter (log sigma 0 at the "
        "start, SB3's default), not PPO-DE's sigma network."
    ),
    "threshold": (
        "td3 and sac train with TD3-VTM's 0.99 stop. An episode whose first view already reaches it has "
        "no move to learn: the SB3 view of the environment redraws such starting views (TD3-VTM's loop "
        "skips them the same way), so every SB3 timestep is a real transition."
    ),
    "bootstrap_at_horizon": (
        "The T-th move is reported to SB3 as the end of the return for td3, sac and dqn (TD3-VTM's eq. 1) "
        "and as a time-limit truncation for ppo, which SB3 bootstraps from V(s_T) as PPO-DE does."
    ),
    "learning_starts": (
        "SB3's off-policy algorithms act uniformly at random until learning_starts transitions are "
        "stored, where TD3-VTM acts with its noisy policy from the start; SB3's behaviour is kept."
    ),
    "action_scaling": (
        "SB3 sees moves normalised to [-1, 1] (its recommended action space); the environment receives "
        "them times 512. TD3 and SAC rescale to [-1, 1] internally anyway, so only PPO's Gaussian is "
        "affected: its sigma is in units of 512."
    ),
    "exploration_steps": (
        "DQN's epsilon anneals over 20,000 moves whatever the budget, as in the original DQL; a shorter "
        "profile stops part-way. The target network is copied every 10,000 steps (SB3's default, as in "
        "Mnih et al. 2015; the original DQL is silent)."
    ),
    "sb3_defaults": (
        "Everything not named in Config is SB3's default: PPO normalises advantages, clips the gradient "
        "norm at 0.5 and weighs the value loss by 0.5; SAC tunes its entropy coefficient; DQN clips the "
        "gradient norm at 10."
    ),
    "eval_action": (
        "SB3's convention: the trained policy plays its mode (deterministic=True); 'sample' draws from "
        "the Gaussian of PPO or SAC with the evaluator's generator."
    ),
}


def training_env(config: Config) -> TrainingEnv:
    """T moves, the variant's threshold, eq. 6's strict decrease; discrete moves for DQN."""
    actions = "discrete" if config.algorithm == "dqn" else "continuous"
    return TrainingEnv(
        env=EnvConfig(horizon=config.horizon, threshold=config.threshold, actions=actions, entropy_tie="zero"),
        num_envs=config.num_envs,
    )


# Stable-Baselines3, imported on first use ----------------------------------------------------------
def stable_baselines() -> ModuleType:
    """The ``stable_baselines3`` package, or a one-line AorError naming the extra to install."""
    try:
        import stable_baselines3
    except ImportError:
        raise AorError(f"the sb3 peers need Stable-Baselines3, which is not installed ({INSTALL_HINT})") from None
    return stable_baselines3


ALGORITHM_CLASSES = {"td3": "TD3", "sac": "SAC", "ppo": "PPO", "dqn": "DQN"}


def algorithm_class(algorithm: str) -> type:
    return getattr(stable_baselines(), ALGORITHM_CLASSES[algorithm])


def policy_kwargs(algorithm: str, hidden_sizes: tuple[int, ...]) -> dict[str, Any]:
    """SB3 ``policy_kwargs`` for the layer sizes: PPO's separate policy and value networks, else one list."""
    layers = list(hidden_sizes)
    net_arch: Any = {"pi": layers, "vf": list(layers)} if algorithm == "ppo" else layers
    return {"net_arch": net_arch, "activation_fn": nn.ReLU}


def sb3_spaces(obs_dim: int, n_actions: int | None) -> tuple[spaces.Box, spaces.Space]:
    """What SB3 sees: the fused belief, and a move in [-1, 1] (x 512) or one of ``n_actions`` moves."""
    observation = spaces.Box(0.0, 1.0, (obs_dim,), dtype=np.float32)
    if n_actions is not None:
        return observation, spaces.Discrete(n_actions)
    return observation, spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)


class EpisodeBatchAdapter:
    """SB3's ``VecEnv`` interface over one vectorised environment: its B episodes are SB3's B envs.

    Semantics are those of ``aor/ViewpointPlanning-v0`` (one reward, one stop rule), stepped as one
    batch: a finished episode is reset in the same step, its last observation goes to SB3 as
    ``info["terminal_observation"]``, and ``info["TimeLimit.truncated"]`` tells SB3 whether to
    bootstrap there (``bootstrap_at_horizon``). Starting views at or above the threshold are
    redrawn (see INTERPRETATIONS "threshold"). Moves arrive normalised to [-1, 1]. Finished
    episodes' returns collect in ``finished_returns`` for the training record.

    SB3's ``VecEnv`` base is combined with this class on first use (:func:`make_vec_env`), so
    that importing this module does not import SB3.
    """

    render_mode: ClassVar[str | None] = None

    def __init__(self, env: Any, bootstrap_at_horizon: bool) -> None:
        self.core = env
        self.bootstrap_at_horizon = bootstrap_at_horizon
        self.discrete = env.action_kind == "discrete"
        self.max_move = float(env.action_high)
        observation_space, action_space = sb3_spaces(env.observation_dim, env.n_actions if self.discrete else None)
        super().__init__(env.num_envs, observation_space, action_space)
        self.episode_return = torch.zeros(env.num_envs)
        self.finished_returns: list[torch.Tensor] = []
        self.actions: np.ndarray | None = None

    def start(self, mask: torch.Tensor | None) -> torch.Tensor:
        """Reset the episodes of ``mask`` (all if None) at views below the threshold; all observations.

        Every other episode is running (finished ones are always reset together), so any episode
        still done after a reset started at the threshold and is drawn again."""
        obs = self.core.reset(mask=mask)
        for _ in range(MAX_START_REDRAWS):
            if not self.core.done.any():
                return obs
            obs = self.core.reset(mask=self.core.done)
        raise AorError(
            f"after {MAX_START_REDRAWS} draws some episodes still start at the threshold "
            f"{self.core.config.threshold}: the training split has too few views below it"
        )

    def reset(self) -> np.ndarray:
        # SB3's seed(s) gives env i the seed s + i; the episodes' one shared generator takes s.
        if self._seeds[0] is not None:
            self.core.generator.manual_seed(self._seeds[0])
        self._reset_seeds()
        self._reset_options()
        self.episode_return = torch.zeros(self.num_envs)
        return self.start(None).numpy()

    def step_async(self, actions: np.ndarray) -> None:
        self.actions = actions

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        actions = torch.as_tensor(self.actions).reshape(self.num_envs)
        step = self.core.step(actions.long() if self.discrete else actions.double() * self.max_move)
        self.episode_return = self.episode_return + step.reward
        done = step.done
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        obs = step.obs
        if done.any():
            self.finished_returns.append(self.episode_return[done])
            self.episode_return = torch.where(done, 0.0, self.episode_return)
            timeout = (step.truncated & ~step.terminated) if self.bootstrap_at_horizon else torch.zeros_like(done)
            last = obs.numpy()
            for row in done.nonzero().squeeze(1).tolist():
                infos[row] = {"terminal_observation": last[row], "TimeLimit.truncated": bool(timeout[row])}
            obs = self.start(done)
        return obs.numpy(), step.reward.numpy(), done.numpy(), infos

    def close(self) -> None:
        """Nothing to release: the vectorised environment belongs to the caller."""

    # The B episodes share one environment: attributes and methods are that environment's.
    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: Any = None, **method_kwargs) -> list[Any]:
        result = getattr(self, method_name)(*method_args, **method_kwargs)
        return [result] * len(self._get_indices(indices))

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(self._get_indices(indices))


@functools.cache
def on_sb3_base(cls: type, module: str, base: str) -> type:
    """``cls`` combined with the SB3 base class ``module.base`` (created once, on first use)."""
    stable_baselines()
    return type(cls.__name__, (cls, getattr(importlib.import_module(module), base)), {})


def make_vec_env(env: Any, bootstrap_at_horizon: bool) -> EpisodeBatchAdapter:
    """The SB3 ``VecEnv`` over ``env`` (a :class:`~aorbench.env.ViewpointPlanningVecEnv`)."""
    return on_sb3_base(EpisodeBatchAdapter, "stable_baselines3.common.vec_env", "VecEnv")(env, bootstrap_at_horizon)


def build_model(config: Config, vec_env: EpisodeBatchAdapter, seed: int) -> Any:
    """The SB3 algorithm of ``config`` on ``vec_env``, its networks initialised from ``seed``.

    Off-policy algorithms take one gradient step per transition (``train_freq=1``,
    ``gradient_steps=-1``: as many as the vector step collected). Noise in joint units is
    converted to SB3's normalised actions (divided by 512).
    """
    algorithm = config.algorithm
    common: dict[str, Any] = {
        "learning_rate": config.learning_rate,
        "gamma": config.gamma,
        "batch_size": config.batch_size,
        "policy_kwargs": policy_kwargs(algorithm, config.hidden_sizes),
        "seed": seed,
        "device": "cpu",
        "verbose": 0,
    }
    cls = algorithm_class(algorithm)
    if algorithm == "ppo":
        return cls(
            "MlpPolicy",
            vec_env,
            n_steps=config.horizon,
            n_epochs=config.n_epochs,
            gae_lambda=config.gae_lambda,
            clip_range=config.clip_range,
            ent_coef=config.entropy_coef,
            **common,
        )
    common.update(
        buffer_size=config.buffer_size, learning_starts=config.learning_starts, train_freq=1, gradient_steps=-1
    )
    if algorithm == "dqn":
        return cls(
            "MlpPolicy",
            vec_env,
            exploration_fraction=config.exploration_steps / config.timesteps,
            exploration_final_eps=config.final_epsilon,
            **common,
        )
    if algorithm == "sac":
        return cls("MlpPolicy", vec_env, tau=config.tau, **common)
    from stable_baselines3.common.noise import NormalActionNoise, VectorizedActionNoise

    scale = vec_env.max_move
    noise = NormalActionNoise(mean=np.zeros(1), sigma=np.full(1, config.exploration_noise / scale))
    if config.num_envs > 1:
        noise = VectorizedActionNoise(noise, config.num_envs)
    return cls(
        "MlpPolicy",
        vec_env,
        tau=config.tau,
        action_noise=noise,
        policy_delay=config.policy_delay,
        target_policy_noise=config.policy_noise / scale,
        target_noise_clip=config.noise_clip / scale,
        **common,
    )


class TrainingProgress:
    """SB3 callback: advances the record's progress bar after every vector step, and logs a row
    once ``log_every`` more transitions are done, at the start of the next rollout (after SB3's
    gradient steps, so PPO's row has its iteration's losses) and at the end of training: finished
    episodes' mean reward and SB3's latest ``train/*`` statistics (losses, entropy coefficient, ...).

    Combined with SB3's ``BaseCallback`` on first use, like :class:`EpisodeBatchAdapter`.
    """

    def __init__(self, vec_env: EpisodeBatchAdapter, record: TrainingRecord, log_every: int) -> None:
        super().__init__()
        self.vec_env = vec_env
        self.record = record
        self.log_every = log_every
        self.logged_until = 0

    def _on_step(self) -> bool:
        self.record.advance(self.vec_env.num_envs)
        return True

    def _on_rollout_start(self) -> None:
        if self.model.num_timesteps >= self.logged_until + self.log_every:
            self.log_row()

    def _on_training_end(self) -> None:
        if self.model.num_timesteps > self.logged_until:
            self.log_row()

    def log_row(self) -> None:
        timesteps = self.model.num_timesteps
        finished = self.vec_env.finished_returns
        returns = torch.cat(finished) if finished else torch.zeros(0)
        row: dict[str, float] = {"episodes": returns.numel()}
        if returns.numel():
            row["episode_reward"] = returns.mean().item()
        for name, value in self.model.logger.name_to_value.items():
            if name.startswith("train/") and isinstance(value, (int, float, np.number)):
                row[name.removeprefix("train/")] = float(value)
        self.record.log(timesteps, **row)
        finished.clear()
        self.logged_until = timesteps


def train(env: Any, config: Config, seed: int, record: TrainingRecord) -> Policy:
    """Train the SB3 algorithm of ``config`` on ``env`` for ``config.timesteps`` moves; its policy."""
    stable_baselines()
    expected = "discrete" if config.algorithm == "dqn" else "continuous"
    if env.action_kind != expected or env.num_envs != config.num_envs or env.horizon != config.horizon:
        raise ValueError(
            f"the env runs {env.num_envs} episodes of {env.horizon} {env.action_kind} moves; {config.algorithm} "
            f"asks for {config.num_envs} of {config.horizon} {expected} moves (build it with training_env)"
        )
    vec_env = make_vec_env(env, config.bootstrap_at_horizon)
    model = build_model(config, vec_env, seed)
    from stable_baselines3.common.logger import Logger

    # SB3's default logger makes a timestamped folder in the temp directory on every run, even
    # with nothing to write: statistics reach the TrainingRecord through the callback instead.
    model.set_logger(Logger(folder=None, output_formats=[]))
    progress = on_sb3_base(TrainingProgress, "stable_baselines3.common.callbacks", "BaseCallback")
    model.learn(
        total_timesteps=config.timesteps, callback=progress(vec_env, record, config.log_every), log_interval=None
    )
    if config.algorithm == "dqn":
        return StableBaselinesDiscretePolicy(
            config.algorithm, env.observation_dim, config.hidden_sizes, env.n_actions, sb3_policy=model.policy
        )
    return StableBaselinesPolicy(
        config.algorithm,
        env.observation_dim,
        config.hidden_sizes,
        float(env.action_high),
        config.eval_action,
        sb3_policy=model.policy,
    )


# The trained policy --------------------------------------------------------------------------------
def build_sb3_policy(algorithm: str, obs_dim: int, hidden_sizes: tuple[int, ...], n_actions: int | None) -> Any:
    """A freshly initialised SB3 policy of ``algorithm`` with these networks (for loading weights)."""
    observation_space, action_space = sb3_spaces(obs_dim, n_actions)
    policy_class = algorithm_class(algorithm).policy_aliases["MlpPolicy"]
    return policy_class(observation_space, action_space, lambda _: 0.0, **policy_kwargs(algorithm, hidden_sizes))


def acting_network(algorithm: str, sb3_policy: Any) -> nn.Module:
    """The part of an SB3 policy that acts: TD3 and SAC's actor, PPO's actor-critic, DQN's Q network."""
    if algorithm in ("td3", "sac"):
        return sb3_policy.actor
    if algorithm == "dqn":
        return sb3_policy.q_net
    return sb3_policy


class _PeerPolicy(Policy):
    """What every SB3 peer policy shares: the SB3 policy object, its persistence, batch acting."""

    def __init__(
        self,
        algorithm: str,
        obs_dim: int,
        hidden_sizes: tuple[int, ...] | list[int],
        n_actions: int | None,
        sb3_policy: Any | None,
    ) -> None:
        if algorithm not in ALGORITHM_CLASSES:
            raise ValueError(f"unknown SB3 algorithm {algorithm!r} (choose from {', '.join(ALGORITHM_CLASSES)})")
        self.algorithm = algorithm
        self.obs_dim = int(obs_dim)
        self.hidden_sizes = tuple(int(size) for size in hidden_sizes)
        if sb3_policy is None:
            sb3_policy = build_sb3_policy(algorithm, self.obs_dim, self.hidden_sizes, n_actions)
        self.sb3_policy = sb3_policy
        self.sb3_policy.set_training_mode(False)

    @torch.no_grad()
    def mode(self, obs: torch.Tensor) -> torch.Tensor:
        """SB3's deterministic action for every row of ``obs``: the policy's ``_predict``, the one
        batched forward pass every SB3 policy implements (``predict`` adds a numpy round trip)."""
        return self.sb3_policy._predict(obs, deterministic=True).reshape(obs.shape[0])

    def config_dict(self) -> dict[str, Any]:
        return {"algorithm": self.algorithm, "obs_dim": self.obs_dim, "hidden_sizes": list(self.hidden_sizes)}

    def networks(self) -> dict[str, nn.Module]:
        return {self.algorithm: acting_network(self.algorithm, self.sb3_policy)}


@register_policy("sb3")
class StableBaselinesPolicy(_PeerPolicy):
    """A continuous SB3 policy (TD3, SAC, PPO): its normalised move x ``max_move``, clipped to
    [-1, 1] first as SB3's ``predict`` does."""

    action_kind = "continuous"

    def __init__(
        self,
        algorithm: str,
        obs_dim: int,
        hidden_sizes: tuple[int, ...] | list[int],
        max_move: float,
        eval_action: str = "deterministic",
        sb3_policy: Any | None = None,
    ) -> None:
        if eval_action not in ("deterministic", "sample"):
            raise ValueError(f"eval_action must be 'deterministic' or 'sample', got {eval_action!r}")
        if eval_action == "sample" and algorithm not in ("ppo", "sac"):
            raise ValueError(f"eval_action='sample' needs a stochastic policy (ppo, sac), not {algorithm}")
        super().__init__(algorithm, obs_dim, hidden_sizes, None, sb3_policy)
        self.max_move = float(max_move)
        self.eval_action = eval_action

    @torch.no_grad()
    def act(self, obs: torch.Tensor, env: Any, generator: torch.Generator) -> torch.Tensor:
        normalised = self.sample(obs, generator) if self.eval_action == "sample" else self.mode(obs)
        return normalised.clamp(-1.0, 1.0) * self.max_move

    @torch.no_grad()
    def sample(self, obs: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        """A draw from the policy's Gaussian with ``generator``: PPO's N(mu, sigma^2), SAC's tanh of one."""
        if self.algorithm == "ppo":
            gaussian = self.sb3_policy.get_distribution(obs).distribution
            return (gaussian.loc + gaussian.scale * torch.randn(gaussian.loc.shape, generator=generator)).squeeze(-1)
        mean, log_std, _ = self.sb3_policy.actor.get_action_dist_params(obs)
        return torch.tanh(mean + log_std.exp() * torch.randn(mean.shape, generator=generator)).squeeze(-1)

    def config_dict(self) -> dict[str, Any]:
        return {**super().config_dict(), "max_move": self.max_move, "eval_action": self.eval_action}


@register_policy("sb3_discrete")
class StableBaselinesDiscretePolicy(_PeerPolicy):
    """A discrete SB3 policy (DQN): the greedy move index."""

    action_kind = "discrete"

    def __init__(
        self,
        algorithm: str,
        obs_dim: int,
        hidden_sizes: tuple[int, ...] | list[int],
        n_actions: int,
        sb3_policy: Any | None = None,
    ) -> None:
        super().__init__(algorithm, obs_dim, hidden_sizes, n_actions, sb3_policy)
        self.n_actions = int(n_actions)

    @torch.no_grad()
    def act(self, obs: torch.Tensor, env: Any, generator: torch.Generator) -> torch.Tensor:
        return self.mode(obs).long()

    def config_dict(self) -> dict[str, Any]:
        return {**super().config_dict(), "n_actions": self.n_actions}
