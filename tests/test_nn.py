"""Shared network pieces: the mixed-precision forward of the methods' ``precision`` field."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from aorbench.nn import Scale, bf16_matrix_units, mixed_forward, mlp


def network() -> nn.Sequential:
    torch.manual_seed(0)
    return mlp([136, 256, 256, 1], output=nn.Sequential(nn.Tanh(), Scale(512.0)))


def test_fp32_is_the_plain_forward():
    net, x = network(), torch.rand(32, 136)
    assert torch.equal(mixed_forward(net, x, "fp32"), net(x))


def test_bf16_runs_the_hidden_layers_in_bf16_and_returns_fp32():
    net, x = network(), torch.rand(32, 136)
    out = mixed_forward(net, x, "bf16")
    assert out.dtype == torch.float32
    assert not torch.equal(out, net(x))
    assert torch.allclose(out, net(x), atol=2.0)  # within a few joint units of 512
    out.square().mean().backward()
    assert all(param.grad is not None and param.grad.dtype == torch.float32 for param in net.parameters())


def test_the_output_layer_stays_fp32():
    # Near 512 bf16 rounds to multiples of 2 joint units; with the last product and the tanh in
    # fp32, inputs that bf16 holds exactly give outputs 8e-4 units apart, which stay distinct.
    net = nn.Sequential(nn.Linear(1, 1), nn.ReLU(), nn.Linear(1, 1), nn.Sequential(nn.Tanh(), Scale(512.0)))
    with torch.no_grad():
        net[0].weight.fill_(1.0)
        net[0].bias.zero_()
        net[2].weight.fill_(0.01)
        net[2].bias.fill_(3.0)
    x = torch.tensor([[0.5], [0.5 + 1 / 64], [0.5 + 2 / 64]])
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
        assert net(x).unique().numel() < 3  # all of it in bf16: the outputs collapse
    assert mixed_forward(net, x, "bf16").unique().numel() == 3


def test_unknown_precision_is_refused():
    with pytest.raises(ValueError, match="precision must be"):
        mixed_forward(network(), torch.rand(2, 136), "fp16")


def test_bf16_matrix_units_are_read_from_the_cpu_flags(tmp_path):
    cpuinfo = tmp_path / "cpuinfo"
    cpuinfo.write_text("processor\t: 0\nflags\t\t: fpu avx2 fma amx_tile amx_bf16\n")
    assert bf16_matrix_units(str(cpuinfo)) == ("amx_bf16",)
    cpuinfo.write_text("processor\t: 0\nflags\t\t: fpu avx2 fma\n")
    assert bf16_matrix_units(str(cpuinfo)) == ()
    assert bf16_matrix_units(str(tmp_path / "missing")) == ()
