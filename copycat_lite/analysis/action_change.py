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
