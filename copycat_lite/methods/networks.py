"""The small convolutional encoder every image method shares."""

from __future__ import annotations

import torch
from torch import nn


class ConvEncoder(nn.Module):
    """Frames stacked on channels -> a ``feature_dim`` vector.

    3x3 stride-2 convolutions (16, 32, 32, ... channels) until the map is 8x8 or
    smaller, then one linear layer and a ReLU. Inputs are in [0, 1] and centred here.
    Small on purpose: the ``lite`` toy experiment trains 15 of these in minutes on a CPU.
    """

    def __init__(self, in_channels: int, image_size: int, feature_dim: int):
        super().__init__()
        layers, channels, size = [], in_channels, image_size
        widths = iter([16, 32, 32, 64, 64, 64])
        while size > 8:
            width = next(widths)
            layers += [nn.Conv2d(channels, width, 3, stride=2, padding=1), nn.ReLU()]
            channels, size = width, (size + 1) // 2
        self.conv = nn.Sequential(*layers)
        self.fc = nn.Sequential(nn.Flatten(), nn.Linear(channels * size * size, feature_dim), nn.ReLU())
        self.in_channels, self.image_size, self.feature_dim = in_channels, image_size, feature_dim

    @property
    def last_conv(self) -> nn.Module:
        """The last convolutional layer (where Grad-CAM looks)."""
        return [m for m in self.conv if isinstance(m, nn.Conv2d)][-1]

    def forward(self, stacked: torch.Tensor) -> torch.Tensor:
        if stacked.ndim != 4 or stacked.shape[1:] != (self.in_channels, self.image_size, self.image_size):
            raise ValueError(
                f"expected frames of shape (B, {self.in_channels}, {self.image_size}, {self.image_size}), "
                f"got {tuple(stacked.shape)}"
            )
        return self.fc(self.conv(stacked - 0.5))


def stack_frames(history: torch.Tensor) -> torch.Tensor:
    """``(B, K, C, H, W)`` -> ``(B, K*C, H, W)``: the frames of a history side by side on channels."""
    if history.ndim != 5:
        raise ValueError(f"a history must have shape (B, K, C, H, W), got {tuple(history.shape)}")
    return history.flatten(1, 2)
