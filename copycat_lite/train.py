"""One training loop for every method: Adam, plateau LR decay, early stopping, seeds, progress bar.

With ``snapshot_at`` one run also gives the runs of shorter budgets: the weights a run
of budget ``B`` would keep (its best validation up to ``B``) are copied when the loop
passes ``B``. The LR schedule and early stopping read only the validations so far, never
the budget, so a run of budget ``B`` is exactly this run's first ``B`` iterations; the
copy is that run's result (tested), and a learning curve costs evaluations, not training.

With ``checkpoint_path`` a run is resumable: the whole training state (weights,
optimiser, LR schedule, best weights so far, logs, and the random generators) is
saved at every validation and when the run is interrupted, and a later call with
the same path continues from it instead of starting again.
"""

from __future__ import annotations

import copy
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from .augment import Augmentation
from .data import HistoryBatches
from .devices import autocast
from .methods.base import Method

CHECKPOINT_VERSION = 1


@dataclass
class TrainResult:
    iterations: int
    wall_s: float
    best_val_loss: float  # the best value of the validation term training selected on (train(select_on=...))
    best_iteration: int
    train_log: list[dict] = field(default_factory=list)  # one row per logged iteration
    val_log: list[dict] = field(default_factory=list)  # one row per validation
    # budget -> what a run of that budget keeps: {"best_iteration", "best_val_loss", "state_dict"}
    # (train(snapshot_at=...); only budgets the loop reached before it stopped)
    snapshots: dict[int, dict] = field(default_factory=dict)

    @property
    def ms_per_iteration(self) -> float:
        return 1000.0 * self.wall_s / max(self.iterations, 1)


@torch.no_grad()
def validation_losses(method: Method, batches: HistoryBatches, batch_size: int = 512) -> dict[str, float]:
    """The method's loss terms averaged over every validation row."""
    was_training = method.training
    method.eval()
    totals: dict[str, float] = {}
    count = 0
    for batch in batches.iterate(batch_size):
        loss, logs = method.loss(batch)
        n = len(batch.action)
        for key, value in {"loss": loss.item(), **logs}.items():
            totals[key] = totals.get(key, 0.0) + value * n
        count += n
    method.train(was_training)
    return {k: v / count for k, v in totals.items()}


class CheckpointError(ValueError):
    """A checkpoint that does not belong to this run (another method, or different settings)."""


