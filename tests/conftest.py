import os

import numpy as np
import pytest
import torch

from copycat_lite.data import Batch, Demonstrations, with_previous_actions

# Tests use one thread: the machines are small, and it makes timings and results repeatable.
torch.set_num_threads(1)
os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture
def tmp_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("COPYCAT_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


def _synthetic_demos(episode_lengths=(7, 5), action_dim=2, image_size=16, seed=0) -> Demonstrations:
    """Random frames and actions in episodes of the given lengths, with consistent bookkeeping."""
    rng = np.random.default_rng(seed)
    timesteps = np.concatenate([np.arange(n) for n in episode_lengths]).astype(np.int32)
    episodes = np.concatenate([[i] * n for i, n in enumerate(episode_lengths)]).astype(np.int32)
    actions = rng.uniform(-1, 1, (len(timesteps), action_dim)).astype(np.float32)
    frames = rng.integers(0, 256, (len(timesteps), image_size, image_size, 3), dtype=np.uint8)
    starts = timesteps == 0
    return Demonstrations(frames, actions, with_previous_actions(actions, starts), starts, timesteps, episodes)


def _batch(b=6, k=3, a=2, image_size=16, seed=0, rows=None) -> Batch:
    """A random :class:`Batch` of ``b`` histories of ``k`` frames and ``a``-dimensional actions."""
    g = torch.Generator().manual_seed(seed)
    return Batch(history=torch.rand(b, k, 3, image_size, image_size, generator=g),
                 action=torch.rand(b, a, generator=g) * 2 - 1, prev_action=torch.rand(b, a, generator=g) * 2 - 1,
                 rows=torch.arange(b) if rows is None else rows)


@pytest.fixture
def synthetic_demos():
    """A factory: ``synthetic_demos(episode_lengths=(7, 5), action_dim=2, image_size=16, seed=0)``."""
    return _synthetic_demos


@pytest.fixture
def make_batch():
    """A factory: ``make_batch(b=6, k=3, a=2, image_size=16, seed=0, rows=None)``."""
    return _batch
