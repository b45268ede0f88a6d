"""Lesson 04's checks (``notebooks/04_train_all_methods.ipynb``): Historical Dropout's one line, one cell of
Table 3, the two runs of Adam's learning rate."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import torch

from ..methods.hd import HistoricalDropout
from .machinery import _hidden, expect, fail, forbidden, history_shapes, new_rng, passed, random_frames


# ---------------------------------------------------------------------------------------------
# Exercise 04·1: Historical Dropout's one line

@_hidden
def _dropped(history: torch.Tensor, dropped: torch.Tensor, fill: str = "copy", upto: int | None = None,
             invert: bool = False) -> torch.Tensor:
    out = history.clone()
    rows = [i for i in range(len(history)) if bool(dropped[i]) != invert]
    for i in rows:
        for k in range(1, history.shape[1] if upto is None else min(upto, history.shape[1])):
            out[i, k] = history[i, 0] if fill == "copy" else 0.0
    return out


def _masks(rng: np.random.Generator, batch: int) -> torch.Tensor:
    mask = rng.random(batch) < rng.uniform(0.2, 0.8)
    mask[0], mask[-1] = True, False  # some dropped, some kept
    return torch.from_numpy(rng.permutation(mask))


def check_drop_history(my_drop_history: Callable, namespace: dict | None = None, n: int = 8) -> None:
    """Exercise 04·1: a new history in which every past frame of each dropped sample is its current frame."""
    rng = new_rng()
    for shape in history_shapes(rng, n, batch=(2, 9), frames=(2, 6)):
        history = random_frames(rng, *shape)
        dropped = _masks(rng, shape[0])
        given = history.clone(), dropped.clone()
        with forbidden((HistoricalDropout, "drop_history"), ("copycat_lite.analysis.intervention", "intervene_history"),
                       step="historical dropout's fill", namespace=namespace):
            out = my_drop_history(*given)
        expect(torch.equal(given[0], history) and torch.equal(given[1], dropped),
               "the input was changed in place: work on a copy and leave the history as it is")
        expect(isinstance(out, torch.Tensor), f"return a tensor, not {type(out).__name__}")
        expect(out.shape == history.shape, f"keep the (B, K, C, H, W) shape, {tuple(history.shape)} here; yours has "
                                           f"{tuple(out.shape)}")
        expect(out.untyped_storage().data_ptr() != given[0].untyped_storage().data_ptr(),
               "the result shares the input's memory (a view, or the input itself): return a new tensor")
        expected = _dropped(history, dropped)
        if torch.equal(out, expected):
            continue
        k = shape[1]
        expect(torch.equal(out[:, 0], history[:, 0]), "the current frame o_t (frame 0) is never dropped: it stays")
        expect(not torch.equal(out, history), "nothing was dropped: the past frames of the dropped samples must change")
        expect(not torch.equal(out, _dropped(history, dropped, invert=True)),
               "the mask is the wrong way round: the samples where dropped is True lose their past")
        expect(not torch.equal(out, _dropped(history, torch.ones_like(dropped))),
               "every sample was dropped: only those where dropped is True")
        expect(not torch.equal(out, _dropped(history, dropped, fill="zero")),
               "the past frames became black: they become copies of the current frame")
        expect(torch.equal(out[~dropped], history[~dropped]), "the samples that are not dropped keep their history")
        for frame in range(1, k):
            expect(torch.equal(out[dropped, frame], history[dropped, 0]),
                   f"with K = {k} frames, past frame {frame} of a dropped sample must become its current frame: every "
                   "past frame, 1 .. K-1, and K changes from case to case")
        fail("every past frame of each dropped sample must be its current frame, everything else as it was")
    passed(f"{n} random histories (K from 2 to 6 frames) and masks: a new tensor, the input untouched")


# ---------------------------------------------------------------------------------------------
# Exercise 04·2: one cell of Table 3

@_hidden
def _cell(values: list[float], ddof: int = 1) -> tuple[float | None, float | None]:
    if not values:
        return None, None
    mean = sum(values) / len(values)
    if len(values) == 1:
        return mean, 0.0
    return mean, math.sqrt(sum((v - mean) ** 2 for v in values) / (len(values) - ddof))


def _records(rng: np.random.Generator, count: int) -> list[dict]:
    scale, centre = float(rng.choice([1.0, 50.0, 800.0])), float(rng.uniform(-200, 3000))
    return [{"method": "BCOH", "seed": int(seed), "task": "Hopper-v5",
             "metrics": {"mean_return": float(rng.normal(centre, scale)), "val_action_mse": float(rng.uniform(0, 1)),
                         "std_return": float(rng.uniform(0, scale))}}
            for seed in rng.permutation(10)[:count]]


def check_table_cell(my_cell: Callable, namespace: dict | None = None, n: int = 8) -> None:
    """Exercise 04·2: ``(mean, std)`` over records of each record's ``metrics["mean_return"]``, the std the sample
    one (0 for one record), both None without records."""
    rng = new_rng()
    counts = [0, 1, 2] + [int(c) for c in rng.integers(3, 8, max(n - 3, 0))]
    rng.shuffle(counts)
    for count in counts:
        records = _records(rng, count)
        values = [r["metrics"]["mean_return"] for r in records]
        with forbidden(("copycat_lite.records", "summarise"), ("copycat_lite.records", "summary_table"),
                       ("copycat_lite.reports.tables", "reward_table"), step="the table's cell", namespace=namespace):
            out = my_cell([{**r, "metrics": dict(r["metrics"])} for r in records])
        expect(isinstance(out, (tuple, list)) and len(out) == 2, "return the pair (cell_mean, cell_std)")
        mean, std = out
        expected = _cell(values)
        if count == 0:
            expect(mean is None and std is None, "without records there is no cell: both are None")
            continue
        expect(mean is not None, f"with {count} record(s) the cell has a mean")
        expect(std is not None, "one record has no spread, but the table shows a std of 0 for it" if count == 1
               else f"with {count} records the cell has a std")
        expect(np.isclose(mean, expected[0], rtol=1e-9, atol=1e-9),
               "the mean must be the average over the records of each one's metrics['mean_return']")
        if np.isclose(std, expected[1], rtol=1e-9, atol=1e-9):
            continue
        if count > 1:
            expect(not np.isclose(std, _cell(values, ddof=0)[1], rtol=1e-9, atol=1e-9),
                   "that is the population std: the table uses the sample std, n - 1 in the denominator (ddof=1)")
        else:
            fail("one record has no spread: the table shows a std of 0 for it")
        fail("the std must be the sample standard deviation over the records of metrics['mean_return']")
    passed(f"{len(counts)} random sets of records (0 to 7 seeds)")


# ---------------------------------------------------------------------------------------------
# Exercise 04·3: Adam at the paper's learning rate

def check_adam_runs(paper_run, our_run, loss_paper_lr, loss_our_lr, short) -> None:
    """Exercise 04·3: two BCSO runs of ``short``, at learning rates 0.1 and 1e-3, and their best validation losses.

    The exercise is two training runs with the package's own loop (a minute); a check that ran the student's code
    again on other inputs would train twice more. So this one reads the runs themselves: that they are runs of
    ``short`` at the two rates, and that each loss is the best validation loss its run's log holds.
    """
    from ..train import TrainResult

    limit = short.settings.iterations
    for label, run, lr, loss in (("paper_run", paper_run, 0.1, loss_paper_lr), ("our_run", our_run, 1e-3, loss_our_lr)):
        expect(isinstance(run, TrainResult), f"{label} must be what training returns for that run (its result), "
                                             f"not {type(run).__name__}")
        expect(run.val_log and np.isclose(run.val_log[0]["lr"], lr, rtol=1e-9),
               f"{label} did not start at learning rate {lr}: train on short.with_settings(learning_rate={lr})")
        expect(run.iterations <= limit, f"{label} ran more iterations than `short` allows: train on `short`")
        expect(isinstance(loss, (float, np.floating)) and loss == run.best_val_loss,
               f"the loss of {label} must be its run's best validation loss, read from the run")
    expect(paper_run is not our_run and paper_run.val_log != our_run.val_log, "the two runs must be two trainings")
    passed("two runs of `short`, at learning rates 0.1 and 1e-3, and their best validation losses")
