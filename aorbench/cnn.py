"""Convolutional trunks for image observations (the thesis's raw-pixel variant).

Two trunks, both ending in a 512-unit fully connected layer (the caller adds the activation and
its own head): ``nature`` is the Nature-DQN network (Mnih et al. 2015: 32 8x8 stride 4, 64 4x4
stride 2, 64 3x3 stride 1, ReLU), which the thesis's code uses for PPO; ``ddpg`` is the thesis
code's DDPG trunk (32 7x7 stride 3, 64 3x3 stride 2, 64 3x3 stride 1). Input: (B, C, H, W)
float images in [0, 1]. A frame too small for a trunk is refused with the smallest size it takes.

:func:`image_encoder` is the form the value-based methods (DQL, TD3-VTM/DDPG) build on: it takes
the flattened (B, C*H*W) rows the env interface and the replay buffers hand out, views them as
images, and ends in the 512-unit layer's ReLU, so a method's own MLP head follows unchanged.
:data:`TRUNK_CHOICES` names what a method's ``trunk`` config field may say ("mlp": no CNN).
"""

from __future__ import annotations

import torch
from torch import nn

#: (out channels, kernel, stride) per layer.
TRUNKS: dict[str, tuple[tuple[int, int, int], ...]] = {
    "nature": ((32, 8, 4), (64, 4, 2), (64, 3, 1)),
    "ddpg": ((32, 7, 3), (64, 3, 2), (64, 3, 1)),
}
FC_WIDTH = 512
#: A method's ``trunk`` field: "mlp" (the observation vector straight into the MLP) or a CNN of TRUNKS.
TRUNK_CHOICES = ("mlp", *TRUNKS)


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


class AsImage(nn.Module):
    """Views (B, C*H*W) rows (or (B, C, H, W) images) as (B, C, H, W) images."""

    def __init__(self, shape: tuple[int, int, int]) -> None:
        super().__init__()
        self.shape = tuple(shape)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x.reshape(-1, *self.shape)

    def extra_repr(self) -> str:
        return f"shape={self.shape}"


def image_encoder(obs_shape: tuple[int, ...], kind: str) -> tuple[list[nn.Module], int]:
    """The layers (view as image, convolutions, flatten, linear to 512, ReLU) mapping flattened
    (B, C*H*W) frames in [0, 1] to (B, 512) features, and that width. A list, so that a method
    can splice them into one flat ``nn.Sequential`` with its head."""
    if kind not in TRUNKS:
        raise ValueError(f"unknown CNN {kind!r} (choose from {', '.join(TRUNKS)})")
    trunk, width = conv_trunk(obs_shape, kind)
    return [AsImage(obs_shape), *trunk, nn.ReLU()], width


def check_trunk(trunk: str, obs_shape: tuple[int, ...]) -> None:
    """One-line errors for a ``trunk`` field the observations cannot take."""
    if trunk not in TRUNK_CHOICES:
        raise ValueError(f"unknown trunk {trunk!r} (choose from {', '.join(TRUNK_CHOICES)})")
    if trunk != "mlp" and len(obs_shape) != 3:
        raise ValueError(f"trunk {trunk!r} needs an env that declares (C, H, W) observations, got {tuple(obs_shape)}")
