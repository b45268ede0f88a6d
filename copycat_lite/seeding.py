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


# Environment seed ranges, named once: every world draws its episodes from these, so no two
# purposes ever share an episode.
DEMO_SEED = 0  # demonstration episodes: env seeds 0, 1, 2, ... (MujocoSettings.demo_seed may move them)
EXPERT_EVAL_SEED = 10_000  # a MuJoCo expert's own evaluation (copycat_lite.experts)
DAGGER_ENV_SEED = 50_000  # DAgger's learner rollouts
EVAL_SEED = 100_000  # closed-loop evaluation of trained policies: never seen in training
