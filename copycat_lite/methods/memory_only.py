"""The memory-only ablation (the paper's Table 5): can the memory stream drive on its own?

OURS's memory stream ``M_phi`` reads the history and is trained on the residual
``a_t - a_{t-1}``. The paper takes a well-trained one and drives with it alone, in two ways:

* **residual controller**: ``a_t = a_{t-1} + r_t``, the stream's own residual added to
  the previous action (in closed loop: the action the controller executed one step
  before, zero at the reset);
* **learned controller**: a head trained on ``m_t`` alone to predict ``a_t``.

Both fail in every CARLA episode (0.0 successes): ``m_t`` holds too little of the scene.

Here both variants are one network: OURS's memory stream and residual head, plus a
controller head that reads ``sg(m_t)`` and is trained on ``a_t``. Because OURS's memory
stream already sits behind a stop-gradient, its weights follow the residual loss alone,
so training it beside the controller head *is* "a well-trained memory stream, frozen,
with a controller fitted to it" (only the controller's start differs: it learns while
the memory stream does). The two variants train alike and differ only in how they act.

Where the paper is inconsistent: its appendix says the learned controller regresses
``a_{t-1}``, its main text that it fits ``a_t``; a controller must output ``a_t``, so
``a_t`` it is. The controller head has the size of every method's head (``head_hidden``),
not the appendix's 3-layer MLP. Validation (early stopping) follows the objective, the
residual loss plus the controller's; ``action_mse`` is the error of the action this
variant drives with (for the residual controller, ``a_{t-1}`` from the demonstrations).

OURS's two opt-in settings apply to its memory stream as to OURS's: ``memory_final_relu=False``
ends the memory encoder without its ReLU, and ``velocity_weight = w > 0`` puts a linear head on
``m_t`` predicting ``v_t`` (its one stream; the controller head reads ``sg(m_t)`` and has no
stream of its own): the loss is ``(1 - w) * (residual + controller) + w * velocity MSE`` in
training, the residual plus the controller's in eval mode.
"""

from __future__ import annotations

import torch

from .base import Method, mse
from .networks import make_encoder, make_head, stack_frames
from .ours import residual_target

CONTROLLERS = ("residual", "learned")


class MemoryOnly(Method):
    feature_name = "memory feature m_t"

    def __init__(self, history_frames: int, action_dim: int, image_size: int, feature_dim: int, channels: int = 3,
                 backbone: str = "cnn", head_hidden: int = 0, controller: str = "learned",
                 memory_final_relu: bool = True, velocity_weight: float = 0.0, velocity_keys: tuple[str, ...] = (),
                 velocity_dim: int | None = None):
        super().__init__(history_frames, action_dim)
        if controller not in CONTROLLERS:
            raise ValueError(f"controller must be one of {', '.join(CONTROLLERS)}, got {controller!r}")
        self.controller = controller
        self.reads_previous_action = controller == "residual"
        self.name = f"Memory-only-{controller}"
        self.memory_final_relu = memory_final_relu
        self.memory_encoder = make_encoder(backbone, channels * history_frames, image_size, feature_dim,
                                           final_relu=memory_final_relu)
        self.residual_head = make_head(feature_dim, action_dim, head_hidden)
        self.controller_head = make_head(feature_dim, action_dim, head_hidden)
        self.init_velocity(velocity_weight, velocity_keys, velocity_dim, {"memory": feature_dim})  # last

    def features(self, history: torch.Tensor) -> torch.Tensor:
        self.check_history(history)
        return self.memory_encoder(stack_frames(history))

    def heads(self, history: torch.Tensor, features: dict | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """(predicted residual r_t, the learned controller's a_t): the controller reads sg(m_t).
        ``features``: a dict that receives ``memory`` (m_t)."""
        memory = self.features(history)
        if features is not None:
            features["memory"] = memory
        return self.residual_head(memory), self.controller_head(memory.detach())

    def forward(self, history: torch.Tensor, prev_action: torch.Tensor | None = None) -> torch.Tensor:
        residual, learned = self.heads(history)
        if self.controller == "learned":
            return learned
        if prev_action is None:
            raise ValueError("the residual controller acts a_{t-1} + r_t: pass prev_action (B, A)")
        return prev_action + residual

    def loss(self, batch):
        features = {}
        residual, learned = self.heads(batch.history, features)
        target = residual_target(batch.action, batch.prev_action)
        residual_loss = self.criterion(residual, target)
        controller_loss = self.criterion(learned, batch.action)
        driven = learned if self.controller == "learned" else batch.prev_action + residual
        return self.with_velocity(residual_loss + controller_loss, {
            "action_mse": mse(driven, batch.action).item(),
            "residual_mse": self.logged_mse(residual_loss, residual, target),
            "controller_mse": self.logged_mse(controller_loss, learned, batch.action)}, batch, features)
