"""The image encoders every method builds its streams from, chosen by the preset's ``backbone``.

* ``"cnn"`` (:class:`ConvEncoder`, ``smoke`` and ``lite``): a small strided CNN. It departs
  from the paper on purpose: the ``lite`` toy experiment trains 35 of these in minutes on a
  2-core CPU, where a ResNet18 step costs about 10x more (measured: ``benchmarks/paper_scale.py``).
* ``"resnet18"`` (:class:`ResNet18Encoder`, ``paper``): the paper's appendix, "ResNet18 as
  the backbone ... to a 300-dimensional feature": the standard ResNet18 layout (He et al.
  2016; torchvision's ``resnet18``: a 7x7 stride-2 stem and max-pool, four stages of two
  basic blocks of 64, 128, 256 and 512 channels, global average pooling) with its first
  convolution taking the stacked frames (3 x K channels) and its classifier replaced by a
  linear layer to ``feature_dim`` and a ReLU. Where the paper is silent: trained from
  scratch (no ImageNet weights: they expect 3 channels and another domain), batch norm
  as in torchvision (train-mode statistics in training, running ones in ``eval``).
  Written here because torchvision 0.28 does not import beside the CPU build of torch 2.13.

Both centre their [0, 1] inputs and name the layer Grad-CAM reads (``gradcam_layer``).

``final_relu=False`` (``make_encoder``) ends either encoder in its linear layer, without the
ReLU: a feature that can be negative and whose units cannot all die. OURS's memory encoder
takes it from the ``memory_final_relu`` setting (the pre-registered variant R3); the layer's
parameters, their names and their initialisation are the same either way.
"""

from __future__ import annotations

import torch
from torch import nn

BACKBONES = ("cnn", "resnet18")


class ConvEncoder(nn.Module):
    """Frames stacked on channels -> a ``feature_dim`` vector.

    3x3 stride-2 convolutions (16, 32, 32, ... channels) until the map is 8x8 or
    smaller, then one linear layer and a ReLU. Inputs are in [0, 1] and centred here.
    Small on purpose: the ``lite`` toy experiment trains 15 of these in minutes on a CPU.
    """

    def __init__(self, in_channels: int, image_size: int, feature_dim: int, final_relu: bool = True):
        super().__init__()
        layers, channels, size = [], in_channels, image_size
        widths = iter([16, 32, 32, 64, 64, 64])
        while size > 8:
            width = next(widths)
            layers += [nn.Conv2d(channels, width, 3, stride=2, padding=1), nn.ReLU()]
            channels, size = width, (size + 1) // 2
        self.conv = nn.Sequential(*layers)
        self.fc = nn.Sequential(nn.Flatten(), nn.Linear(channels * size * size, feature_dim),
                                *([nn.ReLU()] if final_relu else []))
        self.in_channels, self.image_size, self.feature_dim = in_channels, image_size, feature_dim

    @property
    def last_conv(self) -> nn.Module:
        """The last convolutional layer."""
        return [m for m in self.conv if isinstance(m, nn.Conv2d)][-1]

    @property
    def gradcam_layer(self) -> nn.Module:
        """Where Grad-CAM looks: the last convolution's rectified output (the ReLU after it)."""
        modules = list(self.conv)
        following = modules[modules.index(self.last_conv) + 1]
        return following if isinstance(following, nn.ReLU) else self.last_conv

    def forward(self, stacked: torch.Tensor) -> torch.Tensor:
        check_frames(stacked, self.in_channels, self.image_size)
        return self.fc(self.conv(stacked - 0.5))


def check_frames(stacked: torch.Tensor, in_channels: int, image_size: int) -> None:
    if stacked.ndim != 4 or stacked.shape[1:] != (in_channels, image_size, image_size):
        raise ValueError(f"expected frames of shape (B, {in_channels}, {image_size}, {image_size}), "
                         f"got {tuple(stacked.shape)}")


class BasicBlock(nn.Module):
    """ResNet's basic block: two 3x3 convolutions with batch norm, and the identity (or a 1x1 projection)."""

    def __init__(self, in_channels: int, channels: int, stride: int = 1):
        super().__init__()
        self.conv1 = nn.Conv2d(in_channels, channels, 3, stride=stride, padding=1, bias=False)
        self.bn1 = nn.BatchNorm2d(channels)
        self.conv2 = nn.Conv2d(channels, channels, 3, padding=1, bias=False)
        self.bn2 = nn.BatchNorm2d(channels)
        self.relu = nn.ReLU(inplace=True)
        self.downsample = None
        if stride != 1 or in_channels != channels:
            self.downsample = nn.Sequential(nn.Conv2d(in_channels, channels, 1, stride=stride, bias=False),
                                            nn.BatchNorm2d(channels))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        return self.relu(self.bn2(self.conv2(out)) + identity)


