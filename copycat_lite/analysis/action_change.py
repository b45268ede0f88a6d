"""The paper's Table 1 statistic: how often an expert's action barely changes from one step to the next."""

from __future__ import annotations

import numpy as np

from ..data import Demonstrations

# The paper's Table 1 bins of ||a_t - a_{t-1}||^2.
ACTION_CHANGE_EDGES = (0.0, 1e-3, 1e-2, 1e-1, float("inf"))
ACTION_CHANGE_LABELS = ("[0, 1e-3)", "[1e-3, 1e-2)", "[1e-2, 1e-1)", ">= 1e-1")


def action_change_fractions(demos: Demonstrations, edges=ACTION_CHANGE_EDGES) -> dict[str, float]:
    """The share of steps whose ||a_t - a_{t-1}||^2 falls in each of the paper's Table 1 bins.

    Episode starts are left out: their ``a_{-1} = 0`` is a convention, not an action.
    """
    inside = ~np.asarray(demos.episode_starts, bool)
    change = np.sum((demos.actions[inside] - demos.prev_actions[inside]) ** 2, axis=1)
    inner_edges = np.asarray(edges[1:-1], dtype=np.float64)  # bins are [lo, hi); the last is open above
    counts = np.bincount(np.searchsorted(inner_edges, change, side="right"), minlength=len(edges) - 1)
    total = max(int(counts.sum()), 1)
    labels = ACTION_CHANGE_LABELS if tuple(edges) == ACTION_CHANGE_EDGES else [
        f"[{lo:g}, {hi:g})" for lo, hi in zip(edges[:-1], edges[1:])]
    return {label: float(count) / total for label, count in zip(labels, counts)}


def repeat_baseline(demos: Demonstrations) -> dict[str, float]:
    """How well "repeat a_{t-1}" predicts a_t, against the mean action, inside episodes.

    ``repeat_mse`` is the MSE of the copycat answer a_{t-1}, ``mean_mse`` that of the
    constant mean action (the action's variance per joint, averaged), and ``ratio`` their
    quotient: below 1, a policy that can read a_{t-1} from a history of frames beats
    the mean for free (the copycat shortcut); near 0, it is almost the whole answer.
    Takes a demonstration set or an expert rollout (:func:`copycat_lite.data.collect.expert_rollout`).
    """
    inside = ~np.asarray(demos.episode_starts, bool)
    a, a_prev = np.asarray(demos.actions)[inside], np.asarray(demos.prev_actions)[inside]
    if len(a) < 2:
        raise ValueError(f"need at least two steps inside episodes to compare, got {len(a)}")
    repeat_mse = float(np.mean((a - a_prev) ** 2))
    mean_mse = float(np.mean((a - a.mean(0)) ** 2))
    return {"repeat_mse": repeat_mse, "mean_mse": mean_mse, "ratio": repeat_mse / mean_mse}


def predict_zero_residual_mse(demos: Demonstrations) -> float:
    """E[r²]: the MSE of predicting the residual ``r_t = a_t - a_{t-1}`` as zero, over every row.

    The row set and the target are OURS's memory loss's (``a_{-1} = 0`` at an episode start, which
    :func:`repeat_baseline` leaves out), so that OURS's ``residual_mse`` reads against it directly:
    near 1× of it, the memory stream has learnt next to nothing about the action's change.
    """
    change = np.asarray(demos.actions, np.float64) - np.asarray(demos.prev_actions, np.float64)
    if change.size == 0:
        raise ValueError("no rows to measure the residual on")
    return float(np.mean(change ** 2))


def action_change_table(rows: dict[str, dict[str, float]]) -> str:
    """Table 1's layout as text: one line per named row of :func:`action_change_fractions`, in percent."""
    lines = [f"{'||a_t - a_(t-1)||^2':22s}" + "".join(f"{label:>14s}" for label in ACTION_CHANGE_LABELS)]
    lines += [f"{name:22s}" + "".join(f"{100 * row[label]:13.1f}%" for label in ACTION_CHANGE_LABELS)
              for name, row in rows.items()]
    return "\n".join(lines)
