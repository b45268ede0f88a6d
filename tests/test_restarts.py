"""The copycat measured in closed loop (analysis/restarts.py): restarts, lags, timeouts by cause."""

import numpy as np
import pytest

from copycat_lite.analysis.restarts import restart_events, restart_metrics, timeout_cause
from copycat_lite.evaluate import Evaluation, Rollout
from copycat_lite.worlds.toy import NEAREST

CODE = {name: code for code, name in NEAREST.items()}


def rollout(speed, expert, action, nearest, outcome="timeout"):
    """A rollout whose state before step t has ``speed[t]``, ``nearest[t]`` (the traces have one value more)."""
    steps = len(action)
    return Rollout(seed=0, outcome=outcome, steps=steps, total_reward=0.0,
                   actions=np.asarray(action, np.float32).reshape(-1, 1),
                   expert_actions=np.asarray(expert, np.float32).reshape(-1, 1),
                   info_traces={"speed": np.append(speed, speed[-1]),
                                "nearest": np.append([CODE[n] for n in nearest], CODE[nearest[-1]])})


def test_a_restart_answered_late_and_one_missed():
    # standing at a crossing 0-9; the expert would go from step 4; the policy gives throttle at step 7
    speed = [0.0] * 10 + [0.3] * 5 + [0.0] * 10
    expert = [-1] * 4 + [0.7] * 6 + [0.2] * 5 + [-1] * 3 + [0.7] * 7
    action = [-1] * 7 + [0.5] * 3 + [0.2] * 5 + [-1] * 10  # and never at the second restart (a light)
    nearest = ["crossing"] * 15 + ["light"] * 10
    events = restart_events(rollout(speed, expert, action, nearest), takeover_step=0)
    assert [(e.step, e.cause, e.lag) for e in events] == [(4, "crossing", 3), (18, "light", None)]
    # the restart's own episode: a takeover after the first restart began sees only the second
    assert [e.step for e in restart_events(rollout(speed, expert, action, nearest), takeover_step=5)] == [5, 18]


def test_metrics_per_cause_and_timeouts_add_up():
    stuck = rollout([0.0] * 6, [-1, -1, 0.7, 0.7, 0.7, 0.7], [-1] * 6, ["crossing"] * 6)
    at_once = rollout([0.0] * 6, [-1, 0.7, 0.7, 0.7, 0.7, 0.7], [-1, 0.7, 0.7, 0.7, 0.7, 0.7], ["lead"] * 6,
                      outcome="success")
    behind = rollout([0.0] * 4, [-1] * 4, [-1] * 4, ["lead"] * 4)  # timed out behind a lead that never left
    found = restart_metrics(Evaluation([stuck, at_once, behind]), takeover_step=0)
    assert found["restarts_crossing"] == 1 and found["restart_missed_crossing"] == 1.0
    assert found["restart_lag_crossing"] is None
    assert found["restarts_lead"] == 1 and found["restart_missed_lead"] == 0.0 and found["restart_lag_lead"] == 0.0
    assert found["restarts_light"] == 0 and found["restart_missed_light"] is None
    assert found["timeout_crossing_rate"] == pytest.approx(1 / 3) and found["timeout_lead_rate"] == pytest.approx(1 / 3)
    assert sum(found[f"timeout_{c}_rate"] for c in NEAREST.values()) == pytest.approx(2 / 3)
    assert timeout_cause(at_once) is None and timeout_cause(stuck) == "crossing"


def test_the_expert_itself_restarts_at_once_in_the_toy_world():
    """On the expert's own episodes every restart is answered at once (the measure's zero)."""
    from copycat_lite.evaluate import rollout_policy
    from copycat_lite.experiments.worlds import ToyWorld
    from copycat_lite.worlds.toy import CopycatDrivingEnv

    evaluation = rollout_policy(None, lambda: CopycatDrivingEnv(crossing=True), seeds=range(6), history_frames=1,
                                record_info=ToyWorld.record_info, outcomes=ToyWorld.outcomes)
    found = restart_metrics(evaluation, takeover_step=0)
    assert found["restarts_crossing"] >= 5 and found["restart_missed_crossing"] == 0.0
    assert all(found[f"restart_lag_{c}"] in (None, 0.0) for c in NEAREST.values())
    assert found["timeout_crossing_rate"] == 0.0
