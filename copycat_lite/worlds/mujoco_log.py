"""MuJoCo's warnings through Python's :mod:`warnings`: each message once per process, no ``MUJOCO_LOG.TXT``.

MuJoCo 4 warns every time it compiles a model whose XML uses a deprecated attribute, and
gymnasium's HalfCheetah uses one (``settotalmass``): a notebook or ``reproduce`` that builds an
environment per evaluation episode printed the same paragraph a hundred times, and MuJoCo's own
handler also appends each to ``MUJOCO_LOG.TXT`` in the working directory. Routed through
:func:`warnings.warn` (as :class:`MujocoWarning`), a message is shown once, can be filtered like
any Python warning, and leaves no file behind.
"""

from __future__ import annotations

import warnings


class MujocoWarning(RuntimeWarning):
    """A warning MuJoCo's C library raised (the message is MuJoCo's)."""


def _warn(message: str) -> None:
    # the same location and text each time: Python's default filter shows it once per process
    warnings.warn(f"MuJoCo: {message}", MujocoWarning, stacklevel=1)


def make_state_env(task: str, **kwargs):
    """``gymnasium.make(task, **kwargs)`` with MuJoCo's warnings routed first: every MuJoCo env this package makes."""
    import gymnasium as gym

    route_mujoco_warnings()
    return gym.make(task, **kwargs)


def route_mujoco_warnings() -> None:
    """Send MuJoCo's warnings to :func:`warnings.warn` (idempotent; a handler set by someone else stays)."""
    import mujoco

    if mujoco.get_mju_user_warning() is None:
        mujoco.set_mju_user_warning(_warn)
