"""TD3-VTM: TD3 with viewpoint transition management (Sun et al. 2023, Front. Neurorobot. 17:1093132).

Six networks (sec. 3.5): a deterministic policy u(s; theta) (136-512-512-1, ReLU, tanh x 512), two
critics Q(s, a; omega_j) (137-512-512-1, ReLU) and their three target copies (sec. 4.2.1). The
viewpoint transition buffer of capacity K (sec. 3.4) stores every transition with the maximal
priority, samples by P(i) = p_i^lambda / sum_l p_l^lambda (eq. 7) from a sum-tree, and sets the
priorities of the sampled transitions to p_i = |delta_i| + eps (eq. 8), where delta is the
clipped-double-Q TD error (eq. 10) of the bias-corrected TD target (eq. 12). The importance-sampling
weight rho_i = 1 / (K P(i)) (eq. 11) multiplies the TD target (eq. 12) and the actor gradient
(eq. 13); the critics minimise eq. 14. :func:`train` runs Algorithm 1 top to bottom.

The same code, by configuration only, gives the paper's ablations (sec. 4.3.2-4.3.3) and DDPG:

- ``woVTM``: no reuse: a single-use buffer hands each transition to exactly one minibatch update
  (the N oldest unused, once N have arrived) and then discards it; no priorities, rho = 1;
- ``woBC``: prioritized replay without bias correction (rho = 1; eq. 12 becomes eq. 10);
- ``uniform``: uniform replay (Lin 1992), rho = 1;
- ``ours-K1e4`` ... ``woBC-K1e6``, ``maxnorm-K1e4`` ...: buffer capacity K in {1e4, 1e5, 1e6}
  (figure 8), collected 100 transitions per update by 100 parallel episodes so that K = 1e6 fills;
- ``ours-maxnorm``: eq. 11's rho divided by its minibatch maximum (prioritised replay's usual weights);
- ``ddpg`` (E-TRPO's comparison, Lillicrap et al. 2016): one critic, no target smoothing, no
  policy delay, uniform replay, otherwise the same hyper-parameters.

Where the paper is silent the choice is a ``Config`` field, explained in :data:`INTERPRETATIONS`
(the report's deviations section): total steps and warm-up, bootstrapping at T_max, the form of
rho before the buffer is full, the scale of the critic's action input, the maximal priority of new
transitions, parallel episodes and transitions per update.

On an env that declares image observations (a 3-D ``observation_shape``, e.g. the thesis's
Reacher on pixels through :mod:`aorbench.gymnasium.gym_bridge`), ``trunk`` gives the actor and each critic
its own CNN of :mod:`aorbench.cnn` before the hidden layers (the critic's action joins the CNN's
512 features), and the buffer keeps the frames as uint8 (:class:`aorbench.replay.Frames`). The
default, ``trunk="mlp"``, is the paper's networks above.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any, Literal

import torch
from torch import nn

from aorbench.cnn import check_trunk, image_encoder
from aorbench.env import EnvConfig
from aorbench.evaluate import BOUNDARY_INTERPRETATION
from aorbench.nn import adam, mixed_forward, mlp, soft_update
from aorbench.policy import Policy, register_policy
from aorbench.record import TrainingRecord
from aorbench.replay import Frames, PrioritizedReplay, ReplaySample, SingleUseReplay, UniformReplay
from methods import TrainingEnv

PAPER = (
    "Sun et al. 2023, Viewpoint planning with transition management for active object recognition "
    "(Front. Neurorobot. 17:1093132)"
)
REPORT_WORDS = {"hyperparameters": "TD3-VTM hyper-parameters (the values of TD3-VTM section 4.2)"}


@dataclass(frozen=True)
class Config:
    """TD3-VTM hyper-parameters; defaults are the paper's (sec. 4.2) unless marked unstated."""

    # Networks (sec. 4.2.1) ---------------------------------------------------------------------
    hidden_sizes: tuple[int, ...] = (512, 512)
    """Hidden layers of the policy and value networks (136-512-512-1 and 137-512-512-1, sec. 4.2.1)."""
    critic_action_input: Literal["normalized", "joint_units"] = "normalized"
    """Unstated: the critic's action input as move / 512 in [-1, 1], or in joint units (+-512)."""
    trunk: Literal["mlp", "nature", "ddpg"] = "mlp"
    """Not the paper's (its input is the belief vector): ``mlp`` feeds the observation to the hidden
    layers; ``ddpg`` (the thesis code's DDPG CNN: 32 7x7/3, 64 3x3/2, 64 3x3/1, FC 512) or
    ``nature`` (Mnih et al. 2015's) first encodes the (C, H, W) frames an image env declares."""

    # Viewpoint transition management (sec. 3.4, 4.2.2) -------------------------------------------
    replay: Literal["prioritized", "uniform", "single_use"] = "prioritized"
    """Which transitions are reused: prioritized (eq. 7-8, sec. 3.4.2), uniform (Lin 1992,
    sec. 4.3.3), or single_use (woVTM, sec. 4.3.2: each transition in one update, then dropped)."""
    buffer_capacity: int = 1_000_000
    """K, the capacity of the viewpoint transition buffer (sec. 4.2.2; 1e4-1e6 in sec. 3.4.1)."""
    priority_exponent: float = 0.6
    """lambda of eq. 7 (sec. 4.2.2, after Schaul et al. 2016)."""
    priority_eps: float = 0.01
    """epsilon of eq. 8 (sec. 4.2.2)."""
    bias_correction: Literal["capacity", "size", "per_beta", "none"] = "capacity"
    """rho: eq. 11 with the capacity K (paper), the current size, Schaul et al.'s
    (n P(i))^-beta / max w, or none (woBC, sec. 4.3.2: rho = 1)."""
    per_beta: float = 0.4
    """beta of ``bias_correction="per_beta"`` (Schaul et al. 2016's beta_0); unused otherwise."""

    # Training (sec. 4.2.3, Algorithm 1) --------------------------------------------------------
    gamma: float = 0.95
    """Reward discount factor (sec. 4.2.3)."""
    batch_size: int = 128
    """N, transitions per minibatch (sec. 4.2.3)."""
    horizon: int = 12
    """T_max, moves per episode (sec. 4.2.3)."""
    threshold: float | None = 0.99
    """Episodes stop once the top belief reaches this (sec. 2, 4.2.3)."""
    boundary: Literal["clip", "wrap"] = "clip"
    """Unstated: a target beyond the track's range takes the nearest available pose (the common
    protocol's rule, E-TRPO IV-D) or wraps around it (the original DQL code)."""
    actor_lr: float = 1e-4
    """Adam learning rate alpha of the policy network (sec. 4.2.3)."""
    critic_lr: float = 1e-3
    """Adam learning rate beta of both value networks (sec. 4.2.3)."""
    exploration_noise: float = 128.0
    """sigma_1, std of the Gaussian behaviour noise in joint units (Algorithm 1 line 5, sec. 4.2.3)."""
    policy_noise: float = 32.0
    """sigma_2, std of the target smoothing noise in joint units (Algorithm 1 line 11, sec. 4.2.3)."""
    noise_clip: float = 512.0
    """c, the smoothing noise is clipped to [-c, c] joint units (Algorithm 1 line 11, sec. 4.2.3)."""
    policy_delay: int = 2
    """d, one policy and target update per d critic updates (Algorithm 1 line 15, sec. 4.2.3)."""
    tau: float = 0.01
    """Soft target update rate (Algorithm 1 lines 18-19, sec. 4.2.3)."""
    twin_critics: bool = True
    """Clipped double Q with two critics (TD3, eq. 10); False: one critic (DDPG)."""
    target_smoothing: bool = True
    """Target policy smoothing (Algorithm 1 line 11); False for DDPG."""
    bootstrap_at_horizon: bool = False
    """Unstated: True treats the T_max-th move as a truncation and bootstraps from s_{t+1};
    False ends the return there (eq. 1 sums to T). Reaching the threshold never bootstraps."""
    total_steps: int = 20_000
    """Unstated: Algorithm 1's T, the steps of training, one update each (one transition each unless
    ``transitions_per_update`` says more). 20k: on the default synth data set (left arm, seed 0) the
    training episode reward (train split) has no trend after 5k transitions, and 20k is about three
    times that onset. Never chosen on the test split; see INTERPRETATIONS for the validation curve."""
    learning_starts: int = 1_000
    """Unstated: updates begin once this many transitions are stored (Algorithm 1 samples from
    the first transition on; a short warm-up avoids fitting the first few episodes over and over)."""
    num_envs: int = 1
    """Episodes advanced together; Algorithm 1 runs one (one update per ``transitions_per_update``
    stored transitions either way)."""
    transitions_per_update: int = 1
    """Not the paper's (Algorithm 1: 1): stored transitions per update. The run makes
    ``total_steps`` steps of ``transitions_per_update`` transitions each (collect them with as many
    parallel episodes, ``num_envs``), one update per step after the warm-up. The capacity study
    (figure 8) uses 100 so that the largest buffer (K = 1e6) fills: 2e6 transitions at the paper's
    budget, the buffer full from half-way on (see INTERPRETATIONS)."""
    precision: Literal["fp32", "bf16"] = "fp32"
    """Not the paper's (which states none; fp32 is PyTorch's default): "bf16" runs the updates'
    hidden layers in bf16 autocast, with fp32 weights, optimiser state, output layers, losses, TD
    errors and priorities (:func:`aorbench.nn.mixed_forward`). Pays only on CPUs with AMX."""
    log_every: int = 1_000
    """Transitions between rows of the training record."""

    def __post_init__(self) -> None:
        if not self.hidden_sizes or min(self.hidden_sizes) < 1:
            raise ValueError(f"hidden_sizes must be positive, got {self.hidden_sizes}")
        if self.trunk not in ("mlp", "nature", "ddpg"):
            raise ValueError(f"trunk must be 'mlp', 'nature' or 'ddpg', got {self.trunk!r}")
        if self.buffer_capacity < self.batch_size:
            raise ValueError(f"buffer_capacity ({self.buffer_capacity}) must hold a batch ({self.batch_size})")
        if self.replay == "single_use" and self.buffer_capacity < self.learning_starts + self.num_envs:
            raise ValueError("a single-use buffer must hold learning_starts + num_envs transitions")
        if self.replay != "prioritized" and self.bias_correction != "none":
            raise ValueError(f"bias_correction={self.bias_correction!r} needs replay='prioritized'")
        if self.priority_exponent < 0 or self.priority_eps <= 0:
            raise ValueError("priority_exponent must be >= 0 and priority_eps > 0")
        if not 0.0 <= self.gamma <= 1.0:
            raise ValueError(f"gamma must lie in [0, 1], got {self.gamma}")
        if not 0.0 < self.tau <= 1.0:
            raise ValueError(f"tau must lie in (0, 1], got {self.tau}")
        counts = ("batch_size", "horizon", "policy_delay", "total_steps", "num_envs", "log_every")
        for name in (*counts, "transitions_per_update"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.learning_starts < 0:
            raise ValueError(f"learning_starts must be >= 0, got {self.learning_starts}")
        for name in ("actor_lr", "critic_lr", "exploration_noise", "policy_noise", "noise_clip"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be non-negative, got {getattr(self, name)}")

    @property
    def n_critics(self) -> int:
        return 2 if self.twin_critics else 1

    @property
    def total_transitions(self) -> int:
        """Transitions the run collects: ``total_steps`` steps of ``transitions_per_update`` each."""
        return self.total_steps * self.transitions_per_update


_UNCORRECTED = {"bias_correction": "none"}
_CAPACITIES = {"K1e4": 10_000, "K1e5": 100_000, "K1e6": 1_000_000}
#: Figure 8's capacity sweep: 100 parallel episodes, 100 stored transitions per update, so that at
#: the paper's 20k updates the largest buffer (K = 1e6) holds 1e6 of the 2e6 transitions from
#: half-way on (the quick profile's 1,000 updates fill K = 1e4 and 1e5 only).
_FILL = {"num_envs": 100, "transitions_per_update": 100}
#: The standard reading of the importance weights (Schaul et al. 2016): eq. 11's rho divided by
#: the largest rho of the minibatch, (K P(i))^-1 / max_j (K P(j))^-1 (beta = 1, eq. 11's exponent).
_MAX_NORMALISED = {"bias_correction": "per_beta", "per_beta": 1.0}

VARIANTS: dict[str, dict[str, Any]] = {
    "ours": {},
    "woVTM": {"replay": "single_use", **_UNCORRECTED},
    "woBC": _UNCORRECTED,
    "uniform": {"replay": "uniform", **_UNCORRECTED},
    "ours-maxnorm": _MAX_NORMALISED,
    **{f"ours-{name}": {"buffer_capacity": k, **_FILL} for name, k in _CAPACITIES.items()},
    **{f"woBC-{name}": {"buffer_capacity": k, **_FILL, **_UNCORRECTED} for name, k in _CAPACITIES.items()},
    **{f"maxnorm-{name}": {"buffer_capacity": k, **_FILL, **_MAX_NORMALISED} for name, k in _CAPACITIES.items()},
    "ddpg": {
        "twin_critics": False,
        "target_smoothing": False,
        "policy_delay": 1,
        "replay": "uniform",
        **_UNCORRECTED,
    },
}
DEFAULT_VARIANT = "ours"

PROFILE_BUDGETS: dict[str, dict[str, Any]] = {
    "smoke": {"total_steps": 300, "learning_starts": 128, "log_every": 100},
    "quick": {"total_steps": 1_000, "learning_starts": 300},
}


INTERPRETATIONS: dict[str, str] = {
    "boundary": BOUNDARY_INTERPRETATION,
    "total_steps": (
        "The paper gives no number of training steps. Algorithm 1's T counts moves, one update each. An "
        "earlier version of this text read 20k off a TEST-split accuracy curve, which model selection must "
        "not see; that reading is withdrawn. 20k stands on the training split alone: on the default synth "
        "data set (left arm, seed 0, the paper's networks) the training episode reward had no trend after 5k "
        "transitions (-1.3 to -1.9), and 20k is about three times that onset. Checked on the VALIDATION split "
        "(--set eval.validate_every=2500; synth, left arm, seed 0, every validation frame): accuracy at k = 12 "
        "0.597 at 3k, 0.603 at 5k, 0.594-0.609 from 8k to 18k and 0.613 at 20k (mean over k = 1..12 0.567 "
        "rising to 0.598 at 20k): no decline, the best value at the last point, so 20k is kept. One seed, "
        "measured on a shared CPU."
    ),
    "learning_starts": (
        "Unstated. Algorithm 1 samples N transitions from the first move on; updates here begin once "
        "learning_starts transitions are stored, so the first minibatches are not a handful of "
        "transitions drawn over and over. The behaviour policy is u(s) + N(0, sigma_1) throughout "
        "(no uniform-random warm-up: Algorithm 1 has none)."
    ),
    "bootstrap_at_horizon": (
        "Unstated whether the T_max-th move ends the return (eq. 1 sums rewards up to T) or is a time-limit "
        "truncation that bootstraps from s_{t+1}. Default: it ends the return, as eq. 1 defines it. "
        "Reaching the 0.99 threshold ends the episode and never bootstraps."
    ),
    "bias_correction": (
        "Eq. 11 divides by the capacity K even while the buffer holds fewer transitions, so early in "
        "training rho (and with it the TD target of eq. 12) is about size / K, e.g. 1e-3 after 1e3 of "
        "K = 1e6 transitions. Kept as written by default ('capacity'); 'size' uses the current number "
        "of stored transitions (weights average 1 under P), 'per_beta' Schaul et al.'s (n P(i))^-beta "
        "normalised by the largest weight in the minibatch. The woBC, uniform and ddpg variants use "
        "'none' (rho = 1). As written, rho ~ n/K shrinks every TD target (measured rho ~3-5e-4 and critic "
        "loss ~1e-6 after a few hundred steps), so ours-vs-woBC largely measures that shrinkage; the "
        "standard reading, 'ours-maxnorm' and 'maxnorm-K*' (per_beta with beta = 1: eq. 11's rho divided by "
        "its minibatch maximum, where K cancels), sits beside the literal one in the bc, capacity and "
        "sampling studies."
    ),
    "critic_action_input": (
        "The critic's 137th input is the move; the paper does not say how it is scaled. Default: the "
        "move / 512, in [-1, 1] like the actor's tanh, so that it is on the scale of the belief inputs; "
        "'joint_units' feeds +-512 directly. The two differ only in the first layer's effective "
        "initialisation and learning rate."
    ),
    "replay": (
        "woVTM is read as 'no transition management': no buffer reuse, every transition is used in "
        "exactly one minibatch update (the N oldest unused, as soon as N have arrived) and then "
        "discarded, so woVTM makes 1/N as many updates as ours for the same transitions. New "
        "transitions of the prioritized buffer enter at the running maximum of all priorities so far "
        "(Schaul et al. 2016, Algorithm 1 line 6), p = 1 before any TD error; the exponent lambda is "
        "applied once."
    ),
    "precision": (
        "Unstated, so fp32 (PyTorch's default) by default. 'bf16' (--precision bf16) runs the hidden "
        "layers of the training arithmetic in bf16 autocast and keeps the weights, the optimiser, the "
        "1-wide output layers and every loss in fp32; it pays only on CPUs with AMX. The evaluation is "
        "fp32 either way."
    ),
    "num_envs": (
        "Algorithm 1 runs one episode at a time; num_envs episodes may advance together, with one "
        "update per stored transition still (default 1, as in the paper)."
    ),
    "transitions_per_update": (
        "The paper states K = 1e6 and compares K = 1e4, 1e5, 1e6 (fig. 8) but no training length. At the "
        "default 20k transitions (one update each) K = 1e5 and 1e6 never fill, so woBC-K1e5 and woBC-K1e6 "
        "trained bitwise-identical actors and the panels differed only by rho's 1/K. The capacity sweep's "
        "variants (ours-K*, woBC-K*, maxnorm-K*) therefore run 100 parallel episodes and make one update per "
        "100 stored transitions: the same 20k updates see 2e6 transitions, so K = 1e6 is full from update "
        "~10k on (K = 1e4 from update 100, 1e5 from 1k). Their updates still replay each transition ~1.3 "
        "times on average at K = 1e6, against ~120 times in Algorithm 1's one-per-transition stream, so the "
        "sweep is a different data regime from 'ours' in the other studies; its cost: +15-20% wall time "
        "(a move of 100 episodes costs about a fifth of an update) and 1.1 GB of buffer memory at K = 1e6. "
        "The quick profile's 1,000 updates (1e5 transitions) fill K = 1e4 and 1e5 but not 1e6; the "
        "report's fill table says so."
    ),
    "trunk": (
        "The paper's input is the belief vector: no CNN. For image observations (the thesis's Reacher on "
        "pixels) trunk='ddpg' gives the actor and each critic their own copy of the thesis code's DDPG CNN "
        "(32 7x7/3, 64 3x3/2, 64 3x3/1, FC 512 ReLU; not shared, as in that code), the critic's action joining "
        "the CNN's 512 features; the buffer keeps the frames as uint8, converted to float when sampled. The "
        "default 'mlp' is the paper's networks, unchanged."
    ),
}


def training_budget(config: Config) -> float:
    """Training work in update-equivalents (the harness sizes runs by it): one update per
    ``transitions_per_update`` stored transitions after the warm-up, woVTM one per N transitions;
    a move of the parallel episodes costs about 1/30 update, plus 1/600 per transition it stores."""
    transitions = config.total_transitions
    if config.replay == "single_use":
        updates = transitions / config.batch_size
    else:
        updates = max(transitions - config.learning_starts, 0) / config.transitions_per_update + 1
    moves = transitions / config.num_envs
    return updates + moves / 30 + transitions / 600


def training_env(config: Config) -> TrainingEnv:
    """Continuous moves, T_max = 12 and the 0.99 threshold (sec. 4.2.3); eq. 6's strict decrease."""
    return TrainingEnv(
        env=EnvConfig(
            horizon=config.horizon,
            threshold=config.threshold,
            actions="continuous",
            entropy_tie="zero",
            boundary=config.boundary,
        ),
        num_envs=config.num_envs,
    )


# Equations -----------------------------------------------------------------------------------------
def corrected_td_target(
    reward: torch.Tensor, next_qs: torch.Tensor, terminal: torch.Tensor, gamma: float, rho: torch.Tensor
) -> torch.Tensor:
    """y^corr = rho (r + gamma min_j Q(s', u(s'; theta^-); omega_j^-)) (eq. 12; eq. 10's y when rho = 1).

    ``next_qs`` is (n_critics, N): the min runs over the target critics (one for DDPG);
    ``terminal`` (N,) is 1 where s' ends the return (no bootstrap).
    """
    return rho * (reward + gamma * (1.0 - terminal) * next_qs.min(dim=0).values)


def td_error(target: torch.Tensor, qs: torch.Tensor) -> torch.Tensor:
    """delta = sum_j |y - Q(s, a; omega_j)| over the critics (eq. 10; eq. 12 with y^corr)."""
    return (target - qs).abs().sum(dim=0)


# The learner ---------------------------------------------------------------------------------------
class Critic(nn.Module):
    """Q(s, a; omega): 137-512-512-1 with ReLU (sec. 4.2.1); with a CNN ``trunk``, the frames of
    ``obs_shape`` -> CNN -> FC 512 ReLU, the action joined to those features, then the hidden layers."""

    def __init__(
        self,
        obs_dim: int,
        hidden_sizes: tuple[int, ...],
        action_input_scale: float,
        precision: str = "fp32",
        action_dim: int = 1,
        trunk: str = "mlp",
        obs_shape: tuple[int, ...] | None = None,
    ) -> None:
        super().__init__()
        self.encoder: nn.Sequential | None = None
        if trunk != "mlp":
            check_trunk(trunk, obs_shape or (obs_dim,))
            layers, obs_dim = image_encoder(obs_shape, trunk)
            self.encoder = nn.Sequential(*layers)
        self.net = mlp([obs_dim + action_dim, *hidden_sizes, 1])
        self.action_input_scale = action_input_scale
        self.precision = precision

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Q values (N,) of normalised actions (N, A) in [-1, 1], fp32 whatever the precision."""
        features = obs if self.encoder is None else mixed_forward(self.encoder, obs, self.precision)
        state_action = torch.cat([features, action * self.action_input_scale], dim=-1)
        return mixed_forward(self.net, state_action, self.precision).squeeze(-1)


def make_actor(
    obs_dim: int,
    hidden_sizes: tuple[int, ...],
    action_dim: int = 1,
    trunk: str = "mlp",
    obs_shape: tuple[int, ...] | None = None,
) -> nn.Sequential:
    """u(s; theta): 136-512-512-1, ReLU, tanh (sec. 4.2.1); times 512 in :class:`DeterministicPolicy`.
    With a CNN ``trunk``: the frames of ``obs_shape`` -> CNN -> FC 512 ReLU -> the hidden layers -> tanh."""
    if trunk == "mlp":
        return mlp([obs_dim, *hidden_sizes, action_dim], output=nn.Tanh())
    check_trunk(trunk, obs_shape or (obs_dim,))
    encoder, width = image_encoder(obs_shape, trunk)
    return nn.Sequential(*encoder, *mlp([width, *hidden_sizes, action_dim], output=nn.Tanh()))


class TD3VTM:
    """One training run of Algorithm 1: the six networks, optimisers, buffer and episode state.

    Actions are kept normalised to [-1, 1] inside (the actor's tanh); the environment sees them
    times ``action_scale``, the env's declared ``action_high`` (512 joint units, sec. 4.2.1). An
    env may declare ``action_dim`` > 1 (e.g. a Gymnasium task through :mod:`aorbench.gymnasium.gym_bridge`);
    the viewpoint-planning env has one joint and declares none.
    """

    def __init__(self, env: Any, config: Config, seed: int) -> None:
        if env.action_kind != "continuous":
            raise ValueError("TD3-VTM needs a continuous action space")
        self.env = env
        self.config = config
        self.action_scale = float(env.action_high)
        self.action_dim = int(getattr(env, "action_dim", 1))
        self.generator = torch.Generator().manual_seed(seed)
        obs_dim = env.observation_dim
        self.obs_shape = tuple(getattr(env, "observation_shape", (obs_dim,)))
        check_trunk(config.trunk, self.obs_shape)
        image = {"trunk": config.trunk, "obs_shape": self.obs_shape} if config.trunk != "mlp" else {}
        action_input_scale = self.action_scale if config.critic_action_input == "joint_units" else 1.0

        # Algorithm 1 lines 1-2: networks with random parameters (seeded), targets as copies.
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            self.actor = make_actor(obs_dim, config.hidden_sizes, self.action_dim, **image)
            self.critics = nn.ModuleList(
                Critic(obs_dim, config.hidden_sizes, action_input_scale, config.precision, self.action_dim, **image)
                for _ in range(config.n_critics)
            )
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_targets = copy.deepcopy(self.critics).requires_grad_(False)
        self.actor_optimizer = adam(self.actor.parameters(), config.actor_lr)
        self.critic_optimizer = adam(self.critics.parameters(), config.critic_lr)

        # Algorithm 1 line 3: the viewpoint transition buffer of capacity K (images as uint8 frames).
        observation = Frames((obs_dim,)) if len(self.obs_shape) == 3 else ((obs_dim,), torch.float32)
        spec = {
            "obs": observation,
            "action": ((self.action_dim,), torch.float32),
            "reward": ((), torch.float32),
            "next_obs": observation,
            "terminal": ((), torch.float32),
        }
        if config.replay == "prioritized":
            self.replay = PrioritizedReplay(
                config.buffer_capacity,
                spec,
                exponent=config.priority_exponent,
                eps=config.priority_eps,
                weighting=config.bias_correction,
                beta=config.per_beta,
            )
        elif config.replay == "uniform":
            self.replay = UniformReplay(config.buffer_capacity, spec)
        else:
            self.replay = SingleUseReplay(config.buffer_capacity, spec)

        self.obs = env.reset()
        self.transitions = 0
        self.pending = 0  # stored transitions not yet paid for by an update (transitions_per_update)
        self.updates = 0
        self.episode_return = torch.zeros(env.num_envs)
        self.finished_returns: list[torch.Tensor] = []
        self.update_stats: list[torch.Tensor] = []  # (critic loss, mean delta, mean rho) per update

    # Algorithm 1, one move of every episode and its updates ------------------------------------------
    def iteration(self) -> None:
        """Lines 5-6 for every running episode, then lines 7-19 once per stored transition."""
        config, env = self.config, self.env
        # Line 5: behaviour policy with exploration noise, a ~ u(s; theta) + N(0, sigma_1).
        with torch.no_grad():
            action = self.actor(self.obs)
        noise = torch.randn(action.shape, generator=self.generator) * (config.exploration_noise / self.action_scale)
        action = (action + noise).clamp(-1.0, 1.0)
        move = action * self.action_scale
        step = env.step(move.squeeze(-1) if self.action_dim == 1 else move)

        # Line 6: store the real transitions (episodes running when the move began) at p_max.
        active = step.active
        terminal = step.terminated if config.bootstrap_at_horizon else step.done
        self.replay.extend(
            {
                "obs": self.obs[active],
                "action": action[active],
                "reward": step.reward[active],
                "next_obs": step.obs[active],
                "terminal": terminal[active].float(),
            }
        )
        new = int(active.sum())
        self.transitions += new
        self.episode_return += step.reward
        done = step.done
        self.finished_returns.append(self.episode_return[done])
        self.episode_return = torch.where(done, 0.0, self.episode_return)
        self.obs = env.reset(mask=done | ~active)

        # Lines 7-19: one update per new transition (woVTM: one per N unused transitions), or per
        # transitions_per_update of them (Config.transitions_per_update; the remainder carries over).
        if self.transitions < config.learning_starts:
            return
        if config.replay == "single_use":
            while self.replay.ready(config.batch_size):
                self.update(self.replay.sample(config.batch_size, self.generator))
        else:
            self.pending += new
            due, self.pending = divmod(self.pending, config.transitions_per_update)
            for _ in range(due):
                sample = self.replay.sample(config.batch_size, self.generator)  # line 8: eq. 7
                delta = self.update(sample)
                if config.replay == "prioritized":
                    self.replay.update_priorities(sample.indices, delta)  # line 13: eq. 8

    def critic_loss(self, batch: dict[str, torch.Tensor], rho: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Eq. 14 summed over the critics, and the corrected TD error delta^corr (eq. 12)."""
        config = self.config
        with torch.no_grad():
            # Line 11: target action with smoothing, u(s'; theta^-) + clip(N(0, sigma_2), -c, c).
            next_action = mixed_forward(self.actor_target, batch["next_obs"], config.precision)
            if config.target_smoothing:
                noise = torch.randn(next_action.shape, generator=self.generator) * config.policy_noise
                noise = noise.clamp(-config.noise_clip, config.noise_clip) / self.action_scale
                next_action = (next_action + noise).clamp(-1.0, 1.0)
            next_qs = torch.stack([critic(batch["next_obs"], next_action) for critic in self.critic_targets])
            target = corrected_td_target(batch["reward"], next_qs, batch["terminal"], config.gamma, rho)  # eq. 12
        qs = torch.stack([critic(batch["obs"], batch["action"]) for critic in self.critics])
        loss = 0.5 * (target - qs).pow(2).mean(dim=1).sum()  # eq. 14: (1 / 2N) sum_i (y^corr - Q_j)^2, j = 1, 2
        return loss, td_error(target, qs.detach())  # eq. 12

    def actor_loss(self, obs: torch.Tensor, rho: torch.Tensor) -> torch.Tensor:
        """Minus the objective whose gradient is eq. 13: (1/N) sum_i rho_i Q(s_i, u(s_i; theta); omega_1)."""
        return -(rho * self.critics[0](obs, mixed_forward(self.actor, obs, self.config.precision))).mean()

    def update(self, sample: ReplaySample) -> torch.Tensor:
        """Lines 9-19 on one minibatch; returns delta^corr for the priorities (eq. 12)."""
        batch, rho = sample.data, sample.weights  # line 9: rho (eq. 11), 1 without correction
        loss, delta = self.critic_loss(batch, rho)  # lines 10-12
        self.critic_optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.critic_optimizer.step()  # line 14
        self.updates += 1
        if self.updates % self.config.policy_delay == 0:  # line 15
            actor_loss = self.actor_loss(batch["obs"], rho)  # line 16: eq. 13
            actor_params = list(self.actor.parameters())
            for param, grad in zip(actor_params, torch.autograd.grad(actor_loss, actor_params), strict=True):
                param.grad = grad  # gradients for theta only, none accumulate in the critics
            self.actor_optimizer.step()
            soft_update(self.critic_targets, self.critics, self.config.tau)  # line 18
            soft_update(self.actor_target, self.actor, self.config.tau)  # line 19
        self.update_stats.append(torch.stack([loss.detach(), delta.mean(), rho.mean()]))
        return delta

    # Training record -------------------------------------------------------------------------------
    def log(self, record: TrainingRecord) -> None:
        """One row: episode reward, critic loss, mean |TD error|, rho and priority statistics."""
        returns = torch.cat(self.finished_returns)
        row: dict[str, float] = {"episodes": returns.numel(), "updates": self.updates}
        if not isinstance(self.replay, SingleUseReplay):  # woVTM's buffer drops what it used: never fills
            row["buffer_fill"] = self.fill()
        if returns.numel():
            row["episode_reward"] = returns.mean().item()
        if self.update_stats:
            loss, delta, rho = torch.stack(self.update_stats).mean(dim=0).tolist()
            row.update(critic_loss=loss, td_error=delta, rho=rho)
        if isinstance(self.replay, PrioritizedReplay) and len(self.replay):
            leaves = torch.from_numpy(self.replay.tree.leaves()[: len(self.replay)])
            row.update(
                priority_max=self.replay.max_priority,
                priority_leaf_mean=leaves.mean().item(),
                priority_leaf_max=leaves.max().item(),
                priority_leaf_min=leaves.min().item(),
            )
        record.log(self.transitions, **row)
        self.finished_returns.clear()
        self.update_stats.clear()

    def fill(self) -> float:
        """Fraction of the buffer's capacity K holding transitions (1: full, the oldest being replaced);
        logged as ``buffer_fill`` (not for woVTM's single-use buffer)."""
        return len(self.replay) / self.replay.capacity

    def policy(self) -> DeterministicPolicy:
        image = {"trunk": self.config.trunk, "obs_shape": self.obs_shape} if self.config.trunk != "mlp" else {}
        return DeterministicPolicy(
            self.env.observation_dim, self.config.hidden_sizes, self.action_scale, self.actor, self.action_dim, **image
        )


@register_policy("td3_vtm")
class DeterministicPolicy(Policy):
    """a = u(s; theta) x 512 (sec. 3.5: the planned move of the trained policy network)."""

    action_kind = "continuous"

    def __init__(
        self,
        obs_dim: int,
        hidden_sizes: tuple[int, ...],
        action_scale: float,
        actor: nn.Module | None = None,
        action_dim: int = 1,
        trunk: str = "mlp",
        obs_shape: tuple[int, ...] | None = None,
    ) -> None:
        self.obs_dim = obs_dim
        self.hidden_sizes = tuple(hidden_sizes)
        self.action_scale = action_scale
        self.action_dim = action_dim
        self.trunk = trunk
        self.obs_shape = tuple(obs_shape) if obs_shape is not None else None
        if actor is not None:
            self.actor = copy.deepcopy(actor)
        else:
            self.actor = make_actor(obs_dim, self.hidden_sizes, action_dim, trunk, self.obs_shape)
        self.actor.requires_grad_(False).eval()

    @torch.no_grad()
    def act(self, obs: torch.Tensor, env: Any, generator: torch.Generator) -> torch.Tensor:
        move = self.actor(obs) * self.action_scale
        return move.squeeze(-1) if self.action_dim == 1 else move

    def config_dict(self) -> dict[str, Any]:
        config = {"obs_dim": self.obs_dim, "hidden_sizes": list(self.hidden_sizes), "action_scale": self.action_scale}
        if self.action_dim != 1:
            config["action_dim"] = self.action_dim
        if self.trunk != "mlp":
            config.update(trunk=self.trunk, obs_shape=list(self.obs_shape))
        return config

    def networks(self) -> dict[str, nn.Module]:
        return {"actor": self.actor}


def train(env: Any, config: Config, seed: int, record: TrainingRecord) -> DeterministicPolicy:
    """Algorithm 1: returns the policy network u(s; theta) after ``config.total_steps`` transitions."""
    run = TD3VTM(env, config, seed)
    log_every = config.log_every * config.transitions_per_update
    next_log = log_every
    while run.transitions < config.total_transitions:  # line 4
        before = run.transitions
        run.iteration()  # lines 5-19
        record.advance(run.transitions - before)
        if run.transitions >= next_log:
            run.log(record)
            record.checkpoint(run.transitions, run.policy)  # validation curve, if the harness asks
            next_log += log_every
    return run.policy()  # line 20
