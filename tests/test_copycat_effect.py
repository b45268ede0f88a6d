"""The scientific claim of lesson 1, at a size CI can afford: BCOH copycats on the toy world, OURS much less.

Seeded and small (a fraction of the ``lite`` budget); the full claim over five
seeds is the recorded ``lite`` run under ``data/results/lite/toy/``.
"""

import dataclasses

import pytest
import torch

from copycat_lite.experiments.runner import run_one
from copycat_lite.experiments.worlds import ToyWorld
from copycat_lite.presets import get_preset

SETTINGS = dataclasses.replace(get_preset("lite").toy, train_episodes=20, val_episodes=4, iterations=600,
                               eval_every=150, eval_episodes=16, seeds=(0,), workers=1)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    torch.set_num_threads(1)
    cache = tmp_path_factory.mktemp("cache")
    mp = pytest.MonkeyPatch()
    mp.setenv("COPYCAT_CACHE", str(cache))
    world = ToyWorld(name="toy", preset="lite", settings=SETTINGS)
    data = world.demonstrations(progress=False, verbose=False)
    result = {name: run_one(world, name, 0, data, progress=False) for name in ("BCOH", "OURS")}
    mp.undo()
    return result


def test_intervention_changes_bcoh_far_more_than_ours(runs):
    """do(history) = still frames makes BCOH brake on a clear road; OURS keeps driving."""
    bcoh = runs["BCOH"].metrics["intervention_change_rate"]
    ours = runs["OURS"].metrics["intervention_change_rate"]
    assert bcoh > 0.5, f"BCOH should stop under the intervention in most moving states, got {bcoh:.2f}"
    assert ours < 0.2, f"OURS should rarely stop under the intervention, got {ours:.2f}"


def test_bcoh_fails_in_closed_loop_more_often_than_ours(runs):
    def failures(run):
        return run.metrics["collision_rate"] + run.metrics["timeout_rate"]

    assert failures(runs["BCOH"]) > failures(runs["OURS"]) + 0.2, {
        name: {k: run.metrics[k] for k in ("success_rate", "collision_rate", "timeout_rate")}
        for name, run in runs.items()
    }


def test_bcoh_has_the_lower_validation_loss(runs):
    """The copycat's signature: better offline, worse when it drives."""
    assert runs["BCOH"].metrics["val_action_mse"] < runs["OURS"].metrics["val_action_mse"]
