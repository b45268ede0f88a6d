"""The training loop: resumable from a checkpoint, augmentation on training batches only."""

import numpy as np
import pytest
import torch

from copycat_lite.augment import random_shift, shift_augmentation
from copycat_lite.data import HistoryBatches
from copycat_lite.methods import make_method
from copycat_lite.seeding import seed_everything
from copycat_lite.train import CheckpointError, train


SIZES = dict(history_frames=2, action_dim=2, image_size=16, feature_dim=8)
SETTINGS = dict(iterations=40, batch_size=8, learning_rate=1e-2, eval_every=10, early_stop_patience=100)


class Interrupted(Exception):
    pass


class CountingBatches(HistoryBatches):
    """Counts the batches served; raises before serving batch number ``fail_at`` (1-based)."""

    def __init__(self, *args, fail_at=None, **kwargs):
        super().__init__(*args, **kwargs)
        self.served, self.fail_at = 0, fail_at

    def sample(self, batch_size, generator):
        if self.fail_at is not None and self.served + 1 == self.fail_at:
            raise Interrupted
        self.served += 1
        return super().sample(batch_size, generator)


def fresh(name="HD", seed=0):
    generator = seed_everything(seed)
    return make_method(name, **SIZES), generator


@pytest.mark.parametrize("name", ["HD", "OURS"])  # HD also draws from torch's global generator
def test_an_interrupted_run_resumes_where_it_stopped_and_ends_as_an_uninterrupted_one(synthetic_demos, tmp_path, name):
    demos = synthetic_demos((30, 20))
    train_b, val_b = HistoryBatches(demos, 2), HistoryBatches(demos, 2)
    augment = shift_augmentation(2)

    method, generator = fresh(name)
    straight = train(method, CountingBatches(demos, 2), val_b, generator=generator, progress=False, augment=augment,
                     **SETTINGS)
    expected = {k: v.clone() for k, v in method.state_dict().items()}

    path = tmp_path / "run.ckpt"
    method, generator = fresh(name)
    interrupted = CountingBatches(demos, 2, fail_at=24)  # in the middle of a validation interval
    with pytest.raises(Interrupted):
        train(method, interrupted, val_b, generator=generator, progress=False, augment=augment,
              checkpoint_path=path, **SETTINGS)
    assert interrupted.served == 23 and path.exists()

    method, generator = fresh(name, seed=123)  # a new process: other initial weights and generator state
    resumed_batches = CountingBatches(demos, 2)
    resumed = train(method, resumed_batches, val_b, generator=generator, progress=False, augment=augment,
                    checkpoint_path=path, **SETTINGS)
    assert resumed_batches.served == SETTINGS["iterations"] - 23  # nothing repeated, nothing lost
    assert all(torch.equal(expected[k], v) for k, v in method.state_dict().items())
    assert resumed.best_iteration == straight.best_iteration and resumed.iterations == straight.iterations
    assert resumed.val_log == straight.val_log
    assert [r["iteration"] for r in resumed.train_log] == [r["iteration"] for r in straight.train_log]
    del train_b


def test_a_finished_checkpoint_restores_the_result_without_training(synthetic_demos, tmp_path):
    demos = synthetic_demos((30, 20))
    path = tmp_path / "run.ckpt"
    method, generator = fresh("BCOH")
    first = train(method, HistoryBatches(demos, 2), HistoryBatches(demos, 2), generator=generator, progress=False,
                  checkpoint_path=path, **SETTINGS)
    weights = {k: v.clone() for k, v in method.state_dict().items()}
    method, generator = fresh("BCOH", seed=5)
    batches = CountingBatches(demos, 2)
    again = train(method, batches, HistoryBatches(demos, 2), generator=generator, progress=False,
                  checkpoint_path=path, **SETTINGS)
    assert batches.served == 0
    assert again.best_val_loss == first.best_val_loss
    assert all(torch.equal(weights[k], v) for k, v in method.state_dict().items())


def test_a_checkpoint_of_another_run_is_refused_and_kept(synthetic_demos, tmp_path):
    demos = synthetic_demos((30, 20))
    path = tmp_path / "run.ckpt"
    method, generator = fresh("BCOH")
    train(method, HistoryBatches(demos, 2), HistoryBatches(demos, 2), generator=generator, progress=False,
          checkpoint_path=path, **SETTINGS)
    saved = path.read_bytes()
    method, generator = fresh("BCOH")
    with pytest.raises(CheckpointError, match="Delete it"):
        train(method, HistoryBatches(demos, 2), HistoryBatches(demos, 2), generator=generator, progress=False,
              checkpoint_path=path, **{**SETTINGS, "learning_rate": 1e-3})
    assert path.read_bytes() == saved


