"""One PPO-DE iteration (Algorithm 1 lines 3-11) beside a plain-torch reference of the same work.

The work: 12 rollout steps of 128 trajectories on the vectorised environment (136 objects), the
value network on the 13 x 128 observations, GAE (eq. 11) and the value targets, one policy epoch
(12 minibatches of 128: the mean and sigma networks, eq. 10, Adam) and ten value epochs (120
minibatches of 128, eq. 12, Adam), all networks 136-1024-1 in fp32. The reference writes this
out as plain torch with no library pieces besides the environment, so the ratio of the two
groups' times is the cost of the method's structure (rollout storage, configurable sigma,
statistics for the training record).

Compare the two tests' minimum times (the machine is shared; the minimum is the least disturbed).
Measured on the shared 2-core development machine at a load average of 8-11, one thread:
reference min 1.65 s, method min 1.68 s (ratio 1.02; medians 1.69 and 2.03 as the load moved);
10 iterations of each, interleaved in one process: ratio 1.05. On an idle core the reference
takes 75-170 ms; the ratio is what this benchmark is for.

Where the method's time goes (10 iterations timed by phase, and torch.profiler over 3):

    value epochs (120 minibatches of eq. 12)      75%
    policy epoch (12 minibatches of eq. 10)       15%
    rollout (12 env steps + mu and sigma nets)     7%
    V on the 13 x 128 states, GAE, targets         3%

By operation: 65% is matrix products (addmm and mm: the forward pass and weight gradient of the
136 x 1024 first layers; the 1024 x 1 second layers are cheap), 12% fused Adam steps, 2-3% the
minibatch gathers, and the rest elementwise work (ReLU and its backward, exp, pow, sums) and
autograd bookkeeping. The environment (gathers, fusion, searchsorted) is about 2%. The method adds
to the reference only the training record's statistics (approximate KL, clip fraction, losses:
a few small reductions per minibatch) and the rollout storage's copies, both well under 5%.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import torch
from torch import nn

from aorbench.dataset import BeliefDataset
from aorbench.env import ViewpointPlanningVecEnv
from aorbench.nn import set_threads
from aorbench.tracks import TrackSet
from methods import ppo_de

N_OBJECTS = 136


def random_tracks(n_objects: int = N_OBJECTS, tracks_per_object: int = 2, frames: int = 150) -> TrackSet:
    """A GERMS-shaped train split with random beliefs: the environment's cost does not depend on them."""
    rng = np.random.default_rng(0)
    n_tracks = n_objects * tracks_per_object
    track = np.repeat(np.arange(n_tracks), frames)
    positions = np.cumsum(rng.uniform(5.0, 20.0, (n_tracks, frames)), axis=1).ravel()
    table = pd.DataFrame(
        {
            "track": track,
            "frame": np.tile(np.arange(frames), n_tracks),
            "position": positions,
            "label": track % n_objects,
            "arm": "left",
            "split": "train",
        }
    )
    beliefs = rng.dirichlet(np.full(n_objects, 0.1), n_tracks * frames).astype(np.float32)
    return TrackSet.from_dataset(BeliefDataset(table, beliefs / beliefs.sum(1, keepdims=True)), "left", "train")


@pytest.fixture(scope="module")
def tracks() -> TrackSet:
    set_threads(1)
    return random_tracks()


def make_env(tracks: TrackSet, config: ppo_de.Config) -> ViewpointPlanningVecEnv:
    spec = ppo_de.training_env(config)
    return ViewpointPlanningVecEnv(tracks, spec.env, spec.num_envs, seed=0)


