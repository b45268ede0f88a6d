"""The toy world's lead car: validation frames with its pixel mask, and how much attribution falls on it.

The demonstrations store no masks, so :func:`lead_frames` replays the expert on the
validation episodes (the world and the expert are deterministic given the seed);
:func:`lead_attribution` compares a model's Grad-CAM with those masks and with
chance. Taught in ``notebooks/06_attention_maps.ipynb``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..data import frames_to_history
from ..data.collect import toy_env
from ..methods import Method
from ..presets import ToySettings
from ..seeding import DEMO_SEED
from ..worlds.toy import ToyExpert
from .attention import (
    dilate,
    gradcam_layers,
    layer_output_size,
    mass_inside,
    method_grad_cam,
    pointing_hits,
)


@dataclass
class LeadFrames:
    """Validation frames of the toy world with what attribution is compared against."""

    history: torch.Tensor  # (N, K, C, H, W) float in [0, 1], frame 0 current
    masks: np.ndarray  # (N, H, W) bool: the lead car's pixels in frame 0
    # (N,) bool: the expert brakes for the lead car: the lead is in the ego's lane, no red light is
    # ahead (so the lead is the only thing to brake for) and the expert's action is the brake (< 0)
    braking: np.ndarray
    expert_actions: np.ndarray  # (N,)
    speeds: np.ndarray  # (N,) the ego's speed (m/step), never drawn
    gaps: np.ndarray  # (N,) bumper to bumper (m); FREE_GAP once the lead has left the lane
    closing_speeds: np.ndarray  # (N,) how fast the gap shrinks (m/step): the motion one frame does not show
    episode_seeds: np.ndarray  # (N,)
    timesteps: np.ndarray  # (N,)


def toy_validation_seeds(settings: ToySettings) -> list[int]:
    """Env seeds of the validation episodes: the last ``val_episodes`` of the demonstrations."""
    first = DEMO_SEED + settings.train_episodes
    return list(range(first, first + settings.val_episodes))


def lead_frames(settings: ToySettings, seeds: list[int] | None = None,
                first_timestep: int | None = None) -> LeadFrames:
    """Replay the expert on the validation episodes (the same frames as the validation demonstrations).

    Keeps every step ``t >= first_timestep`` (default: the take-over step) where the
    lead car is in view, with its history and pixel mask. The demonstrations store
    no masks, so the episodes are run again, with the env the demonstrations were
    collected in (:func:`copycat_lite.data.collect.toy_demonstrations`: the training
    town and weather, mixed traffic); the world and the expert are deterministic
    given the seed.
    """
    seeds = toy_validation_seeds(settings) if seeds is None else list(seeds)
    first_timestep = settings.takeover_step if first_timestep is None else first_timestep
    env = toy_env(settings)
    expert = ToyExpert(env)
    keep = {k: [] for k in ("history", "masks", "braking", "expert", "speed", "gap", "closing", "seed", "t")}
    k = settings.history_frames
    for seed in seeds:
        obs, info = env.reset(seed=seed)
        history, t = [obs] * k, 0
        while True:
            mask = env.lead_mask()
            action = expert()
            if t >= first_timestep and mask.any():
                keep["history"].append(np.stack(history))
                keep["masks"].append(mask)
                keep["braking"].append(env.state.lead.in_lane and env.state.red_light_ahead() is None
                                       and float(action[0]) < 0.0)
                keep["expert"].append(float(action[0]))
                keep["speed"].append(info["speed"])
                keep["gap"].append(info["gap"])
                keep["closing"].append(info["closing_speed"])
                keep["seed"].append(seed)
                keep["t"].append(t)
            obs, _, terminated, truncated, info = env.step(action)
            history = [obs] + history[:-1]
            t += 1
            if terminated or truncated:
                break
    if not keep["history"]:
        raise ValueError(f"no step at or after t = {first_timestep} of episodes {seeds} has the lead car in view")
    return LeadFrames(
        history=frames_to_history(np.stack(keep["history"])),  # (N, K, H, W, C) uint8 -> floats
        masks=np.stack(keep["masks"]), braking=np.asarray(keep["braking"], bool),
        expert_actions=np.asarray(keep["expert"], np.float32), speeds=np.asarray(keep["speed"], np.float32),
        gaps=np.asarray(keep["gap"], np.float32), closing_speeds=np.asarray(keep["closing"], np.float32),
        episode_seeds=np.asarray(keep["seed"]), timesteps=np.asarray(keep["t"]),
    )


def evenly(indices: np.ndarray, at_most: int) -> np.ndarray:
    """At most ``at_most`` of ``indices``, evenly spaced (all of them if there are fewer)."""
    if len(indices) <= at_most:
        return indices
    return indices[np.linspace(0, len(indices) - 1, at_most).round().astype(int)]


def lead_attribution(model: Method, frames: LeadFrames, rows: np.ndarray, score="brake",
                     stream: str | None = None) -> dict[str, float | int | None]:
    """How much of a model's Grad-CAM falls on the lead car, over ``rows`` of ``frames``, beside chance.

    * ``attribution_share``: positive mass inside the lead car's pixels (mean over
      frames); ``pixel_share``: their share of the frame (chance);
    * ``neighbourhood_share`` / ``neighbourhood_pixel_share``: the same for the mask
      grown by one cell of the Grad-CAM layer (the map's own resolution);
    * ``pointing_rate``: frames whose map peaks inside that neighbourhood (chance:
      ``neighbourhood_pixel_share``).
    """
    stream = next(iter(gradcam_layers(model))) if stream is None else stream
    history, masks = frames.history[rows], frames.masks[rows]
    maps = method_grad_cam(model, history, score=score, stream=stream)
    cell = int(np.ceil(history.shape[-1] / layer_output_size(model, stream, history)[-1]))
    near = dilate(masks, cell)
    share, chance = mass_inside(maps, masks)
    near_share, near_chance = mass_inside(maps, near)
    valid = np.isfinite(share)

    def mean(values):
        return float(np.mean(values[valid])) if valid.any() else None

    return {"attribution_share": mean(share), "pixel_share": float(np.mean(chance)),
            "neighbourhood_share": mean(near_share), "neighbourhood_pixel_share": float(np.mean(near_chance)),
            "pointing_rate": float(np.mean(pointing_hits(maps, near))), "cell_pixels": cell,
            "frames": len(rows), "frames_without_attribution": int((~valid).sum())}
