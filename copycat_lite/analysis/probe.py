"""Probes: what a frozen representation still says about the previous action (the paper's Table 4, bottom row).

The paper regresses ``a_{t-1}`` from a trained model's representation with a
2-layer MLP and reads the validation MSE as a proxy for the information the
representation keeps about the previous action: **higher MSE, less information**,
less of the copycat shortcut. Taught in ``notebooks/02_mutual_information_bound.ipynb``
(first use, on OURS and BCOH) and ``notebooks/05_intervention_and_probe.ipynb``
(every method, both worlds).

The recipe, the same for every method and world:

1. freeze the model and read ``method.features(history)`` on every row of the
   training and the validation split (:func:`frozen_outputs`); the feature is the
   one the method names in ``feature_name`` (OURS: the memory feature ``m_t``;
   BCOH, HD, Keyframe, DAgger: the encoder's output; FCA: its embedding ``e_t``;
   BCSO: its encoder's output, which reads ``o_t`` alone);
2. fit the probe on the **training split only** (:func:`fit_probe`): the features
   and the target are standardised with the training split's mean and standard
   deviation, then an MLP with one hidden layer of 64 units (two linear layers:
   the paper's "2-layer MLP") is fitted by scikit-learn's Adam with early stopping.
   Early stopping holds out 10% of the *training* rows, never validation rows;
3. score it on the validation split (:func:`probe_scores`): the MSE in the
   target's own units (mean over action dimensions) and the MSE divided by the
   target's validation variance (per dimension, then averaged), so that 1 means
   "no better than predicting the mean" and numbers compare across worlds.

``a_t`` is probed the same way as a control: a representation that drives a good
policy must predict ``a_t`` well, so a high ``a_{t-1}`` MSE is only interesting
next to a low ``a_t`` MSE. A probe's MSE is a proxy, not an information measure:
a different probe could read more.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import torch
from sklearn.compose import TransformedTargetRegressor
from sklearn.exceptions import ConvergenceWarning
from sklearn.neural_network import MLPRegressor
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from threadpoolctl import threadpool_limits

from ..data import HistoryBatches
from ..methods.base import Method

PROBE_HIDDEN = 64  # units in the probe's one hidden layer
PROBE_MAX_ITER = 200  # epochs at most (early stopping usually ends it sooner)


@torch.no_grad()
def frozen_outputs(model: Method, batches: HistoryBatches, batch_size: int = 512) -> tuple[np.ndarray, np.ndarray | None]:
    """``(features, residual predictions or None)`` of a trained model on every row ``batches`` serves.

    The features are ``model.features(history)``; the second item is OURS's residual
    head's prediction of ``a_t - a_{t-1}`` (``None`` for a method without ``streams``).
    The model is put in eval mode and left there.
    """
    model.eval()
    device = next(model.parameters()).device  # batches may live on another device than the model
    features, residuals = [], []
    for batch in batches.iterate(batch_size):
        history = batch.history.to(device)
        features.append(model.features(history).float().cpu().numpy())
        if hasattr(model, "streams"):
            residuals.append(model.streams(history)[1].float().cpu().numpy())
    return np.concatenate(features), (np.concatenate(residuals) if residuals else None)


def fit_probe(train_x: np.ndarray, train_y: np.ndarray, seed: int = 0, hidden: int = PROBE_HIDDEN,
              max_iter: int = PROBE_MAX_ITER) -> TransformedTargetRegressor:
    """A 2-layer MLP (one hidden layer of ``hidden``) on standardised features and a standardised target.

    It sees only what it is given: pass the training split. ``train_y`` is ``(N,)`` or
    ``(N, A)``; the scalers' statistics come from these rows alone.
    """
    train_x, train_y = np.asarray(train_x), np.asarray(train_y)
    if len(train_x) != len(train_y):
        raise ValueError(f"{len(train_x)} feature rows but {len(train_y)} target rows")
    mlp = MLPRegressor(hidden_layer_sizes=(hidden,), early_stopping=True, max_iter=max_iter, random_state=seed)
    probe = TransformedTargetRegressor(make_pipeline(StandardScaler(), mlp), transformer=StandardScaler())
    with warnings.catch_warnings(), threadpool_limits(limits=1):  # one BLAS thread: small problems, busy machines
        warnings.simplefilter("ignore", ConvergenceWarning)  # tiny smoke budgets stop early; expected there
        return probe.fit(train_x, train_y)


def predict(probe: TransformedTargetRegressor, x: np.ndarray) -> np.ndarray:
    """The probe's predictions as ``(N, A)`` (a single target comes back as one column)."""
    with threadpool_limits(limits=1):
        out = np.asarray(probe.predict(x))
    return out.reshape(len(x), -1)


