"""Behavioural cloning: BCSO (the current frame only) and BCOH (a history of frames).

BC maximises log P(a_t | o~_t); under a fixed-variance Gaussian that is the L2
loss. BCSO sees ``o_t`` and cannot see motion; BCOH sees ``[o_t, ..., o_{t-H}]``
and so can read the car's speed - and, through it, its own previous action: the
shortcut of the copycat problem. Taught in ``notebooks/01_copycat_toy.ipynb``.

Options shared by the family (HD, Keyframe and DAgger build on BCOH):

* ``velocity_weight`` (0: off), ``velocity_keys``, ``velocity_dim``: the velocity
  regularisation (:mod:`copycat_lite.methods.base`): one linear head on the encoder's
  feature predicts ``v_t``; the loss is ``(1 - w) * action loss + w * velocity MSE`` in
  training, the action loss alone in eval mode (validation);
* ``memory_final_relu`` is accepted and ignored: these methods have no memory stream, so a
  variant ``memory_final_relu=false`` trains them exactly as the preset does (their runs of
  that variant repeat the preset's).
"""

from __future__ import annotations

import torch

from .base import Method
from .networks import make_encoder, make_head, stack_frames


class BehaviouralCloning(Method):
    """One CNN on the stacked frames it reads, a head (linear, or an MLP: ``head_hidden``) to ``a_t``."""

    feature_name = "encoder output"

    def __init__(self, history_frames: int, action_dim: int, image_size: int, feature_dim: int,
                 frames_read: int, channels: int = 3, backbone: str = "cnn", head_hidden: int = 0,
                 velocity_weight: float = 0.0, velocity_keys: tuple[str, ...] = (), velocity_dim: int | None = None,
                 memory_final_relu: bool = True):
        super().__init__(history_frames, action_dim)
        if not 1 <= frames_read <= history_frames:
            raise ValueError(f"frames_read must be between 1 and history_frames={history_frames}")
        self.frames_read = frames_read
        self.encoder = make_encoder(backbone, channels * frames_read, image_size, feature_dim)
        self.head = make_head(feature_dim, action_dim, head_hidden)
        self.init_velocity(velocity_weight, velocity_keys, velocity_dim, {"encoder": feature_dim})  # last

    def features(self, history: torch.Tensor) -> torch.Tensor:
        self.check_history(history)
        return self.encoder(stack_frames(history[:, : self.frames_read]))

    def head_of(self, feature: torch.Tensor) -> torch.Tensor:
        """The action from the encoder's feature."""
        return self.head(feature)

    def forward(self, history: torch.Tensor) -> torch.Tensor:
        return self.head(self.features(history))

    def regularised(self, loss: torch.Tensor, logs: dict, batch, feature: torch.Tensor):
        """The velocity regularisation on the encoder's feature (training mode; unchanged otherwise)."""
        return self.with_velocity(loss, logs, batch, {"encoder": feature})

    def loss(self, batch):
        feature = self.features(batch.history)
        prediction = self.head(feature)
        loss = self.criterion(prediction, batch.action)
        return self.regularised(loss, {"action_mse": self.logged_mse(loss, prediction, batch.action)}, batch, feature)


class BCSO(BehaviouralCloning):
    """Behavioural cloning from a single observation ``o_t``."""

    name = "BCSO"

    def __init__(self, history_frames: int, action_dim: int, image_size: int, feature_dim: int,
                 backbone: str = "cnn", head_hidden: int = 0, **options):
        super().__init__(history_frames, action_dim, image_size, feature_dim, frames_read=1, backbone=backbone,
                         head_hidden=head_hidden, **options)


class BCOH(BehaviouralCloning):
    """Behavioural cloning from the observation history ``[o_t, ..., o_{t-H}]``."""

    name = "BCOH"

    def __init__(self, history_frames: int, action_dim: int, image_size: int, feature_dim: int,
                 backbone: str = "cnn", head_hidden: int = 0, **options):
        super().__init__(history_frames, action_dim, image_size, feature_dim, frames_read=history_frames,
                         backbone=backbone, head_hidden=head_hidden, **options)
