"""PPO (Schulman et al. 2017) for Gymnasium tasks: a small, general actor-critic, CleanRL-style.

PPO-DE (:mod:`methods.ppo_de`) is the viewpoint-planning paper's method: one joint, one hidden
layer, a sigma network and an entropy schedule, and N episodes started together for exactly T
moves. The thesis's PPO and the validation against Stable-Baselines3 need the textbook algorithm
instead: several action dimensions or a categorical head, two hidden layers, a state-independent
learned log sigma, episodes of any length reset as they end inside a rollout, advantage
normalisation, one optimiser for actor and critic with a value coefficient and gradient-norm
clipping. Adapting PPO-DE to all of that would change most of its lines, so this is its own
module; the two share :func:`aorbench.rollout.gae`, not their rollout storage (PPO-DE's rollout
has no reset inside a batch).

One iteration: ``num_envs`` copies run ``rollout_steps`` steps under pi_old (an episode that ends
is reset at once; a truncated one bootstraps from V(s_final) by adding gamma V(s_final) to its last
reward, as Stable-Baselines3 does), GAE(lambda) advantages (Schulman et al. 2016), then
``epochs`` passes of minibatches of the clipped surrogate (PPO eq. 7) minus ``entropy_coef`` H plus
``value_coef`` times the squared value error, one Adam step each, gradients clipped to
``max_grad_norm``. Observations with an image shape (an env that declares a 3-D
``observation_shape``) go through a CNN trunk (:func:`aorbench.cnn.conv_trunk`) first.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import torch
from torch import nn

from aorbench.cnn import conv_trunk
from aorbench.env import EnvConfig
from aorbench.nn import mlp
from aorbench.policy import Policy, register_policy
from aorbench.record import TrainingRecord
from aorbench.rollout import gae
from methods import TrainingEnv

PAPER = "Schulman et al. 2017, Proximal Policy Optimization Algorithms (arXiv:1707.06347)"

ACTIVATIONS: dict[str, type[nn.Module]] = {"tanh": nn.Tanh, "relu": nn.ReLU}


@dataclass(frozen=True)
class Config:
    """PPO hyper-parameters. Defaults are Stable-Baselines3's PPO defaults, so a validation
    against SB3 changes only what both change."""

    actor_hidden: tuple[int, ...] = (64, 64)
    """Hidden layers of the policy network (SB3 default 64-64)."""
    critic_hidden: tuple[int, ...] = (64, 64)
    """Hidden layers of the value network (SB3 default 64-64)."""
    actor_activation: Literal["tanh", "relu"] = "tanh"
    """Activation of the policy network (SB3: tanh; the thesis's discrete actor: ReLU)."""
    critic_activation: Literal["tanh", "relu"] = "tanh"
    """Activation of the value network."""
    mean_activation: Literal["linear", "tanh"] = "linear"
    """Output of the continuous actor's mean: linear (SB3, CleanRL) or tanh, bounding the mean to
    (-1, 1) (the thesis's Table 5.5: 'Output layer, Dimension of action space, Tanh'); the Gaussian
    noise is added after it and the env clips the sample. Unused by a categorical actor."""
    cnn: Literal["nature", "ddpg"] = "nature"
    """The trunk for image observations: Nature-DQN's (32 8x8/4, 64 4x4/2, 64 3x3/1, FC 512), or
    the thesis code's DDPG trunk (32 7x7/3, 64 3x3/2, 64 3x3/1, FC 512); unused for vectors."""
    log_std_init: float = 0.0
    """Initial state-independent log sigma of the Gaussian (SB3 default 0)."""
    ortho_init: bool = True
    """Orthogonal initialisation (gain sqrt 2 hidden, 0.01 policy output, 1 value output; SB3 default)."""

    total_steps: int = 100_000
    """Environment steps over all copies."""
    num_envs: int = 1
    """Copies stepped together."""
    rollout_steps: int = 2048
    """Steps per copy per iteration (SB3's n_steps)."""
    minibatch_size: int = 64
    """Samples per gradient step (SB3's batch_size)."""
    epochs: int = 10
    """Passes over each rollout (SB3's n_epochs)."""
    lr: float = 3e-4
    """Adam learning rate of actor and critic together."""
    gamma: float = 0.99
    """Discount."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    clip_eps: float = 0.2
    """Clipping range of the surrogate."""
    entropy_coef: float = 0.0
    """Entropy bonus coefficient."""
    value_coef: float = 0.5
    """Value-loss coefficient."""
    max_grad_norm: float = 0.5
    """Gradient-norm clip."""
    normalize_advantages: bool = True
    """Advantages normalised per minibatch (SB3 default)."""
    bootstrap_at_horizon: bool = True
    """A truncated episode (time limit) bootstraps from V(s_final); False treats it as terminal."""
    eval_action: Literal["mean", "sample"] = "mean"
    """The trained policy plays the mean / the most probable action (SB3's deterministic predict),
    or samples."""
    log_every: int = 1
    """Iterations between rows of the training record."""

    def __post_init__(self) -> None:
        for name in ("total_steps", "num_envs", "rollout_steps", "minibatch_size", "epochs", "log_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not self.actor_hidden or not self.critic_hidden:
            raise ValueError("actor_hidden and critic_hidden need at least one layer")
        if not 0.0 <= self.gamma <= 1.0 or not 0.0 <= self.gae_lambda <= 1.0:
            raise ValueError("gamma and gae_lambda must lie in [0, 1]")
        if not 0.0 < self.clip_eps < 1.0:
            raise ValueError(f"clip_eps must lie in (0, 1), got {self.clip_eps}")
        for name in ("lr", "max_grad_norm"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")

    @property
    def iterations(self) -> int:
        return max(1, math.ceil(self.total_steps / (self.rollout_steps * self.num_envs)))


VARIANTS: dict[str, dict[str, Any]] = {"sb3-defaults": {}}
DEFAULT_VARIANT = "sb3-defaults"
PROFILE_BUDGETS: dict[str, dict[str, Any]] = {
    "smoke": {"total_steps": 512, "rollout_steps": 128},
    "quick": {"total_steps": 20_000},
}
INTERPRETATIONS: dict[str, str] = {
    "bootstrap_at_horizon": (
        "A time-limit end is not a terminal state: its last reward gets gamma V(s_final) added, as "
        "Stable-Baselines3 does (PPO's paper does not discuss time limits)."
    ),
    "mean_activation": (
        "The continuous actor's mean is linear by default (SB3, CleanRL); 'tanh' bounds it to (-1, 1) as the "
        "thesis's Table 5.5 does (its output layer's activation is Tanh), the noise added after it."
    ),
    "log_std_init": "A state-independent learned log sigma (the PPO paper's MuJoCo setting, SB3's and CleanRL's).",
}


def training_env(config: Config) -> TrainingEnv:
    """PPO trains on Gymnasium tasks through :class:`aorbench.gymnasium.gym_bridge.GymVecEnv`; on the
    viewpoint-planning env it would take continuous moves, 12 per episode."""
    return TrainingEnv(env=EnvConfig(actions="continuous", threshold=None), num_envs=config.num_envs)


# Networks ------------------------------------------------------------------------------------------
def _init(layer: nn.Module, gain: float) -> None:
    if isinstance(layer, nn.Linear | nn.Conv2d):
        nn.init.orthogonal_(layer.weight, gain)
        nn.init.zeros_(layer.bias)


def make_head(
    obs_shape: tuple[int, ...], hidden: tuple[int, ...], activation: str, out: int, cnn: str, ortho: bool, gain: float
) -> nn.Sequential:
    """obs -> [CNN trunk if an image] -> hidden MLP -> ``out`` linear outputs."""
    act = ACTIVATIONS[activation]
    if len(obs_shape) == 3:
        trunk, width = conv_trunk(obs_shape, cnn)
        body = mlp([width, *hidden, out], activation=act)
        net = nn.Sequential(trunk, act(), body)
    else:
        net = mlp([int(np.prod(obs_shape)), *hidden, out], activation=act)
    if ortho:
        net.apply(lambda layer: _init(layer, math.sqrt(2.0)))
        last = [m for m in net.modules() if isinstance(m, nn.Linear)][-1]
        _init(last, gain)
    return net


class ActorCritic(nn.Module):
    """pi(a|s) (Gaussian with state-independent log sigma, or categorical) and V(s)."""

    def __init__(self, obs_shape: tuple[int, ...], action_kind: str, action_dim: int, n_actions: int, config: Config):
        super().__init__()
        self.discrete = action_kind == "discrete"
        outputs = n_actions if self.discrete else action_dim
        self.actor = make_head(
            obs_shape, config.actor_hidden, config.actor_activation, outputs, config.cnn, config.ortho_init, 0.01
        )
        self.critic = make_head(
            obs_shape, config.critic_hidden, config.critic_activation, 1, config.cnn, config.ortho_init, 1.0
        )
        if not self.discrete and config.mean_activation == "tanh":
            self.actor.append(nn.Tanh())  # Table 5.5's Tanh output: the Gaussian's mean in (-1, 1)
        self.log_std = nn.Parameter(torch.full((outputs,), config.log_std_init), requires_grad=not self.discrete)
        self.obs_shape = obs_shape

    def _view(self, obs: torch.Tensor) -> torch.Tensor:
        return obs.view(-1, *self.obs_shape) if len(self.obs_shape) == 3 else obs

    def dist(self, obs: torch.Tensor) -> torch.distributions.Distribution:
        out = self.actor(self._view(obs))
        if self.discrete:
            return torch.distributions.Categorical(logits=out)
        return torch.distributions.Normal(out, self.log_std.exp().expand_as(out))

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        return self.critic(self._view(obs)).squeeze(-1)

    def log_prob(self, dist: torch.distributions.Distribution, action: torch.Tensor) -> torch.Tensor:
        lp = dist.log_prob(action)
        return lp if self.discrete else lp.sum(-1)

    def entropy(self, dist: torch.distributions.Distribution) -> torch.Tensor:
        h = dist.entropy()
        return h if self.discrete else h.sum(-1)


# Training ------------------------------------------------------------------------------------------
def sample_action(dist: torch.distributions.Distribution, generator: torch.Generator) -> torch.Tensor:
    """A draw from pi(.|s) with ``generator`` (``Distribution.sample`` would use torch's global one)."""
    if isinstance(dist, torch.distributions.Categorical):
        return torch.multinomial(dist.probs, 1, generator=generator).squeeze(-1)
    return dist.mean + dist.stddev * torch.randn(dist.mean.shape, generator=generator)


def _obs_shape(env: Any) -> tuple[int, ...]:
    return tuple(getattr(env, "observation_shape", (env.observation_dim,)))


def train(env: Any, config: Config, seed: int, record: TrainingRecord) -> PPOPolicy:
    """``config.iterations`` x (rollout, GAE, ``epochs`` of clipped-surrogate minibatch steps)."""
    if env.num_envs != config.num_envs:
        raise ValueError(f"the env runs {env.num_envs} copies, the config asks for {config.num_envs}")
    generator = torch.Generator().manual_seed(seed)
    discrete = env.action_kind == "discrete"
    action_dim = 1 if discrete else int(getattr(env, "action_dim", 1))
    n_actions = env.n_actions if discrete else 0
    obs_shape = _obs_shape(env)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        net = ActorCritic(obs_shape, env.action_kind, action_dim, n_actions, config)
    optimizer = torch.optim.Adam([p for p in net.parameters() if p.requires_grad], lr=config.lr, eps=1e-5)
    B, S, D = env.num_envs, config.rollout_steps, env.observation_dim
    obs = env.reset()
    episode_return = torch.zeros(B)
    finished: list[torch.Tensor] = []
    steps = 0
    for iteration in range(1, config.iterations + 1):
        buf_obs = torch.zeros(S, B, D)
        buf_act = torch.zeros(S, B) if discrete else torch.zeros(S, B, action_dim)
        buf_logp, buf_rew, buf_val, buf_end = (torch.zeros(S, B) for _ in range(4))
        with torch.no_grad():
            for t in range(S):
                dist = net.dist(obs)
                # The run's own generator, never torch's global one: same seed, same run.
                action = sample_action(dist, generator)
                buf_obs[t], buf_act[t] = obs, action
                buf_logp[t], buf_val[t] = net.log_prob(dist, action), net.value(obs)
                step = env.step(action.long() if discrete else action.squeeze(-1) if action_dim == 1 else action)
                reward = step.reward.clone()
                if config.bootstrap_at_horizon and step.truncated.any():
                    # A time limit is not a terminal state: bootstrap from V(s_final) (as SB3 does).
                    reward[step.truncated] += config.gamma * net.value(step.obs[step.truncated])
                buf_rew[t] = reward
                done = step.done
                buf_end[t] = done.float()
                episode_return += step.reward
                finished.append(episode_return[done])
                episode_return = torch.where(done, 0.0, episode_return)
                obs = env.reset(mask=done) if done.any() else step.obs
                steps += B
            next_value = net.value(obs)
        # GAE (Schulman et al. 2016): an ended step (terminal, or truncated with its bootstrap
        # already in the reward) neither bootstraps nor carries the sum past itself.
        ended = buf_end.bool()
        values = torch.cat([buf_val, next_value[None]])
        advantages = gae(buf_rew, values, ended, ended, config.gamma, config.gae_lambda)
        returns = advantages + buf_val
        flat = {
            "obs": buf_obs.reshape(S * B, D),
            "act": buf_act.reshape(S * B, *buf_act.shape[2:]),
            "logp": buf_logp.reshape(-1),
            "adv": advantages.reshape(-1),
            "ret": returns.reshape(-1),
        }
        stats = []
        for _ in range(config.epochs):
            for index in torch.randperm(S * B, generator=generator).split(config.minibatch_size):
                dist = net.dist(flat["obs"][index])
                act = flat["act"][index]
                logp = net.log_prob(dist, act.long() if discrete else act)
                log_ratio = logp - flat["logp"][index]
                ratio = log_ratio.exp()
                adv = flat["adv"][index]
                if config.normalize_advantages and adv.numel() > 1:
                    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                # PPO eq. 7: the clipped surrogate, minus the entropy bonus, plus the value loss.
                surrogate = torch.min(ratio * adv, ratio.clamp(1 - config.clip_eps, 1 + config.clip_eps) * adv)
                entropy = net.entropy(dist).mean()
                value_loss = (net.value(flat["obs"][index]) - flat["ret"][index]).pow(2).mean()
                loss = -surrogate.mean() - config.entropy_coef * entropy + config.value_coef * value_loss
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                nn.utils.clip_grad_norm_(net.parameters(), config.max_grad_norm)
                optimizer.step()
                with torch.no_grad():
                    kl = ((ratio - 1.0) - log_ratio).mean()
                stats.append(torch.stack([loss.detach(), value_loss.detach(), entropy.detach(), kl]))
        record.advance(S * B)
        if iteration % config.log_every == 0 or iteration == config.iterations:
            done_returns = torch.cat(finished)
            row = {"episodes": done_returns.numel()}
            if done_returns.numel():
                row["episode_reward"] = done_returns.mean().item()
            loss, value_loss, entropy, kl = torch.stack(stats).mean(dim=0).tolist()
            row.update(loss=loss, value_loss=value_loss, entropy=entropy, approx_kl=kl)
            record.log(steps, **row)
            finished.clear()
    return PPOPolicy(obs_shape, env.action_kind, action_dim, n_actions, config, config.eval_action, net)


@register_policy("ppo")
class PPOPolicy(Policy):
    """The trained actor: the mean (continuous) or argmax (discrete), or a sample."""

    def __init__(
        self,
        obs_shape: tuple[int, ...],
        action_kind: str,
        action_dim: int,
        n_actions: int,
        config: Config | dict,
        action: str = "mean",
        net: ActorCritic | None = None,
    ) -> None:
        self.config = config if isinstance(config, Config) else _config_from_dict(config)
        self.obs_shape, self.action_dim, self.n_actions, self.action = tuple(obs_shape), action_dim, n_actions, action
        self.action_kind = action_kind
        self.net = (
            copy.deepcopy(net)
            if net is not None
            else ActorCritic(self.obs_shape, action_kind, action_dim, n_actions, self.config)
        )
        self.net.requires_grad_(False).eval()

    @torch.no_grad()
    def act(self, obs: torch.Tensor, env: Any, generator: torch.Generator) -> torch.Tensor:
        dist = self.net.dist(obs)
        if self.action == "sample":
            out = sample_action(dist, generator)
        else:
            out = dist.probs.argmax(-1) if self.net.discrete else dist.mean
        return out if self.net.discrete or self.action_dim > 1 else out.squeeze(-1)

    def config_dict(self) -> dict[str, Any]:
        fields = {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.config.__dict__.items()}
        return {
            "obs_shape": list(self.obs_shape),
            "action_kind": self.action_kind,
            "action_dim": self.action_dim,
            "n_actions": self.n_actions,
            "config": fields,
            "action": self.action,
        }

    def networks(self) -> dict[str, nn.Module]:
        return {"net": self.net}


def _config_from_dict(fields: dict[str, Any]) -> Config:
    return Config(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in fields.items()})
