"""Speed of the replay library and of one TD3-VTM training step beside plain TD3.

Run with ``pytest benchmarks/perf/test_td3_perf.py --benchmark-enable --benchmark-json=OUT`` (one
torch thread). Each group's table shows the ratio to its fastest member in parentheses: in
``td3-step``, TD3-VTM (prioritized replay, eq. 7-12) against plain TD3 with uniform replay, same
networks (sec. 4.2.1), same batch N = 128; the budget is at most 1.3x. On a shared machine the
paired benchmark's ``ratio`` (extra_info in OUT) is the figure to read.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
import torch

from aorbench.replay import PrioritizedReplay, SumTree

LEAVES = 1_000_000
BATCH = 128


@pytest.mark.benchmark(group="sum-tree")
def test_sum_tree_sample_and_update_at_1e6_leaves(benchmark):
    tree = SumTree(LEAVES)
    tree.update(np.arange(LEAVES), np.random.default_rng(0).random(LEAVES))
    generator = torch.Generator().manual_seed(0)
    priorities = np.random.default_rng(1).random(BATCH)

    def sample_and_update():
        tree.update(tree.sample(BATCH, generator), priorities)

    benchmark(sample_and_update)


@pytest.mark.benchmark(group="sum-tree")
def test_prioritized_replay_sample_and_update_priorities_at_1e6(benchmark):
    spec = {"obs": ((136,), torch.float32), "reward": ((), torch.float32)}
    replay = PrioritizedReplay(LEAVES, spec)
    for _ in range(LEAVES // 100_000):
        replay.extend({"obs": torch.rand(100_000, 136), "reward": torch.rand(100_000)})
    generator = torch.Generator().manual_seed(0)
    td_error = torch.rand(BATCH)

    def sample_and_update():
        sample = replay.sample(BATCH, generator)
        replay.update_priorities(sample.indices, td_error)

    benchmark(sample_and_update)


@pytest.mark.benchmark(group="td3-step")
@pytest.mark.parametrize("variant", ["uniform", "ours"], ids=["plain-TD3-uniform", "TD3-VTM"])
def test_one_training_step(benchmark, filled_td3_vtm, variant):
    """One move of one episode, its storage, one minibatch sample and one update (Algorithm 1)."""
    if variant == "uniform":
        benchmark.extra_info["role"] = "reference"
    benchmark.pedantic(filled_td3_vtm(variant).iteration, rounds=150, warmup_rounds=10)


@pytest.mark.benchmark(group="td3-step-paired")
def test_td3_vtm_step_over_plain_td3_step(benchmark, filled_td3_vtm):
    """Both steps alternately, so that a load that varies over time (a shared machine) hits both
    alike: ``ratio`` in extra_info (``--benchmark-json``) is the TD3-VTM time over the plain time."""
    plain, vtm = filled_td3_vtm("uniform"), filled_td3_vtm("ours")
    seconds = {"plain": 0.0, "vtm": 0.0, "steps": 0}

    def both():
        start = time.perf_counter()
        plain.iteration()
        middle = time.perf_counter()
        vtm.iteration()
        seconds["plain"] += middle - start
        seconds["vtm"] += time.perf_counter() - middle
        seconds["steps"] += 1

    benchmark.pedantic(both, rounds=200, warmup_rounds=10)
    ratio = seconds["vtm"] / seconds["plain"]
    per_step = {f"{name}_ms": 1e3 * seconds[name] / seconds["steps"] for name in ("plain", "vtm")}
    benchmark.extra_info.update(ratio=ratio, **per_step)


@pytest.mark.benchmark(group="td3-step-precision")
@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_td3_vtm_step_by_precision(benchmark, filled_td3_vtm, precision):
    """One TD3-VTM step with the updates' hidden layers in fp32 (the reference) or bf16 autocast."""
    if precision == "fp32":
        benchmark.extra_info["role"] = "reference"
    benchmark.pedantic(filled_td3_vtm("ours", precision).iteration, rounds=150, warmup_rounds=10)