class ReferenceIteration:
    """The same iteration in plain torch: three nn.Sequential networks, fused Adam, inline losses."""

    def __init__(self, env: ViewpointPlanningVecEnv, seed: int = 0) -> None:
        torch.manual_seed(seed)
        d, h = env.observation_dim, 1024
        self.env = env
        self.mean = nn.Sequential(nn.Linear(d, h), nn.ReLU(), nn.Linear(h, 1), nn.Tanh())
        self.std = nn.Sequential(nn.Linear(d, h), nn.ReLU(), nn.Linear(h, 1), nn.Softplus())
        self.value = nn.Sequential(nn.Linear(d, h), nn.ReLU(), nn.Linear(h, 1))
        self.pi_opt = torch.optim.Adam([*self.mean.parameters(), *self.std.parameters()], lr=1e-4, fused=True)
        self.v_opt = torch.optim.Adam(self.value.parameters(), lr=2e-4, fused=True)
        self.generator = torch.Generator().manual_seed(seed)

    def __call__(self) -> None:
        env, g = self.env, self.generator
        T, N, gamma, lam, eps, c = 12, env.num_envs, 0.96, 0.95, 0.2, 0.3
        obs = torch.zeros(T + 1, N, env.observation_dim)
        actions, log_probs, rewards = torch.zeros(T, N), torch.zeros(T, N), torch.zeros(T, N)
        obs[0] = env.reset()
        with torch.no_grad():
            for t in range(T):
                mu, sigma = self.mean(obs[t]).squeeze(-1) * 512.0, self.std(obs[t]).squeeze(-1)
                a = mu + sigma * torch.randn(N, generator=g)
                log_probs[t] = -0.5 * ((a - mu) / sigma) ** 2 - sigma.log() - 0.9189385
                step = env.step(a)
                actions[t], rewards[t], obs[t + 1] = a, step.reward, step.obs
            values = self.value(obs).squeeze(-1)
            adv, ret = torch.zeros(T, N), torch.zeros(T, N)
            last_adv, last_ret = torch.zeros(N), values[T]
            for t in reversed(range(T)):
                delta = rewards[t] + gamma * values[t + 1] - values[t]
                last_adv = delta + gamma * lam * last_adv
                last_ret = rewards[t] + gamma * last_ret
                adv[t], ret[t] = last_adv, last_ret
        b_obs, b_act, b_logp = obs[:-1].reshape(T * N, -1), actions.reshape(-1), log_probs.reshape(-1)
        b_adv, b_ret = adv.reshape(-1), ret.reshape(-1)
        for index in torch.randperm(T * N, generator=g).split(128):
            mu, sigma = self.mean(b_obs[index]).squeeze(-1) * 512.0, self.std(b_obs[index]).squeeze(-1)
            ratio = (-0.5 * ((b_act[index] - mu) / sigma) ** 2 - sigma.log() - 0.9189385 - b_logp[index]).exp()
            surrogate = torch.min(ratio * b_adv[index], ratio.clamp(1 - eps, 1 + eps) * b_adv[index])
            loss = -(surrogate + c * (sigma.log() + 1.4189385)).mean()
            self.pi_opt.zero_grad()
            loss.backward()
            self.pi_opt.step()
        for _ in range(10):
            for index in torch.randperm(T * N, generator=g).split(128):
                loss = (b_ret[index] - self.value(b_obs[index]).squeeze(-1)).pow(2).mean()
                self.v_opt.zero_grad()
                loss.backward()
                self.v_opt.step()


@pytest.mark.benchmark(group="ppo-de-iteration")
def test_reference_iteration(benchmark, tracks):
    iteration = ReferenceIteration(make_env(tracks, ppo_de.Config()))
    iteration()  # warm up (first-call allocations)
    benchmark.extra_info["role"] = "reference"
    benchmark.pedantic(iteration, rounds=15, warmup_rounds=1)


@pytest.mark.benchmark(group="ppo-de-iteration")
def test_ppo_de_iteration(benchmark, tracks):
    config = ppo_de.Config()
    run = ppo_de.PPODE(make_env(tracks, config), config, seed=0)
    run.iteration()
    benchmark.pedantic(run.iteration, rounds=15, warmup_rounds=1)


@pytest.mark.benchmark(group="ppo-de-iteration-precision")
@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_ppo_de_iteration_by_precision(benchmark, tracks, precision):
    """One PPO-DE iteration with the hidden layers in fp32 (the reference) or bf16 autocast."""
    config = ppo_de.Config(precision=precision)
    run = ppo_de.PPODE(make_env(tracks, config), config, seed=0)
    run.iteration()
    if precision == "fp32":
        benchmark.extra_info["role"] = "reference"
    benchmark.pedantic(run.iteration, rounds=15, warmup_rounds=1)