def _save_checkpoint(path: Path, state: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(state, tmp)
    os.replace(tmp, path)  # atomic: a crash while saving leaves the previous checkpoint intact


def train(
    method: Method,
    train_batches: HistoryBatches,
    val_batches: HistoryBatches,
    *,
    iterations: int,
    batch_size: int,
    learning_rate: float,
    generator: torch.Generator,
    eval_every: int,
    lr_patience: int = 2,
    lr_factor: float = 0.1,
    min_lr: float = 1e-6,
    early_stop_patience: int = 4,
    weight_decay: float = 0.0,
    augment: Augmentation | None = None,
    checkpoint_path: Path | None = None,
    progress: bool = True,
    desc: str | None = None,
    select_on: str = "loss",
    precision: str = "fp32",
    snapshot_at: tuple[int, ...] = (),
) -> TrainResult:
    """Train ``method`` and leave it holding its best-validation weights.

    Every ``eval_every`` iterations the validation loss is computed; the learning
    rate is multiplied by ``lr_factor`` after ``lr_patience`` validations without
    improvement (torch's ``ReduceLROnPlateau``), and training stops early after
    ``early_stop_patience`` validations without improvement. ``select_on`` names the
    validation term that the schedule, early stopping and the kept weights follow:
    ``"loss"`` (the method's training objective) or any term its ``loss`` logs, such as
    ``"action_mse"`` (for OURS the objective adds the residual loss; for the others the
    two are the same). ``augment(history,
    generator)`` transforms training histories (never validation ones). ``precision``
    ``"bf16"`` runs every training step and validation under bfloat16 autocast on the
    batches' device (:mod:`copycat_lite.devices`); the weights stay fp32.

    ``snapshot_at``: budgets below ``iterations`` (multiples of ``eval_every``, so that a
    validation falls on each, as it does on a run's last iteration) at which the best weights
    so far are kept in ``result.snapshots``: what a run with ``iterations=B`` returns.

    ``checkpoint_path``: where the training state is kept. If a checkpoint is there,
    training continues from it (a finished one just restores the result); it must
    come from the same method and settings, else :class:`CheckpointError`. The file
    stays after training ends: the caller deletes it once the run's result is safe.
    """
    if iterations < 1 or batch_size < 1 or eval_every < 1:
        raise ValueError("iterations, batch_size and eval_every must be positive")
    snapshot_at = tuple(sorted(set(int(b) for b in snapshot_at)))
    off = [b for b in snapshot_at if b < 1 or b >= iterations or b % eval_every]
    if off:
        raise ValueError(f"snapshot budgets {off} must lie below iterations={iterations} and be multiples of "
                         f"eval_every={eval_every} (a run of budget B validates at B)")
    optimizer = method.configure_optimizer(learning_rate, weight_decay)
    scheduler = torch.optim.lr_scheduler.ReduceLROnPlateau(
        optimizer, mode="min", factor=lr_factor, patience=lr_patience, min_lr=min_lr
    )
    settings = {"method": method.name, "iterations": iterations, "batch_size": batch_size,
                "learning_rate": learning_rate, "eval_every": eval_every, "lr_patience": lr_patience,
                "lr_factor": lr_factor, "early_stop_patience": early_stop_patience, "weight_decay": weight_decay,
                "augment": augment is not None, "train_rows": len(train_batches), "val_rows": len(val_batches)}
    if select_on != "loss":  # named only when used: checkpoints saved before the option existed stay resumable
        settings["select_on"] = select_on
    if precision != "fp32":  # the same
        settings["precision"] = precision
    if snapshot_at:  # the same
        settings["snapshot_at"] = list(snapshot_at)
    device = train_batches.device
    best = (float("inf"), 0, copy.deepcopy(method.state_dict()))
    stale, finished, wall_before = 0, False, 0.0
    result = TrainResult(0, 0.0, float("inf"), 0)
    checkpoint_path = Path(checkpoint_path) if checkpoint_path is not None else None
    if checkpoint_path is not None and checkpoint_path.exists():
        # on the CPU: random-generator states must be, and load_state_dict puts weights where the model is
        state = torch.load(checkpoint_path, weights_only=False, map_location="cpu")
        if state.get("version") != CHECKPOINT_VERSION or state.get("settings") != settings:
            raise CheckpointError(
                f"{checkpoint_path} was saved by another run ({state.get('settings')}), not this one ({settings}). "
                "Delete it to start this run afresh, or pass the settings it was made with."
            )
        method.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        scheduler.load_state_dict(state["scheduler"])
        best, stale, finished = (state["best_loss"], state["best_iteration"], state["best_model"]), state["stale"], state["finished"]
        generator.set_state(state["generator"])
        torch.set_rng_state(state["torch_rng"])
        if state.get("cuda_rng") is not None and torch.cuda.is_available():  # HD draws its masks on the device
            torch.cuda.set_rng_state_all(state["cuda_rng"])
        result = TrainResult(**state["result"])
        wall_before = result.wall_s

    def checkpoint(done: bool) -> None:
        if checkpoint_path is not None:
            result.wall_s = wall_before + time.perf_counter() - start
            _save_checkpoint(checkpoint_path, {
                "version": CHECKPOINT_VERSION, "settings": settings, "model": method.state_dict(),
                "optimizer": optimizer.state_dict(), "scheduler": scheduler.state_dict(),
                "best_loss": best[0], "best_iteration": best[1], "best_model": best[2], "stale": stale,
                "finished": done, "generator": generator.get_state(), "torch_rng": torch.get_rng_state(),
                "cuda_rng": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None,
                "result": asdict(result),
            })

    def validate(iteration: int) -> bool:
        """The validation of ``iteration``: the LR schedule, the kept weights, a snapshot; True to stop early."""
        nonlocal best, stale
        with autocast(precision, device):
            val = validation_losses(method, val_batches)
        if select_on not in val:
            raise ValueError(f"select_on={select_on!r} is not a validation term of {method.name}; "
                             f"its terms are {', '.join(val)}")
        result.val_log.append({"iteration": iteration, "lr": optimizer.param_groups[0]["lr"], **val})
        scheduler.step(val[select_on])
        if val[select_on] < best[0]:
            best, stale = (val[select_on], iteration, copy.deepcopy(method.state_dict())), 0
        else:
            stale += 1
        bar.set_postfix(val_loss=f"{val['loss']:.4f}", lr=f"{optimizer.param_groups[0]['lr']:.0e}")
        if iteration in snapshot_at:  # what a run of this budget keeps (its last iteration validates too)
            result.snapshots[iteration] = {"best_iteration": best[1], "best_val_loss": best[0],
                                           "state_dict": copy.deepcopy(best[2])}
        return stale >= early_stop_patience

    def validates(iteration: int) -> bool:
        return iteration % eval_every == 0 or iteration == iterations

    start = time.perf_counter()
    method.train()
    first = result.iterations + 1
    bar = tqdm(range(first, iterations + 1), desc=desc or f"training {method.name}",
               disable=not progress or finished, leave=False)
    # interrupted after a training step of a validation iteration but before its validation was kept:
    # that validation is done first, so the resumed run is the uninterrupted one
    pending = (not finished and result.iterations > 0 and validates(result.iterations)
               and (not result.val_log or result.val_log[-1]["iteration"] != result.iterations))
    try:
        stop = pending and validate(result.iterations)
        if pending:
            checkpoint(done=False)
        for iteration in ([] if finished or stop else bar):
            batch = train_batches.sample(batch_size, generator)
            if augment is not None:
                batch = batch._replace(history=augment(batch.history, generator))
            with autocast(precision, device):
                logs = method.train_step(batch, optimizer)
            result.iterations = iteration
            if iteration % min(25, eval_every) == 0:  # a training-loss point at least every validation
                result.train_log.append({"iteration": iteration, **logs})
            if validates(iteration):
                if validate(iteration):
                    break
                checkpoint(done=False)
    except BaseException:  # interrupted (Ctrl-C, a killed notebook cell): keep every finished iteration
        checkpoint(done=False)
        raise
    finally:
        bar.close()
    result.wall_s = wall_before + time.perf_counter() - start
    result.best_val_loss, result.best_iteration = best[0], best[1]
    checkpoint(done=True)
    method.load_state_dict(best[2])
    method.eval()
    return result


def loss_curves(result: TrainResult) -> dict[str, np.ndarray]:
    """Arrays for plotting: train iterations and loss terms, validation iterations and losses."""
    out = {}
    if result.train_log:
        out["train_iteration"] = np.array([r["iteration"] for r in result.train_log])
        for key in result.train_log[0]:
            if key != "iteration":
                out[f"train_{key}"] = np.array([r[key] for r in result.train_log])
    if result.val_log:
        out["val_iteration"] = np.array([r["iteration"] for r in result.val_log])
        out["val_loss"] = np.array([r["loss"] for r in result.val_log])
    return out
