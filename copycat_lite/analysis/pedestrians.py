"""The toy world's pedestrians: validation frames with their pixel masks, and how much attribution falls on them.

The demonstrations store no masks, so :func:`pedestrian_frames` replays the expert on
the validation episodes (the world and the expert are deterministic given the seed);
:func:`pedestrian_attribution` compares a model's Grad-CAM with those masks and with
chance. Taught in ``notebooks/06_attention_maps.ipynb``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..data import frames_to_history
from ..methods import Method
from ..presets import ToySettings
from ..seeding import DEMO_SEED
from ..worlds.toy import CopycatDrivingEnv, ToyExpert
from .attention import dilate, gradcam_layers, layer_output_size, mass_inside, method_grad_cam, pointing_hits


@dataclass
class PedestrianFrames:
    """Validation frames of the toy world with what attribution is compared against."""

    history: torch.Tensor  # (N, K, C, H, W) float in [0, 1], frame 0 current
    masks: np.ndarray  # (N, H, W) bool: the pedestrians' pixels in frame 0
    blocking: np.ndarray  # (N,) bool: a crossing pedestrian constrains the expert (it brakes or waits for it)
    expert_actions: np.ndarray  # (N,)
    speeds: np.ndarray  # (N,)
    episode_seeds: np.ndarray  # (N,)
    timesteps: np.ndarray  # (N,)


def toy_validation_seeds(settings: ToySettings) -> list[int]:
    """Env seeds of the validation episodes: the last ``val_episodes`` of the demonstrations."""
    first = DEMO_SEED + settings.train_episodes
    return list(range(first, first + settings.val_episodes))


def pedestrian_frames(settings: ToySettings, seeds: list[int] | None = None,
                      first_timestep: int | None = None) -> PedestrianFrames:
    """Replay the expert on the validation episodes (the same frames as the validation demonstrations).

    Keeps every step ``t >= first_timestep`` (default: the take-over step) where a
    pedestrian is in view, with its history and pixel mask. The demonstrations store
    no masks, so the episodes are run again; the world and the expert are
    deterministic given the seed.
    """
    seeds = toy_validation_seeds(settings) if seeds is None else list(seeds)
    first_timestep = settings.takeover_step if first_timestep is None else first_timestep
    env = CopycatDrivingEnv(image_size=settings.image_size)
    expert = ToyExpert(env)
    keep = {k: [] for k in ("history", "masks", "blocking", "expert", "speed", "seed", "t")}
    k = settings.history_frames
    for seed in seeds:
        obs, info = env.reset(seed=seed)
        history, t = [obs] * k, 0
        while True:
            mask = env.pedestrian_mask()
            action = expert()
            if t >= first_timestep and mask.any():
                keep["history"].append(np.stack(history))
                keep["masks"].append(mask)
                keep["blocking"].append(info["target_speed"] < info["cruise_speed"] - 1e-6)
                keep["expert"].append(float(action[0]))
                keep["speed"].append(info["speed"])
                keep["seed"].append(seed)
                keep["t"].append(t)
            obs, _, terminated, truncated, info = env.step(action)
            history = [obs] + history[:-1]
            t += 1
            if terminated or truncated:
                break
    return PedestrianFrames(
        history=frames_to_history(np.stack(keep["history"])),  # (N, K, H, W, C) uint8 -> floats
        masks=np.stack(keep["masks"]), blocking=np.asarray(keep["blocking"], bool),
        expert_actions=np.asarray(keep["expert"], np.float32), speeds=np.asarray(keep["speed"], np.float32),
        episode_seeds=np.asarray(keep["seed"]), timesteps=np.asarray(keep["t"]),
    )


def evenly(indices: np.ndarray, at_most: int) -> np.ndarray:
    """At most ``at_most`` of ``indices``, evenly spaced (all of them if there are fewer)."""
    if len(indices) <= at_most:
        return indices
    return indices[np.linspace(0, len(indices) - 1, at_most).round().astype(int)]


def pedestrian_attribution(model: Method, frames: PedestrianFrames, rows: np.ndarray, score="brake",
                           stream: str | None = None) -> dict[str, float | int | None]:
    """How much of a model's Grad-CAM falls on the pedestrians, over ``rows`` of ``frames``, beside chance.

    * ``attribution_share``: positive mass inside the pedestrians' pixels (mean over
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
            "frames": int(len(rows)), "frames_without_attribution": int((~valid).sum())}
