"""DQL: deep Q-learning on the 10 discrete moves, the GERMS baseline of Malmir et al. (BMVC 2015).

The comparison of all three papers (E-TRPO sec. V-C item 3, TD3-VTM and PPO-DE): a Q network
136 -> 512 ReLU -> 512 ReLU -> 10 on the fused belief, one output per move +-{32 .. 512} joint units
(+-pi/64 .. +-pi/4). The original's settings (from the authors' DeepQL code):
reward +10 (top-1 minus top-2 belief) if the prediction after the move is right and -10 if wrong;
gamma 0.9; epsilon-greedy exploration annealed from 1 to 0.1 over 20,000 iterations, and 0.1 at
test time; 5 moves per episode; minibatches of 128; SGD with momentum 0.9 and weight decay 5e-4;
learning rate 0.01, x0.1 every 5,000 iterations, floored at 1e-4.

Where the original is silent this follows Mnih et al. (2015): a uniform experience replay
(:class:`aorbench.replay.UniformReplay`) and a target network copied every ``target_update_every``
iterations, with the TD target y = r + gamma max_a' Q(s', a'; theta^-) (Mnih et al. eq. 2-3).

One iteration (as in the original) moves ``num_envs`` = 128 parallel episodes once, stores their
transitions, and makes one SGD step on a minibatch of 128. A variant uses the reward of TD3-VTM
eq. 6 (-1 wrong, 0 right and entropy not lower, +1 right and lower) instead of the margin reward.
See :data:`INTERPRETATIONS` for every choice the sources leave open.

On an env that declares image observations (a 3-D ``observation_shape``, e.g. the thesis's
Reacher on pixels through :mod:`aorbench.gym_bridge`), ``trunk`` puts a CNN of
:mod:`aorbench.cnn` before the hidden layers, and the replay keeps the frames as uint8
(:class:`aorbench.replay.Frames`). The default, ``trunk="mlp"``, is the network above.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any, Literal

import torch
from torch import nn

from aorbench.cnn import check_trunk, image_encoder
from aorbench.env import EnvConfig
from aorbench.nn import mlp
from aorbench.policy import Policy, register_policy
from aorbench.record import TrainingRecord
from aorbench.replay import Frames, UniformReplay
from methods import TrainingEnv

PAPER = "Malmir et al. 2015, Deep Q-learning for Active Recognition of GERMS (BMVC), the baseline of all three papers"


@dataclass(frozen=True)
class Config:
    """DQL hyper-parameters; defaults are the original code's unless marked Mnih et al. or unstated."""

    # Network and reward (original) -------------------------------------------------------------------
    hidden_sizes: tuple[int, ...] = (512, 512)
    """Hidden ReLU layers of the Q network (136-512-512-10)."""
    trunk: Literal["mlp", "nature", "ddpg"] = "mlp"
    """Not the original's (its input is the belief vector): ``mlp`` feeds the observation to the
    hidden layers; ``nature`` (Mnih et al. 2015's CNN to FC 512) or ``ddpg`` (the thesis code's
    DDPG CNN) first encodes the (C, H, W) frames an image env declares (:mod:`aorbench.cnn`)."""
    reward: Literal["margin", "entropy"] = "margin"
    """``margin``: +10 (top1 - top2) if right, -10 if wrong (original); ``entropy``: TD3-VTM eq. 6."""
    gamma: float = 0.9
    """Discount factor (original)."""
    horizon: int = 5
    """Moves per training episode (original)."""
    boundary: Literal["clip", "wrap"] = "clip"
    """A target beyond the track: nearest pose (the common protocol) or wrapped (the original code)."""

    # Exploration and optimisation (original) ---------------------------------------------------------------
    iterations: int = 20_000
    """Iterations: one move of every parallel episode and one SGD step each. The original runs 25
    epochs but stops learning at 20,000 (its exploration and step-size schedules end there)."""
    num_envs: int = 128
    """Episodes moved together per iteration (the original's minibatch of 128 starting frames)."""
    batch_size: int = 128
    """Transitions per SGD step (original)."""
    epsilon_start: float = 1.0
    """Exploration at the first iteration (original)."""
    epsilon_end: float = 0.1
    """Exploration after the annealing, also the default at test time (original)."""
    epsilon_anneal_fraction: float = 1.0
    """epsilon falls linearly to ``epsilon_end`` over this fraction of ``iterations`` (original:
    20,000 of 20,000)."""
    test_epsilon: float = 0.1
    """Exploration of the trained policy at test time: 0.1 (original) or 0 (greedy)."""
    lr: float = 0.01
    """Initial learning rate (original)."""
    lr_decay: float = 0.1
    """Learning-rate factor at every step of the schedule (original)."""
    lr_step_fraction: float = 0.25
    """The learning rate is multiplied by ``lr_decay`` every this fraction of ``iterations``
    (original: every 5,000 of 20,000)."""
    lr_floor: float = 1e-4
    """Smallest learning rate (original)."""
    momentum: float = 0.9
    """SGD momentum (original)."""
    momentum_dampening: float = 0.9
    """The original's momentum buffer is m <- 0.9 m + 0.1 lr g: PyTorch's dampening 0.9."""
    weight_decay: float = 5e-4
    """L2 weight decay (original)."""
    optimizer_kind: Literal["sgd", "adam"] = "sgd"
    """The original's SGD with momentum (``momentum``, ``momentum_dampening``, ``weight_decay``), or
    Adam at ``lr`` (Mnih et al. use RMSProp; the thesis's Keras DQN trains with Adam)."""
    loss: Literal["rmse", "mse", "huber"] = "rmse"
    """The original minimises the root mean squared TD error; ``mse``, or ``huber`` (Mnih et al.'s
    clipped error)."""

    # Replay and target network (Mnih et al. 2015, where the original is silent) -------------------------------
    buffer_capacity: int = 100_000
    """Uniform replay capacity in transitions (Mnih et al.: 1e6; see INTERPRETATIONS)."""
    learning_starts: int = 1_280
    """Transitions stored before the first SGD step (10 iterations)."""
    target_update_every: int = 200
    """Iterations between hard copies of the Q network into the target network."""
    bootstrap_at_horizon: bool = True
    """The last move of an episode bootstraps from max_a Q(s_T, a) (the original always adds
    gamma max Q(s')); False ends the return there."""
    log_every: int = 500
    """Iterations between rows of the training record."""

    def __post_init__(self) -> None:
        if not self.hidden_sizes or min(self.hidden_sizes) < 1:
            raise ValueError(f"hidden_sizes must be positive, got {self.hidden_sizes}")
        if self.trunk not in ("mlp", "nature", "ddpg"):
            raise ValueError(f"trunk must be 'mlp', 'nature' or 'ddpg', got {self.trunk!r}")
        for name in ("horizon", "iterations", "num_envs", "batch_size", "target_update_every", "log_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not 0.0 <= self.gamma < 1.0:
            raise ValueError(f"gamma must lie in [0, 1), got {self.gamma}")
        for name in ("epsilon_start", "epsilon_end", "test_epsilon", "momentum", "momentum_dampening"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must lie in [0, 1], got {getattr(self, name)}")
        for name in ("epsilon_anneal_fraction", "lr_step_fraction"):
            if not 0.0 < getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must lie in (0, 1], got {getattr(self, name)}")
        if not 0.0 < self.lr_decay <= 1.0:
            raise ValueError(f"lr_decay must lie in (0, 1], got {self.lr_decay}")
        if not 0.0 < self.lr_floor <= self.lr:
            raise ValueError(f"need 0 < lr_floor <= lr, got {self.lr_floor} and {self.lr}")
        if self.weight_decay < 0:
            raise ValueError(f"weight_decay must be >= 0, got {self.weight_decay}")
        if self.buffer_capacity < max(self.batch_size, self.num_envs, self.learning_starts):
            raise ValueError("buffer_capacity must hold a batch, an iteration's transitions and learning_starts")

    @property
    def epsilon_anneal_iterations(self) -> int:
        return max(1, round(self.epsilon_anneal_fraction * self.iterations))

    @property
    def lr_step_iterations(self) -> int:
        return max(1, round(self.lr_step_fraction * self.iterations))

    def epsilon(self, iteration: int) -> float:
        """Linear from ``epsilon_start`` to ``epsilon_end`` over the annealing, then constant."""
        progress = min(1.0, iteration / self.epsilon_anneal_iterations)
        return self.epsilon_start + progress * (self.epsilon_end - self.epsilon_start)

    def learning_rate(self, iteration: int) -> float:
        """0.01 x 0.1^(steps of the schedule so far), floored at 1e-4."""
        return max(self.lr_floor, self.lr * self.lr_decay ** (iteration // self.lr_step_iterations))


VARIANTS: dict[str, dict[str, Any]] = {
    "original": {},
    "entropy-reward": {"reward": "entropy"},
    # The original's SGD moves by 0.1 lr g (dampening 0.9) on a normalised (RMSE) gradient: at the
    # paper's budget on synth its TD loss stays at its first value (9.6) and Q varies over states by
    # ~0.01 against ~0.6 across moves, so the greedy move is one constant. Adam at lr 1e-3 (same
    # schedule) learns a state-dependent Q (spread over states ~19): a diagnostic, not the paper's.
    "adam": {"optimizer_kind": "adam", "lr": 1e-3},
}
DEFAULT_VARIANT = "original"

PROFILE_BUDGETS: dict[str, dict[str, Any]] = {
    "smoke": {"iterations": 300, "log_every": 100},
    "quick": {"iterations": 1_500},
}

INTERPRETATIONS: dict[str, str] = {
    "iterations": (
        "An iteration is, as in the original code, one move of 128 parallel episodes and one SGD step. The "
        "original trains 25 epochs over the training frames, but its epsilon (to 0.1) and its stochastic-"
        "approximation factor (to 0) end at 20,000 iterations, where learning stops: 20,000 here. Shorter "
        "profiles keep the schedules' shapes (they are fractions of the iterations)."
    ),
    "replay_and_target": (
        "The original updates online on the 128 current transitions, without replay or target network, and "
        "blends its target as alpha (r + gamma max Q) + (1 - alpha) Q with alpha annealed from 1 to 0. As the "
        "brief asks, this follows Mnih et al. (2015) instead: uniform replay of capacity 1e5 transitions "
        "(1e6 would hold 1.1 GB of beliefs), learning from 1,280 stored transitions, and a target network "
        "copied every 200 iterations (Mnih et al.'s 10,000 of 50M frames would copy it twice in 20,000)."
    ),
    "loss": "The original minimises the RMSE of the TD error (not the MSE); kept. Mnih et al. clip it (huber).",
    "optimizer": (
        "The original's SGD: m <- 0.9 m + 0.1 lr g; theta <- theta - m - 5e-4 theta. Here PyTorch's SGD with "
        "momentum 0.9 and dampening 0.9 (the same momentum), and weight decay 5e-4 as a coupled L2 term: the "
        "original's decay of 5e-4 per step outside the learning rate would shrink the weights by e^-10 over "
        "20,000 steps unless the gradient held them. Measured at the paper's budget on synth: with this "
        "optimiser the TD loss stays at its first value (9.57) and Q varies over states by ~0.01 against ~0.6 "
        "between moves, so the policy is one constant move (+512; 0.529 at k = 12 on the validation split). "
        "Kept, as the original's; the variant 'adam' (Adam at lr 1e-3, the same schedule) learns a "
        "state-dependent Q (0.640 on the validation split) and shows what the literal reading costs."
    ),
    "epsilon": (
        "Annealed linearly from 1 to 0.1 over the 20,000 iterations, as the original's settings state: "
        "epsilon_i = 1 - 0.9 min(i / 20000, 1), so 0.55 at 10,000 and 0.1 from 20,000 on (the reading "
        "max(0.1, 1 - i / 20000), which this text used to quote, would reach 0.1 already at 18,000). Shorter "
        "profiles anneal over all their iterations (epsilon_anneal_fraction = 1). 0.1 at test time "
        "(test_epsilon; 0 acts greedily). The original's greedy part samples an action "
        "with probability proportional to Q - min Q ('soft' selection layer); here the argmax (Mnih et al.)."
    ),
    "bootstrap_at_horizon": (
        "The original bootstraps every move, including the fifth (gamma max Q(s')): the state has no clock "
        "and the value is that of an unending inspection. Kept; False ends the return at the horizon."
    ),
    "boundary": (
        "The original code wraps targets beyond a track around its range; the common protocol (and the "
        "evaluation) takes the nearest available pose, so training does too (boundary='wrap' for the original)."
    ),
    "trunk": (
        "The original's input is the belief vector: no CNN. For image observations (the thesis's Reacher on "
        "pixels) trunk='nature' puts Mnih et al. (2015)'s CNN (32 8x8/4, 64 4x4/2, 64 3x3/1, FC 512 ReLU) before "
        "the hidden layers, and the replay keeps the frames as uint8, converted to float when sampled. The "
        "default 'mlp' is the original network, unchanged."
    ),
}


def training_env(config: Config) -> TrainingEnv:
    """128 parallel episodes of 5 discrete moves with the original's margin reward (or eq. 6)."""
    return TrainingEnv(
        env=EnvConfig(
            horizon=config.horizon,
            threshold=None,
            actions="discrete",
            boundary=config.boundary,
            reward=config.reward,
            entropy_tie="zero",
        ),
        num_envs=config.num_envs,
    )


# Equations ---------------------------------------------------------------------------------------------------
def td_targets(reward: torch.Tensor, next_q: torch.Tensor, terminal: torch.Tensor, gamma: float) -> torch.Tensor:
    """y = r + gamma (1 - terminal) max_a' Q(s', a'; theta^-) (Mnih et al. 2015 eq. 3);
    ``next_q`` (N, A) are the target network's values of s', ``terminal`` (N,) 1 where s' ends the return."""
    return reward + gamma * (1.0 - terminal) * next_q.max(dim=1).values


def td_loss(q_taken: torch.Tensor, target: torch.Tensor, kind: str) -> torch.Tensor:
    """The original's RMSE sqrt(mean (Q - y)^2), or the MSE, or the Huber loss (Mnih et al.)."""
    if kind == "rmse":
        return (q_taken - target).square().mean().sqrt()
    if kind == "mse":
        return (q_taken - target).square().mean()
    return nn.functional.smooth_l1_loss(q_taken, target)


def epsilon_greedy(q: torch.Tensor, epsilon: float, generator: torch.Generator) -> torch.Tensor:
    """argmax_a Q(s, a), replaced by a uniform action with probability epsilon."""
    greedy = q.argmax(dim=1)
    if epsilon <= 0:
        return greedy
    explore = torch.rand(q.shape[0], generator=generator) < epsilon
    uniform = torch.randint(q.shape[1], (q.shape[0],), generator=generator)
    return torch.where(explore, uniform, greedy)


def make_q_network(
    obs_dim: int,
    hidden_sizes: tuple[int, ...],
    n_actions: int,
    trunk: str = "mlp",
    obs_shape: tuple[int, ...] | None = None,
) -> nn.Sequential:
    """Q(s, .; theta): 136-512-512-10 with ReLU (original); with a CNN ``trunk``, the flattened
    (C, H, W) frames of ``obs_shape`` -> CNN -> FC 512 ReLU -> the hidden layers -> n_actions."""
    if trunk == "mlp":
        return mlp([obs_dim, *hidden_sizes, n_actions])
    check_trunk(trunk, obs_shape or (obs_dim,))
    encoder, width = image_encoder(obs_shape, trunk)
    return nn.Sequential(*encoder, *mlp([width, *hidden_sizes, n_actions]))


def observation_field(env: Any) -> tuple[tuple[int, ...], torch.dtype] | Frames:
    """How the replay stores the env's observation rows: as uint8 :class:`~aorbench.replay.Frames`
    when the env declares (C, H, W) images (rendered frames, k/255), else as float32 vectors."""
    if len(getattr(env, "observation_shape", ())) == 3:
        return Frames((env.observation_dim,))
    return ((env.observation_dim,), torch.float32)


@register_policy("dql")
class EpsilonGreedyPolicy(Policy):
    """The trained Q network acting epsilon-greedily (epsilon 0.1 in the original's tests; 0: greedy)."""

    action_kind = "discrete"

    def __init__(
        self,
        obs_dim: int,
        hidden_sizes: tuple[int, ...],
        n_actions: int,
        epsilon: float,
        q: nn.Module | None = None,
        trunk: str = "mlp",
        obs_shape: tuple[int, ...] | None = None,
    ) -> None:
        self.obs_dim = obs_dim
        self.hidden_sizes = tuple(hidden_sizes)
        self.n_actions = n_actions
        self.epsilon = epsilon
        self.trunk = trunk
        self.obs_shape = tuple(obs_shape) if obs_shape is not None else None
        if q is not None:
            self.q = copy.deepcopy(q)
        else:
            self.q = make_q_network(obs_dim, self.hidden_sizes, n_actions, trunk, self.obs_shape)
        self.q.requires_grad_(False).eval()

    @torch.no_grad()
    def act(self, obs: torch.Tensor, env: Any, generator: torch.Generator) -> torch.Tensor:
        return epsilon_greedy(self.q(obs), self.epsilon, generator)

    def config_dict(self) -> dict[str, Any]:
        return {
            "obs_dim": self.obs_dim,
            "hidden_sizes": list(self.hidden_sizes),
            "n_actions": self.n_actions,
            "epsilon": self.epsilon,
            **({"trunk": self.trunk, "obs_shape": list(self.obs_shape)} if self.trunk != "mlp" else {}),
        }

    def networks(self) -> dict[str, nn.Module]:
        return {"q": self.q}


# Training ----------------------------------------------------------------------------------------------------
def train(env: Any, config: Config, seed: int, record: TrainingRecord) -> EpsilonGreedyPolicy:
    """Deep Q-learning: ``iterations`` x (one epsilon-greedy move of every episode, store, one SGD step)."""
    if env.action_kind != "discrete":
        raise ValueError("DQL needs a discrete action space")
    obs_shape = tuple(getattr(env, "observation_shape", (env.observation_dim,)))
    check_trunk(config.trunk, obs_shape)
    generator = torch.Generator().manual_seed(seed)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        q_net = make_q_network(env.observation_dim, config.hidden_sizes, env.n_actions, config.trunk, obs_shape)
    target_net = copy.deepcopy(q_net).requires_grad_(False)
    if config.optimizer_kind == "adam":
        optimizer: torch.optim.Optimizer = torch.optim.Adam(q_net.parameters(), lr=config.lr)
    else:
        optimizer = torch.optim.SGD(
            q_net.parameters(),
            lr=config.lr,
            momentum=config.momentum,
            dampening=config.momentum_dampening,
            weight_decay=config.weight_decay,
        )
    replay = UniformReplay(
        config.buffer_capacity,
        {
            "obs": observation_field(env),
            "action": ((), torch.int64),
            "reward": ((), torch.float32),
            "next_obs": observation_field(env),
            "terminal": ((), torch.float32),
        },
    )
    obs = env.reset()
    episode_return = torch.zeros(env.num_envs)
    finished: list[torch.Tensor] = []
    losses: list[torch.Tensor] = []
    for iteration in range(1, config.iterations + 1):
        # Act: epsilon-greedy on Q(s, .; theta), epsilon annealed (original).
        epsilon = config.epsilon(iteration)
        with torch.no_grad():
            actions = epsilon_greedy(q_net(obs), epsilon, generator)
        step = env.step(actions)
        terminal = step.terminated if config.bootstrap_at_horizon else step.done
        active = step.active
        replay.extend(
            {
                "obs": obs[active],
                "action": actions[active],
                "reward": step.reward[active],
                "next_obs": step.obs[active],
                "terminal": terminal[active].float(),
            }
        )
        episode_return += step.reward
        finished.append(episode_return[step.done])
        episode_return = torch.where(step.done, 0.0, episode_return)
        obs = env.reset(mask=step.done | ~active)

        # Learn: one SGD step on a uniform minibatch against the target network (Mnih et al.).
        if len(replay) >= config.learning_starts:
            batch = replay.sample(config.batch_size, generator).data
            with torch.no_grad():
                target = td_targets(batch["reward"], target_net(batch["next_obs"]), batch["terminal"], config.gamma)
            q_taken = q_net(batch["obs"]).gather(1, batch["action"][:, None]).squeeze(1)
            loss = td_loss(q_taken, target, config.loss)
            for group in optimizer.param_groups:
                group["lr"] = config.learning_rate(iteration)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            losses.append(loss.detach())
        if iteration % config.target_update_every == 0:
            target_net.load_state_dict(q_net.state_dict())
        record.advance()

        if iteration % config.log_every == 0 or iteration == config.iterations:
            returns = torch.cat(finished)
            row = {"epsilon": epsilon, "lr": config.learning_rate(iteration), "episodes": returns.numel()}
            if returns.numel():
                row["episode_return"] = returns.mean().item()
                row["average_reward"] = returns.mean().item() / config.horizon
            if losses:
                row["loss"] = torch.stack(losses).mean().item()
            record.log(iteration, **row)
            record.checkpoint(  # validation curve, if the harness asks
                iteration,
                lambda: _policy(env, config, q_net, obs_shape),
            )
            finished.clear()
            losses.clear()
    return _policy(env, config, q_net, obs_shape)


def _policy(env: Any, config: Config, q_net: nn.Module, obs_shape: tuple[int, ...]) -> EpsilonGreedyPolicy:
    image = config.trunk != "mlp"
    return EpsilonGreedyPolicy(
        env.observation_dim,
        config.hidden_sizes,
        env.n_actions,
        config.test_epsilon,
        q_net,
        trunk=config.trunk,
        obs_shape=obs_shape if image else None,
    )
