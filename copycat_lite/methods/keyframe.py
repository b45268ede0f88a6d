"""Keyframe: keyframe-focused imitation (Wen et al. 2021), re-weighting the moments that matter.

Where the expert's action is *predictable from its previous actions*, a copycat is
right for free; the samples where the action changes unexpectedly (braking for a
red light or a braking car, starting again) are the ones a copycat gets wrong. Keyframe finds them
and up-weights them in an otherwise ordinary BCOH loss:

1. an **action-prediction-error (APE) model**, a small MLP from the previous ``P``
   actions ``[a_{t-1}, ..., a_{t-P}]`` to ``a_t``, is fitted on the training
   demonstrations (:func:`fit_ape_model`);
2. each sample's **APE** is that model's squared error on it (:func:`action_prediction_errors`);
3. **weights** ``w = 1 + (W - 1) * [APE > tau]``, ``W = 5``, ``tau`` the APE at the
   top 10% (:func:`keyframe_weights`);
4. the policy is a BCOH trained with the **weighted mean** of per-sample squared errors.

``prepare(demos, rows)`` runs steps 1-3 before training and keeps one weight per
demonstration row in a buffer; ``loss(batch)`` looks them up through ``batch.rows``.

Choices, and where they differ from the authors' (CARLA) code:

* APE model: one hidden layer of 300, LeakyReLU(0.2), ``P = 9`` previous actions,
  zero-padded before an episode starts (as theirs). Adam 1e-3 (as theirs), but
  ``ape_epochs = 30`` with batches of 256 instead of 300 epochs of 512: a few seconds
  on the toy world's lite demonstrations, and the model only has to *rank* samples.
  Fitted and evaluated on the same rows (theirs holds out 20%), for the same reason.
* The APE of a sample with several action dimensions is the sum of squared errors
  (any monotone error gives the same ranking).
* ``tau``: with the APEs sorted from the largest, ``tau`` is the largest APE *outside*
  the top ``round(0.1 * N)``. A sample is up-weighted only if its APE is strictly
  above ``tau``, so samples with equal APE always get equal weights, and ties at the
  boundary make the up-weighted share *smaller* than 10%, never larger. Identical
  APEs are common where actions repeat: on the toy world every step of a stop has
  the same nine previous actions (full brake) and the same target, and those steps,
  a sixth of the rows, tie exactly at ``tau``; they stay at weight 1 (a stop is
  predictable, not a keyframe), and only a few percent of the rows are up-weighted.
  ``key_fraction`` in the training log shows the share per batch.
* Which rows are ranked: ``rows`` (the rows the trainer serves, e.g. those after the
  take-over step), or every row if it is ``None``. Other rows keep weight 1.
* The loss is ``sum(w_i * e_i) / sum(w_i)``, a weighted *mean*; the authors' code
  sums over the batch (a quirk that ties the loss scale to the batch size).
* In eval mode (validation, which drives early stopping and the LR schedule) the
  loss is the plain action MSE: validation rows belong to another demonstration
  set, which has no weights, and so the stopping signal is BCOH's.
* The APE model draws its initial weights and batches from torch's global generator
  (seeded by :func:`~copycat_lite.seeding.seed_everything`); it is thrown away after
  ``prepare``; the APEs and ``tau`` stay as ``ape`` and ``ape_threshold``.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from .bc import BCOH


def previous_actions(demos, window: int, rows: np.ndarray | None = None) -> np.ndarray:
    """``(len(rows), window * A)``: ``[a_{t-1}, ..., a_{t-window}]`` per row, zeros before its episode's start."""
    rows = np.arange(len(demos)) if rows is None else np.asarray(rows)
    lags = np.arange(1, window + 1)[None, :]
    inside = demos.timesteps[rows][:, None] >= lags  # (N, P): a_{t-j} exists in this episode
    source = np.clip(rows[:, None] - lags, 0, None)
    past = np.where(inside[..., None], demos.actions[source], 0.0)  # (N, P, A)
    return past.reshape(len(rows), -1).astype(np.float32)


def make_ape_model(window: int, action_dim: int, hidden: int = 300) -> nn.Module:
    return nn.Sequential(nn.Linear(window * action_dim, hidden), nn.LeakyReLU(0.2), nn.Linear(hidden, action_dim))


def fit_ape_model(inputs: np.ndarray, targets: np.ndarray, window: int, epochs: int = 30, batch_size: int = 256,
                  learning_rate: float = 1e-3) -> nn.Module:
    """Fit the APE model (MSE, Adam) from previous actions to the current action."""
    x, y = torch.from_numpy(inputs), torch.from_numpy(np.asarray(targets, np.float32))
    model = make_ape_model(window, y.shape[1])
    optimizer = torch.optim.Adam(model.parameters(), lr=learning_rate)
    for _ in range(epochs):
        for picks in torch.randperm(len(x)).split(batch_size):
            optimizer.zero_grad(set_to_none=True)
            torch.mean((model(x[picks]) - y[picks]) ** 2).backward()
            optimizer.step()
    return model.eval()


