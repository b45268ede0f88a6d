import os

import pytest
import torch

# Tests use one thread: the machines are small, and it makes timings and results repeatable.
torch.set_num_threads(1)
os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture
def tmp_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("COPYCAT_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"
