"""MuJoCo-Image sizes per preset (notebook 03): a view onto :attr:`Preset.mujoco`.

The settings live in :mod:`copycat_lite.presets` with every other size; this module
keeps the names the MuJoCo code imports. ``mujoco_settings()`` resolves the preset
exactly as :func:`copycat_lite.get_preset` does (argument, else ``$COPYCAT_PRESET``,
else ``lite``). ``paper`` uses the paper's numbers (Sec. 5.1 and the appendix:
128x128 RGB; 20k transitions for Hopper and Walker2d, 1k for HalfCheetah, 1k Ant,
5k Reacher, 200k Humanoid).
"""

from __future__ import annotations

from .presets import ALL_TASKS, EXTRA_TASKS, MAIN_TASKS, PAPER_DEMO_TRANSITIONS, PRESETS, MujocoSettings, get_preset

MUJOCO_SETTINGS: dict[str, MujocoSettings] = {name: preset.mujoco for name, preset in PRESETS.items()}


def mujoco_settings(name: str | None = None) -> MujocoSettings:
    """The :class:`MujocoSettings` of preset ``name`` (or ``$COPYCAT_PRESET``, default ``lite``)."""
    return get_preset(name).mujoco


__all__ = ["ALL_TASKS", "EXTRA_TASKS", "MAIN_TASKS", "PAPER_DEMO_TRANSITIONS", "MUJOCO_SETTINGS", "MujocoSettings",
           "mujoco_settings"]
