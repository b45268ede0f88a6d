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

Three options are the paper's ablations (Table 5 and its appendix; lesson 7), each the
default's one-line change, registered by name in :mod:`copycat_lite.methods.ablations`:

* ``memory_target``: what the memory stream predicts: ``"residual"`` (OURS),
  ``"action"`` (``a_t``) or ``"previous_action"`` (``a_{t-1}``);
* ``stop_gradient=False``: the policy head reads ``m_t`` itself, so the action loss
  trains the memory stream too;
* ``residual_branches=m``: ``m`` heads on ``m_t``, head ``i`` predicting
  ``a_t - a_{t-i}`` (``a_{t-i} = 0`` before the episode's start, as ``a_{-1}``, while
  the frames before it repeat ``o_0``). The earlier actions come from the training
  demonstrations (:meth:`prepare`); validation rows belong to other demonstrations, so in
  eval mode the loss keeps branch 1 only (OURS's loss), as Keyframe's validation keeps
  the unweighted loss.

Two opt-in settings of the pre-registered MuJoCo-Image study (``data/results/lite/mujoco-design.md``),
both off by default (a model built with the defaults is the one built before they existed):

* ``memory_final_relu=False`` (R3): the memory encoder ends in its linear layer, without the
  final ReLU, so ``m_t`` can be negative and its units cannot all die (trained by the residual
  loss alone, every unit of a ReLU ``m_t`` can). The policy encoder keeps its ReLU;
* ``velocity_weight = w > 0`` (R4, the paper's CARLA speed regularisation, ``alpha = 1 - w``):
  one linear head on ``p_t`` and one on ``m_t`` predict the world's velocity state ``v_t``
  (standardised, :mod:`copycat_lite.methods.base`), and each module's loss is
  ``(1 - w) * its loss + w * its velocity MSE``: the memory encoder learns from
  ``(1 - w) * residual + w * velocity``, the policy stream from ``(1 - w) * action + w *
  velocity``, and the stop-gradient still keeps the action loss out of the memory. In eval
  mode (validation) the velocity terms are left out.
"""

from __future__ import annotations

import numpy as np
import torch

from .base import Method
from .keyframe import previous_actions
from .networks import make_encoder, make_head, stack_frames

MEMORY_TARGETS = ("residual", "action", "previous_action")


def residual_target(action: torch.Tensor, prev_action: torch.Tensor) -> torch.Tensor:
    """The memory stream's target ``r_t = a_t - a_{t-1}`` (``a_{-1} = 0`` at an episode start)."""
    return action - prev_action


class ResidualActionPrediction(Method):
    name = "OURS"
    feature_name = "memory feature m_t"

    def __init__(self, history_frames: int, action_dim: int, image_size: int, feature_dim: int, channels: int = 3,
                 backbone: str = "cnn", head_hidden: int = 0, memory_target: str = "residual",
                 stop_gradient: bool = True, residual_branches: int = 1, memory_final_relu: bool = True,
                 velocity_weight: float = 0.0, velocity_keys: tuple[str, ...] = (), velocity_dim: int | None = None):
        super().__init__(history_frames, action_dim)
        if memory_target not in MEMORY_TARGETS:
            raise ValueError(f"memory_target must be one of {', '.join(MEMORY_TARGETS)}, got {memory_target!r}")
        if residual_branches < 1 or (residual_branches > 1 and memory_target != "residual"):
            raise ValueError(f"residual_branches must be >= 1, and > 1 only with memory_target='residual', "
                             f"got {residual_branches} with {memory_target!r}")
        self.memory_target, self.stop_gradient, self.residual_branches = memory_target, stop_gradient, residual_branches
        self.memory_final_relu = memory_final_relu
        self.memory_encoder = make_encoder(backbone, channels * history_frames, image_size, feature_dim,
                                           final_relu=memory_final_relu)
        self.residual_head = make_head(feature_dim, action_dim * residual_branches, head_hidden)
        self.policy_encoder = make_encoder(backbone, channels, image_size, feature_dim)
        self.policy_head = make_head(2 * feature_dim, action_dim, head_hidden)
        # branches > 1: [a_{t-1}, ..., a_{t-m}] per training row (prepare); data, not weights
        self.register_buffer("earlier_actions", torch.zeros(0), persistent=False)
        # last, and only when asked: a head on p_t, then one on m_t
        self.init_velocity(velocity_weight, velocity_keys, velocity_dim,
                           {"policy": feature_dim, "memory": feature_dim})

    def memory_feature(self, history: torch.Tensor) -> torch.Tensor:
        self.check_history(history)
        return self.memory_encoder(stack_frames(history))

    def features(self, history: torch.Tensor) -> torch.Tensor:
        return self.memory_feature(history)

    def streams(self, history: torch.Tensor, memory_transform=None, features: dict | None = None
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """(predicted action a_t, the memory stream's prediction: r_t, or its ``memory_target``).

        With ``residual_branches`` > 1 the second item is ``(B, m, A)``, branch ``i`` predicting
        ``a_t - a_{t-i}``. ``memory_transform`` (analyses only) replaces the ``m_t`` the policy
        head reads, e.g. by zeros or by another state's (``copycat_lite.analysis.memory``).
        ``features``: a dict that receives the streams' features ``policy`` (p_t) and ``memory`` (m_t).
        """
        memory = self.memory_feature(history)
        policy_feature = self.policy_encoder(history[:, 0])
        read = memory.detach() if self.stop_gradient else memory  # the stop-gradient
        if memory_transform is not None:
            read = memory_transform(read)
        fused = torch.cat([policy_feature, read], dim=1)
        predicted = self.residual_head(memory)
        if self.residual_branches > 1:
            predicted = predicted.view(len(memory), self.residual_branches, self.action_dim)
        if features is not None:
            features.update(policy=policy_feature, memory=memory)
        return self.policy_head(fused), predicted

    def forward(self, history: torch.Tensor, memory_transform=None) -> torch.Tensor:
        return self.streams(history, memory_transform)[0]

    def prepare(self, demos, rows: np.ndarray | None = None) -> None:
        """With residual branches: keep ``[a_{t-1}, ..., a_{t-m}]`` per training row (zero before an episode);
        with the velocity regularisation: its targets."""
        if self.residual_branches > 1:
            earlier = previous_actions(demos, self.residual_branches).reshape(len(demos), self.residual_branches, -1)
            self.earlier_actions = torch.from_numpy(earlier).to(self.earlier_actions.device)
        self.prepare_velocity(demos, rows)  # the velocity regularisation's targets (a no-op without it)

    def memory_targets(self, batch) -> torch.Tensor:
        """What the memory stream is trained to predict on ``batch`` (the shape of ``streams(...)[1]``)."""
        if self.memory_target == "action":
            return batch.action
        if self.memory_target == "previous_action":
            return batch.prev_action
        if self.residual_branches == 1:
            return residual_target(batch.action, batch.prev_action)
        if len(self.earlier_actions) == 0:
            raise RuntimeError("residual branches need the earlier actions: call method.prepare(train_demos) first")
        return batch.action[:, None] - self.earlier_actions[batch.rows]  # branch i: a_t - a_{t-i}

    def loss(self, batch):
        features = {}
        action, predicted = self.streams(batch.history, features=features)
        if self.residual_branches > 1 and not self.training:  # validation rows: branch 1, OURS's loss
            predicted, target = predicted[:, 0], residual_target(batch.action, batch.prev_action)
        else:
            target = self.memory_targets(batch)
        memory_loss = self.criterion(predicted, target)
        action_loss = self.criterion(action, batch.action)
        memory_term = "residual_mse" if self.memory_target == "residual" else "memory_mse"
        logs = {"action_mse": self.logged_mse(action_loss, action, batch.action),
                memory_term: self.logged_mse(memory_loss, predicted, target)}
        # the velocity regularisation (off by default, and in eval mode): (1 - w) * (L_M + L_pi) + w * (V_M + V_pi)
        return self.with_velocity(memory_loss + action_loss, logs, batch, features)
