"""The intervention on observation histories (the paper's Section 5.4).

``do(o~_t) = [o_t, o_t, ..., o_t]``: every history frame replaced by the current
one. A still history tells a copycat that the car is stopped, so it "repeats" a
stop; a causally correct policy acts on what the current frame shows.
"""

from __future__ import annotations

import numpy as np
import torch

from ..data import HistoryBatches
from ..methods.base import Method


def intervene_history(history: torch.Tensor) -> torch.Tensor:
    """``(B, K, C, H, W)`` -> the same shape, every frame a copy of frame 0 (the current one)."""
    if history.ndim != 5:
        raise ValueError(f"a history must have shape (B, K, C, H, W), got {tuple(history.shape)}")
    return history[:, :1].expand_as(history).clone()


def _act(method, history: torch.Tensor, batch) -> np.ndarray:
    """``method.act(history)``; a method that acts on ``a_{t-1}`` too is given the demonstrations' (the
    intervention changes the frames only). Anything with an ``act(history)`` will do."""
    if getattr(method, "reads_previous_action", False):
        return method.act(history, prev_action=batch.prev_action)
    return method.act(history)


@torch.no_grad()
def toy_intervention_change(
    method: Method, batches: HistoryBatches, speed: np.ndarray, min_speed: float = 0.05, batch_size: int = 512
) -> dict[str, float | None]:
    """The paper's metric on the toy world's demonstrations.

    Among states where the car moves (``speed > min_speed``) and the policy drives
    on (``pi(o~_t) > 0``, throttle), the fraction where the policy brakes or stops
    (``pi(do(o~_t)) <= 0``) under the intervention:
    ``N(v>0, pi(o~)>0, pi(do(o~))<=0) / N(v>0, pi(o~)>0)``.
    """
    if len(speed) != len(batches.demos):
        raise ValueError(f"speed has {len(speed)} rows, the demonstrations {len(batches.demos)}")
    moving_driving, changed = 0, 0
    for batch in batches.iterate(batch_size):
        rows = batch.rows.cpu().numpy()
        original = _act(method, batch.history, batch)[:, 0]
        intervened = _act(method, intervene_history(batch.history), batch)[:, 0]
        eligible = (speed[rows] > min_speed) & (original > 0)
        moving_driving += int(eligible.sum())
        changed += int((eligible & (intervened <= 0)).sum())
    return {
        "eligible_states": moving_driving,
        "changed_states": changed,
        # undefined (None) for a policy that never drives on in a moving state
        "change_rate": changed / moving_driving if moving_driving else None,
    }


def reads_history(method: Method) -> bool:
    """Whether a method's action can depend on the past frames (BCSO's cannot: it reads ``o_t`` alone)."""
    return getattr(method, "frames_read", method.history_frames) > 1


def expert_residual_scale(demos, quantile: float = 0.5) -> float:
    """The expert's typical one-step action change: a quantile (default the median) of ``||a_t - a_{t-1}||``.

    Rows at an episode start are left out (their ``a_{-1} = 0`` is a convention, not
    a change the expert made). Read it on the *training* split.
    """
    inside = ~np.asarray(demos.episode_starts, bool)
    if not inside.any():
        raise ValueError("no rows inside an episode: the expert's action change is undefined")
    change = np.linalg.norm(demos.actions[inside] - demos.prev_actions[inside], axis=1)
    return float(np.quantile(change, quantile))


@torch.no_grad()
def continuous_intervention_change(
    method: Method, batches: HistoryBatches, threshold: float, batch_size: int = 512
) -> dict[str, float | int]:
    """The intervention on continuous actions (MuJoCo-Image), where "stops" has no meaning.

    The toy metric asks whether a driving policy stops once its history stands still.
    A hopper has no "stop"; what carries over is *how much the action moves when only
    the motion in the history is taken away*. With ``d = ||pi(do(o~_t)) - pi(o~_t)||``
    (actions clipped to [-1, 1], as the policy acts):

    * ``change_rate``: the share of states with ``d > threshold``. Pass the expert's
      typical one-step change, :func:`expert_residual_scale` of the training split:
      a policy whose action moves by more than the expert's own action usually moves
      in a step has changed its behaviour by an amount that matters, not by noise;
      the Table 4 analogue (lower: fewer copycat reactions);
    * ``relative_change``: ``mean(d) / mean(||pi(o~_t)||)``, the size of the change
      against the size of the actions. A ratio of means rather than a mean of
      ratios: single states with a near-zero action would dominate the latter;
    * ``mean_change`` (action units) and ``states``.

    A method that reads only ``o_t`` (BCSO) gives exactly 0: the intervention leaves
    its input unchanged.
    """
    if threshold <= 0:
        raise ValueError(f"threshold must be positive, got {threshold}")
    original, intervened = actions_before_and_after(method, batches, batch_size)
    change, size = np.linalg.norm(intervened - original, axis=1), np.linalg.norm(original, axis=1)
    return {
        "states": int(len(change)),
        "threshold": float(threshold),
        "change_rate": float(np.mean(change > threshold)),
        "relative_change": float(change.mean() / max(size.mean(), 1e-12)),
        "mean_change": float(change.mean()),
    }


@torch.no_grad()
def actions_before_and_after(method: Method, batches: HistoryBatches, batch_size: int = 512
                             ) -> tuple[np.ndarray, np.ndarray]:
    """``(pi(o~_t), pi(do(o~_t)))`` for every state ``batches`` serves, in its order: ``(N, A)`` each."""
    original, intervened = [], []
    for batch in batches.iterate(batch_size):
        original.append(_act(method, batch.history, batch))
        intervened.append(_act(method, intervene_history(batch.history), batch))
    return np.concatenate(original), np.concatenate(intervened)


def intervention_distances(method: Method, batches: HistoryBatches, batch_size: int = 512) -> np.ndarray:
    """``d_t = ||pi(do(o~_t)) - pi(o~_t)||`` for every state ``batches`` serves: how far the intervention moves it."""
    original, intervened = actions_before_and_after(method, batches, batch_size)
    return np.linalg.norm(intervened - original, axis=1)
