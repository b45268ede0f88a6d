"""copycat-lite: the copycat problem in visual imitation learning, and residual action prediction.

A small library behind the teaching notebooks in ``notebooks/``. It reproduces
Chuang, Yang, Wen and Gao, *Resolving Copycat Problems in Visual Imitation
Learning via Residual Action Prediction* (ECCV 2022).
"""

__version__ = "0.1.0"

import os  # noqa: E402

# MuJoCo reads MUJOCO_GL when it is first imported, by whatever imports it first (gymnasium included):
# the package's default (headless EGL) is set here, before any of its modules can import it.
os.environ.setdefault("MUJOCO_GL", "egl")

from .presets import PRESETS, Preset, UnknownPresetError, get_preset  # noqa: E402
from .seeding import seed_everything  # noqa: E402

__all__ = ["PRESETS", "Preset", "UnknownPresetError", "get_preset", "seed_everything", "__version__"]
