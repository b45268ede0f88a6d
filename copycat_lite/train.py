"""One training loop for every method: Adam, plateau LR decay, early stopping, seeds, progress bar."""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field

import numpy as np
import torch
from tqdm.auto import tqdm

from .demos import HistoryBatches
from .methods.base import Method


@dataclass
class TrainResult:
    iterations: int
    wall_s: float
    best_val_loss: float
    best_iteration: int
    train_log: list[dict] = field(default_factory=list)  # one row per logged iteration
    val_log: list[dict] = field(default_factory=list)  # one row per validation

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
        n = len(batch["action"])
        for key, value in {"loss": loss.item(), **logs}.items():
            totals[key] = totals.get(key, 0.0) + value * n
        count += n
    method.train(was_training)
    return {k: v / count for k, v in totals.items()}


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
    progress: bool = True,
    desc: str | None = None,
) -> TrainResult:
    """Train ``method`` and leave it holding its best-validation weights.

    Every ``eval_every`` iterations the validation loss is computed; the learning
    rate is multiplied by ``lr_factor`` after ``lr_patience`` validations without
    improvement (torch's ``ReduceLROnPlateau``), and training stops early after
    ``early_stop_patience`` validations without improvement.
    """
    if iterations < 1 or batch_size < 1 or eval_every < 1:
        raise ValueError("iterations, batch_size and eval_every must be positive")
    optimizer = method.configure_optimizer(learning_rate)
    scheduler = torch.optim.lr_scheduler.ReduceLROnPlateau(
        optimizer, mode="min", factor=lr_factor, patience=lr_patience, min_lr=min_lr
    )
    best = (float("inf"), 0, copy.deepcopy(method.state_dict()))
    stale = 0
    result = TrainResult(0, 0.0, float("inf"), 0)
    start = time.perf_counter()
    method.train()
    bar = tqdm(range(1, iterations + 1), desc=desc or f"training {method.name}", disable=not progress, leave=False)
    for iteration in bar:
        logs = method.train_step(train_batches.sample(batch_size, generator), optimizer)
        result.iterations = iteration
        if iteration % 25 == 0:
            result.train_log.append({"iteration": iteration, **logs})
        if iteration % eval_every == 0 or iteration == iterations:
            val = validation_losses(method, val_batches)
            result.val_log.append({"iteration": iteration, "lr": optimizer.param_groups[0]["lr"], **val})
            scheduler.step(val["loss"])
            if val["loss"] < best[0]:
                best, stale = (val["loss"], iteration, copy.deepcopy(method.state_dict())), 0
            else:
                stale += 1
            bar.set_postfix(val_loss=f"{val['loss']:.4f}", lr=f"{optimizer.param_groups[0]['lr']:.0e}")
            if stale >= early_stop_patience:
                break
    method.load_state_dict(best[2])
    method.eval()
    result.wall_s = time.perf_counter() - start
    result.best_val_loss, result.best_iteration = best[0], best[1]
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
