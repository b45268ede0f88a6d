"""Lesson 1's claims at a size CI affords: one frame is not enough (BCSO crashes, BCOH follows),
and OURS's policy relies on its memory (taken away, its action error more than doubles).

Seeded and deterministic (one thread). The full claims (all seven methods, 5 + 5 seeds)
are the recorded lite runs under data/results/lite/toy/, read by notebook 01.
"""

import pickle

import pytest
import torch
from filelock import FileLock

from copycat_lite.experiments import runner
from copycat_lite.experiments.worlds import collisions_after_braking, make_world

SMALL = {"train_episodes": 12, "val_episodes": 2, "iterations": 600, "eval_episodes": 12,
         "heldout_episodes": 0}


def _trained_once(tmp_path_factory, name: str) -> runner.Run:
    """``name`` trained at SMALL once per test session, whichever xdist worker asks first.

    The three tests may run on different workers (``--dist worksteal``); each run is pickled into the
    session's shared temporary folder under a file lock, so a second worker reads it instead of
    training it again (pytest-xdist's documented pattern for work done once per session).
    """
    shared = tmp_path_factory.getbasetemp()
    if shared.name.startswith("popen-gw"):  # a worker's own folder: its parent is the session's
        shared = shared.parent
    path = shared / f"toy-ordering-{name}.pkl"
    with FileLock(f"{path}.lock"):
        if path.exists():
            return pickle.loads(path.read_bytes())
        torch.set_num_threads(1)
        world = make_world("toy", "lite", SMALL)
        run = runner.run_one(world, name, 0, world.demonstrations(progress=False, verbose=False), progress=False)
        path.write_bytes(pickle.dumps(run))
        return run


@pytest.fixture(scope="module")
def small_runs(tmp_path_factory):
    """The runs each test asks for, by method (``small_runs("OURS")``)."""
    return lambda name: _trained_once(tmp_path_factory, name)


def test_a_single_frame_crashes_into_the_lead_car_and_a_history_does_not(small_runs):
    bcso, bcoh = small_runs("BCSO").metrics, small_runs("BCOH").metrics
    assert bcso["collision_rate"] >= bcoh["collision_rate"] + 0.4, (bcso, bcoh)
    # offline, history explains the expert far better: the closing speed is in it
    assert bcoh["val_action_mse"] < 0.5 * bcso["val_action_mse"]


def test_bcso_collides_after_the_lead_car_brakes(small_runs):
    """BCSO's failure is the missing motion: most of its crashes follow a braking lead car."""
    collisions, braked = collisions_after_braking(small_runs("BCSO").evaluation)
    assert collisions
    assert braked / collisions >= 0.5


def test_ours_policy_relies_on_its_memory(small_runs):
    """m_t carries what OURS's policy needs: zeroed, or another state's, its action error more than doubles.

    Open loop only: at this size OURS itself still crashes (it needs the lite budget); the
    closed-loop ablation (success 78% -> 1% with m_t = 0) is in the recorded lite runs.
    """
    ours = small_runs("OURS").metrics
    for ablation in ("zeros", "shuffled"):
        assert ours[f"memory_{ablation}_val_action_mse"] > 1.8 * ours["val_action_mse"], ours
        assert ours[f"memory_{ablation}_mean_action_change"] > 0.05, ours
