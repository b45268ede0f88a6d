"""The two-stream ablation (the paper's appendix, "The influence of two-streams architecture").

Is OURS better only because it has two encoders? The paper keeps OURS's two-stream
network, feeds **both streams the history**, and trains it with BCOH's loss, or with
Keyframe's weighted loss (CARLA NoCrash Dense: 23.7 and 38.7 successes against OURS's
52.0, and more timeouts than the one-stream BCOH and Keyframe).

Where the paper is silent, chosen here: no residual loss and **no stop-gradient** (with
a stop-gradient and no loss of its own, the second stream would stay at its random
initial weights, and the variant would test a random feature, not capacity); the head
reads the two features concatenated, as OURS's policy head does; a probe reads that
concatenation (what the head reads, as BCOH's probe reads its encoder's output).

OURS's two opt-in settings, on OURS's network: ``memory_final_relu=False`` ends the second
("memory") encoder without its ReLU, as OURS's (so the variant still differs from OURS by the
loss alone); ``velocity_weight = w > 0`` puts a linear velocity head on each stream's feature,
and the loss is ``(1 - w) * its loss + w * (the two streams' velocity MSEs, summed)`` in
training (each stream a velocity term, as OURS's two), its own loss in eval mode.
"""

from __future__ import annotations

import torch

from .base import Method
from .keyframe import KeyframeWeighting
from .networks import make_encoder, make_head, stack_frames


class TwoStreamBCOH(Method):
    """OURS's two encoders and head, both encoders on the stacked history, BCOH's loss."""

    name = "BCOH-two-stream"
    feature_name = "both streams' features"

    def __init__(self, history_frames: int, action_dim: int, image_size: int, feature_dim: int, channels: int = 3,
                 backbone: str = "cnn", head_hidden: int = 0, memory_final_relu: bool = True,
                 velocity_weight: float = 0.0, velocity_keys: tuple[str, ...] = (), velocity_dim: int | None = None):
        super().__init__(history_frames, action_dim)
        self.memory_final_relu = memory_final_relu
        self.memory_encoder = make_encoder(backbone, channels * history_frames, image_size, feature_dim,
                                           final_relu=memory_final_relu)
        self.policy_encoder = make_encoder(backbone, channels * history_frames, image_size, feature_dim)
        self.policy_head = make_head(2 * feature_dim, action_dim, head_hidden)
        self.feature_dim = feature_dim
        self.init_velocity(velocity_weight, velocity_keys, velocity_dim,
                           {"policy": feature_dim, "memory": feature_dim})  # last

    def features(self, history: torch.Tensor) -> torch.Tensor:
        self.check_history(history)
        stacked = stack_frames(history)
        return torch.cat([self.policy_encoder(stacked), self.memory_encoder(stacked)], dim=1)

    def head_of(self, feature: torch.Tensor) -> torch.Tensor:
        """The action from both streams' features (concatenated)."""
        return self.policy_head(feature)

    def forward(self, history: torch.Tensor) -> torch.Tensor:
        return self.policy_head(self.features(history))

    def regularised(self, loss: torch.Tensor, logs: dict, batch, feature: torch.Tensor):
        """The velocity regularisation on each stream's half of ``feature`` (training mode; unchanged otherwise)."""
        if not self.regularises_velocity:
            return loss, logs
        policy, memory = feature.split(self.feature_dim, dim=1)
        return self.with_velocity(loss, logs, batch, {"policy": policy, "memory": memory})

    def loss(self, batch):
        feature = self.features(batch.history)
        prediction = self.head_of(feature)
        loss = self.criterion(prediction, batch.action)
        return self.regularised(loss, {"action_mse": self.logged_mse(loss, prediction, batch.action)}, batch, feature)


class TwoStreamKeyframe(KeyframeWeighting, TwoStreamBCOH):
    """The same network trained with Keyframe's weighted loss (its APE weights, as :class:`KeyframeFocused`)."""

    name = "Keyframe-two-stream"

    def __init__(self, history_frames: int, action_dim: int, image_size: int, feature_dim: int, channels: int = 3,
                 backbone: str = "cnn", head_hidden: int = 0, **options):
        super().__init__(history_frames, action_dim, image_size, feature_dim, channels, backbone, head_hidden,
                         **options)
        self.init_keyframe()
