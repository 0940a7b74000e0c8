"""DQL: deep Q-learning on the 10 discrete moves, the GERMS baseline of Malmir et al. (BMVC 2015).

The comparison of all three papers (E-TRPO sec. V-C item 3, TD3-VTM and PPO-DE): a Q network
136 -> 512 ReLU -> 512 ReLU -> 10 on the fused belief, one output per move +-{32 .. 512} joint units
(+-pi/64 .. +-pi/4). The papers say no more than that. The authors' public code is the
specification of the default variant ``original``: GitHub ``mohsenmalmir/DeepLearningStack``,
``Tutorials/DeepQL/DQL.py`` at commit 97ee9a7 (2016-11-15, the newest; it only passes the input's
size to the network, lines 129-130; the algorithm is that of b78c2ed, 2016-06-21, line for line).
Cited below as ``DQL.py:LINE``, with ``DQLArch.xml``, ``LU.py`` (``DeepLearningStack/Core``) and
``ActionSelection.py`` (``DeepLearningStack/RL``) of the same commit.

``original``, one iteration (``DQL.py:249-301``): 128 episodes of 5 moves each move once; the
action is drawn with probability proportional to Q(s, a) - min Q over the minibatch (the 'soft'
selection layer, ``DQLArch.xml:58``, ``ActionSelection.py:36-42``), replaced by a uniform move with
probability epsilon = max(0.1, 1 - c / 20000) (line 251, c the code's counter); the reward is
+10 (top-1 minus top-2 belief) if the prediction after the move is right, -10 if wrong (285-288);
the target blends the TD target with the current value,
y = alpha (r + 0.9 max_a' Q(s', a')) + (1 - alpha) Q(s, a), alpha = max(0, 1 - c / 20000) fixed
per episode (244, 283-289), Q(s', .) from the same network before the update (no target network,
no replay: the step learns from the 128 transitions just made); one step on the root mean squared
error (142) with the code's SGD, m <- 0.9 m + 0.1 lr g, theta <- theta - m_old - 5e-4 theta
(148-152; Theano applies both updates from the old values), the learning rate 0.01 x 0.1 when
c % 5000 = 4999, floored at 1e-4 (252-253); weights N(0, 0.01^2), every bias 1 (``LU.py:45-49``,
``DQLArch.xml:12,33,54``).

Two more readings are named variants: ``hybrid`` (the original's optimiser, loss and schedules
grafted onto Mnih et al. (2015)'s uniform replay and target network, this module's default until
the original code was read) and ``dqn`` (Mnih et al. 2015: replay, target network, Huber loss, and
Adam as the thesis's DQN and SB3 use it). :class:`Config`'s field defaults are the hybrid's (so
that a config built field by field, as the thesis's DQN is, keeps its meaning); the variants set
the rest. See :data:`INTERPRETATIONS` for every choice the sources leave open, and
:func:`q_diagnostics` for whether a trained Q depends on the state.

On an env that declares image observations (a 3-D ``observation_shape``, e.g. the thesis's
Reacher on pixels through :mod:`aorbench.gymnasium.gym_bridge`), ``trunk`` puts a CNN of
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
from aorbench.config import added_field
from aorbench.env import EnvConfig
from aorbench.nn import mlp
from aorbench.policy import Policy, register_policy
from aorbench.record import TrainingRecord
from aorbench.replay import Frames, UniformReplay
from methods import TrainingEnv

PAPER = "Malmir et al. 2015, Deep Q-learning for Active Recognition of GERMS (BMVC), the baseline of all three papers"


@dataclass(frozen=True)
class Config:
    """DQL hyper-parameters. The defaults are the ``hybrid`` variant's: the original code's values
    (``DQL.py``) where they are marked so, Mnih et al. (2015)'s replay and target network where the
    hybrid departs from the code. The variant ``original`` (:data:`VARIANTS`) sets ``update``,
    ``td_blend``, ``optimizer_kind``, ``init``, ``selection`` and ``schedules`` to the code's."""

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

    # How the original learns (DQL.py; the defaults are the hybrid's) ---------------------------------------------
    update: Literal["replay", "online"] = added_field("replay")
    """``online`` (DQL.py:249-301): each iteration's SGD step learns from the ``num_envs``
    transitions it just made, with Q(s', .) from the same network before the step (no replay, no
    target network). ``replay``: a minibatch from a uniform replay against a target network
    (Mnih et al. 2015; ``buffer_capacity``, ``learning_starts``, ``target_update_every``)."""
    td_blend: Literal["none", "annealed"] = added_field("none")
    """``annealed`` (DQL.py:244, 289): the target is alpha (r + gamma max Q(s')) + (1 - alpha) Q(s, a),
    alpha = max(0, 1 - c / N) with c the iteration the episode started at, N = ``blend_anneal_fraction``
    x ``iterations`` (the code: 20,000). Under the RMSE loss a blend uniform over the minibatch does
    not change the step (the RMSE's gradient does not depend on the error's scale; see
    INTERPRETATIONS). ``none``: alpha = 1 (Mnih et al.'s target)."""
    blend_anneal_fraction: float = added_field(1.0)
    """alpha reaches 0 after this fraction of ``iterations`` (original: 20,000 of 20,000)."""
    init: Literal["torch", "original"] = added_field("torch")
    """``original``: every weight N(0, 0.01^2), every bias 1.0 (LU.py:45-49, DQLArch.xml:12,33,54);
    ``torch``: PyTorch's default for ``nn.Linear`` (uniform, +-1/sqrt(fan_in))."""
    selection: Literal["argmax", "soft"] = added_field("argmax")
    """The greedy part of the epsilon-greedy choice, in training and at test time. ``soft``
    (DQLArch.xml:58, ActionSelection.py:36-42): move a with probability proportional to
    Q(s, a) - min Q, the minimum over every move and row of the minibatch of 128; ``argmax``
    (Mnih et al.)."""
    schedules: Literal["aligned", "original"] = added_field("aligned")
    """``original`` (DQL.py:118, 250-253): the code's counter c = iteration + 1;
    epsilon = max(epsilon_end, epsilon_start - c / N_eps) (1 - c / 20000: 0.1 from c = 18,000); the
    learning rate x ``lr_decay`` whenever c % S = S - 1 (S = 5,000), floored. ``aligned``: epsilon
    falls linearly from ``epsilon_start`` to ``epsilon_end`` over N_eps, and the learning rate x
    ``lr_decay`` at every multiple of S (the hybrid's reading)."""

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
    optimizer_kind: Literal["sgd", "adam", "original"] = "sgd"
    """``original`` (DQL.py:148-152): m <- momentum m + (1 - dampening) lr g and
    theta <- theta - m_old - weight_decay theta, both from the old values (Theano's simultaneous
    updates), so the step uses the previous momentum and the decay does not scale with the learning
    rate; ``sgd``: PyTorch's SGD with the same momentum and the decay as a coupled L2 term (the
    hybrid); ``adam``: Adam at ``lr``, no weight decay (Mnih et al. use RMSProp; the thesis's Keras
    DQN and SB3's DQN train with Adam)."""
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
        if not 0.0 < self.blend_anneal_fraction <= 1.0:
            raise ValueError(f"blend_anneal_fraction must lie in (0, 1], got {self.blend_anneal_fraction}")
        if self.update == "replay" and self.buffer_capacity < max(self.batch_size, self.num_envs, self.learning_starts):
            raise ValueError("buffer_capacity must hold a batch, an iteration's transitions and learning_starts")

    @property
    def epsilon_anneal_iterations(self) -> int:
        return max(1, round(self.epsilon_anneal_fraction * self.iterations))

    @property
    def lr_step_iterations(self) -> int:
        return max(1, round(self.lr_step_fraction * self.iterations))

    @property
    def blend_anneal_iterations(self) -> int:
        return max(1, round(self.blend_anneal_fraction * self.iterations))

    def epsilon(self, iteration: int) -> float:
        """Exploration at ``iteration`` (1, 2, ...): see ``schedules``."""
        if self.schedules == "original":  # DQL.py:251, the counter c = iteration + 1 (250)
            return max(self.epsilon_end, self.epsilon_start - (iteration + 1) / self.epsilon_anneal_iterations)
        progress = min(1.0, iteration / self.epsilon_anneal_iterations)
        return self.epsilon_start + progress * (self.epsilon_end - self.epsilon_start)

    def learning_rate(self, iteration: int) -> float:
        """0.01 x 0.1^(steps of the schedule so far), floored at 1e-4; see ``schedules``."""
        if self.schedules == "original":  # DQL.py:252-253: x0.1 at c = 4999, 9999, ... (c = iteration + 1)
            steps = (iteration + 2) // self.lr_step_iterations
        else:
            steps = iteration // self.lr_step_iterations
        return max(self.lr_floor, self.lr * self.lr_decay**steps)

    def blend(self, started_at: torch.Tensor) -> torch.Tensor:
        """alpha of the episodes that began at iteration ``started_at`` (DQL.py:244): max(0, 1 - c / N),
        c = ``started_at`` (the code's counter before the episode's first move); 1 without the blend."""
        if self.td_blend == "none":
            return torch.ones(started_at.shape)
        return (1.0 - started_at.to(torch.float32) / self.blend_anneal_iterations).clamp_min(0.0)