class ResNet18Encoder(nn.Module):
    """Frames stacked on channels -> ResNet18 -> a ``feature_dim`` vector (see the module's docstring)."""

    STAGES = ((64, 1), (128, 2), (256, 2), (512, 2))  # (channels, stride of the first block), two blocks each

    def __init__(self, in_channels: int, image_size: int, feature_dim: int, final_relu: bool = True):
        super().__init__()
        if image_size < 32:
            raise ValueError(f"ResNet18 halves the frame five times: it needs frames of at least 32 px, got {image_size}")
        self.stem = nn.Sequential(nn.Conv2d(in_channels, 64, 7, stride=2, padding=3, bias=False), nn.BatchNorm2d(64),
                                  nn.ReLU(inplace=True), nn.MaxPool2d(3, stride=2, padding=1))
        stages, channels = [], 64
        for width, stride in self.STAGES:
            stages.append(nn.Sequential(BasicBlock(channels, width, stride), BasicBlock(width, width)))
            channels = width
        self.layer1, self.layer2, self.layer3, self.layer4 = stages
        self.pool = nn.AdaptiveAvgPool2d(1)
        self.fc = nn.Sequential(nn.Flatten(), nn.Linear(512, feature_dim), *([nn.ReLU()] if final_relu else []))
        self.in_channels, self.image_size, self.feature_dim = in_channels, image_size, feature_dim
        for module in self.modules():  # torchvision's initialisation
            if isinstance(module, nn.Conv2d):
                nn.init.kaiming_normal_(module.weight, mode="fan_out", nonlinearity="relu")
            elif isinstance(module, nn.BatchNorm2d):
                nn.init.ones_(module.weight)
                nn.init.zeros_(module.bias)

    @property
    def gradcam_layer(self) -> nn.Module:
        """Where Grad-CAM looks: the last stage's output (rectified by its last block's ReLU)."""
        return self.layer4

    def forward(self, stacked: torch.Tensor) -> torch.Tensor:
        check_frames(stacked, self.in_channels, self.image_size)
        x = self.stem(stacked - 0.5)
        x = self.layer4(self.layer3(self.layer2(self.layer1(x))))
        return self.fc(self.pool(x))


def make_encoder(backbone: str, in_channels: int, image_size: int, feature_dim: int,
                 final_relu: bool = True) -> nn.Module:
    """The encoder of one stream: ``backbone`` is ``"cnn"`` or ``"resnet18"``; ``final_relu=False``: its
    feature is the last linear layer's output (no ReLU after it)."""
    if not isinstance(final_relu, bool):
        raise ValueError(f"final_relu (memory_final_relu) must be true or false, got {final_relu!r}")
    if backbone == "cnn":
        return ConvEncoder(in_channels, image_size, feature_dim, final_relu)
    if backbone == "resnet18":
        return ResNet18Encoder(in_channels, image_size, feature_dim, final_relu)
    raise ValueError(f"unknown backbone {backbone!r}; the backbones are: {', '.join(BACKBONES)}")


def make_head(in_features: int, action_dim: int, hidden: int = 0) -> nn.Module:
    """What turns a stream's features into an action: one linear layer (``hidden=0``, the paper's MuJoCo
    appendix), or an MLP with one ReLU hidden layer of ``hidden`` units (its CARLA models feed the fused
    features "into the following layers" of MLPs: a product of gap and closing speed needs one)."""
    if hidden < 0:
        raise ValueError(f"head_hidden must be 0 (a linear head) or a positive width, got {hidden}")
    if hidden == 0:
        return nn.Linear(in_features, action_dim)
    return nn.Sequential(nn.Linear(in_features, hidden), nn.ReLU(), nn.Linear(hidden, action_dim))


def stack_frames(history: torch.Tensor) -> torch.Tensor:
    """``(B, K, C, H, W)`` -> ``(B, K*C, H, W)``: the frames of a history side by side on channels."""
    if history.ndim != 5:
        raise ValueError(f"a history must have shape (B, K, C, H, W), got {tuple(history.shape)}")
    return history.flatten(1, 2)
