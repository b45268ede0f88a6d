"""The one small interface every imitation method implements.

A method is an ``nn.Module`` with

* ``history_frames`` - how many frames ``[o_t, ..., o_{t-K+1}]`` it reads;
* ``loss(batch)`` - its training loss on a :class:`~copycat_lite.data.Batch`,
  with a dict of floats to log;
* ``forward(history)`` - the predicted action ``a_t`` for ``(B, K, C, H, W)`` histories;
* ``features(history)`` - the representation a probe reads (named by ``feature_name``);
* ``train_step(batch, optimizer)`` - one optimisation step (adversarial methods such as
  FCA override it to alternate the updates of their parts);
* ``prepare(demos, rows)`` - a look at the training demonstrations before training
  (per-row sample weights, for instance); a no-op unless a method needs it. The
  caller calls it, not :func:`~copycat_lite.train.train`;
* ``reads_previous_action`` - False for every method of the paper's tables. A method
  that acts on ``a_{t-1}`` as well (the ablation's memory-only residual controller,
  ``a_t = a_{t-1} + r_t``) sets it, and its ``forward`` takes ``prev_action``: in a
  rollout the action executed one step before (zero at the reset), in the offline
  analyses the demonstration's ``a_{t-1}``. ``act`` passes it on only to such a method;
* ``oracle`` - False except for a method that asks the expert for labels while it trains
  (DAgger): the runner trains it in rounds, the tables label it an oracle, and its
  last round's curve is no early-stopped run.

Histories always carry ``history_frames`` frames, frame 0 the current one; a method
that reads only ``o_t`` simply ignores the rest. ``act`` clips to the world's action
bounds (:meth:`Method.set_action_bounds`; [-1, 1] until a world sets them).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import nn

if TYPE_CHECKING:
    from ..data import Batch


class Method(nn.Module):
    name: str = "method"
    feature_name: str = "feature"
    reads_previous_action: bool = False
    oracle: bool = False  # True for a method that queries the expert while it trains (DAgger): it trains in rounds

    def __init__(self, history_frames: int, action_dim: int):
        super().__init__()
        if history_frames < 1:
            raise ValueError(f"history_frames must be at least 1, got {history_frames}")
        self.history_frames = history_frames
        self.action_dim = action_dim
        # where act() clips: the world's bounds (not part of the weights: the world sets them on every build)
        self.register_buffer("action_low", torch.full((action_dim,), -1.0), persistent=False)
        self.register_buffer("action_high", torch.full((action_dim,), 1.0), persistent=False)

    def set_action_bounds(self, low, high) -> "Method":
        """Clip ``act`` to ``[low, high]`` (per action dimension, e.g. a gymnasium ``Box``'s bounds)."""
        low = torch.as_tensor(np.broadcast_to(np.asarray(low, np.float32), (self.action_dim,)).copy())
        high = torch.as_tensor(np.broadcast_to(np.asarray(high, np.float32), (self.action_dim,)).copy())
        if torch.any(low > high):
            raise ValueError(f"action bounds need low <= high, got {low.tolist()} and {high.tolist()}")
        self.action_low.copy_(low)
        self.action_high.copy_(high)
        return self

    def check_history(self, history: torch.Tensor) -> None:
        if history.ndim != 5 or history.shape[1] != self.history_frames:
            raise ValueError(
                f"{self.name} expects histories of shape (B, {self.history_frames}, C, H, W), got {tuple(history.shape)}"
            )

    def prepare(self, demos, rows: np.ndarray | None = None) -> None:
        """Called once with the training demonstrations before training; ``rows`` are those served."""

    def loss(self, batch: Batch) -> tuple[torch.Tensor, dict[str, float]]:
        raise NotImplementedError

    def features(self, history: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def configure_optimizer(self, learning_rate: float, weight_decay: float = 0.0) -> torch.optim.Optimizer:
        """Adam over every parameter (``weight_decay``: Adam's L2 penalty, as the paper's table lists it)."""
        return torch.optim.Adam(self.parameters(), lr=learning_rate, weight_decay=weight_decay)

    def train_step(self, batch: Batch, optimizer: torch.optim.Optimizer) -> dict[str, float]:
        optimizer.zero_grad(set_to_none=True)
        loss, logs = self.loss(batch)
        loss.backward()
        optimizer.step()
        return logs

    @torch.no_grad()
    def act(self, history: torch.Tensor, prev_action: torch.Tensor | None = None, **forward_options) -> np.ndarray:
        """Actions for a batch of histories, clipped to the action bounds, as a numpy array (on any device).

        ``prev_action`` ``(B, A)``: ``a_{t-1}``, read only by a method that ``reads_previous_action``
        (which needs it); ``forward_options`` go to ``forward`` (OURS's ``memory_transform``, for the analyses).
        """
        was_training = self.training
        self.eval()
        history = history.to(self.action_low.device)
        if self.reads_previous_action:
            if prev_action is None:
                raise ValueError(f"{self.name} acts on the previous action as well: pass prev_action (B, A)")
            forward_options["prev_action"] = torch.as_tensor(prev_action, dtype=torch.float32).to(history.device)
        action = self(history, **forward_options)
        action = torch.clamp(action, min=self.action_low, max=self.action_high).float().cpu().numpy()
        self.train(was_training)
        return action


def mse(prediction: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean squared error over batch and action dimensions (the paper's L2 loss)."""
    return torch.mean((prediction - target) ** 2)
