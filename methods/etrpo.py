"""E-TRPO: trust region policy optimisation with an extreme-learning-machine policy.

Liu, Wang, Sun, Wang, Zhang (2018), "Extreme Trust Region Policy Optimization for Active Object
Recognition", IEEE TNNLS 29(6): sec. IV-A (ELM policy), IV-B (Algorithm 1, eq. 3-7, Remark 1),
IV-D (acting with the mean), V-B and Table I (settings).

The policy is pi_theta(a|s) = N(theta^T h(s), sigma^2): h(s) are L = 1000 sigmoid units with fixed
random weights (:class:`aorbench.elm.ELM`), theta the only parameters, sigma fixed. Algorithm 1
makes M passes over N training sequences and one update per sequence: sample one path with
pi_theta_old (line 5), Q by the recursion of line 6, the gradient g of the surrogate (eq. 5), the
natural-gradient direction s = F^-1 g with the Fisher matrix of Remark 1, the largest step that
meets the quadratic KL bound (eq. 7), and a backtracking line search on the surrogate (lines 9-16).
The Fisher matrix is a sum of T outer products of features (rank <= T << L): the direction is
its minimum-norm (pseudo-inverse) solution F^+ g, through a T x T system
(:func:`aorbench.elm.solve_low_rank_pinv`), so an update costs O(T^2 L).

Interpretations (each a ``Config`` field; the report's deviations section lists them, see
:data:`INTERPRETATIONS`): sigma's unit, the ELM weight distribution, theta's initialisation, what
a training sequence is, the number of sequences per pass, the Fisher constant and damping, the
index range of eq. 3's sums, the line search's reference value and bound. Two options that are
not in the paper make the ``batched`` variant: several paths per update and a running baseline.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import torch

from aorbench.elm import (
    ELMGaussianPolicy,
    ELMInit,
    Path,
    TimeBaseline,
    collect_path,
    fisher_quadratic,
    fisher_trace,
    initial_policy,
    log_ratio,
    mean_kl,
    q_values,
    solve_low_rank,
    solve_low_rank_pinv,
)
from aorbench.env import EnvConfig
from aorbench.record import TrainingRecord
from methods import TrainingEnv

PAPER = "Liu et al. 2018, Extreme Trust Region Policy Optimization for Active Object Recognition (IEEE TNNLS)"
REPORT_WORDS = {"hyperparameters": "E-TRPO hyper-parameters (replicates E-TRPO Table I, parameter setting)"}


@dataclass(frozen=True)
class Config:
    """E-TRPO hyper-parameters; defaults are Table I and sec. V-B unless marked unstated."""

    # The ELM policy (sec. IV-A) ----------------------------------------------------------------------
    n_hidden: int = 1000
    """L, the number of hidden sigmoid units (Table I)."""
    elm_init: ELMInit = "uniform"
    """Unstated ("randomly determined according to specified probability distribution", IV-A):
    hidden weights and biases i.i.d. U[-elm_scale, elm_scale] (classic ELM), or N(0, elm_scale^2)."""
    elm_scale: float = 1.0
    """Range (uniform) or std (normal) of the hidden weights and biases."""
    sigma: float = 0.1
    """Standard deviation of the Gaussian policy, in units of ``action_unit``. Table I gives 0.01
    and calls it the variance: std sqrt(0.01) = 0.1 largest moves = 51 joint units (see
    INTERPRETATIONS)."""
    action_unit: Literal["max_move", "joint"] = "max_move"
    """Unstated: the unit of the policy's action. ``max_move``: a = 1 is the largest move
    (512 joint units = 45 degrees), as TRPO implementations normalise actions; ``joint``: raw units."""
    theta_init_std: float = 0.01
    """Unstated ("initialize theta as a random vector", Algorithm 1 line 1): theta ~ N(0, std^2)."""
    test_mode: Literal["mean", "sample"] = "mean"
    """How the trained policy acts: with the mean theta^T h(s) (sec. IV-D) or by sampling."""

    # Algorithm 1 (sec. IV-B, Table I) --------------------------------------------------------------------
    passes: int = 20
    """M, passes ("episodes") over the training sequences (Table I, sec. V-B)."""
    sequences_per_pass: int = 408
    """N, training sequences per pass, one update each (Algorithm 1 line 3). A sequence is one
    episode from a frame drawn uniformly from the training split (see INTERPRETATIONS). 408 = the
    GERMS training tracks of one arm (816 / 2; the default synth has 136 x 3 per arm)."""
    horizon: int = 10
    """T, moves per sequence (sec. V-B)."""
    gamma: float = 1.0
    """Discount factor of Q (Table I)."""
    delta: float = 0.01
    """delta, the bound on the mean KL divergence (eq. 3, Table I)."""
    fisher_solve: Literal["pinv", "damped"] = "pinv"
    """Unstated how s = F^-1 g is solved for the singular F of Remark 1 (rank <= T << L): ``pinv``
    takes the minimum-norm solution s = F^+ g, in F's row space (the natural gradient); ``damped``
    solves (F + lambda I) s = g with lambda = fisher_damping x tr(F) (see INTERPRETATIONS)."""
    fisher_rcond: float = 1e-10
    """``pinv``: eigenvalues of F below this fraction of its largest count as zero (float64 noise)."""
    fisher_damping: float = 1e-3
    """``damped``: lambda = fisher_damping x tr(F) (tr(F) is the sum of its non-zero eigenvalues). Only
    the direction uses it; eq. 7 uses F."""
    max_halvings: int = 10
    """Bound on the halvings of the line search (lines 9-16 loop without one); after it the step
    is rejected (theta = theta_old), as in Schulman's TRPO line search (10 backtracks)."""
    line_search_reference: Literal["previous", "initial"] = "previous"
    """Line 13 accepts beta^(k) when L^(k) > L^(k-1), the previous trial (as written); ``initial``
    compares with L^(0), the surrogate at theta_old (Schulman et al. 2015)."""
    baseline: Literal["none", "running"] = "none"
    """Eq. 5 weights the score by Q itself (``none``). ``running`` subtracts b_t, the running
    mean of Q_t at move t over past sequences (not in the paper; see INTERPRETATIONS)."""
    baseline_rate: float = 0.05
    """Weight of the newest sequence in the running baseline (after the first 1 / rate)."""
    sequences_per_update: int = 1
    """Sequences whose paths form one update: 1 in Algorithm 1 (lines 3-18); more averages g and
    F over several paths, as TRPO's batches do (not in the paper; see INTERPRETATIONS)."""
    log_every: int = 1
    """Passes between rows of the training record (each row averages the passes since the last)."""

    def __post_init__(self) -> None:
        for name in (
            "n_hidden", "passes", "sequences_per_pass", "horizon", "max_halvings", "sequences_per_update", "log_every"
        ):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("elm_scale", "sigma", "delta", "fisher_damping", "fisher_rcond"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if self.theta_init_std < 0:
            raise ValueError(f"theta_init_std must be >= 0, got {self.theta_init_std}")
        if not 0.0 < self.gamma <= 1.0:
            raise ValueError(f"gamma must lie in (0, 1] (sec. IV), got {self.gamma}")
        if not 0.0 < self.baseline_rate <= 1.0:
            raise ValueError(f"baseline_rate must lie in (0, 1], got {self.baseline_rate}")

    def update_sizes(self) -> list[int]:
        """Sequences per update within one pass: N ones in Algorithm 1 (line 3); chunks of
        ``sequences_per_update`` otherwise (the last one smaller when they do not divide N)."""
        full, rest = divmod(self.sequences_per_pass, self.sequences_per_update)
        return [self.sequences_per_update] * full + ([rest] if rest else [])


VARIANTS: dict[str, dict[str, Any]] = {
    "e-trpo": {},
    # Not in the paper: TRPO's usual estimator, 10 paths per update and a baseline (INTERPRETATIONS).
    "batched": {"sequences_per_update": 10, "baseline": "running"},
    # The earlier reading of s = F^-1 g: damped, (F + 1e-3 tr(F) I)^-1 g (INTERPRETATIONS "fisher_solve").
    "damped": {"fisher_solve": "damped"},
}
DEFAULT_VARIANT = "e-trpo"

PROFILE_BUDGETS: dict[str, dict[str, Any]] = {
    "smoke": {"passes": 2, "sequences_per_pass": 20},
    "quick": {"passes": 20, "sequences_per_pass": 100},
}

INTERPRETATIONS: dict[str, str] = {
    "sigma": (
        "Table I sets sigma = 0.01 and calls it the variance of the Gaussian (Remark 1 also calls sigma the "
        "variance, but writes exp(-(a - mu)^2 / 2 sigma^2)). Read as the variance, the standard deviation is "
        "0.1 in the policy's action unit (action_unit = max_move: 0.1 x 512 = 51 joint units, about 4.5 "
        "degrees, a few frames). Read as a std in joint units it would be 0.01 units: a KL of delta = 0.01 "
        "then lets the mean move by 0.0014 units per update, and the policy cannot learn at all."
    ),
    "action_unit": (
        "Unstated. The policy's action is a move in units of the largest move (512 joint units = 45 degrees), "
        "as TRPO implementations normalise the action space to [-1, 1]; the env clips larger moves. KL, "
        "natural gradient and line search do not depend on the unit; sigma and theta's initialisation do."
    ),
    "elm_init": (
        "Unstated distribution of the ELM's hidden weights and biases: U[-1, 1] as in the classic ELM "
        "(Huang et al. 2006). The input is the fused belief (sums to 1), so w^T s + b lies in [-2, 2]."
    ),
    "theta_init_std": (
        "Algorithm 1 line 1 draws theta at random; theta ~ N(0, 0.01^2), so the initial mean moves are a few "
        "tenths of the largest move, nearly the same for every belief."
    ),
    "sequences_per_pass": (
        "Algorithm 1 visits N training sequences per pass, s_0 from the first frame of each. Here a training "
        "sequence is one episode of the training split from a start frame the environment draws uniformly "
        "(the evaluation starts from every frame, not from the first), T moves, N = 408 sequences per pass "
        "(GERMS: 816 training tracks over both arms). The method sees only the environment's declared "
        "interface, so it does not enumerate tracks."
    ),
    "fisher": (
        "Remark 1 states F_ij = 2 / (T sigma^2) sum_{t=0}^{T} h_i h_j and D = 1 / ((T + 1) sigma) sum (dmu)^2, "
        "which disagree with each other and with the KL of two Gaussians. We use the exact Hessian of the mean "
        "KL of eq. 3, F = 1 / (T sigma^2) sum_t h(s_t) h(s_t)^T, checked against a numerical Hessian in the tests."
    ),
    "sums": (
        "Eq. 3 and Algorithm 1 sum over t = 0..T with 1/(T + 1), but a path of T moves has T state-action "
        "pairs (s_T has no action). The sums run over the T pairs t = 0..T-1 with 1/T; Q_t is the reward-to-go "
        "of line 6 with Q_{T-1} = r_{T-1}, where r_t is the reward of move a_t (sec. IV-C)."
    ),
    "fisher_solve": (
        "F has rank <= T << L and is singular, so s = F^-1 g (Remark 1) needs a reading. Default: the "
        "minimum-norm solution s = F^+ g (the pseudo-inverse natural gradient; g = H^T u lies in F's row space, "
        "so F s = g holds exactly), in O(T^2 L) through a T x T eigen-solve; eigenvalues below 1e-10 of the "
        "largest count as zero. The earlier reading, 'damped' (F + lambda I) s = g with lambda = 1e-3 tr(F), "
        "let the damping set the direction: 3-8 of the 10 non-zero eigenvalues fell below lambda and the "
        "direction's cosine with F^+ g was 0.0003-0.43 on test paths, so it was closer to the plain gradient "
        "than to the natural one. Eq. 7 uses the undamped F either way, so the full step meets the quadratic "
        "(here exact) KL bound with equality. The natural gradient learns worse here: eq. 3's KL is measured on "
        "the path's T states only, and the minimum-norm F^+ g moves those T means exactly as the weighted "
        "advantages ask while theta grows without bound elsewhere (|theta| 380-420 after 2,000 sequences, "
        "against 0.7-0.8 damped). At CI size (24-object synth, T = 5, 2,000 sequences, seeds 0 and 1) k = 5 "
        "test accuracy was 0.594 and 0.566 with F^+ g, 0.658 and 0.672 damped, random 0.627. The 'damped' "
        "variant keeps the old reading beside the paper's."
    ),
    "line_search": (
        "Lines 9-16 halve beta from beta_max until L^(k) > L^(k-1) (as written; 'initial' compares with "
        "L^(0) as Schulman et al. do), with no bound. Bounded here by max_halvings = 10 (Schulman's "
        "TRPO); if no trial is accepted theta stays theta_old. A zero gradient (all Q = 0) makes no update."
    ),
    "sequences_per_update": (
        "Algorithm 1 updates after every single path of T = 10 moves, and eq. 7 always takes the full KL "
        "step, so each update moves the policy by the same amount whatever the evidence. On the synth data "
        "this makes the paper's E-TRPO a near random walk of theta whose mean often drifts until the moves "
        "saturate at +-512 (in either direction, seed-dependent). Default: the paper's one path; the "
        "'batched' variant averages g and F over 10 paths per update (as TRPO's batches do) and subtracts "
        "the running baseline: it follows the reward gradient, slowly at sigma = 0.1."
    ),
    "baseline": (
        "Eq. 5 weights the score by Q itself (default). The 'batched' variant subtracts b_t, the running mean "
        "of Q_t at move t over past sequences (cumulative for the first 20, then weight 0.05): state-"
        "independent, so the gradient stays unbiased; without it a normalised step carries little more than "
        "the sign of sum_t Q_t (a_t - mu_t)."
    ),
    "evaluation_start": (
        "Deviation from the paper's protocol: sec. V-C's fig. 3 starts each test episode at the first frame of "
        "each test video ('the case when the number is zero corresponds to recognizing the objects using the "
        "first frame of the test video instance'), and Algorithm 1 extracts s_0 from the first frame of each "
        "training sequence. The common protocol of this suite evaluates every method from every frame of every "
        "test track (or a seeded subsample), so E-TRPO's accuracies are averages over all starting views, not "
        "over the videos' first frames (training also starts from uniformly drawn frames, see "
        "sequences_per_pass). The evaluator's first-frame start option (where "
        "available) gives the paper's protocol."
    ),
    "training_env": (
        "Training and evaluation take the nearest available pose for targets beyond the track (IV-D), no "
        "early stop (T = 10 moves always) and the reward of sec. IV-C with H_t <= H_{t-1} rewarded +1."
    ),
}


def training_env(config: Config) -> TrainingEnv:
    """One episode at a time (Algorithm 1 follows one sequence per update), T = 10 continuous moves,
    no early stop, sec. IV-C's reward with the <= tie rule."""
    return TrainingEnv(
        env=EnvConfig(horizon=config.horizon, threshold=None, actions="continuous", entropy_tie="positive"),
        num_envs=1,
    )


# Equations ---------------------------------------------------------------------------------------------
def gradient_coefficients(path: Path, q: torch.Tensor, sigma: float) -> torch.Tensor:
    """u with g = H^T u (eq. 5): g = (1/T) sum_t Q_t / pi_old(a_t|s_t) d pi(a_t|s_t) / d theta
    = (1/T) sum_t Q_t (a_t - theta_old^T h_t) / sigma^2 h_t (Remark 1's derivative of pi)."""
    return q * (path.actions - path.means) / (path.length * sigma**2)


def fisher_coefficients(path: Path, sigma: float) -> torch.Tensor:
    """c with F = sum_t c_t h_t h_t^T: the Hessian of the mean KL (eq. 3), c_t = 1 / (T sigma^2)."""
    return torch.full((path.length,), 1.0 / (path.length * sigma**2), dtype=torch.float64)


def natural_direction(path: Path, u: torch.Tensor, sigma: float, damping: float) -> torch.Tensor:
    """s = (F + lambda I)^-1 g with g = H^T u, lambda = damping x tr(F) (F s = g, damped)."""
    c = fisher_coefficients(path, sigma)
    return solve_low_rank(path.features, c, u, damping * fisher_trace(path.features, c))


def pinv_natural_direction(path: Path, u: torch.Tensor, sigma: float, rcond: float) -> torch.Tensor:
    """s = F^+ g with g = H^T u: the minimum-norm natural gradient (Remark 1's F is singular)."""
    return solve_low_rank_pinv(path.features, fisher_coefficients(path, sigma), u, rcond)


def step_direction(path: Path, u: torch.Tensor, config: Config) -> torch.Tensor:
    """The direction s of line 8 by ``config.fisher_solve``: F^+ g (default) or (F + lambda I)^-1 g."""
    if config.fisher_solve == "pinv":
        return pinv_natural_direction(path, u, config.sigma, config.fisher_rcond)
    return natural_direction(path, u, config.sigma, config.fisher_damping)


def max_step(path: Path, direction: torch.Tensor, sigma: float, delta: float) -> float:
    """Eq. 7: beta_max = sqrt(2 delta / s^T F s), so that 1/2 beta^2 s^T F s = delta (eq. 6)."""
    curvature = float(fisher_quadratic(path.features, fisher_coefficients(path, sigma), direction))
    return math.sqrt(2.0 * delta / curvature) if curvature > 0 else 0.0


def surrogate(path: Path, q: torch.Tensor, mean_new: torch.Tensor, sigma: float) -> float:
    """L_theta of eq. 3 (Algorithm 1 line 12): (1/T) sum_t pi_theta(a_t|s_t) / pi_old(a_t|s_t) Q_t."""
    return float((log_ratio(path.actions, path.means, mean_new, sigma).exp() * q).mean())


def line_search(
    surrogate_at: Callable[[float], float], initial: float, beta_max: float, max_halvings: int, reference: str
) -> tuple[float, int]:
    """Algorithm 1 lines 9-16: beta^(k) = 0.5^(k-1) beta_max for k = 1, 2, ... until
    L^(k) > L^(k-1) (``reference="previous"``) or > L^(0) (``"initial"``); ``initial`` is L^(0).

    ``surrogate_at(beta)`` gives L at theta_old + beta s. Returns (beta^(k), k) for the first
    accepted k, or (0.0, max_halvings) when none of the ``max_halvings`` trials is accepted.
    """
    previous = initial
    for k in range(1, max_halvings + 1):
        beta = 0.5 ** (k - 1) * beta_max  # line 10
        value = surrogate_at(beta)  # lines 11-12
        if value > (previous if reference == "previous" else initial):  # line 13
            return beta, k
        previous = value
    return 0.0, max_halvings


@dataclass(frozen=True)
class Update:
    """The outcome of one natural-gradient update (Algorithm 1 lines 4-17)."""

    theta: torch.Tensor
    beta: float
    """The accepted step size (0: rejected or zero gradient)."""
    beta_max: float
    halvings: int
    """k of the accepted trial (or the number tried)."""
    kl: float
    """Mean KL between pi_theta_old and the new policy on the path's states (exact)."""
    gain: float
    """L^(k) - L^(0): the surrogate's improvement."""


def update(path: Path, q: torch.Tensor, theta_old: torch.Tensor, config: Config) -> Update:
    """Algorithm 1 lines 7-17 on one path with its Q values (line 6): eq. 5, s = F^-1 g, eq. 7,
    line search. Returns theta_old unchanged when the gradient is zero (every Q = 0)."""
    sigma = config.sigma
    initial = float(q.mean())  # line 7: L^(0) = (1/T) sum_t Q_t
    u = gradient_coefficients(path, q, sigma)  # eq. 5: g = H^T u
    if not bool(u.abs().max() > 0):
        return Update(theta_old, 0.0, 0.0, 0, 0.0, 0.0)
    direction = step_direction(path, u, config)  # s = F^-1 g (F^+ g: Config.fisher_solve)
    beta_max = max_step(path, direction, sigma, config.delta)  # line 8: eq. 7
    mean_step = path.features @ direction  # d mu_t per unit beta: each trial costs O(T)

    def surrogate_at(beta: float) -> float:
        return surrogate(path, q, path.means + beta * mean_step, sigma)

    beta, k = line_search(surrogate_at, initial, beta_max, config.max_halvings, config.line_search_reference)
    if beta == 0.0:
        return Update(theta_old, 0.0, beta_max, k, 0.0, 0.0)
    new_means = path.means + beta * mean_step
    return Update(
        theta=theta_old + beta * direction,  # line 11 / 17
        beta=beta,
        beta_max=beta_max,
        halvings=k,
        kl=float(mean_kl(path.means, new_means, sigma)),
        gain=surrogate(path, q, new_means, sigma) - initial,
    )


# Algorithm 1 --------------------------------------------------------------------------------------------
def train(env: Any, config: Config, seed: int, record: TrainingRecord) -> ELMGaussianPolicy:
    """Algorithm 1: M passes of N sequences, one update per ``sequences_per_update`` of them (1 in
    the paper); logs the average reward per move of every pass (fig. 2)."""
    if env.action_kind != "continuous":
        raise ValueError("E-TRPO needs a continuous action space")
    generator = torch.Generator().manual_seed(seed)
    policy = initial_policy(env, config, generator)  # line 1
    baseline = TimeBaseline(config.horizon, config.baseline_rate) if config.baseline == "running" else None
    rows: list[list[float]] = []
    for episode in range(1, config.passes + 1):  # line 2
        for size in config.update_sizes():  # line 3 (size 1 in the paper)
            # Lines 4-6: theta_old = theta; a path of pi_theta_old per sequence and its Q values.
            paths = [collect_path(env, policy, generator) for _ in range(size)]
            qs = [q_values(path.rewards, config.gamma) for path in paths]
            if baseline is not None:
                advantages = [q - baseline(q.shape[0]) for q in qs]
                for q in qs:
                    baseline.update(q)
                qs = advantages
            result = update(Path.concatenate(paths), torch.cat(qs), policy.theta, config)  # lines 7-16
            policy.theta = result.theta  # line 17
            for path in paths:
                accepted = float(result.beta > 0)
                rows.append([float(path.rewards.mean()), float(path.rewards.sum()), accepted, result.kl, result.gain])
            record.advance(len(paths))
        if episode % config.log_every == 0 or episode == config.passes:
            reward, episode_return, accepted, kl, gain = torch.tensor(rows).mean(dim=0).tolist()
            record.log(
                episode,
                average_reward=reward,
                episode_return=episode_return,
                accepted=accepted,
                kl=kl,
                surrogate_gain=gain,
                theta_norm=float(policy.theta.norm()),
            )
            record.checkpoint(episode, lambda: policy)  # validation curve, if the harness asks
            rows.clear()
    return policy  # line 20