def test_random_shift_moves_every_frame_of_a_history_by_the_same_offset():
    g = torch.Generator().manual_seed(0)
    history = torch.rand(16, 3, 3, 12, 12, generator=g)
    history[:, 1] = history[:, 0]  # two identical frames must stay identical
    shifted = random_shift(history, 3, torch.Generator().manual_seed(1))
    assert shifted.shape == history.shape
    assert torch.equal(shifted[:, 0], shifted[:, 1])
    # interior pixels are the input's, moved by an offset in [-3, 3]^2, the same for all frames
    for i in range(16):
        found = [(dy, dx) for dy in range(-3, 4) for dx in range(-3, 4)
                 if torch.equal(shifted[i, :, :, 3:9, 3:9], history[i, :, :, 3 + dy : 9 + dy, 3 + dx : 9 + dx])]
        assert found, f"sample {i} is not a shift of its input"
    assert not torch.equal(shifted, history)  # some sample moved
    assert torch.equal(random_shift(history, 0, g), history)
    assert shift_augmentation(0) is None


def test_random_shift_is_reproducible_and_refuses_bad_input():
    history = torch.rand(4, 2, 3, 8, 8)
    a = random_shift(history, 2, torch.Generator().manual_seed(7))
    b = random_shift(history, 2, torch.Generator().manual_seed(7))
    assert torch.equal(a, b)
    with pytest.raises(ValueError, match="B, K, C, H, W"):
        random_shift(history[0], 2, torch.Generator())
    with pytest.raises(ValueError, match="non-negative"):
        random_shift(history, -1, torch.Generator())
    assert np.isfinite(a.numpy()).all()


def test_select_on_picks_the_validation_term_that_keeps_the_weights(synthetic_demos):
    demos = synthetic_demos((30, 20))
    val_b = HistoryBatches(demos, 2)
    for term in ("loss", "action_mse"):
        method, generator = fresh("OURS")
        result = train(method, HistoryBatches(demos, 2), val_b, generator=generator, progress=False,
                       select_on=term, **{**SETTINGS, "iterations": 80})
        log = result.val_log
        best = min(log, key=lambda r: r[term])
        assert (result.best_iteration, result.best_val_loss) == (best["iteration"], best[term])
    # OURS's objective adds the residual loss to the action loss: the two criteria are different numbers
    assert all(r["loss"] > r["action_mse"] for r in log)
    method, generator = fresh("BCOH")
    with pytest.raises(ValueError, match="residual_mse.*not a validation term of BCOH"):
        train(method, HistoryBatches(demos, 2), val_b, generator=generator, progress=False, select_on="residual_mse",
              **SETTINGS)


@pytest.mark.parametrize("name", ["BCOH", "OURS"])
def test_a_snapshot_at_budget_b_is_the_run_of_budget_b(synthetic_demos, name):
    """The learning curve's premise: nothing in the loop reads the budget, so a longer run's snapshot at B is
    exactly what a run with iterations=B keeps (weights and best iteration)."""
    demos = synthetic_demos((30, 20))
    val_b = HistoryBatches(demos, 2)
    settings = {**SETTINGS, "lr_patience": 0}  # the LR decays during the run: the schedule must not see the budget
    method, generator = fresh(name)
    short = train(method, HistoryBatches(demos, 2), val_b, generator=generator, progress=False,
                  **{**settings, "iterations": 20})
    expected = {k: v.clone() for k, v in method.state_dict().items()}
    method, generator = fresh(name)
    long = train(method, HistoryBatches(demos, 2), val_b, generator=generator, progress=False, snapshot_at=(20,),
                 **settings)
    snap = long.snapshots[20]
    assert (snap["best_iteration"], snap["best_val_loss"]) == (short.best_iteration, short.best_val_loss)
    assert all(torch.equal(expected[k], v) for k, v in snap["state_dict"].items())
    assert not all(torch.equal(expected[k], v) for k, v in method.state_dict().items())  # the long run went on
    assert long.val_log[:2] == short.val_log


def test_snapshot_budgets_must_fall_on_a_validation_below_the_budget(synthetic_demos):
    demos = synthetic_demos((30, 20))
    for bad in [(15,), (40,), (0,)]:
        method, generator = fresh("BCSO")
        with pytest.raises(ValueError, match="multiples of eval_every"):
            train(method, HistoryBatches(demos, 2), HistoryBatches(demos, 2), generator=generator, progress=False,
                  snapshot_at=bad, **SETTINGS)


class InterruptedValidation(HistoryBatches):
    """Validation batches that raise the ``fail_at``-th time a validation reads them (1-based)."""

    def __init__(self, *args, fail_at=None, **kwargs):
        super().__init__(*args, **kwargs)
        self.calls, self.fail_at = 0, fail_at

    def iterate(self, batch_size):
        self.calls += 1
        if self.calls == self.fail_at:
            raise Interrupted
        return super().iterate(batch_size)


