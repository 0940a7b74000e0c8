"""The machine unit: one fp32 Adam update of a 136-1024-1 network on a minibatch of 128 (PPO-DE's
value network, sec. 5.1), one torch thread.

Absolute times on shared machines drift by 30-50% between runs; every benchmark of the suite is
also reported in the report's performance table as a multiple of this unit, measured in the same
run, so two runs can be compared by their ratios. (Benchmarks with a natural reference, e.g. a
plain-torch PPO iteration or a plain TD3 step, also get a ratio to that reference.)
"""

from __future__ import annotations

import pytest
import torch

from aorbench.nn import adam, mlp, set_threads


@pytest.mark.benchmark(group="machine-unit")
def test_machine_unit(benchmark):
    set_threads(1)
    generator = torch.Generator().manual_seed(0)
    network = mlp((136, 1024, 1))
    optimizer = adam(network.parameters(), 2e-4)
    states = torch.rand(128, 136, generator=generator)
    targets = torch.rand(128, generator=generator)

    def update():
        loss = (network(states).squeeze(-1) - targets).pow(2).mean()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()

    benchmark.extra_info["role"] = "machine_unit"
    benchmark.pedantic(update, rounds=200, warmup_rounds=10)