ORIGINAL: dict[str, Any] = {
    "update": "online",  # DQL.py:249-301: no replay, no target network
    "td_blend": "annealed",  # DQL.py:244, 289
    "optimizer_kind": "original",  # DQL.py:148-152
    "init": "original",  # LU.py:45-49, DQLArch.xml:12,33,54
    "selection": "soft",  # DQLArch.xml:58, ActionSelection.py:36-42
    "schedules": "original",  # DQL.py:250-253
}
"""The authors' code where it differs from :class:`Config`'s defaults (the hybrid)."""

DQN: dict[str, Any] = {
    "optimizer_kind": "adam",  # the thesis's Keras DQN, SB3's DQN (Mnih et al.: RMSProp)
    "lr": 1e-4,  # SB3's DQN default; constant (Mnih et al. keep theirs constant)
    "lr_decay": 1.0,
    "weight_decay": 0.0,
    "loss": "huber",  # Mnih et al.: the TD error clipped to [-1, 1]
    "epsilon_anneal_fraction": 0.02,  # Mnih et al.: 1 to 0.1 over the first 1M of 50M frames
}
"""Mnih et al. (2015)'s DQN on the original's problem (network, reward, gamma, 5 moves, 128
episodes per iteration and per minibatch); replay and target network as in the hybrid."""