@torch.no_grad()
def action_prediction_errors(model: nn.Module, inputs: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Each sample's APE: the squared error of the APE model, summed over action dimensions."""
    prediction = model(torch.from_numpy(inputs)).numpy()
    return np.sum((prediction - targets) ** 2, axis=1)


def keyframe_threshold(ape: np.ndarray, top_fraction: float = 0.1) -> float:
    """``tau``: the largest APE outside the top ``round(top_fraction * N)`` (see the module's docstring)."""
    if not 0.0 <= top_fraction < 1.0:
        raise ValueError(f"top_fraction must be in [0, 1), got {top_fraction}")
    ranked = np.sort(np.asarray(ape, np.float64))[::-1]
    return float(ranked[min(int(round(top_fraction * len(ranked))), len(ranked) - 1)])


def keyframe_weights(ape: np.ndarray, top_fraction: float = 0.1, weight: float = 5.0) -> tuple[np.ndarray, float]:
    """(``w = 1 + (weight - 1) * [APE > tau]`` per sample, ``tau``)."""
    tau = keyframe_threshold(ape, top_fraction)
    return (1.0 + (weight - 1.0) * (np.asarray(ape) > tau)).astype(np.float32), tau


class KeyframeWeighting:
    """Keyframe's sample weights and weighted loss, for any history-reading network (a mixin before it).

    :class:`KeyframeFocused` puts them on BCOH's network; the two-stream ablation on OURS's
    two streams (:mod:`copycat_lite.methods.two_stream`). The network gives ``features(history)``,
    ``head_of(features)`` (its action) and ``regularised(loss, logs, batch, features)`` (the
    velocity regularisation on those features, a no-op unless it is on).
    """

    def init_keyframe(self, action_window: int = 9, key_weight: float = 5.0, top_fraction: float = 0.1,
                      ape_epochs: int = 30, ape_batch_size: int = 256, ape_learning_rate: float = 1e-3) -> None:
        self.action_window, self.key_weight, self.top_fraction = action_window, key_weight, top_fraction
        self.ape_epochs, self.ape_batch_size, self.ape_learning_rate = ape_epochs, ape_batch_size, ape_learning_rate
        # Per training row; bookkeeping of the data, not of the model, so not in the state dict.
        self.register_buffer("row_weights", torch.ones(0), persistent=False)
        self.ape: np.ndarray | None = None
        self.ape_threshold: float | None = None

    def prepare(self, demos, rows: np.ndarray | None = None) -> None:
        """Fit the APE model on ``rows`` of the training demonstrations and store one weight per row."""
        rows = np.arange(len(demos)) if rows is None else np.asarray(rows)
        inputs, targets = previous_actions(demos, self.action_window, rows), demos.actions[rows]
        model = fit_ape_model(inputs, targets, self.action_window, self.ape_epochs, self.ape_batch_size,
                              self.ape_learning_rate)
        self.ape = action_prediction_errors(model, inputs, targets)
        weights, self.ape_threshold = keyframe_weights(self.ape, self.top_fraction, self.key_weight)
        row_weights = np.ones(len(demos), np.float32)
        row_weights[rows] = weights
        self.row_weights = torch.from_numpy(row_weights).to(self.row_weights.device)
        self.prepare_velocity(demos, rows)  # the velocity regularisation's targets (a no-op without it)

    def loss(self, batch):
        feature = self.features(batch.history)
        prediction = self.head_of(feature)
        per_sample = self.per_sample_criterion(prediction, batch.action)
        unweighted = per_sample.mean()
        action_mse = self.logged_mse(unweighted, prediction, batch.action)
        if not self.training:
            return unweighted, {"action_mse": action_mse}
        if len(self.row_weights) == 0:
            raise RuntimeError(f"{self.name} needs its sample weights: call method.prepare(train_demos) before training")
        weights = self.row_weights[batch.rows]
        loss = torch.sum(weights * per_sample) / torch.sum(weights)
        # the velocity regularisation (off by default): (1 - w) * the weighted loss + w * velocity MSE
        return self.regularised(loss, {"action_mse": action_mse, f"weighted_{self.action_loss}": loss.item(),
                                       "key_fraction": (weights > 1).float().mean().item()}, batch, feature)


class KeyframeFocused(KeyframeWeighting, BCOH):
    name = "Keyframe"

    def __init__(self, history_frames: int, action_dim: int, image_size: int, feature_dim: int,
                 action_window: int = 9, key_weight: float = 5.0, top_fraction: float = 0.1,
                 ape_epochs: int = 30, ape_batch_size: int = 256, ape_learning_rate: float = 1e-3,
                 backbone: str = "cnn", head_hidden: int = 0, **options):
        super().__init__(history_frames, action_dim, image_size, feature_dim, backbone=backbone,
                         head_hidden=head_hidden, **options)
        self.init_keyframe(action_window, key_weight, top_fraction, ape_epochs, ape_batch_size, ape_learning_rate)
