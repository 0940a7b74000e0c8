"""fp32 against bf16 autocast for the papers' network shapes, on this CPU.

bf16 pays only where the CPU has bf16 matrix units (AMX or AVX512-BF16); ``extra_info`` records
whether this one does. The methods' own steps in both precisions are in test_td3_perf.py
(``td3-step-precision``) and test_ppo_perf.py (``ppo-de-iteration-precision``).

Measured (one thread, idle, medians):

- AMD EPYC (neither unit): bf16 about 10x slower than fp32. Again 2026-12-17 on a 2-core AMD
  EPYC with AVX2 only, under load (minimum times): 136-1024-1 2.5 ms fp32, 33 ms bf16 (13x
  slower); 137-512-512-1 5.7 ms fp32, 178 ms bf16 (31x slower).
- Intel Xeon with AMX: a bare 128 x 512 x 512 product 420 us fp32, 101 us bf16 (4.2x), but a
  512 x 512 Linear under autocast only 1.65x faster (it casts input, weight and bias on every
  call: 45 us per 512 x 512 weight). Forward and backward: 137-512-512-1 critic 3.3 -> 2.1 ms,
  136-1024-1 PPO network 1.18 -> 1.04 ms. Whole steps: a TD3-VTM update 12.4 -> 10.4 ms (1.2x;
  the products' time fell from 357 to 148 ms per 50 steps, the casts added 73 ms), a PPO-DE
  iteration 264 -> 270 ms (no gain: at batch 128 its one 136 x 1024 product per pass is too
  small for the casts to pay). So fp32 stays the default.
"""

from __future__ import annotations

import pytest
import torch

from aorbench.nn import autocast, bf16_matrix_units, mlp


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
    units = bf16_matrix_units()
    benchmark.extra_info["amx_bf16"] = "amx_bf16" in units
    benchmark.extra_info["avx512_bf16"] = "avx512_bf16" in units
