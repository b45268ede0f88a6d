"""Does OURS use its memory? Its policy evaluated with the memory feature ``m_t`` taken away.

OURS's policy head reads ``[p_t, sg(m_t)]``. If ``m_t`` carries what history adds (the
motion a single frame lacks), replacing it must hurt; if the head had learned to
ignore it, nothing would change and OURS would be BCSO with extra parameters.
Two replacements (taught in ``notebooks/01_copycat_toy.ipynb``):

* ``zeros``: ``m_t = 0`` (every memory unit silent; a ReLU feature's floor);
* ``shuffled``: the ``m_t`` of another state, drawn at random from the validation
  demonstrations' memory features: a plausible memory of the wrong moment.

:func:`memory_ablation_metrics` measures both in closed loop (the world's evaluation
seeds, so the same routes as the intact evaluation) and open loop (the validation
action error and how far the actions move).
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch

from ..data import HistoryBatches

ABLATIONS = ("zeros", "shuffled")


def has_memory(model) -> bool:
    """Whether a model has OURS's memory stream (``memory_feature`` and a ``memory_transform`` hook)."""
    return hasattr(model, "memory_feature")


@torch.no_grad()
def memory_bank(model, batches: HistoryBatches, batch_size: int = 512) -> torch.Tensor:
    """``m_t`` of every served row of ``batches`` (the pool ``shuffled`` draws from)."""
    model.eval()
    return torch.cat([model.memory_feature(b.history).float() for b in batches.iterate(batch_size)])


def memory_transform(mode: str, bank: torch.Tensor | None = None, seed: int = 0) -> Callable[[torch.Tensor], torch.Tensor]:
    """What replaces ``m_t``: ``zeros``, or ``shuffled`` (rows of ``bank`` drawn with a seeded generator)."""
    if mode == "zeros":
        return torch.zeros_like
    if mode == "shuffled":
        if bank is None or not len(bank):
            raise ValueError("the shuffled ablation needs a bank of memory features (memory_bank)")
        generator = torch.Generator().manual_seed(seed)

        def shuffled(memory: torch.Tensor) -> torch.Tensor:
            picks = torch.randint(len(bank), (len(memory),), generator=generator)
            return bank[picks].to(memory.device, memory.dtype)

        return shuffled
    raise ValueError(f"unknown memory ablation {mode!r}; the ablations are: {', '.join(ABLATIONS)}")


def ablated_policy(model, transform: Callable[[torch.Tensor], torch.Tensor]) -> Callable[[torch.Tensor], np.ndarray]:
    """``model.act`` with ``m_t`` replaced by ``transform(m_t)``."""
    return lambda history: model.act(history, memory_transform=transform)


@torch.no_grad()
def open_loop_ablation(model, batches: HistoryBatches, transform, batch_size: int = 512) -> dict[str, float]:
    """On demonstrations: the action error intact and ablated, and the mean size of the change."""
    model.eval()
    errors, ablated_errors, changes = [], [], []
    act = ablated_policy(model, transform)
    for batch in batches.iterate(batch_size):
        intact = model.act(batch.history)
        ablated = act(batch.history)
        label = batch.action.cpu().numpy()
        errors.append(((intact - label) ** 2).mean(1))
        ablated_errors.append(((ablated - label) ** 2).mean(1))
        changes.append(np.abs(ablated - intact).mean(1))
    return {"val_action_mse": float(np.concatenate(errors).mean()),
            "ablated_val_action_mse": float(np.concatenate(ablated_errors).mean()),
            "mean_action_change": float(np.concatenate(changes).mean())}


def memory_ablation_metrics(world, model, val_batches: HistoryBatches, episodes: int | None = None,
                            seed: int = 0) -> dict[str, float]:
    """Closed- and open-loop effects of each ablation, as flat record metrics (``memory_<ablation>_...``).

    Closed loop: the outcome rates of :meth:`World.evaluate` with the ablated policy (the
    same seeds as the intact evaluation). Open loop: :func:`open_loop_ablation`.
    """
    if not has_memory(model):
        raise ValueError(f"{getattr(model, 'name', model)!r} has no memory stream to ablate (OURS has)")
    bank = memory_bank(model, val_batches)
    metrics: dict[str, float] = {}
    for mode in ABLATIONS:
        transform = memory_transform(mode, bank, seed)
        evaluation = world.evaluate(ablated_policy(model, transform), episodes=episodes, progress=False)
        metrics.update({f"memory_{mode}_{k}_rate": v for k, v in evaluation.rates().items()})
        loop = open_loop_ablation(model, val_batches, memory_transform(mode, bank, seed))
        metrics[f"memory_{mode}_val_action_mse"] = loop["ablated_val_action_mse"]
        metrics[f"memory_{mode}_mean_action_change"] = loop["mean_action_change"]
    return metrics
