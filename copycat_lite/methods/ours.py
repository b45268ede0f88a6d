"""OURS: residual action prediction (the paper's Section 4).

Two streams:

* the **memory extraction module** ``M_phi`` reads the whole history
  ``o~_t = [o_t, ..., o_{t-H}]`` and is trained to predict the action *residual*
  ``r_t = a_t - a_{t-1}`` (:func:`residual_target`). Its feature ``m_t`` should keep
  what the history adds about the action's *change*, and little about ``a_{t-1}``
  itself (Theorem 1: this maximises a lower bound on I(m_t; a_t | a_{t-1}));
* the **policy module** ``pi_theta`` reads only ``o_t``; its feature is concatenated
  with ``m_t`` *through a stop-gradient* (``m_t.detach()``) and a head predicts ``a_t``.
  The stop-gradient keeps the action loss from pushing previous-action
  information back into the memory stream.

Loss: ``L2(residual_head(m_t), a_t - a_{t-1}) + L2(policy_head([p_t, sg(m_t)]), a_t)``,
both streams trained jointly (the MuJoCo appendix's sum of the two losses).
Taught in ``notebooks/01_copycat_toy.ipynb``.
"""

from __future__ import annotations

import torch

from .base import Method, mse
from .networks import make_encoder, make_head, stack_frames


def residual_target(action: torch.Tensor, prev_action: torch.Tensor) -> torch.Tensor:
    """The memory stream's target ``r_t = a_t - a_{t-1}`` (``a_{-1} = 0`` at an episode start)."""
    return action - prev_action


class ResidualActionPrediction(Method):
    name = "OURS"
    feature_name = "memory feature m_t"

    def __init__(self, history_frames: int, action_dim: int, image_size: int, feature_dim: int, channels: int = 3,
                 backbone: str = "cnn", head_hidden: int = 0):
        super().__init__(history_frames, action_dim)
        self.memory_encoder = make_encoder(backbone, channels * history_frames, image_size, feature_dim)
        self.residual_head = make_head(feature_dim, action_dim, head_hidden)
        self.policy_encoder = make_encoder(backbone, channels, image_size, feature_dim)
        self.policy_head = make_head(2 * feature_dim, action_dim, head_hidden)

    def memory_feature(self, history: torch.Tensor) -> torch.Tensor:
        self.check_history(history)
        return self.memory_encoder(stack_frames(history))

    def features(self, history: torch.Tensor) -> torch.Tensor:
        return self.memory_feature(history)

    def streams(self, history: torch.Tensor, memory_transform=None) -> tuple[torch.Tensor, torch.Tensor]:
        """(predicted action a_t, predicted residual r_t).

        ``memory_transform`` (analyses only) replaces the ``m_t`` the policy head reads,
        e.g. by zeros or by another state's (``copycat_lite.analysis.memory``).
        """
        memory = self.memory_feature(history)
        policy_feature = self.policy_encoder(history[:, 0])
        read = memory.detach() if memory_transform is None else memory_transform(memory.detach())
        fused = torch.cat([policy_feature, read], dim=1)  # the stop-gradient
        return self.policy_head(fused), self.residual_head(memory)

    def forward(self, history: torch.Tensor, memory_transform=None) -> torch.Tensor:
        return self.streams(history, memory_transform)[0]

    def loss(self, batch):
        action, residual = self.streams(batch.history)
        residual_loss = mse(residual, residual_target(batch.action, batch.prev_action))
        action_loss = mse(action, batch.action)
        return residual_loss + action_loss, {"action_mse": action_loss.item(), "residual_mse": residual_loss.item()}
