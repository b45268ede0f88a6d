"""One place that seeds every source of randomness we use."""

from __future__ import annotations

import random

import numpy as np
import torch


def seed_everything(seed: int) -> torch.Generator:
    """Seed ``random``, ``numpy`` and ``torch``; return a ``torch.Generator`` seeded the same.

    Pass the returned generator explicitly wherever a lesson samples (batches,
    initial weights), so that the seed a student sees is the seed that matters.
    Environments are seeded separately through ``env.reset(seed=...)``.
    """
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    seed = int(seed)
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)
    generator = torch.Generator()
    generator.manual_seed(seed)
    return generator
