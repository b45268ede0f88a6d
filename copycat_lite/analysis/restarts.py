"""The copycat measured in closed loop: restarts, their lags, and timeouts by what the car stood behind.

The copycat's failure is a car that keeps doing what it did: standing after the way has
cleared. These measures read it off a policy's own episodes (toy world):

* a **restart** is a moment after takeover when the car stands (slower than the expert's
  hold-brake speed) and the expert, in that very state, would drive: the lead car has
  driven off, the light has turned green, the pedestrian has cleared the lane;
* its **lag** is the number of steps until the policy first gives throttle (0: at once);
  a restart the policy never answers before the episode ends is **missed**;
* each restart and each timeout is named by what stood nearest ahead
  (:data:`~copycat_lite.worlds.toy.NEAREST`): the lead car, a traffic light, a crossing,
  or a free road.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..evaluate import Evaluation, Rollout
from ..worlds.toy import HOLD_BRAKE_BELOW, NEAREST

CAUSES = tuple(NEAREST.values())  # "free", "lead", "light", "crossing"
CODES = {cause: code for code, cause in NEAREST.items()}  # and back: a cause's NEAREST code


@dataclass(frozen=True)
class Restart:
    """One restart: the step it began, what the car stood behind, and the policy's lag (None: missed)."""

    step: int
    cause: str
    lag: int | None


def restart_events(rollout: Rollout, takeover_step: int) -> list[Restart]:
    """Every restart in one episode after ``takeover_step`` (see the module's definitions)."""
    speed = np.asarray(rollout.info_traces["speed"][:-1], float)  # the state each action was taken in
    nearest = np.asarray(rollout.info_traces["nearest"][:-1], float)
    expert = np.asarray(rollout.expert_actions[:, 0], float)
    action = np.asarray(rollout.actions[:, 0], float)
    due = (speed < HOLD_BRAKE_BELOW) & (expert > 0)
    events = []
    for t in range(takeover_step, len(due)):
        if not due[t] or (t > takeover_step and due[t - 1]):
            continue  # not a restart, or the same one as the step before
        answered = np.flatnonzero(action[t:] > 0)
        events.append(Restart(step=t, cause=NEAREST[int(nearest[t])],
                              lag=int(answered[0]) if len(answered) else None))
    return events


def timeout_cause(rollout: Rollout) -> str | None:
    """What a timed-out episode's car stood nearest at the end (None: the episode did not time out)."""
    if rollout.outcome != "timeout":
        return None
    return NEAREST[int(rollout.info_traces["nearest"][-1])]


def restart_metrics(evaluation: Evaluation, takeover_step: int) -> dict:
    """Per cause: restarts met, the share missed, the median lag of those answered; timeouts per cause.

    ``timeout_<cause>_rate`` is the share of *episodes*; the causes' rates add up to the
    timeout rate. A cause no episode met has ``None`` for its share and lag.
    """
    events = [e for roll in evaluation.rollouts for e in restart_events(roll, takeover_step)]
    n = max(len(evaluation.rollouts), 1)
    causes = [timeout_cause(roll) for roll in evaluation.rollouts]
    metrics = {}
    for cause in CAUSES:
        mine = [e for e in events if e.cause == cause]
        lags = [e.lag for e in mine if e.lag is not None]
        metrics[f"restarts_{cause}"] = len(mine)
        metrics[f"restart_missed_{cause}"] = (len(mine) - len(lags)) / len(mine) if mine else None
        metrics[f"restart_lag_{cause}"] = float(np.median(lags)) if lags else None
        metrics[f"timeout_{cause}_rate"] = causes.count(cause) / n
    return metrics


def pedestrian_collision_rate(evaluation: Evaluation) -> float:
    """The share of episodes that ended running into a pedestrian (``info["hit"]`` at the crossing's code)."""
    return float(np.mean([roll.outcome == "collision" and roll.info_traces["hit"][-1] == CODES["crossing"]
                          for roll in evaluation.rollouts]))
