"""Behavioural cloning: BCSO (the current frame only) and BCOH (a history of frames).

BC maximises log P(a_t | o~_t); under a fixed-variance Gaussian that is the L2
loss. BCSO sees ``o_t`` and cannot see motion; BCOH sees ``[o_t, ..., o_{t-H}]``
and so can read the car's speed - and, through it, its own previous action: the
shortcut of the copycat problem. Taught in ``notebooks/01_copycat_toy.ipynb``.
"""

from __future__ import annotations

import torch

from .base import Method, mse
from .networks import make_encoder, make_head, stack_frames


class BehaviouralCloning(Method):
    """One CNN on the stacked frames it reads, a head (linear, or an MLP: ``head_hidden``) to ``a_t``."""

    feature_name = "encoder output"

    def __init__(self, history_frames: int, action_dim: int, image_size: int, feature_dim: int,
                 frames_read: int, channels: int = 3, backbone: str = "cnn", head_hidden: int = 0):
        super().__init__(history_frames, action_dim)
        if not 1 <= frames_read <= history_frames:
            raise ValueError(f"frames_read must be between 1 and history_frames={history_frames}")
        self.frames_read = frames_read
        self.encoder = make_encoder(backbone, channels * frames_read, image_size, feature_dim)
        self.head = make_head(feature_dim, action_dim, head_hidden)

    def features(self, history: torch.Tensor) -> torch.Tensor:
        self.check_history(history)
        return self.encoder(stack_frames(history[:, : self.frames_read]))

    def forward(self, history: torch.Tensor) -> torch.Tensor:
        return self.head(self.features(history))

    def loss(self, batch):
        loss = mse(self(batch.history), batch.action)
        return loss, {"action_mse": loss.item()}


class BCSO(BehaviouralCloning):
    """Behavioural cloning from a single observation ``o_t``."""

    name = "BCSO"

    def __init__(self, history_frames: int, action_dim: int, image_size: int, feature_dim: int,
                 backbone: str = "cnn", head_hidden: int = 0):
        super().__init__(history_frames, action_dim, image_size, feature_dim, frames_read=1, backbone=backbone,
                         head_hidden=head_hidden)


class BCOH(BehaviouralCloning):
    """Behavioural cloning from the observation history ``[o_t, ..., o_{t-H}]``."""

    name = "BCOH"

    def __init__(self, history_frames: int, action_dim: int, image_size: int, feature_dim: int,
                 backbone: str = "cnn", head_hidden: int = 0):
        super().__init__(history_frames, action_dim, image_size, feature_dim, frames_read=history_frames,
                         backbone=backbone, head_hidden=head_hidden)
