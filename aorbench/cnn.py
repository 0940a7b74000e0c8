"""Convolutional trunks for image observations (the thesis's raw-pixel variant).

Two trunks, both ending in a 512-unit fully connected layer (the caller adds the activation and
its own head): ``nature`` is the Nature-DQN network (Mnih et al. 2015: 32 8x8 stride 4, 64 4x4
stride 2, 64 3x3 stride 1, ReLU), which the thesis's code uses for PPO; ``ddpg`` is the thesis
code's DDPG trunk (32 7x7 stride 3, 64 3x3 stride 2, 64 3x3 stride 1). Input: (B, C, H, W)
float images in [0, 1]. A frame too small for a trunk is refused with the smallest size it takes.
"""

from __future__ import annotations

from torch import nn

#: (out channels, kernel, stride) per layer.
TRUNKS: dict[str, tuple[tuple[int, int, int], ...]] = {
    "nature": ((32, 8, 4), (64, 4, 2), (64, 3, 1)),
    "ddpg": ((32, 7, 3), (64, 3, 2), (64, 3, 1)),
}
FC_WIDTH = 512


def conv_output_size(size: int, kind: str) -> int:
    """Spatial size after the trunk's convolutions (no padding); < 1 if the frame is too small."""
    for _, kernel, stride in TRUNKS[kind]:
        size = (size - kernel) // stride + 1
        if size < 1:
            return 0
    return size


def min_frame_size(kind: str) -> int:
    """The smallest square frame the trunk accepts."""
    size = 1
    while conv_output_size(size, kind) < 1:
        size += 1
    return size


def conv_trunk(obs_shape: tuple[int, ...], kind: str = "nature") -> tuple[nn.Sequential, int]:
    """(trunk, output width) for (C, H, W) frames: the convolutions, flatten, linear to 512."""
    if kind not in TRUNKS:
        raise ValueError(f"unknown CNN {kind!r} (choose from {', '.join(TRUNKS)})")
    if len(obs_shape) != 3:
        raise ValueError(f"a CNN needs (C, H, W) observations, got shape {tuple(obs_shape)}")
    channels, height, width = obs_shape
    h, w = conv_output_size(height, kind), conv_output_size(width, kind)
    if h < 1 or w < 1:
        raise ValueError(f"frame {height}x{width} is too small for the {kind} CNN (needs >= {min_frame_size(kind)})")
    layers: list[nn.Module] = []
    for out, kernel, stride in TRUNKS[kind]:
        layers += [nn.Conv2d(channels, out, kernel, stride), nn.ReLU()]
        channels = out
    layers += [nn.Flatten(), nn.Linear(channels * h * w, FC_WIDTH)]
    return nn.Sequential(*layers), FC_WIDTH
