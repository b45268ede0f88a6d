"""Worlds that yield image observations; importing this registers them with gymnasium."""

import gymnasium as gym

from .toy import CopycatDrivingEnv, ToyExpert, expert_action

TOY_ENV_ID = "copycat_lite/CopycatDriving-v0"

if TOY_ENV_ID not in gym.registry:
    gym.register(id=TOY_ENV_ID, entry_point="copycat_lite.worlds.toy:CopycatDrivingEnv")

__all__ = ["TOY_ENV_ID", "CopycatDrivingEnv", "ToyExpert", "expert_action"]