VARIANTS: dict[str, dict[str, Any]] = {
    "original": ORIGINAL,
    "hybrid": {},
    "dqn": DQN,
    # The hybrid with TD3-VTM's reward (eq. 6) instead of the margin reward.
    "entropy-reward": {"reward": "entropy"},
    # The hybrid with Adam at lr 1e-3 (the same step-size schedule): a diagnostic of the hybrid's
    # SGD, which learns no state-dependent Q at the paper's budget (see INTERPRETATIONS).
    "adam": {"optimizer_kind": "adam", "lr": 1e-3},
}
DEFAULT_VARIANT = "original"

PROFILE_BUDGETS: dict[str, dict[str, Any]] = {
    "smoke": {"iterations": 300, "log_every": 100},
    "quick": {"iterations": 1_500},
}

INTERPRETATIONS: dict[str, str] = {
    "source": (
        "The papers name DQL (Malmir et al. 2015) and its 10 moves +-{pi/64 .. pi/4} and nothing else. The "
        "default variant 'original' follows the authors' public code, mohsenmalmir/DeepLearningStack, "
        "Tutorials/DeepQL/DQL.py at 97ee9a7 (2016-11-15, the newest version; it changes only lines 129-130, "
        "the network's input size, since b78c2ed of 2016-06-21). Its earlier versions differ: plain SGD "
        "without momentum or decay before ac5ded7, the learning-rate floor 1e-10 before d831ee0, 50 epochs "
        "before d237b83, epsilon annealed over 800 iterations before 647400e. Line numbers below are DQL.py's "
        "at 97ee9a7."
    ),
    "which_the_papers_ran": (
        "Most likely 'original'. None of the three papers describes a DQL of its own (no replay, no target "
        "network, no hyper-parameters); E-TRPO (V-C item 3) and TD3-VTM cite Malmir et al. for it and quote "
        "exactly the code's 10 moves (DQL.py:273, +-2^5 .. 2^9 joint units), and the authors' code is the one "
        "public implementation. 'hybrid' (the original's SGD, loss and schedules on Mnih et al.'s replay and "
        "target network) was this suite's earlier reading and matches no source; 'dqn' is what a reader who "
        "re-implemented 'deep Q-learning' from Mnih et al. (2015) would run. Whether each learns a Q that "
        "depends on the state is measured, not assumed: q_diagnostics gives the spread over test beliefs of "
        "max_a Q(s, a) and the number of distinct greedy moves of a stored policy. Under the code's optimiser "
        "(see optimizer) a Q that ignores the state is what the arithmetic predicts; with the soft choice the "
        "policy is then a fixed random mixture of moves, a blind policy, not one constant move as the hybrid's "
        "argmax makes it."
    ),
    "iterations": (
        "An iteration is, as in the original code, one move of 128 parallel episodes and one SGD step "
        "(DQL.py:249-296). The code runs 25 epochs over the training frames (DQL.py:120, 227, 241), but its "
        "epsilon reaches 0.1 at c = 18,000 and its blend alpha reaches 0 at c = 20,000 (244), where the target "
        "equals Q(s, a) and learning stops: 20,000 here. Shorter profiles keep the schedules' shapes (they are "
        "fractions of the iterations)."
    ),
    "update": (
        "original: online (DQL.py:280-296): the step learns from the 128 transitions just made, with "
        "max_a' Q(s', a') from the same network before the step; no replay and no target network. hybrid and "
        "dqn: uniform replay of capacity 1e5 transitions (Mnih et al.'s 1e6 would hold 1.1 GB of beliefs), "
        "learning from 1,280 stored transitions, and a target network copied every 200 iterations (Mnih et "
        "al.'s 10,000 of 50M frames would copy it twice in 20,000)."
    ),
    "td_blend": (
        "original: y = alpha (r + 0.9 max Q(s')) + (1 - alpha) Q(s, a) (DQL.py:289), a stochastic-approximation "
        "factor alpha = max(0, 1 - c / 20000) fixed for an episode at its first move's counter (244). Under the "
        "code's RMSE loss this blend does not change the step (the logged RMSE falls with alpha, so its curve "
        "shows the schedule, not learning): the error is alpha (Q - TD target) for every "
        "transition of the minibatch, and the gradient of sqrt(mean e^2) does not depend on e's scale (tested). "
        "The code's step is therefore the normalised TD-error direction, of length set by the learning rate "
        "alone, until alpha = 0 (c >= 20,000), where every error is 0 and the code's sqrt would give 0 / 0; "
        "here that gradient is 0 (only the decay acts)."
    ),
    "loss": "The original minimises the RMSE of the TD error (DQL.py:142), not the MSE; kept in 'original' and "
    "'hybrid'. 'dqn' uses the Huber loss (Mnih et al.'s error clipped to [-1, 1]).",
    "optimizer": (
        "original (DQL.py:148-152): m <- 0.9 m + 0.1 lr g and theta <- theta - m - 5e-4 theta, both computed "
        "from the old values (Theano's updates), so the parameter step uses the previous iteration's momentum "
        "(the first step only decays) and the decay of 5e-4 per step does not scale with the learning rate. "
        "Every parameter decays, biases included: by (1 - 5e-4)^20000 = e^-10 over the run unless the gradient "
        "holds it, and the gradient moves a parameter by about lr per step (the momentum's steady state), "
        "1e-4 from c = 9,999 on, on the RMSE's normalised gradient. The code's decay therefore outweighs its "
        "gradient steps: Q keeps almost no scale and no dependence on the state, and what is left of the "
        "policy is the soft choice among moves by the output layer's biases, the same for every belief "
        "(q_diagnostics measures both). hybrid: PyTorch's SGD with momentum 0.9 and dampening 0.9 and the "
        "decay as a coupled L2 term. dqn: Adam at a constant 1e-4 without decay (SB3's DQN; Mnih et al. use "
        "RMSProp at 2.5e-4). 'adam' is the hybrid with Adam at 1e-3 on the hybrid's schedule, a diagnostic of "
        "the hybrid's optimiser."
    ),
    "init": (
        "original: every weight N(0, 0.01^2), every bias 1.0 (LU.py:45-49; DQLArch.xml:12,33,54). At this scale "
        "the initial Q is nearly the same for every belief (the biases carry it). hybrid and dqn: PyTorch's "
        "default initialisation."
    ),
    "epsilon": (
        "original: epsilon = max(0.1, 1 - c / 20000) with c = iteration + 1 (DQL.py:250-251), so 0.1 from "
        "c = 18,000 on; the learning rate x0.1 when c % 5000 == 4999 (252-253): 0.01, 1e-3 from c = 4,999, 1e-4 "
        "(the floor) from c = 9,999. hybrid: epsilon linear from 1 to 0.1 over the 20,000 iterations and the "
        "learning rate x0.1 at multiples of 5,000. dqn: 1 to 0.1 over the first 2% (Mnih et al.: 1M of 50M "
        "frames). 0.1 at test time in every variant (test_epsilon; the code tests with its final epsilon, "
        "353; Mnih et al. evaluate at 0.05)."
    ),
    "selection": (
        "original: the greedy part of the choice is the code's 'soft' layer (DQLArch.xml:58, "
        "ActionSelection.py:36-42), in training and at test (DQL.py:255, 350): move a with probability "
        "(Q(s, a) - m) / sum_a' (Q(s, a') - m), m the smallest Q over the whole minibatch of 128 rows and 10 "
        "moves (here: over each block of 128 rows the evaluator passes). A Q whose moves differ little, against "
        "its spread over the block, therefore gives near-uniform moves, not one constant move. hybrid and dqn: "
        "the argmax (Mnih et al.)."
    ),
    "starts": (
        "The code's training episodes start at the frames of consecutive minibatches of the shuffled training "
        "set (DQL.py:62, 245; DataLoader.py:79-86), every frame once per epoch; here the environment draws "
        "each start uniformly from all training frames (with replacement)."
    ),
    "bootstrap_at_horizon": (
        "The original bootstraps every move, including the fifth (gamma max Q(s'), DQL.py:283): the state has no "
        "clock and the value is that of an unending inspection. Kept; False ends the return at the horizon."
    ),
    "boundary": (
        "The original code wraps targets beyond a track (DataLoader.py:125-134: p > max becomes p - max, "
        "0 < p < min becomes max - p, p < 0 becomes max - (min - p), not a modular wrap); the common protocol "
        "(and the evaluation) takes the nearest available pose, so training does too; the 'wrap' setting wraps "
        "modularly in both."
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
        mse = (q_taken - target).square().mean()
        # Every error 0 (the original's blend at alpha = 0): the gradient is 0, not sqrt's 0 / 0 = NaN.
        return mse.sqrt() if float(mse.detach()) > 0 else mse * 0.0
    if kind == "mse":
        return (q_taken - target).square().mean()
    return nn.functional.smooth_l1_loss(q_taken, target)


SOFT_BLOCK = 128
"""Rows whose smallest Q value the 'soft' selection subtracts: the original's minibatch (DQL.py:53)."""


def soft_select(q: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """The original's 'soft' action layer (ActionSelection.py:36-42): in each block of
    :data:`SOFT_BLOCK` rows, P(a | s) = (Q(s, a) - m) / sum_a' (Q(s, a') - m) with m the smallest Q of
    the block (over every move and row, ``T.min(input)``), drawn as the first move whose cumulative
    probability reaches u ~ U[0, 1). A row whose moves all equal m (0 / 0 in the code) draws uniformly."""
    moves = []
    for block in q.split(SOFT_BLOCK):
        shifted = block - block.min()
        total = shifted.sum(dim=1, keepdim=True)
        probs = torch.where(total > 0, shifted / total.clamp_min(1e-30), 1.0 / block.shape[1])
        cumulative = probs.cumsum(dim=1)
        cumulative[:, -1] = 1.0  # rounding must not leave u above the last sum
        u = torch.rand(block.shape[0], 1, generator=generator)
        moves.append((cumulative >= u).to(torch.int64).argmax(dim=1))
    return torch.cat(moves)


def epsilon_greedy(
    q: torch.Tensor, epsilon: float, generator: torch.Generator, selection: str = "argmax"
) -> torch.Tensor:
    """argmax_a Q(s, a) (or the original's soft choice), replaced by a uniform action with probability epsilon."""
    greedy = soft_select(q, generator) if selection == "soft" else q.argmax(dim=1)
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


@torch.no_grad()
def original_init(q_net: nn.Module) -> None:
    """Every linear layer's weight ~ N(0, 0.01^2) and bias = 1.0 (LU.py:45-49: W_bound = 0.01;
    DQLArch.xml:12,33,54: <bias>1.0</bias>), drawn from torch's global generator."""
    for layer in q_net.modules():
        if isinstance(layer, nn.Linear):
            layer.weight.normal_(0.0, 0.01)
            layer.bias.fill_(1.0)


class OriginalSGD:
    """The original's update (DQL.py:148-152), both assignments from the old values as Theano applies them:
    m_{t+1} = momentum m_t + (1 - dampening) lr_t g_t and theta_{t+1} = theta_t - m_t - weight_decay theta_t."""

    def __init__(self, params: list[nn.Parameter], momentum: float, dampening: float, weight_decay: float) -> None:
        self.params = list(params)
        self.buffers = [torch.zeros_like(param) for param in self.params]
        self.momentum, self.dampening, self.weight_decay = momentum, dampening, weight_decay

    def zero_grad(self, set_to_none: bool = True) -> None:
        for param in self.params:
            param.grad = None

    @torch.no_grad()
    def step(self, lr: float) -> None:
        for param, buffer in zip(self.params, self.buffers, strict=True):
            old = buffer.clone()
            buffer.mul_(self.momentum).add_(param.grad, alpha=(1.0 - self.dampening) * lr)
            param.mul_(1.0 - self.weight_decay).sub_(old)


@torch.no_grad()
def q_diagnostics(q_net: nn.Module, obs: torch.Tensor) -> dict[str, float]:
    """Does Q depend on the state? On the observations ``obs`` (e.g. the test frames' beliefs):
    the spread over states of the greedy value max_a Q(s, a) (max - min and std), the mean gap
    between the best and the second-best move, and how many distinct greedy moves occur."""
    q = q_net(obs)
    greedy = q.max(dim=1).values
    top2 = q.topk(2, dim=1).values if q.shape[1] > 1 else torch.cat([q, q], dim=1)
    return {
        "q_spread": float(greedy.max() - greedy.min()),
        "q_std": float(greedy.std()) if greedy.numel() > 1 else 0.0,
        "action_gap": float((top2[:, 0] - top2[:, 1]).mean()),
        "greedy_moves": int(q.argmax(dim=1).unique().numel()),
    }


def observation_field(env: Any) -> tuple[tuple[int, ...], torch.dtype] | Frames:
    """How the replay stores the env's observation rows: as uint8 :class:`~aorbench.replay.Frames`
    when the env declares (C, H, W) images (rendered frames, k/255), else as float32 vectors."""
    if len(getattr(env, "observation_shape", ())) == 3:
        return Frames((env.observation_dim,))
    return ((env.observation_dim,), torch.float32)


@register_policy("dql")
class EpsilonGreedyPolicy(Policy):
    """The trained Q network acting epsilon-greedily (epsilon 0.1 in the original's tests; 0: greedy),
    its greedy part the argmax or the original's soft choice (``selection``)."""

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
        selection: str = "argmax",
    ) -> None:
        self.obs_dim = obs_dim
        self.selection = selection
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
        return epsilon_greedy(self.q(obs), self.epsilon, generator, self.selection)

    def config_dict(self) -> dict[str, Any]:
        return {
            "obs_dim": self.obs_dim,
            "hidden_sizes": list(self.hidden_sizes),
            "n_actions": self.n_actions,
            "epsilon": self.epsilon,
            **({"trunk": self.trunk, "obs_shape": list(self.obs_shape)} if self.trunk != "mlp" else {}),
            **({"selection": self.selection} if self.selection != "argmax" else {}),
        }

    def networks(self) -> dict[str, nn.Module]:
        return {"q": self.q}


# Training ----------------------------------------------------------------------------------------------------
def train(env: Any, config: Config, seed: int, record: TrainingRecord) -> EpsilonGreedyPolicy:
    """Deep Q-learning: ``iterations`` x (one epsilon-greedy move of every episode, one SGD step), the
    step on the moves just made (``update="online"``, the original) or on a replayed minibatch."""
    if env.action_kind != "discrete":
        raise ValueError("DQL needs a discrete action space")
    obs_shape = tuple(getattr(env, "observation_shape", (env.observation_dim,)))
    check_trunk(config.trunk, obs_shape)
    online = config.update == "online"
    generator = torch.Generator().manual_seed(seed)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        q_net = make_q_network(env.observation_dim, config.hidden_sizes, env.n_actions, config.trunk, obs_shape)
        if config.init == "original":
            original_init(q_net)
    target_net = None if online else copy.deepcopy(q_net).requires_grad_(False)
    if config.optimizer_kind == "original":
        optimizer: torch.optim.Optimizer | OriginalSGD = OriginalSGD(
            list(q_net.parameters()), config.momentum, config.momentum_dampening, config.weight_decay
        )
    elif config.optimizer_kind == "adam":
        optimizer = torch.optim.Adam(q_net.parameters(), lr=config.lr)
    else:
        optimizer = torch.optim.SGD(
            q_net.parameters(),
            lr=config.lr,
            momentum=config.momentum,
            dampening=config.momentum_dampening,
            weight_decay=config.weight_decay,
        )
    replay = None
    if not online:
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
    started_at = torch.ones(env.num_envs, dtype=torch.int64)  # the iteration each episode began at
    episode_return = torch.zeros(env.num_envs)
    finished: list[torch.Tensor] = []
    losses: list[torch.Tensor] = []
    for iteration in range(1, config.iterations + 1):
        # Act: epsilon-greedy on Q(s, .; theta), epsilon annealed (original); argmax or soft choice.
        epsilon = config.epsilon(iteration)
        if online:
            q_all = q_net(obs)  # kept with its graph: the step below differentiates Q(s, a)
            actions = epsilon_greedy(q_all.detach(), epsilon, generator, config.selection)
        else:
            with torch.no_grad():
                actions = epsilon_greedy(q_net(obs), epsilon, generator, config.selection)
        step = env.step(actions)
        terminal = step.terminated if config.bootstrap_at_horizon else step.done
        active = step.active

        loss = None
        if online:
            # Learn from the moves just made (DQL.py:280-296): Q(s', .) of the same network before
            # the step, y = alpha (r + gamma max Q(s')) + (1 - alpha) Q(s, a), one step on the RMSE.
            with torch.no_grad():
                td = td_targets(step.reward[active], q_net(step.obs[active]), terminal[active].float(), config.gamma)
                alpha = config.blend(started_at[active])
            q_taken = q_all[active].gather(1, actions[active][:, None]).squeeze(1)
            target = alpha * td + (1.0 - alpha) * q_taken.detach()  # DQL.py:289
            if q_taken.numel():
                loss = td_loss(q_taken, target, config.loss)
        else:
            assert replay is not None and target_net is not None
            replay.extend(
                {
                    "obs": obs[active],
                    "action": actions[active],
                    "reward": step.reward[active],
                    "next_obs": step.obs[active],
                    "terminal": terminal[active].float(),
                }
            )
            # Learn: one SGD step on a uniform minibatch against the target network (Mnih et al.).
            if len(replay) >= config.learning_starts:
                batch = replay.sample(config.batch_size, generator).data
                with torch.no_grad():
                    target = td_targets(batch["reward"], target_net(batch["next_obs"]), batch["terminal"], config.gamma)
                q_taken = q_net(batch["obs"]).gather(1, batch["action"][:, None]).squeeze(1)
                loss = td_loss(q_taken, target, config.loss)
        if loss is not None:
            lr = config.learning_rate(iteration)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if isinstance(optimizer, OriginalSGD):
                optimizer.step(lr)
            else:
                for group in optimizer.param_groups:
                    group["lr"] = lr
                optimizer.step()
            losses.append(loss.detach())
        episode_return += step.reward
        finished.append(episode_return[step.done])
        episode_return = torch.where(step.done, 0.0, episode_return)
        restart = step.done | ~active
        obs = env.reset(mask=restart)
        started_at = torch.where(restart, iteration + 1, started_at)
        if target_net is not None and iteration % config.target_update_every == 0:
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
        selection=config.selection,
    )