def test_a_run_interrupted_during_a_validation_redoes_it_and_keeps_its_snapshot(synthetic_demos, tmp_path):
    demos = synthetic_demos((30, 20))
    settings = {**SETTINGS, "lr_patience": 0}
    method, generator = fresh("OURS")
    straight = train(method, HistoryBatches(demos, 2), HistoryBatches(demos, 2), generator=generator, progress=False,
                     snapshot_at=(20,), **settings)
    expected = {k: v.clone() for k, v in method.state_dict().items()}
    path = tmp_path / "run.ckpt"
    method, generator = fresh("OURS")
    with pytest.raises(Interrupted):  # the second validation is iteration 20's, the snapshot budget
        train(method, HistoryBatches(demos, 2), InterruptedValidation(demos, 2, fail_at=2), generator=generator,
              progress=False, snapshot_at=(20,), checkpoint_path=path, **settings)
    method, generator = fresh("OURS", seed=5)
    resumed = train(method, HistoryBatches(demos, 2), HistoryBatches(demos, 2), generator=generator, progress=False,
                    snapshot_at=(20,), checkpoint_path=path, **settings)
    assert resumed.val_log == straight.val_log
    assert resumed.snapshots[20]["best_iteration"] == straight.snapshots[20]["best_iteration"]
    assert all(torch.equal(straight.snapshots[20]["state_dict"][k], v) for k, v in resumed.snapshots[20]["state_dict"].items())
    assert all(torch.equal(expected[k], v) for k, v in method.state_dict().items())


def test_replaying_a_curve_at_zero_tolerance_stops_where_training_stopped(synthetic_demos):
    from copycat_lite.reports import replay_early_stop

    demos = synthetic_demos((30, 20))
    method, generator = fresh("BCSO")
    settings = {**SETTINGS, "iterations": 400, "learning_rate": 5e-2, "early_stop_patience": 3, "lr_patience": 1}
    result = train(method, HistoryBatches(demos, 2), HistoryBatches(demos, 2), generator=generator, progress=False,
                   **settings)
    assert result.iterations < 400  # it stopped by itself, so the replay has a stop to find
    curve = [[r["iteration"], r["loss"], r["lr"]] for r in result.val_log]
    assert replay_early_stop(curve, 3) == {"stop": result.iterations, "best": result.best_iteration}


def test_a_tolerance_stops_a_creeping_curve_and_keeps_the_lowest_loss_so_far():
    from copycat_lite.reports import replay_early_stop

    creeping = [[i * 10, 1.0 - 1e-5 * i, 1e-3] for i in range(1, 21)]  # ever lower, by 0.001% a validation
    assert replay_early_stop(creeping, 3) == {"stop": None, "best": 200}  # the recipe never stops it
    assert replay_early_stop(creeping, 3, tolerance=1e-3) == {"stop": 40, "best": 40}  # 3 stale after the first
    dip = [[10, 1.0, 0], [20, 0.5, 0], [30, 0.4999, 0], [40, 0.6, 0], [50, 0.4998, 0]]
    assert replay_early_stop(dip, 3, tolerance=1e-3) == {"stop": 50, "best": 50}  # 0.4998 is lowest, not a gain
    assert replay_early_stop(dip, 3) == {"stop": None, "best": 50}
    with pytest.raises(ValueError, match="relative gain"):
        replay_early_stop(dip, 3, tolerance=-0.1)


def test_a_best_the_rounded_curve_cannot_tell_from_an_earlier_one_is_still_the_records(tmp_path):
    # records keep losses to 6 decimals: on a plateau training's best (in full precision) can tie an earlier one there
    from copycat_lite.reports import tolerance_rows
    from copycat_lite.records import write_record

    curve = [[10, 0.3, 1e-3], [20, 0.216197, 1e-4], [30, 0.216198, 1e-4], [40, 0.216197, 1e-5], [50, 0.216199, 1e-5]]
    # 40 ties 20 on the curve; 30 is not the lowest; 45 is on no validation (a record that does not match its curve)
    for seed, best, patience in ((0, 40, 6), (1, 30, 6), (2, 40, 2), (3, 45, 6)):
        write_record(world="Hopper-v5", method="OURS", preset="smoke", seed=seed, root=tmp_path, command="test",
                     started="now", wall_s=0.0, config={"mujoco": {"iterations": 50, "early_stop_patience": patience}},
                     metrics={"val_curve": curve, "best_iteration": best, "iterations_run": 50})
    rows = {(r["seed"], r["tolerance"]): r for r in
            tolerance_rows("smoke", tasks=["Hopper-v5"], tolerances=(0.0, 0.5), root=tmp_path)}
    assert rows[(0, 0.0)]["best"] == 20 and rows[(0, 0.0)]["same_best"]  # a tie: the record's choice stands
    assert not rows[(1, 0.0)]["same_best"] and not rows[(3, 0.0)]["same_best"]
    # a tolerance that stops the run before the recorded best keeps other weights, tie or not
    assert rows[(2, 0.5)]["stop"] == 30 and rows[(2, 0.5)]["best"] == 20 and not rows[(2, 0.5)]["same_best"]
