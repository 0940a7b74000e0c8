"""PPO-DE: continuous viewpoint planning with dynamic exploration (PPO-DE paper, Algorithm 1).

The policy is a Gaussian N(mu(s; theta), sigma(s; theta)^2) over the relative move (eq. 5) with
two separate single-hidden-layer networks (SSDN, sec. 4.2): mu 136-1024-1 (ReLU, tanh x 512) and
sigma 136-1024-1 (ReLU, softplus); a value network V(s; omega) 136-1024-1 (sec. 5.1). Each
iteration of :meth:`PPODE.iteration` runs Algorithm 1's body top to bottom: N trajectories of T
moves under theta_old (lines 3-5), GAE advantages (eq. 11) and the value targets of the text after
Algorithm 1 (line 6), K_A epochs of the clipped surrogate with entropy regularisation (eq. 10,
lines 7-8), K_C epochs of the value loss (eq. 12, lines 9-10), and the adaptive entropy
coefficient (AERC, eq. 7-8, line 11) from the mean sigma over sampled states (figure 3's caption).

The paper's comparisons are configurations of this one module (:data:`VARIANTS`):

- ``BL(sigma=0.1)``, ``BL(sigma=100)``: baseline PPO with a constant sigma (table 2), no entropy term;
- ``BL+SSDN``: the sigma network, no entropy term (figure 3's ``c = 0``);
- ``BL+SSDN+ER(c=0.03)``, ``BL+SSDN+ER(c=0.3)``: plus a constant entropy coefficient (eq. 6);
- ``full``: BL+SSDN+ER+AERC, the paper's method (figure 3's ``Adaptive c``);
- ``c=0`` ... ``c=0.5``: figure 3's constant-coefficient sweep (c = 0, 0.03 and 0.3 are the same
  configurations as BL+SSDN, BL+SSDN+ER(c=0.03) and BL+SSDN+ER(c=0.3), under figure 3's names);
- ``ILDDE``: sigma(t) decays linearly from 120 to 0.1 over training, independent of theta (eq. 13,
  sec. 5.3); the sigma network is removed, everything else is the same (its entropy term has no
  gradient, so the coefficient it logs acts on nothing).

Interpretations where the paper is silent or loose (:data:`INTERPRETATIONS`, the report's
deviations section): the unit of the stage time t of eq. 8, the sigma floor of AERC's last stage
(where eq. 8's bounds are negative), the rounding in eq. 8, which states
give sigma-bar and when c is adapted, the T versus T + 1 samples of eq. 10, bootstrapping at the
horizon, raw advantages, the initialisation, and ILDDE's clock.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any, Literal

import torch
from torch import nn

from aorbench.env import EnvConfig
from aorbench.evaluate import BOUNDARY_INTERPRETATION
from aorbench.nn import Scale, adam, mixed_forward, mlp
from aorbench.policy import Policy, register_policy
from aorbench.record import TrainingRecord
from aorbench.rollout import Rollout, discounted_returns, gae, minibatches
from methods import TrainingEnv

PAPER = "Continuous Viewpoint Planning in Conjunction with Dynamic Exploration for Active Object Recognition (PPO-DE)"

#: Iterations per unit of the stage time t at the paper's L = 4200 (t in hundreds of iterations).
COMPONENTS = (
    ("BL", "Baseline PPO framework with a fixed exploration scheme (the standard deviation sigma is a constant)"),
    ("SSDN", "Separate standard deviation network"),
    ("ER", "Entropy regularization (with a fixed coefficient)"),
    ("AERC", "Adaptive entropy regularization coefficient"),
)
"""PPO-DE Table 2: the abbreviations of the dynamic exploration components (the variant names)."""
REPORT_WORDS = {
    "hyperparameters": "PPO-DE hyper-parameters (the values of PPO-DE section 5.1)",
    "variants": "PPO-DE variants (replicates PPO-DE Table 2: " + "; ".join(f"{a} = {m}" for a, m in COMPONENTS) + ")",
}
PAPER_STAGE_UNIT = 100.0
PAPER_ITERATIONS = 4200


@dataclass(frozen=True)
class Config:
    """PPO-DE hyper-parameters; defaults are the paper's (sec. 5.1) unless marked unstated."""

    # Networks (sec. 4.2, 5.1) -----------------------------------------------------------------------
    hidden_size: int = 1024
    """Hidden units of the mean, sigma and value networks (136-1024-1 each, ReLU; sec. 5.1)."""
    std: Literal["network", "fixed", "linear_decay"] = "network"
    """sigma of the Gaussian policy: the separate sigma network (SSDN, sec. 4.2; softplus output),
    a constant (BL, table 2), or ILDDE's linear decay in the training time (eq. 13, sec. 5.3)."""
    fixed_std: float = 0.1
    """BL's constant sigma in joint units (figure 7: 0.1 or 100); used when ``std="fixed"``."""

    # Entropy regularisation and its adaptive coefficient (sec. 4.2, eq. 6-8) -----------------------
    entropy_schedule: Literal["adaptive", "constant"] = "adaptive"
    """c of eq. 10: adapted each iteration by eq. 7 (AERC), or the constant ``entropy_coef`` (ER, eq. 6)."""
    entropy_coef: float = 0.0
    """Constant c of eq. 6 (figure 3: 0, 0.03, 0.04, 0.05, 0.1, 0.3, 0.5); used when constant."""
    c_div: float = 0.3
    """Divergence coefficient of eq. 7 (sec. 5.1)."""
    sigma_0: float = 106.0
    """Initial lower bound of eq. 8, joint units (sec. 5.1)."""
    stage_delay: float = 3.0
    """T_M of eq. 8: extra stage time of the first stage (sec. 5.1)."""
    stage_width: float = 3.0
    """T_W of eq. 8: stage time per stage (sec. 5.1)."""
    sigma_delta: float = 14.0
    """sigma_Delta of eq. 8: decrement of the bounds per stage, joint units (sec. 5.1)."""
    sigma_span: float = 14.0
    """sigma_S of eq. 8: sigma_H - sigma_L, joint units (sec. 5.1)."""
    stage_time_unit: float | None = None
    """Unstated: iterations per unit of the stage time t of eq. 8. None: 100 x iterations / 4200,
    i.e. t in hundreds of iterations at the paper's L = 4200, and the same schedule compressed in
    proportion when a profile shortens training (see INTERPRETATIONS)."""
    sigma_floor: float | None = 8.0
    """Not the paper's: AERC's last stage. Once eq. 8's sigma_H(t) falls below this floor (joint
    units; from iteration 3000 of 4200 at the paper's numbers, where sigma_H < 0 and eq. 7 gives
    c = -c_div for good), sigma(s) is bounded below by it, sigma(s) = max(sigma_net(s), floor), in
    training and in the trained policy: the shrinking of the last stage ends at a near-deterministic
    policy instead of sigma -> 0 (KL and policy-ratio explosion, NaN). The default 8 is the smallest
    positive lower bound eq. 8 reaches (106 - 7 x 14). None: eq. 7-8 as written, unbounded.
    Applies only to the adaptive schedule with the sigma network (``full``)."""

    # ILDDE (eq. 13, sec. 5.3) -----------------------------------------------------------------------
    ildde_sigma_0: float = 120.0
    """sigma_0 of eq. 13, joint units (figure 8)."""
    ildde_sigma_final: float = 0.1
    """sigma_L of eq. 13, joint units (figure 8)."""
    ildde_duration: int | None = None
    """T_L of eq. 13 in iterations (figure 8: 4200 = L). None: the number of iterations, so that a
    shortened budget decays over the whole run too; sigma stays at sigma_L after T_L."""

    # PPO and Algorithm 1 (sec. 4.4, 5.1) --------------------------------------------------------------
    gamma: float = 0.96
    """Reward discount factor (sec. 5.1)."""
    gae_lambda: float = 0.95
    """GAE parameter lambda of eq. 11 (sec. 5.1)."""
    clip_eps: float = 0.2
    """Clipping parameter epsilon of eq. 3 and 10 (sec. 5.1)."""
    iterations: int = PAPER_ITERATIONS
    """L, Algorithm 1's outer iterations ("episodes"; sec. 5.1)."""
    num_trajectories: int = 128
    """N, trajectories collected per iteration (sec. 5.1)."""
    horizon: int = 12
    """T, moves per trajectory (sec. 5.1)."""
    boundary: Literal["clip", "wrap"] = "clip"
    """Unstated: a target beyond the track's range takes the nearest available pose (the common
    protocol's rule, E-TRPO IV-D) or wraps around it (the original DQL code)."""
    minibatch_size: int = 128
    """M, samples per minibatch of eq. 10 and eq. 12 (sec. 5.1)."""
    policy_epochs: int = 1
    """K_A, passes of eq. 10 over the batch per iteration (sec. 5.1)."""
    value_epochs: int = 10
    """K_C, passes of eq. 12 over the batch per iteration (sec. 5.1)."""
    policy_lr: float = 1e-4
    """Adam learning rate of the policy networks theta (sec. 5.1)."""
    value_lr: float = 2e-4
    """Adam learning rate of the value network omega (sec. 5.1)."""
    bootstrap_at_horizon: bool = True
    """The T-th move bootstraps from V(s_T): the value target of the text after Algorithm 1 ends in
    gamma^{T-t} V(s_T; omega), and eq. 11's last delta does too. False ends the return at T."""

    precision: Literal["fp32", "bf16"] = "fp32"
    """Not the paper's (which states none; fp32 is PyTorch's default): "bf16" runs the hidden
    layers of the rollout and the updates in bf16 autocast, with fp32 weights, optimiser state,
    output layers (mu, sigma, V), log-probabilities and losses (:func:`aorbench.nn.mixed_forward`).
    Pays only on CPUs with AMX. Evaluation is fp32."""

    # Evaluation (end of sec. 4.4) ------------------------------------------------------------------
    eval_action: Literal["sample", "mean"] = "sample"
    """The trained policy samples a ~ N(mu, sigma^2) at test time (end of sec. 4.4), or plays mu."""

    def __post_init__(self) -> None:
        counts = ("hidden_size", "iterations", "num_trajectories", "horizon", "minibatch_size", "policy_epochs")
        for name in (*counts, "value_epochs"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("fixed_std", "sigma_0", "stage_width", "ildde_sigma_0", "ildde_sigma_final"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        for name in ("policy_lr", "value_lr"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        for name in ("c_div", "stage_delay", "sigma_delta", "sigma_span"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be non-negative, got {getattr(self, name)}")
        if self.ildde_sigma_final >= self.ildde_sigma_0:
            raise ValueError("eq. 13 needs ildde_sigma_final < ildde_sigma_0")
        if self.sigma_floor is not None and self.sigma_floor <= 0:
            raise ValueError(f"sigma_floor must be positive, got {self.sigma_floor}")
        if self.stage_time_unit is not None and self.stage_time_unit <= 0:
            raise ValueError(f"stage_time_unit must be positive, got {self.stage_time_unit}")
        if self.ildde_duration is not None and self.ildde_duration < 1:
            raise ValueError(f"ildde_duration must be >= 1, got {self.ildde_duration}")
        if not 0.0 <= self.gamma <= 1.0 or not 0.0 <= self.gae_lambda <= 1.0:
            raise ValueError("gamma and gae_lambda must lie in [0, 1]")
        if not 0.0 < self.clip_eps < 1.0:
            raise ValueError(f"clip_eps must lie in (0, 1), got {self.clip_eps}")

    @property
    def stage_unit(self) -> float:
        """Iterations per unit of eq. 8's t (derived from ``stage_time_unit``)."""
        if self.stage_time_unit is not None:
            return self.stage_time_unit
        return PAPER_STAGE_UNIT * self.iterations / PAPER_ITERATIONS

    @property
    def ildde_T_L(self) -> int:
        """T_L of eq. 13 in iterations (derived from ``ildde_duration``)."""
        return self.ildde_duration if self.ildde_duration is not None else self.iterations


def _constant_c(c: float) -> dict[str, Any]:
    return {"entropy_schedule": "constant", "entropy_coef": c}


FIGURE3_COEFFICIENTS = (0.0, 0.03, 0.04, 0.05, 0.1, 0.3, 0.5)

VARIANTS: dict[str, dict[str, Any]] = {
    # Table 2 and figure 7.
    "BL(sigma=0.1)": {"std": "fixed", "fixed_std": 0.1, **_constant_c(0.0)},
    "BL(sigma=100)": {"std": "fixed", "fixed_std": 100.0, **_constant_c(0.0)},
    "BL+SSDN": _constant_c(0.0),
    "BL+SSDN+ER(c=0.03)": _constant_c(0.03),
    "BL+SSDN+ER(c=0.3)": _constant_c(0.3),
    "full": {},
    # Figure 3's constant-c sweep (its "Adaptive c" curve is ``full``).
    **{f"c={c:g}": _constant_c(c) for c in FIGURE3_COEFFICIENTS},
    # Figure 8 (eq. 13).
    "ILDDE": {"std": "linear_decay"},
}
DEFAULT_VARIANT = "full"

PROFILE_BUDGETS: dict[str, dict[str, Any]] = {
    "smoke": {"iterations": 2},
    "quick": {"iterations": 60},
}

INTERPRETATIONS: dict[str, str] = {
    "boundary": BOUNDARY_INTERPRETATION,
    "stage_time_unit": (
        "The unit of the training time t in eq. 8 is not stated. Counted in single iterations, "
        "sigma_L(t) = 106 - floor(max(t - 3, 0) / 3) * 14 is negative from t = 27 on, so the schedule "
        "would be over after 27 of L = 4200 iterations. t is read as hundreds of iterations (t runs "
        "0..42 over L = 4200): the bounds start at [106, 120], stay there for 600 iterations "
        "(T_M + T_W: sigma must first grow from the network's initial ~0.7), then step down by 14 "
        "every 300 iterations to [8, 22] at iterations 2400-2700; from iteration 3000 sigma_H < 0, so "
        "c = -c_div shrinks sigma towards the near-deterministic policy the paper says is optimal "
        "for the last 1200 iterations, down to sigma_floor (see there). With a shorter budget (profiles) "
        "the unit scales with the number of iterations, so the same schedule runs compressed, as eq. 13's "
        "T_L is 'the total training time'; a number fixes the unit. A compressed schedule is not figure 3's: sigma "
        "moves at a rate set by Adam's step size (1e-4), and from the network's initial ~0.7 it needs "
        "a few hundred iterations to reach the first stage's bounds."
    ),
    "sigma_floor": (
        "Eq. 8's bounds keep falling by sigma_Delta per stage: at the paper's numbers (t in hundreds of "
        "iterations) sigma_H < 0 from iteration 3000, so eq. 7 gives c = -c_div for the last 1200 iterations "
        "and nothing bounds -c log(sigma) from below. Measured at paper budget on synth, sigma-bar fell to "
        "0.4 joint units with approx-KL spikes up to 45, and c = -0.3 held drove sigma below 1e-8 and the "
        "loss to NaN within ~150 iterations. The paper wants the policy to end near-deterministic, not "
        "degenerate, so the last stage has a floor (sigma_floor, default 8 joint units, the smallest positive "
        "lower bound eq. 8 itself reaches): once sigma_H(t) < sigma_floor, sigma(s) = max(sigma_net(s), "
        "sigma_floor) in training and in the trained policy, while eq. 7 goes on as written (c = -c_div "
        "pulls every state's sigma down onto the floor). A sigma of 8 units is 1.6% of the largest move and "
        "about half a frame's spacing (~14 units), so the sampled move lands on or next to the mean's frame. "
        "sigma_floor=None is the literal, unbounded reading."
    ),
    "stage_width": (
        "Eq. 8's rounding operator [.] (with [1/3] = 0) is taken as floor, so that the first stage "
        "lasts T_M + T_W, as the text says max(t - T_M, 0) 'increases the training time of the first "
        "stage by T_M'."
    ),
    "entropy_schedule": (
        "sigma-bar (figure 3's caption: the mean sigma over some sample states) is the mean of "
        "sigma(s; theta) over the N x T states the iteration's rollout visits; they are sampled by "
        "the policy updated in the previous iteration, so this is Algorithm 1's line 11 (the new "
        "policy on N(T+1) samples) with that iteration's sigma computed during the rollout and no "
        "extra pass. The first iteration's c comes from the initial network the same way."
    ),
    "horizon": (
        "Eq. 10 and 12 average over N(T+1) samples, but a trajectory of T moves has T actions: the "
        "batch is the N x T (state, action) pairs, split into minibatches of M = 128."
    ),
    "bootstrap_at_horizon": (
        "The value target in the text after Algorithm 1, V_target(s_t) = r_t + ... + gamma^{T-t-1} "
        "r_{T-1} + gamma^{T-t} V(s_T; omega), ends in V(s_T), and eq. 11's last delta includes gamma "
        "V(s_T): the horizon is treated as a truncation and bootstraps (default True); False ends the "
        "return at the T-th move. The targets are computed once per iteration with omega before the "
        "K_C value epochs (discounted returns, not GAE lambda-returns)."
    ),
    "gae_lambda": (
        "The advantages of eq. 11 enter eq. 10 as they are: no per-minibatch normalisation, which the "
        "paper does not mention (the scale matters: it sets the weight of c H against them)."
    ),
    "hidden_size": (
        "Initialisation is not stated: PyTorch's default for every layer, so the softplus sigma "
        "network starts near sigma = 0.7 joint units and the tanh x 512 mean near 0. Figure 3's "
        "c = 0 curve, which shrinks from a larger start, cannot appear from 0.7: in the entropy study "
        "on synth (300 iterations, 3 seeds, schedule compressed) sigma-bar grew under every c, by "
        "x1.4-1.5 for c = 0 and 0.03, x3-5 for c = 0.04-0.1 and x20-44 for c = 0.3-0.5 (the "
        "'explosion'), and adaptive c raised it to ~7, inside the descending bounds from iteration "
        "~210 on; the claims table gives these verdicts."
    ),
    "ildde_duration": (
        "Eq. 13's t is counted in iterations (T_L = 4200 = L, figure 8), and T_L defaults to the "
        "run's number of iterations so that a shortened run also ends at sigma_L; sigma(t) is held at "
        "sigma_L past T_L. ILDDE's evaluation uses sigma_L. No floor is put under eq. 13 (it is the "
        "paper's baseline as written): on one paper-budget seed (synth, left arm) its approx-KL stayed "
        "below 0.05 for 4,047 of the 4,200 iterations and rose above 0.1 only once sigma fell below ~4 "
        "joint units (the last 139), to 1,273 at sigma 0.13, with 80-90% of the ratios clipped, so "
        "the last ~3% of its training is clipped to a near halt; the run stays finite (0.570 at k = 12)."
    ),
    "precision": (
        "Unstated, so fp32 (PyTorch's default) by default. 'bf16' (--precision bf16) runs the hidden "
        "layers of the training arithmetic in bf16 autocast and keeps the weights, the optimiser, the "
        "1-wide output layers and every loss in fp32; it pays only on CPUs with AMX. The evaluation is "
        "fp32 either way."
    ),
    "eval_action": (
        "The paper samples a ~ N(mu, Sigma) at test time (end of sec. 4.4): the default; 'mean' "
        "plays mu."
    ),
}


# Equations -----------------------------------------------------------------------------------------
LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


def gaussian_log_prob(action: torch.Tensor, mean: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
    """log N(a; mu, sigma^2) for one action dimension (the log of eq. 5)."""
    return -0.5 * ((action - mean) / std).pow(2) - std.log() - LOG_SQRT_2PI


def gaussian_entropy(std: torch.Tensor) -> torch.Tensor:
    """H = 1/2 log(2 pi e sigma^2) per action dimension (the note under eq. 6)."""
    return 0.5 + LOG_SQRT_2PI + std.log()


def clipped_surrogate(ratio: torch.Tensor, advantages: torch.Tensor, clip_eps: float) -> torch.Tensor:
    """min(kappa A, clip(kappa, 1 - eps, 1 + eps) A) per sample (eq. 3, the first term of eq. 10)."""
    return torch.min(ratio * advantages, ratio.clamp(1.0 - clip_eps, 1.0 + clip_eps) * advantages)


def policy_loss(
    ratio: torch.Tensor, advantages: torch.Tensor, entropy: torch.Tensor, c: float, clip_eps: float
) -> torch.Tensor:
    """Minus eq. 10 on a minibatch: -(1/M) sum [min(kappa A, clip(kappa) A) + c H(pi(.|s))]."""
    return -(clipped_surrogate(ratio, advantages, clip_eps) + c * entropy).mean()


def stage_bounds(t: float, config: Config) -> tuple[float, float]:
    """(sigma_L(t), sigma_H(t)) of eq. 8, with [.] read as floor (see INTERPRETATIONS)."""
    stage = math.floor(max(t - config.stage_delay, 0.0) / config.stage_width)
    low = config.sigma_0 - stage * config.sigma_delta
    return low, low + config.sigma_span


def adaptive_coefficient(sigma_bar: float, low: float, high: float, c_div: float) -> float:
    """Eq. 7 for one action dimension: c_div below sigma_L, -c_div above sigma_H, else 0."""
    if sigma_bar < low:
        return c_div
    if sigma_bar > high:
        return -c_div
    return 0.0


def linear_decay_std(iteration: float, config: Config) -> float:
    """ILDDE's sigma(t) = (sigma_L - sigma_0) / T_L t + sigma_0 (eq. 13), held at sigma_L after T_L."""
    t = min(iteration, config.ildde_T_L)
    return (config.ildde_sigma_final - config.ildde_sigma_0) / config.ildde_T_L * t + config.ildde_sigma_0


def take(batch: dict[str, torch.Tensor], index: torch.Tensor, names: tuple[str, ...]) -> dict[str, torch.Tensor]:
    """The rows ``index`` of ``batch``'s tensors ``names`` (index_select: the same rows as
    ``tensor[index]``, 2-3x faster for a row gather on the CPU)."""
    return {name: batch[name].index_select(0, index) for name in names}


# Networks ------------------------------------------------------------------------------------------
def make_mean_net(obs_dim: int, hidden_size: int, action_scale: float) -> nn.Sequential:
    """mu(s; theta): obs-1024-1, ReLU, tanh x 512 (sec. 5.1)."""
    return mlp([obs_dim, hidden_size, 1], output=nn.Sequential(nn.Tanh(), Scale(action_scale)))


def make_std_net(obs_dim: int, hidden_size: int) -> nn.Sequential:
    """sigma(s; theta): obs-1024-1, ReLU, softplus (sec. 5.1)."""
    return mlp([obs_dim, hidden_size, 1], output=nn.Softplus())


def make_value_net(obs_dim: int, hidden_size: int) -> nn.Sequential:
    """V(s; omega): obs-1024-1, ReLU (sec. 4.4, 5.1)."""
    return mlp([obs_dim, hidden_size, 1])


# The learner ---------------------------------------------------------------------------------------
class PPODE:
    """One training run of Algorithm 1: the networks, their optimisers and the entropy schedule."""

    def __init__(self, env: Any, config: Config, seed: int) -> None:
        if env.action_kind != "continuous":
            raise ValueError("PPO-DE needs a continuous action space")
        if env.num_envs != config.num_trajectories or env.horizon != config.horizon:
            raise ValueError(
                f"the env runs {env.num_envs} episodes of {env.horizon} moves, the config asks for "
                f"N = {config.num_trajectories} of T = {config.horizon} (build it with training_env)"
            )
        self.env = env
        self.config = config
        self.action_scale = float(env.action_high)
        self.generator = torch.Generator().manual_seed(seed)
        obs_dim = env.observation_dim

        # Algorithm 1 line 1: the policy networks theta (mean, and sigma with SSDN) and the value
        # network omega, randomly initialised (seeded). theta_old is the rollout's frozen log-probs.
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            self.mean_net = make_mean_net(obs_dim, config.hidden_size, self.action_scale)
            self.std_net = make_std_net(obs_dim, config.hidden_size) if config.std == "network" else None
            self.value_net = make_value_net(obs_dim, config.hidden_size)
        policy_params = list(self.mean_net.parameters())
        if self.std_net is not None:
            policy_params += list(self.std_net.parameters())
        self.policy_optimizer = adam(policy_params, config.policy_lr)
        self.value_optimizer = adam(self.value_net.parameters(), config.value_lr)
        self.iterations = 0

    def stage_time(self) -> float:
        """t of eq. 8 at the start of the current iteration (iterations done / stage unit)."""
        return self.iterations / self.config.stage_unit

    def std_floor(self) -> float | None:
        """The last stage's sigma floor (see ``Config.sigma_floor``) at the current training time, or None."""
        config = self.config
        if config.sigma_floor is None or config.entropy_schedule != "adaptive" or self.std_net is None:
            return None
        _, high = stage_bounds(self.stage_time(), config)
        return config.sigma_floor if high < config.sigma_floor else None

    def distribution(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(mu(s), sigma(s)) of eq. 5, each (B,): the sigma network, BL's constant or eq. 13."""
        precision = self.config.precision
        mean = mixed_forward(self.mean_net, obs, precision).squeeze(-1)
        if self.std_net is not None:
            std = mixed_forward(self.std_net, obs, precision).squeeze(-1)
            floor = self.std_floor()
            return mean, std if floor is None else std.clamp_min(floor)
        if self.config.std == "fixed":
            return mean, torch.full_like(mean, self.config.fixed_std)
        return mean, torch.full_like(mean, linear_decay_std(self.iterations, self.config))

    # Algorithm 1, lines 3-11 ---------------------------------------------------------------------
    def iteration(self) -> dict[str, float]:
        """One outer iteration of Algorithm 1; returns the row of the training record."""
        config = self.config
        t = self.stage_time()
        floor = self.std_floor()  # the last stage's sigma floor (Config.sigma_floor), or None

        # Lines 3-5: theta_old = theta; run pi_theta_old for T moves in each of N trajectories.
        rollout, stds = self.collect()

        # Line 11 (see INTERPRETATIONS "sigma_bar"): sigma-bar over the sampled states, then c by
        # eq. 7 with the stage bounds of eq. 8 at the current training time t.
        sigma_bar = stds[rollout.active].mean().item()
        low, high = stage_bounds(t, config)
        if config.entropy_schedule == "adaptive":
            c = adaptive_coefficient(sigma_bar, low, high, config.c_div)
        else:
            c = config.entropy_coef

        # Line 6: advantages by GAE (eq. 11) and value targets (text after Algorithm 1), both with
        # V_omega before this iteration's value updates.
        with torch.no_grad():
            values = mixed_forward(self.value_net, rollout.obs, config.precision).squeeze(-1)  # (T + 1, N)
        terminal, ended = rollout.ends(bootstrap_truncated=config.bootstrap_at_horizon)
        advantages = gae(rollout.rewards, values, terminal, ended, config.gamma, config.gae_lambda)
        targets = discounted_returns(rollout.rewards, values, terminal, ended, config.gamma)
        batch = rollout.flat(advantages=advantages, targets=targets)

        policy_stats = self.update_policy(batch, c)  # lines 7-8: eq. 10
        value_loss = self.update_value(batch)  # lines 9-10: eq. 12
        self.iterations += 1

        returns = rollout.episode_returns()
        return {
            "transitions": float(batch["obs"].shape[0]),
            "episode_reward": returns.mean().item(),
            "reward": returns.sum().item() / batch["obs"].shape[0],
            "stage_time": t,
            "sigma_bar": sigma_bar,
            "sigma_low": low,
            "sigma_high": high,
            "entropy_coef": c,
            "sigma_floor": 0.0 if floor is None else floor,
            **policy_stats,
            "value_loss": value_loss,
        }

    @torch.no_grad()
    def collect(self) -> tuple[Rollout, torch.Tensor]:
        """Lines 4-5: N trajectories of T moves, a_t ~ N(mu(s_t), sigma(s_t)^2); also sigma per step."""
        env, horizon = self.env, self.config.horizon
        rollout = Rollout.empty(horizon, env.num_envs, env.observation_dim)
        stds = torch.empty(horizon, env.num_envs)
        obs = env.reset()
        rollout.obs[0] = obs
        for t in range(horizon):
            mean, std = self.distribution(obs)
            action = mean + std * torch.randn(mean.shape, generator=self.generator)
            step = env.step(action)
            rollout.store(t, action, gaussian_log_prob(action, mean, std), step)
            stds[t] = std
            obs = step.obs
        return rollout, stds

    def update_policy(self, batch: dict[str, torch.Tensor], c: float) -> dict[str, float]:
        """Lines 7-8: K_A epochs of eq. 10 over minibatches of M; mean loss, entropy, KL, clip fraction."""
        config = self.config
        stats = []
        for _ in range(config.policy_epochs):
            for index in minibatches(batch["obs"].shape[0], config.minibatch_size, self.generator):
                minibatch = take(batch, index, ("obs", "actions", "log_probs", "advantages"))
                mean, std = self.distribution(minibatch["obs"])
                log_ratio = gaussian_log_prob(minibatch["actions"], mean, std) - minibatch["log_probs"]
                ratio = log_ratio.exp()  # kappa(theta) = pi_theta / pi_theta_old
                entropy = gaussian_entropy(std)
                loss = policy_loss(ratio, minibatch["advantages"], entropy, c, config.clip_eps)
                self.policy_optimizer.zero_grad(set_to_none=True)
                loss.backward()
                self.policy_optimizer.step()
                with torch.no_grad():
                    approx_kl = ((ratio - 1.0) - log_ratio).mean()  # k3 estimator of KL(old || new)
                    clipped = ((ratio - 1.0).abs() > config.clip_eps).float().mean()
                    stats.append(torch.stack([loss.detach(), entropy.detach().mean(), approx_kl, clipped]))
        loss, entropy, approx_kl, clipped = torch.stack(stats).mean(dim=0).tolist()
        return {"policy_loss": loss, "entropy": entropy, "approx_kl": approx_kl, "clip_fraction": clipped}

    def update_value(self, batch: dict[str, torch.Tensor]) -> float:
        """Lines 9-10: K_C epochs of eq. 12, (1/M) sum (V_target - V(s; omega))^2; the mean loss."""
        config = self.config
        losses = []
        for _ in range(config.value_epochs):
            for index in minibatches(batch["obs"].shape[0], config.minibatch_size, self.generator):
                minibatch = take(batch, index, ("obs", "targets"))
                values = mixed_forward(self.value_net, minibatch["obs"], config.precision).squeeze(-1)
                loss = (minibatch["targets"] - values).pow(2).mean()
                self.value_optimizer.zero_grad(set_to_none=True)
                loss.backward()
                self.value_optimizer.step()
                losses.append(loss.detach())
        return torch.stack(losses).mean().item()

    def policy(self) -> GaussianPolicy:
        """The trained policy; a constant sigma (BL, or ILDDE's sigma at the end) is stored as a number."""
        if self.config.std == "fixed":
            constant = self.config.fixed_std
        elif self.config.std == "linear_decay":
            constant = linear_decay_std(self.iterations, self.config)
        else:
            constant = None
        return GaussianPolicy(
            obs_dim=self.env.observation_dim,
            hidden_size=self.config.hidden_size,
            action_scale=self.action_scale,
            constant_std=constant,
            action=self.config.eval_action,
            min_std=self.std_floor() if constant is None else None,
            mean_net=self.mean_net,
            std_net=self.std_net,
        )


@register_policy("ppo_de")
class GaussianPolicy(Policy):
    """a ~ N(mu(s), sigma(s)^2) (end of sec. 4.4), or a = mu(s) with ``action="mean"``.

    sigma is the sigma network, or ``constant_std`` when the variant has none (BL, ILDDE); a
    ``min_std`` (the last stage's floor, ``Config.sigma_floor``) bounds the network's sigma below.
    """

    action_kind = "continuous"

    def __init__(
        self,
        obs_dim: int,
        hidden_size: int,
        action_scale: float,
        constant_std: float | None,
        action: str = "sample",
        mean_net: nn.Module | None = None,
        std_net: nn.Module | None = None,
        min_std: float | None = None,
    ) -> None:
        if action not in ("sample", "mean"):
            raise ValueError(f"action must be 'sample' or 'mean', got {action!r}")
        self.obs_dim = obs_dim
        self.hidden_size = hidden_size
        self.action_scale = action_scale
        self.constant_std = constant_std
        self.action = action
        self.min_std = min_std
        if mean_net is None:
            mean_net = make_mean_net(obs_dim, hidden_size, action_scale)
        self.mean_net = copy.deepcopy(mean_net).requires_grad_(False).eval()
        self.std_net = None
        if constant_std is None:
            if std_net is None:
                std_net = make_std_net(obs_dim, hidden_size)
            self.std_net = copy.deepcopy(std_net).requires_grad_(False).eval()

    @torch.no_grad()
    def act(self, obs: torch.Tensor, env: Any, generator: torch.Generator) -> torch.Tensor:
        mean = self.mean_net(obs).squeeze(-1)
        if self.action == "mean":
            return mean
        if self.std_net is None:
            std = self.constant_std
        else:
            std = self.std_net(obs).squeeze(-1)
            if self.min_std is not None:
                std = std.clamp_min(self.min_std)
        return mean + std * torch.randn(mean.shape, generator=generator)

    def config_dict(self) -> dict[str, Any]:
        return {
            "obs_dim": self.obs_dim,
            "hidden_size": self.hidden_size,
            "action_scale": self.action_scale,
            "constant_std": self.constant_std,
            "action": self.action,
            "min_std": self.min_std,
        }

    def networks(self) -> dict[str, nn.Module]:
        return {"mean": self.mean_net} if self.std_net is None else {"mean": self.mean_net, "std": self.std_net}


def training_env(config: Config) -> TrainingEnv:
    """N = 128 episodes of T = 12 continuous moves, no early stop (sec. 3, 5.1); eq. 9's strict decrease."""
    return TrainingEnv(
        env=EnvConfig(
            horizon=config.horizon, threshold=None, actions="continuous", entropy_tie="zero", boundary=config.boundary
        ),
        num_envs=config.num_trajectories,
    )


def train(env: Any, config: Config, seed: int, record: TrainingRecord) -> GaussianPolicy:
    """Algorithm 1: L iterations (line 2) of :meth:`PPODE.iteration` (lines 3-11); returns pi_theta."""
    run = PPODE(env, config, seed)
    for iteration in range(1, config.iterations + 1):
        record.log(iteration, **run.iteration())
        record.checkpoint(iteration, run.policy)  # validation curve, if the harness asks
        record.advance()
    return run.policy()
