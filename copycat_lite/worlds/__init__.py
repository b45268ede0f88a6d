"""Worlds that yield image observations; importing this registers them with gymnasium."""

import gymnasium as gym

from .toy import CopycatDrivingEnv, ToyExpert, expert_action
from .mujoco_image import MujocoImageEnv, RenderBackendError, image_env_id, register_image_envs

TOY_ENV_ID = "copycat_lite/CopycatDriving-v0"

if TOY_ENV_ID not in gym.registry:
    gym.register(id=TOY_ENV_ID, entry_point="copycat_lite.worlds.toy:CopycatDrivingEnv")

MUJOCO_IMAGE_ENV_IDS = register_image_envs()  # copycat_lite/HopperImage-v0, ... (one per task)

__all__ = [
    "TOY_ENV_ID", "CopycatDrivingEnv", "ToyExpert", "expert_action",
    "MUJOCO_IMAGE_ENV_IDS", "MujocoImageEnv", "RenderBackendError", "image_env_id", "register_image_envs",
]