@dataclass(frozen=True)
class ProbeScore:
    target: str
    mse: float  # validation MSE, mean over action dimensions (target units squared)
    normalised_mse: float  # per dimension MSE / Var_val(target), averaged: 1 = no better than the mean
    train_mse: float  # the same MSE on the training split (how well the probe fitted)
    train_rows: int
    val_rows: int

    def as_metrics(self, prefix: str) -> dict[str, float | int]:
        return {f"{prefix}_mse": self.mse, f"{prefix}_normalised_mse": self.normalised_mse,
                f"{prefix}_train_mse": self.train_mse}


def _two_d(y: np.ndarray) -> np.ndarray:
    y = np.asarray(y, np.float64)
    return y.reshape(len(y), -1)


def probe_scores(train_x: np.ndarray, train_y: np.ndarray, val_x: np.ndarray, val_y: np.ndarray, target: str,
                 seed: int = 0, **probe_kwargs) -> tuple[ProbeScore, TransformedTargetRegressor]:
    """Fit a probe on the training rows, score it on the validation rows: ``(score, fitted probe)``.

    The validation arrays are used only after :func:`fit_probe` has returned.
    """
    train_y2, val_y2 = _two_d(train_y), _two_d(val_y)
    fit_target = train_y2[:, 0] if train_y2.shape[1] == 1 else train_y2
    probe = fit_probe(train_x, fit_target, seed=seed, **probe_kwargs)
    val_error = (predict(probe, val_x) - val_y2) ** 2
    train_error = (predict(probe, train_x) - train_y2) ** 2
    variance = val_y2.var(axis=0)
    if np.any(variance <= 0):
        raise ValueError(f"the validation {target} is constant in some dimension: its normalised MSE is undefined")
    score = ProbeScore(
        target=target,
        mse=float(val_error.mean()),
        normalised_mse=float(np.mean(val_error.mean(axis=0) / variance)),
        train_mse=float(train_error.mean()),
        train_rows=len(train_x),
        val_rows=len(val_x),
    )
    return score, probe


PROBE_TARGETS = ("prev_action", "action")


def probe_targets(batches: HistoryBatches) -> dict[str, np.ndarray]:
    """``a_{t-1}`` (zero at an episode start) and ``a_t`` of the rows ``batches`` serves, in its order.

    Probes run on the expert's demonstrations, where the previous action is the one
    that moved the world to ``o_t``.
    """
    rows = batches.rows.cpu().numpy()
    demos = batches.demos
    return {"prev_action": np.asarray(demos.prev_actions[rows], np.float32),
            "action": np.asarray(demos.actions[rows], np.float32)}


def probe_model(model: Method, train_batches: HistoryBatches, val_batches: HistoryBatches, seed: int = 0,
                targets: tuple[str, ...] = PROBE_TARGETS, batch_size: int = 512) -> dict[str, ProbeScore]:
    """Probe one frozen model's ``features`` for each target (``prev_action``, ``action``).

    Same splits, same probe settings for every method: the comparison is between
    representations, not between probes.
    """
    train_x, _ = frozen_outputs(model, train_batches, batch_size)
    val_x, _ = frozen_outputs(model, val_batches, batch_size)
    train_t, val_t = probe_targets(train_batches), probe_targets(val_batches)
    return {name: probe_scores(train_x, train_t[name], val_x, val_t[name], name, seed=seed)[0] for name in targets}


__all__ = ["PROBE_HIDDEN", "PROBE_MAX_ITER", "PROBE_TARGETS", "ProbeScore", "fit_probe", "frozen_outputs",
           "predict", "probe_model", "probe_scores", "probe_targets"]
