"""Did each run stop by its own early stopping, and where would another rule have stopped it (a replay)."""

from __future__ import annotations

from pathlib import Path

from ..methods import is_oracle
from ..records import load_records, record_tasks
from .tables import MUJOCO_METHODS


def early_stopped_records(preset, tasks, methods, root):
    """(task, record) of every recorded run of ``methods`` that early stopping ended, the oracle's aside.

    The oracle is DAgger (:attr:`copycat_lite.methods.Method.oracle`): its metrics are its last round's, a fixed ``dagger_round_iterations`` continuation
    that early stopping cannot end; its round 0 is BCOH's run on the same demonstrations.
    """
    name, tasks = record_tasks(preset, tasks)
    for task in tasks:
        for record in load_records(name, task, root=root):
            if record["method"] in methods and not is_oracle(record["method"]):
                yield task, record


def convergence_rows(preset: str | None = None, tasks=None, methods=MUJOCO_METHODS, share: float = 0.8,
                     root: Path | None = None) -> list[dict]:
    """Did each run stop by its own early stopping? One row per record, DAgger's aside
    (:func:`early_stopped_records`).

    ``budget`` is the iterations the run was allowed, ``best_share`` its best validation
    iteration over that budget, ``converged`` whether that share is at most ``share`` (the
    issue's 80%) and the run stopped before its budget.
    """
    rows = []
    for task, record in early_stopped_records(preset, tasks, methods, root):
        m, budget = record["metrics"], record["config"]["mujoco"]["iterations"]
        rows.append({"task": task, "method": record["method"], "seed": record["seed"], "budget": budget,
                     "best_iteration": m["best_iteration"], "iterations_run": m["iterations_run"],
                     "best_share": m["best_iteration"] / budget,
                     "converged": m["best_iteration"] <= share * budget and m["iterations_run"] < budget})
    return rows


def replay_early_stop(val_curve, patience: int, tolerance: float = 0.0) -> dict:
    """Where a run would have stopped had early stopping asked for a relative gain of ``tolerance``.

    ``val_curve`` is a record's ``[[iteration, validation loss, lr], ...]``. Training counts a
    validation as stale unless it is below the best so far (:func:`copycat_lite.train.train`); here
    it is stale unless it is below ``best * (1 - tolerance)``, and the run stops at the
    ``patience``-th stale validation in a row. The kept weights stay those of the lowest loss so
    far (``best``), as in training. Until the earlier stop the run is the same run (the LR schedule
    has its own threshold), so a replay needs no training. ``tolerance=0`` replays the recipe.
    Returns ``{"stop": iteration or None (ran to the curve's end), "best": iteration}``.
    """
    if not 0.0 <= tolerance < 1.0:
        raise ValueError(f"tolerance is a relative gain in [0, 1), not {tolerance}")
    best, best_at, floor, stale = float("inf"), None, float("inf"), 0
    for iteration, loss, *_ in val_curve:
        if loss < best:
            best, best_at = loss, int(iteration)
        if loss < floor * (1.0 - tolerance):
            floor, stale = loss, 0
        else:
            stale += 1
        if stale >= patience:
            return {"stop": int(iteration), "best": best_at}
    return {"stop": None, "best": best_at}


def tolerance_rows(preset: str | None = None, tasks=None, tolerances=(0.0, 1e-4, 3e-4, 1e-3),
                   methods=MUJOCO_METHODS, root: Path | None = None) -> list[dict]:
    """Each recorded run replayed (:func:`replay_early_stop`) at each tolerance: one row per run and tolerance.

    ``same_stop`` / ``same_best``: whether the replay stops where the run stopped (or, if it ran
    its budget, runs it too) and keeps the weights it kept, so that its record would stand
    unchanged. DAgger is left aside, as in :func:`convergence_rows`, and so is a run that selected
    on another term than its loss (its record's curve is the loss).

    A record's curve keeps each loss to 6 decimals, and on a plateau two validations can tie there
    although training, in full precision, found the later one lower (Humanoid OURS seed 3: 37,000 and
    39,000 both read 0.216197). The replay then names the earlier; ``best`` stays the replay's, and
    ``same_best`` holds when the recorded best lies within the replayed part and ties with it on the
    curve, since training's choice among values the curve cannot tell apart is the record's own.
    The same rounding could make the replay count as stale a validation that training counted as
    progress, and so stop earlier than the run did; ``same_stop`` would then say so (no recorded
    run does, at τ = 0).
    """
    rows = []
    for task, record in early_stopped_records(preset, tasks, methods, root):
        m = record["metrics"]
        if not m.get("val_curve") or record["config"]["mujoco"].get("select_on", "loss") != "loss":
            continue  # the record's curve is the loss
        budget = record["config"]["mujoco"]["iterations"]
        loss_at = {int(it): loss for it, loss, *_ in m["val_curve"]}
        for tolerance in tolerances:
            replay = replay_early_stop(m["val_curve"], record["config"]["mujoco"]["early_stop_patience"],
                                       tolerance)
            stop = replay["stop"] if replay["stop"] is not None else m["val_curve"][-1][0]
            recorded = m["best_iteration"]  # the replay's best itself, or a later validation tied with it on the curve
            same_best = recorded is not None and recorded <= stop and loss_at.get(recorded) == loss_at[replay["best"]]
            rows.append({"task": task, "method": record["method"], "seed": record["seed"],
                         "tolerance": tolerance, "budget": budget, "stop": stop, "best": replay["best"],
                         "same_stop": stop == m["iterations_run"], "same_best": same_best,
                         "best_share": replay["best"] / budget})
    return rows
