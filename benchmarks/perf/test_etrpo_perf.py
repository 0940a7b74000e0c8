"""One E-TRPO update (Algorithm 1 lines 6-17) at the paper's size: L = 1000 hidden units, T = 10.

A full run makes M x N = 20 x 408 of them per arm; through the T x T system of the low-rank Fisher
matrix (Woodbury) one costs about half a millisecond on one core (0.48 ms measured), where a single
dense 1000 x 1000 Cholesky factorisation of F + lambda I alone takes ~25 ms.
"""

from __future__ import annotations

import torch

from aorbench.elm import ELM, Path, q_values
from methods import etrpo


def paper_sized_path() -> tuple[Path, torch.Tensor, torch.Tensor]:
    generator = torch.Generator().manual_seed(0)
    config = etrpo.Config()
    elm = ELM.random(136, config.n_hidden, config.elm_init, config.elm_scale, generator)
    beliefs = torch.softmax(4.0 * torch.randn(config.horizon, 136, generator=generator), dim=1)
    features = elm(beliefs)
    theta = config.theta_init_std * torch.randn(config.n_hidden, generator=generator, dtype=torch.float64)
    means = features @ theta
    actions = means + config.sigma * torch.randn(config.horizon, generator=generator, dtype=torch.float64)
    rewards = torch.randint(-1, 2, (config.horizon,), generator=generator).to(torch.float64)
    path = Path(features, actions, means, rewards)
    return path, q_values(rewards, config.gamma), theta


def test_one_etrpo_update(benchmark):
    torch.set_num_threads(1)
    path, q, theta = paper_sized_path()
    config = etrpo.Config()
    result = benchmark(etrpo.update, path, q, theta, config)
    assert result.beta > 0 and result.kl <= config.delta * (1 + 1e-9)
