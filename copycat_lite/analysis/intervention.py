"""The intervention on observation histories (the paper's Section 5.4).

``do(o~_t) = [o_t, o_t, ..., o_t]``: every history frame replaced by the current
one. A still history tells a copycat that the car is stopped, so it "repeats" a
stop; a causally correct policy acts on what the current frame shows.
"""

from __future__ import annotations

import numpy as np
import torch

from ..demos import HistoryBatches
from ..methods.base import Method


def intervene_history(history: torch.Tensor) -> torch.Tensor:
    """``(B, K, C, H, W)`` -> the same shape, every frame a copy of frame 0 (the current one)."""
    if history.ndim != 5:
        raise ValueError(f"a history must have shape (B, K, C, H, W), got {tuple(history.shape)}")
    return history[:, :1].expand_as(history).clone()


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
        rows = batch["rows"].cpu().numpy()
        original = method.act(batch["history"])[:, 0]
        intervened = method.act(intervene_history(batch["history"]))[:, 0]
        eligible = (speed[rows] > min_speed) & (original > 0)
        moving_driving += int(eligible.sum())
        changed += int((eligible & (intervened <= 0)).sum())
    return {
        "eligible_states": moving_driving,
        "changed_states": changed,
        # undefined (None) for a policy that never drives on in a moving state
        "change_rate": changed / moving_driving if moving_driving else None,
    }
