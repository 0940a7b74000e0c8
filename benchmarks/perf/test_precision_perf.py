"""fp32 against bf16 autocast for the papers' network shapes, on this CPU.

bf16 pays only where the CPU has bf16 matrix units (AMX or AVX512-BF16); ``extra_info`` records
whether this one does. Compare the two rows of a run: on the development machines (AMD EPYC,
neither unit) bf16 measured ~10x slower, so fp32 stays the default everywhere.
"""

from __future__ import annotations

import pytest
import torch

from aorbench.nn import autocast, mlp


def cpu_flags() -> set[str]:
    try:
        with open("/proc/cpuinfo") as handle:
            for line in handle:
                if line.startswith("flags"):
                    return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


@pytest.mark.parametrize("precision", ["fp32", "bf16"])
@pytest.mark.parametrize("sizes", [(137, 512, 512, 1), (136, 1024, 1)], ids=["td3-critic", "ppo-net"])
def test_forward_backward(benchmark, precision, sizes):
    torch.set_num_threads(1)
    torch.manual_seed(0)
    network = mlp(list(sizes))
    batch = torch.randn(128, sizes[0])

    def forward_backward():
        with autocast(precision):
            loss = network(batch).float().square().mean()
        loss.backward()

    benchmark(forward_backward)
    flags = cpu_flags()
    benchmark.extra_info["amx_bf16"] = "amx_bf16" in flags
    benchmark.extra_info["avx512_bf16"] = "avx512_bf16" in flags
