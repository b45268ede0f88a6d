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
  last round's curve is no early-stopped run;
* ``velocity_weight`` - 0 (off) unless a method is built with the velocity regularisation
  (below);
* ``action_loss`` - ``"mse"`` (the MuJoCo recipe's L2, every preset's) or ``"l1"`` (the paper's
  CARLA recipe), set by :meth:`Method.set_action_loss`: the imitation loss of every module
  (below).

**The imitation loss** (``action_loss``). Every module loss a method trains on (the action,
OURS's memory target, the velocity heads) goes through :meth:`Method.criterion`: the mean
squared error by default, the mean absolute error with ``"l1"``. What is *logged* as an
``*_mse`` (``action_mse``, ``residual_mse``, ...) stays a squared error whatever trains, so
that validation action MSE compares recipes; the validation ``loss`` (what schedules, stops
and selects unless ``select_on`` says otherwise) is the trained criterion. FCA's adversary
keeps its MSE: it is the adversary's regression, not an imitation loss. At ``"mse"`` a model
computes exactly what it did before the option existed.

**Velocity regularisation** (opt-in, ``velocity_weight = w`` in [0, 1); the analogue of the
paper's speed regularisation, its CARLA appendix: ``L_M = alpha L(r) + (1 - alpha) L(v)``,
``alpha = 0.95``, i.e. ``w = 0.05``). Every stream of a method also predicts the world's
velocity state ``v_t`` (the world names its keys: ``World.velocity_keys``) from its feature
through a linear head of its own (:meth:`Method.init_velocity`, created after every other
layer, and only when ``w > 0``: at ``w = 0`` a model has exactly the parameters, losses and
random draws it had before the option existed). Each module's loss becomes
``(1 - w) * its loss + w * criterion(velocity head(feature), v_t)`` (the method's imitation loss).
The targets are standardised per dimension with the mean and std of the training rows
(:meth:`Method.prepare_velocity`, from ``prepare(demos, rows)``) and looked up through
``batch.rows``. Validation rows come from other demonstrations, which have no targets here:
in eval mode the velocity term is left out, so the validation loss (and what schedules, stops
and selects) is the method's own loss, as Keyframe's validation keeps its unweighted loss.
Training logs the velocity term (``velocity_mse``, or ``velocity_l1`` under L1; per stream
``velocity_<loss>_<stream>`` when a method has several).

Histories always carry ``history_frames`` frames, frame 0 the current one; a method
that reads only ``o_t`` simply ignores the rest. ``act`` clips to the world's action
bounds (:meth:`Method.set_action_bounds`; [-1, 1] until a world sets them).
"""

from __future__ import annotations

import numbers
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
    velocity_weight: float = 0.0  # the velocity regularisation's w (init_velocity): 0 is off
    velocity_keys: tuple[str, ...] = ()  # the demonstrations' state keys of v_t, when it is on
    velocity_dim: int = 0  # the width of v_t, when it is on
    action_loss: str = "mse"  # every module's imitation loss (set_action_loss): "mse" or "l1"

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

    def set_action_loss(self, action_loss: str) -> "Method":
        """Train every module on ``action_loss`` (:data:`ACTION_LOSSES`); logs stay squared errors."""
        check_action_loss(action_loss)
        self.action_loss = action_loss
        return self

    def criterion(self, prediction: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """A module's imitation loss, averaged over batch and dimensions: MSE, or L1 with ``action_loss="l1"``."""
        return mse(prediction, target) if self.action_loss == "mse" else l1(prediction, target)

    def per_sample_criterion(self, prediction: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """:meth:`criterion` per sample ``(B,)``, averaged over the action dimensions (for weighted losses)."""
        error = prediction - target
        return torch.mean(error ** 2 if self.action_loss == "mse" else error.abs(), dim=1)

    def logged_mse(self, loss: torch.Tensor, prediction: torch.Tensor, target: torch.Tensor) -> float:
        """The MSE of ``prediction`` for the logs: ``loss`` itself when it is the MSE, else computed apart."""
        return loss.item() if self.action_loss == "mse" else mse(prediction.detach(), target).item()

    def check_history(self, history: torch.Tensor) -> None:
        if history.ndim != 5 or history.shape[1] != self.history_frames:
            raise ValueError(
                f"{self.name} expects histories of shape (B, {self.history_frames}, C, H, W), got {tuple(history.shape)}"
            )

    def prepare(self, demos, rows: np.ndarray | None = None) -> None:
        """Called once with the training demonstrations before training; ``rows`` are those served.

        The velocity regularisation's targets (a no-op without it); a method with its own
        ``prepare`` calls :meth:`prepare_velocity` too.
        """
        self.prepare_velocity(demos, rows)

    # -- the velocity regularisation (opt-in; see the module's docstring) --------------------
    def init_velocity(self, velocity_weight: float, velocity_keys, velocity_dim: int | None,
                      streams: dict[str, int]) -> None:
        """Set up the velocity regularisation: one linear head ``feature -> v_t`` per stream
        (``streams``: name -> feature width, in the order the heads are created).

        Call it at the end of ``__init__``, after every other layer. With ``velocity_weight == 0``
        it creates nothing (no parameter, no buffer, no random draw).
        """
        check_velocity_weight(velocity_weight)
        if velocity_weight == 0:
            return
        keys = tuple(velocity_keys or ())
        if not keys or velocity_dim is None or int(velocity_dim) < 1:
            raise ValueError(f"velocity_weight={velocity_weight} needs the world's velocity state: velocity_keys "
                             f"(the demonstrations' state keys of v_t) and velocity_dim >= 1, got {keys} and "
                             f"{velocity_dim}")
        self.velocity_weight, self.velocity_keys, self.velocity_dim = float(velocity_weight), keys, int(velocity_dim)
        self.velocity_heads = nn.ModuleDict({name: nn.Linear(width, self.velocity_dim)
                                             for name, width in streams.items()})
        # per training row, standardised (prepare_velocity): data, not weights, so not in the state dict
        self.register_buffer("velocity_targets", torch.zeros(0), persistent=False)
        self.velocity_mean: np.ndarray | None = None  # the standardisation, per dimension (training rows)
        self.velocity_std: np.ndarray | None = None

    @property
    def regularises_velocity(self) -> bool:
        return self.velocity_weight > 0

    def prepare_velocity(self, demos, rows: np.ndarray | None = None) -> None:
        """Keep ``v_t`` of every row of ``demos``, standardised with the mean and std of ``rows`` (all if None)."""
        if not self.regularises_velocity:
            return
        velocity = velocity_state(demos, self.velocity_keys)
        if velocity.shape[1] != self.velocity_dim:
            raise ValueError(f"{self.name} was built for a {self.velocity_dim}-dimensional velocity state, the "
                             f"demonstrations' {', '.join(self.velocity_keys)} have {velocity.shape[1]}")
        served = velocity if rows is None else velocity[np.asarray(rows)]
        mean = served.mean(axis=0)
        std = served.std(axis=0)
        std = np.where(std > 1e-6, std, 1.0)  # a constant dimension: centred only
        self.velocity_mean, self.velocity_std = mean.astype(np.float32), std.astype(np.float32)
        targets = ((velocity - mean) / std).astype(np.float32)
        self.velocity_targets = torch.from_numpy(targets).to(self.velocity_targets.device)

    def velocity_losses(self, batch: Batch, features: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Each stream's ``criterion(velocity head(feature), v_t)`` on ``batch`` (standardised targets);
        empty without the regularisation or in eval mode (validation rows have no targets)."""
        if not self.regularises_velocity or not self.training:
            return {}
        if len(self.velocity_targets) == 0:
            raise RuntimeError(f"{self.name} regularises the velocity: call method.prepare(train_demos, rows) "
                               "before training")
        target = self.velocity_targets[batch.rows]
        return {name: self.criterion(self.velocity_heads[name](features[name]), target) for name in self.velocity_heads}

    def with_velocity(self, loss: torch.Tensor, logs: dict, batch: Batch,
                      features: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict]:
        """``(1 - w) * loss + w * (sum of the streams' velocity terms)`` and the logs with ``velocity_mse``
        (``velocity_l1`` under L1; the streams' mean) and, with several streams, ``velocity_<loss>_<stream>``;
        ``(loss, logs)`` unchanged without the regularisation or in eval mode.

        ``loss`` is the sum of the method's module losses: each module's loss is weighted by ``1 - w``
        and its stream's velocity MSE by ``w``.
        """
        terms = self.velocity_losses(batch, features)
        if not terms:
            return loss, logs
        w = self.velocity_weight
        velocity = sum(terms.values())
        key = f"velocity_{self.action_loss}"
        logs = {**logs, key: velocity.item() / len(terms)}
        if len(terms) > 1:
            logs.update({f"{key}_{name}": term.item() for name, term in terms.items()})
        return (1.0 - w) * loss + w * velocity, logs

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


def check_velocity_weight(velocity_weight) -> None:
    """One clear error for a weight outside [0, 1)."""
    if isinstance(velocity_weight, bool) or not isinstance(velocity_weight, numbers.Real) \
            or not 0.0 <= float(velocity_weight) < 1.0:
        raise ValueError(f"velocity_weight must be a number in [0, 1) (0: off; the paper's alpha = 0.95 is 0.05), "
                         f"got {velocity_weight!r}")


ACTION_LOSSES = ("mse", "l1")  # the imitation losses a method can train on (Method.set_action_loss)


def check_action_loss(action_loss) -> None:
    """One clear error for a loss that is not one of :data:`ACTION_LOSSES`."""
    if action_loss not in ACTION_LOSSES:
        raise ValueError(f"action_loss must be one of {', '.join(ACTION_LOSSES)} (mse: the MuJoCo recipe's L2, "
                         f"the presets'; l1: the paper's CARLA recipe), got {action_loss!r}")


def velocity_state(demos, keys) -> np.ndarray:
    """``(N, D)`` float64: the demonstrations' hidden-state ``keys`` side by side (a scalar key is one column)."""
    missing = [k for k in keys if k not in demos.state]
    if missing:
        raise KeyError(f"the demonstrations keep no {', '.join(missing)} in their state (they keep: "
                       f"{', '.join(demos.state) or 'nothing'})")
    columns = [np.asarray(demos.state[k], np.float64).reshape(len(demos), -1) for k in keys]
    return np.concatenate(columns, axis=1)


def mse(prediction: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean squared error over batch and action dimensions (the paper's L2 loss)."""
    return torch.mean((prediction - target) ** 2)


def l1(prediction: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean absolute error over batch and action dimensions (the paper's CARLA loss)."""
    return torch.mean(torch.abs(prediction - target))
