"""Training batches: histories of frames as float tensors, with the actions they are labelled with.

Frames are stored as uint8 ``(H, W, C)`` images; a policy reads a *history*
``(B, K, C, H, W)`` of floats in [0, 1], frame 0 the current one.
:func:`frames_to_history` is the one place that conversion is written; the
batches served here, evaluation rollouts, DAgger's learner and the analyses all
call it.
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np
import torch

from .demonstrations import Demonstrations


def frames_to_history(frames: np.ndarray | Sequence[np.ndarray], device: str | torch.device = "cpu") -> torch.Tensor:
    """uint8 frames ``(..., K, H, W, C)`` -> float histories ``(..., K, C, H, W)`` in [0, 1].

    ``(B, K, H, W, C)`` gives a batch of histories; one history ``(K, H, W, C)`` (or a
    list of ``K`` frames, frame 0 the current one) gives a batch of one.
    """
    frames = np.asarray(frames) if not isinstance(frames, np.ndarray) else frames
    if frames.dtype != np.uint8 or frames.ndim not in (4, 5):
        raise ValueError(f"frames must be uint8 (K, H, W, C) or (B, K, H, W, C), got {frames.shape} {frames.dtype}")
    if frames.ndim == 4:
        frames = frames[None]
    # the permuted view keeps the (H, W, C) memory layout (as every rollout has always fed its policy);
    # training batches make it contiguous (HistoryBatches.batch)
    return torch.from_numpy(np.ascontiguousarray(frames)).to(device).permute(0, 1, 4, 2, 3).float().div_(255.0)


class Batch(NamedTuple):
    """One batch of demonstration rows (after Stable-Baselines3's ``ReplayBufferSamples``)."""

    history: torch.Tensor  # (B, K, C, H, W) float in [0, 1], frame 0 = o_t
    action: torch.Tensor  # (B, A): a_t, the label
    prev_action: torch.Tensor  # (B, A): a_{t-1} (zero at an episode start)
    rows: torch.Tensor  # (B,) long: the rows of the demonstrations they come from


class HistoryBatches:
    """Serves :class:`Batch` es of histories from demonstrations.

    The frames stay where the demonstrations keep them (in memory, or memory-mapped
    on disk for the folder form) as uint8, and only a batch's frames are read and
    converted. Only rows with ``timestep >= first_timestep`` are served (their
    histories may still reach back to earlier frames): worlds where the learner
    takes over a moving car train on what the learner will meet.
    """

    def __init__(self, demos: Demonstrations, history_frames: int, device: str | torch.device = "cpu",
                 first_timestep: int = 0):
        self.demos = demos
        self.history_frames = history_frames
        self.device = torch.device(device)
        self.actions = torch.from_numpy(demos.actions).to(self.device)
        self.prev_actions = torch.from_numpy(demos.prev_actions).to(self.device)
        self.indices = torch.from_numpy(demos.history_indices(history_frames)).long().to(self.device)
        self.rows = torch.from_numpy(np.flatnonzero(demos.timesteps >= first_timestep)).long().to(self.device)
        if len(self.rows) == 0:
            raise ValueError(f"no demonstration rows with timestep >= {first_timestep}")

    def __len__(self) -> int:
        return len(self.rows)

    def batch(self, rows: torch.Tensor) -> Batch:
        """The batch of the given demonstration rows (indices into the demonstrations)."""
        frames = self.demos.frames[self.indices[rows].cpu().numpy()]  # (B, K, H, W, C) uint8: reads only these
        history = frames_to_history(frames, self.device).contiguous()
        return Batch(history, self.actions[rows], self.prev_actions[rows], rows)

    def sample(self, batch_size: int, generator: torch.Generator) -> Batch:
        picks = torch.randint(len(self.rows), (batch_size,), generator=generator).to(self.device)
        return self.batch(self.rows[picks])

    def iterate(self, batch_size: int = 512):
        """Every served row in order, in batches (for validation and analyses)."""
        for start in range(0, len(self.rows), batch_size):
            yield self.batch(self.rows[start : start + batch_size])
