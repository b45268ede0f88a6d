"""Image augmentation for training batches: random shifts (DrQ's, Kostrikov et al. 2021).

Each sample's frames are padded by ``pad`` pixels (edge pixels repeated) and cropped
back to their size at a random offset: the picture moves by up to ``pad`` pixels in
each direction. Every frame of one sample's history moves by the *same* offset, so
motion between frames is left exactly as it was - only where the scene sits in the
frame changes. It is applied to training batches only (never to validation or to
closed-loop evaluation) through :func:`copycat_lite.train.train`'s ``augment``.
"""

from __future__ import annotations

from typing import Callable

import torch
import torch.nn.functional as F

Augmentation = Callable[[torch.Tensor, torch.Generator], torch.Tensor]


def random_shift(history: torch.Tensor, pad: int, generator: torch.Generator) -> torch.Tensor:
    """``(B, K, C, H, W)`` histories, each moved by one random integer offset in ``[-pad, pad]^2``.

    The offsets are drawn from ``generator``; ``pad = 0`` returns the input unchanged.
    """
    if history.ndim != 5:
        raise ValueError(f"a history must have shape (B, K, C, H, W), got {tuple(history.shape)}")
    if pad < 0:
        raise ValueError(f"pad must be non-negative, got {pad}")
    if pad == 0:
        return history
    batch, frames, channels, height, width = history.shape
    padded = F.pad(history.reshape(batch, frames * channels, height, width), (pad, pad, pad, pad), mode="replicate")
    offsets = torch.randint(0, 2 * pad + 1, (batch, 2), generator=generator).tolist()
    crops = [padded[i, :, dy : dy + height, dx : dx + width] for i, (dy, dx) in enumerate(offsets)]
    return torch.stack(crops).reshape(batch, frames, channels, height, width)


def shift_augmentation(pad: int) -> Augmentation | None:
    """The ``augment`` argument of :func:`~copycat_lite.train.train` for shifts of up to ``pad`` pixels (None if 0)."""
    if pad == 0:
        return None
    return lambda history, generator: random_shift(history, pad, generator)
