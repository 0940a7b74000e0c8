"""Network pieces shared by every method: MLPs, soft target updates, the optimiser, threads."""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Sequence

import torch
from torch import nn


def mlp(sizes: Sequence[int], activation: type[nn.Module] = nn.ReLU, output: nn.Module | None = None) -> nn.Sequential:
    """Fully connected layers ``sizes[0] -> ... -> sizes[-1]``, ``activation`` between them,
    and an optional ``output`` module after the last layer (e.g. tanh)."""
    if len(sizes) < 2:
        raise ValueError(f"an MLP needs at least input and output sizes, got {sizes}")
    layers: list[nn.Module] = []
    for index, (fan_in, fan_out) in enumerate(itertools.pairwise(sizes)):
        layers.append(nn.Linear(fan_in, fan_out))
        if index < len(sizes) - 2:
            layers.append(activation())
    if output is not None:
        layers.append(output)
    return nn.Sequential(*layers)


class Scale(nn.Module):
    """Multiply by a constant: tanh x 512 maps to moves in [-45, 45] degrees (TD3 4.2.1, PPO 5.1)."""

    def __init__(self, factor: float) -> None:
        super().__init__()
        self.factor = factor

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.factor


@torch.no_grad()
def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    """theta- <- tau theta + (1 - tau) theta- (TD3 Algorithm 1 lines 18-19), in one fused op."""
    target_params = list(target.parameters())
    torch._foreach_lerp_(target_params, list(source.parameters()), tau)


def adam(params: Iterable[torch.nn.Parameter], lr: float) -> torch.optim.Adam:
    """Adam with the fused CPU kernel: a third of a small network's update is the optimiser."""
    return torch.optim.Adam(params, lr=lr, fused=True)


def set_threads(n: int = 1) -> None:
    """One intra-op thread per worker process: two threads per process are 2-5x slower here
    when another process holds the other core."""
    torch.set_num_threads(n)


PRECISIONS = ("fp32", "bf16")
"""Precisions of a network method's training arithmetic (the ``precision`` config field)."""


BF16_CPU_FLAGS = ("amx_bf16", "avx512_bf16")
"""The /proc/cpuinfo flags of CPU units that run bf16 products natively (Intel AMX, AVX512-BF16)."""


def bf16_matrix_units(cpuinfo: str = "/proc/cpuinfo") -> tuple[str, ...]:
    """Which of :data:`BF16_CPU_FLAGS` this CPU has (empty: bf16 autocast will not pay here).

    Only a detection: the grid does not switch precision by itself. Measured 2026-12-17 on an AMD
    EPYC with AVX2 only (neither flag; benchmarks/perf/test_precision_perf.py), a 136-1024-1
    forward and backward at batch 128 was ~13x slower in bf16 autocast than in fp32, the
    137-512-512-1 critic ~30x slower; on a Xeon with AMX, 1.1-1.6x faster (see that file).
    """
    try:
        with open(cpuinfo) as handle:
            for line in handle:
                if line.startswith("flags"):
                    flags = set(line.split(":", 1)[1].split())
                    return tuple(flag for flag in BF16_CPU_FLAGS if flag in flags)
    except OSError:
        pass
    return ()


def autocast(precision: str):
    """Network arithmetic in ``precision``: "fp32" (default) or "bf16" autocast on the CPU.

    The weights, the optimiser state and every loss stay fp32 (autocast's master-weight scheme).
    It pays only on CPUs with bf16 matrix units (AMX, AVX512-BF16): on AMD EPYC machines, which
    have neither, a 136-512-512-1 forward and backward at batch 128 measured ~10x slower in bf16
    than in fp32 (benchmarks/perf/test_precision_perf.py records which units a CPU has).
    """
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be 'fp32' or 'bf16', got {precision!r}")
    return torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision == "bf16")


def mixed_forward(network: nn.Sequential, x: torch.Tensor, precision: str) -> torch.Tensor:
    """``network(x)`` with the hidden layers in ``precision`` and the output layer in fp32.

    The output layer is a 1-wide product, nothing to gain, and in bf16 (8 significant bits) a
    tanh x 512 mean would be rounded to ~2 joint units: a Gaussian log-probability with sigma = 0.1
    (PPO-DE's BL) or a TD target would be noise. The result is always fp32.
    """
    if precision == "fp32":
        return network(x)
    last = max(index for index, layer in enumerate(network) if isinstance(layer, nn.Linear))
    with autocast(precision):
        for layer in network[:last]:
            x = layer(x)
    x = x.float()
    for layer in network[last:]:
        x = layer(x)
    return x
