"""Worlds that yield image observations; importing this registers them with gymnasium.

* :mod:`.toy` - the copycat toy driving world and its scripted expert (numpy only);
* :mod:`.mujoco_image` - gymnasium's MuJoCo tasks seen through a camera.

The TRPO experts on state that drive MuJoCo-Image are :mod:`copycat_lite.experts`
(load and act in ``experts.policy``, training in ``experts.training``).

Registration uses entry-point strings, so importing this package (or the toy world)
does not import MuJoCo: ``MujocoImageEnv`` and friends load on first use. MuJoCo reads
``MUJOCO_GL`` when it is first imported; the package sets the default ``egl`` on import
(``copycat_lite/__init__.py``), before any of its modules can import MuJoCo.
"""

import gymnasium as gym  # noqa: E402

from ..presets import ALL_TASKS  # noqa: E402
from .toy import CopycatDrivingEnv, ToyExpert, expert_action  # noqa: E402

TOY_ENV_ID = "copycat_lite/CopycatDriving-v1"


def image_env_id(task: str) -> str:
    """The gymnasium id of a task's image version, e.g. ``copycat_lite/HopperImage-v0``."""
    return f"copycat_lite/{task.split('-')[0]}Image-v0"


def register_image_envs(tasks=ALL_TASKS) -> list[str]:
    """Register ``copycat_lite/<Task>Image-v0`` for every task (idempotent; imports no MuJoCo)."""
    ids = []
    for task in tasks:
        env_id = image_env_id(task)
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point="copycat_lite.worlds.mujoco_image:MujocoImageEnv", kwargs={"task": task})
        ids.append(env_id)
    return ids


if TOY_ENV_ID not in gym.registry:
    gym.register(id=TOY_ENV_ID, entry_point="copycat_lite.worlds.toy:CopycatDrivingEnv")

MUJOCO_IMAGE_ENV_IDS = register_image_envs()  # copycat_lite/HopperImage-v0, ... (one per task)

_LAZY = {"MujocoImageEnv": "mujoco_image", "RenderBackendError": "mujoco_image"}


def __getattr__(name: str):
    """``MujocoImageEnv`` and ``RenderBackendError`` import MuJoCo only when first asked for."""
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "TOY_ENV_ID", "CopycatDrivingEnv", "ToyExpert", "expert_action",
    "MUJOCO_IMAGE_ENV_IDS", "MujocoImageEnv", "RenderBackendError", "image_env_id", "register_image_envs",
]
