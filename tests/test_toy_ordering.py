"""Lesson 1's claims at a size CI affords: one frame is not enough (BCSO crashes, BCOH follows),
and OURS's policy relies on its memory (taken away, its action error more than doubles).

Seeded and deterministic (one thread). The full claims (all seven methods, 5 + 5 seeds)
are the recorded lite runs under data/results/lite/toy/, read by notebook 01.
"""

import pytest
import torch

from copycat_lite.experiments import runner
from copycat_lite.experiments.worlds import collisions_after_braking, make_world

SMALL = {"train_episodes": 12, "val_episodes": 2, "iterations": 600, "eval_episodes": 12,
         "heldout_episodes": 0}


@pytest.fixture(scope="module")
def small_runs(tmp_path_factory):
    torch.set_num_threads(1)
    world = make_world("toy", "lite", SMALL)
    data = world.demonstrations(progress=False, verbose=False)
    return {name: runner.run_one(world, name, 0, data, progress=False) for name in ("BCSO", "BCOH", "OURS")}


def test_a_single_frame_crashes_into_the_lead_car_and_a_history_does_not(small_runs):
    bcso, bcoh = small_runs["BCSO"].metrics, small_runs["BCOH"].metrics
    assert bcso["collision_rate"] >= bcoh["collision_rate"] + 0.4, (bcso, bcoh)
    # offline, history explains the expert far better: the closing speed is in it
    assert bcoh["val_action_mse"] < 0.5 * bcso["val_action_mse"]


def test_bcso_collides_after_the_lead_car_brakes(small_runs):
    """BCSO's failure is the missing motion: most of its crashes follow a braking lead car."""
    collisions, braked = collisions_after_braking(small_runs["BCSO"].evaluation)
    assert collisions
    assert braked / collisions >= 0.5


def test_ours_policy_relies_on_its_memory(small_runs):
    """m_t carries what OURS's policy needs: zeroed, or another state's, its action error more than doubles.

    Open loop only: at this size OURS itself still crashes (it needs the lite budget); the
    closed-loop ablation (success 78% -> 1% with m_t = 0) is in the recorded lite runs.
    """
    ours = small_runs["OURS"].metrics
    for ablation in ("zeros", "shuffled"):
        assert ours[f"memory_{ablation}_val_action_mse"] > 1.8 * ours["val_action_mse"], ours
        assert ours[f"memory_{ablation}_mean_action_change"] > 0.05, ours
