"""The demonstration container: expert transitions of many episodes, their histories and splits.

One :class:`Demonstrations` holds a flat sequence of expert transitions from many
episodes: frames (uint8), actions, previous actions (zero at an episode start),
episode starts, time steps, and the hidden state (e.g. the car's speed) that the
analyses may read and the image policies never see. It validates itself on
construction: a set whose bookkeeping is off raises :class:`DemonstrationFileError`.

Where they come from: :mod:`copycat_lite.data.collect`; on disk:
:mod:`copycat_lite.data.storage`; as training batches: :mod:`copycat_lite.data.batches`.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np


class DemonstrationFileError(ValueError):
    """A demonstration file that is corrupt, truncated, or made for another config."""


def training_rows(total: int, val_fraction: float) -> int:
    """Of ``total`` transitions, how many :meth:`Demonstrations.split_transitions` keeps for training."""
    return total - int(round(val_fraction * total))


@dataclass
class Demonstrations:
    frames: np.ndarray  # (N, H, W, C) uint8
    actions: np.ndarray  # (N, A) float32
    prev_actions: np.ndarray  # (N, A) float32, zeros where an episode starts
    episode_starts: np.ndarray  # (N,) bool
    timesteps: np.ndarray  # (N,) int32, t within its episode
    episode_index: np.ndarray  # (N,) int32
    state: dict[str, np.ndarray] = field(default_factory=dict)  # hidden, (N, ...) each
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.validate()

    def __len__(self) -> int:
        return len(self.actions)

    @property
    def num_episodes(self) -> int:
        return int(self.episode_starts.sum())

    @property
    def rewards(self) -> np.ndarray | None:
        """The environment's reward per row, where the world records one (``state["reward"]``)."""
        return self.state.get("reward")

    def validate(self) -> None:
        """Check shapes, dtypes and the episode bookkeeping; raise one clear error if anything is off."""
        n = len(self.actions)
        problems = []
        if self.frames.dtype != np.uint8 or self.frames.ndim != 4:
            problems.append(f"frames must be (N, H, W, C) uint8, got {self.frames.shape} {self.frames.dtype}")
        if self.actions.ndim != 2 or self.actions.dtype != np.float32:
            problems.append(f"actions must be (N, A) float32, got {self.actions.shape} {self.actions.dtype}")
        if self.prev_actions.shape != self.actions.shape:
            problems.append(f"prev_actions shape {self.prev_actions.shape} != actions shape {self.actions.shape}")
        for name in ("frames", "episode_starts", "timesteps", "episode_index"):
            if len(getattr(self, name)) != n:
                problems.append(f"{name} has {len(getattr(self, name))} rows, actions has {n}")
        for name, values in self.state.items():
            if len(values) != n:
                problems.append(f"state[{name!r}] has {len(values)} rows, actions has {n}")
        if not problems and n:
            starts = self.timesteps == 0
            if not np.array_equal(starts, self.episode_starts.astype(bool)) or not starts[0]:
                problems.append("episode_starts does not match timesteps == 0")
            elif np.any(self.prev_actions[starts] != 0):
                problems.append("prev_actions must be zero at episode starts")
            elif np.any(self.prev_actions[1:][~starts[1:]] != self.actions[:-1][~starts[1:]]):
                problems.append("prev_actions is not the previous row's action inside an episode")
        if problems:
            raise DemonstrationFileError("invalid demonstrations: " + "; ".join(problems))

    def history_indices(self, history_frames: int, rows: np.ndarray | None = None) -> np.ndarray:
        """Row indices of ``[o_t, o_{t-1}, ..., o_{t-K+1}]`` for each row: shape ``(len(rows), K)``.

        Before an episode's first frame the history repeats that first frame
        (``o_{-k} = o_0``): the car starts at rest, so a still history is truthful.
        """
        if history_frames < 1:
            raise ValueError(f"history_frames must be at least 1, got {history_frames}")
        rows = np.arange(len(self)) if rows is None else np.asarray(rows)
        lags = np.arange(history_frames)[None, :]
        return rows[:, None] - np.minimum(lags, self.timesteps[rows][:, None])

    def split_episodes(self, val_episodes: int) -> tuple["Demonstrations", "Demonstrations"]:
        """Split into (train, validation) by whole episodes: the last ``val_episodes`` validate."""
        if not 0 < val_episodes < self.num_episodes:
            raise ValueError(f"val_episodes must be between 1 and {self.num_episodes - 1}, got {val_episodes}")
        first_val = int(np.flatnonzero(self.episode_starts)[self.num_episodes - val_episodes])
        return self.subset(slice(0, first_val)), self.subset(slice(first_val, len(self)))

    def split_transitions(self, val_fraction: float) -> tuple["Demonstrations", "Demonstrations"]:
        """Split into (train, validation) at a row: the last ``val_fraction`` of the transitions validate.

        For sets with few episodes (HalfCheetah's 1k transitions are one episode). An
        episode cut by the split continues in the validation part as an episode of its
        own that starts at the cut (timesteps from 0, ``a_{-1} = 0``, its first frame
        repeated as history), so no validation history reaches into training frames.
        """
        if not 0.0 < val_fraction < 1.0:
            raise ValueError(f"val_fraction must be between 0 and 1, got {val_fraction}")
        cut = training_rows(len(self), val_fraction)
        if not 0 < cut < len(self):
            raise ValueError(f"{len(self)} transitions cannot give both parts a row at val_fraction={val_fraction}")
        train_part = self.subset(slice(0, cut))
        rows = slice(cut, len(self))
        timesteps = self.timesteps[rows].copy()
        episode = self.episode_index[rows]
        first = episode == episode[0]
        timesteps[first] -= timesteps[0]
        prev = self.prev_actions[rows].copy()
        prev[0] = 0.0
        val_part = Demonstrations(
            frames=self.frames[rows], actions=self.actions[rows], prev_actions=prev, episode_starts=timesteps == 0,
            timesteps=timesteps, episode_index=episode - episode[0], state={k: v[rows] for k, v in self.state.items()},
            meta=dict(self.meta),
        )
        return train_part, val_part

    def actions_digest(self) -> str:
        """A short sha256 of the actions and episode bookkeeping: which demonstrations these are.

        Two collections with the same settings differ here when their rollouts did. Sets made with
        sb3's torch forward pass for the expert differed across CPUs (its float32 sums take AVX-512
        or AVX2 paths, and a rollout that drifts by one bit diverges within an episode); the exact
        forward pass (``expert_inference`` ``exact-sum-1``, every set's cache key names it) is meant
        to give the same set on any CPU. Records name the digest of the data they trained and
        validated on, and of its frames (:meth:`frames_digest`).
        """
        h = hashlib.sha256()
        for array in (self.actions, self.episode_starts, self.timesteps):
            h.update(np.ascontiguousarray(array).tobytes())
        return h.hexdigest()[:16]

    def frames_digest(self, chunk_rows: int = 4096) -> str:
        """A short sha256 of the frames, read in chunks (a memory-mapped set is never loaded whole).

        With :meth:`actions_digest` it says whether two sets are the same demonstrations pixel for
        pixel: the actions can agree while the renderer draws other pixels elsewhere.
        """
        h = hashlib.sha256()
        for start in range(0, len(self.frames), chunk_rows):
            h.update(np.ascontiguousarray(self.frames[start:start + chunk_rows]).tobytes())
        return h.hexdigest()[:16]

    def digests(self) -> dict:
        """What a run record keeps of the set it trained or validated on: rows, and both digests."""
        return {"rows": len(self), "actions_sha256": self.actions_digest(), "frames_sha256": self.frames_digest()}

    def subset(self, rows: slice) -> "Demonstrations":
        return Demonstrations(
            frames=self.frames[rows],
            actions=self.actions[rows],
            prev_actions=self.prev_actions[rows],
            episode_starts=self.episode_starts[rows],
            timesteps=self.timesteps[rows],
            episode_index=self.episode_index[rows] - self.episode_index[rows][0],
            state={k: v[rows] for k, v in self.state.items()},
            meta=dict(self.meta),
        )



def with_previous_actions(actions: np.ndarray, episode_starts: np.ndarray) -> np.ndarray:
    """``a_{t-1}`` for every row: the previous row's action, zero where an episode starts."""
    prev = np.zeros_like(actions)
    prev[1:] = actions[:-1]
    prev[np.asarray(episode_starts, bool)] = 0.0
    return prev


def concatenate_demonstrations(parts: Sequence[Demonstrations], meta: dict | None = None) -> Demonstrations:
    """One set from several, episodes renumbered in order; hidden-state keys that all parts share."""
    keys = set.intersection(*(set(p.state) for p in parts))
    offsets = np.cumsum([0] + [int(p.episode_index.max()) + 1 for p in parts[:-1]])
    actions = np.concatenate([p.actions for p in parts])
    starts = np.concatenate([p.episode_starts for p in parts]).astype(bool)
    return Demonstrations(
        frames=np.concatenate([np.asarray(p.frames) for p in parts]),
        actions=actions, prev_actions=with_previous_actions(actions, starts), episode_starts=starts,
        timesteps=np.concatenate([p.timesteps for p in parts]).astype(np.int32),
        episode_index=np.concatenate([p.episode_index + o for p, o in zip(parts, offsets)]).astype(np.int32),
        state={k: np.concatenate([np.asarray(p.state[k]) for p in parts]) for k in sorted(keys)},
        meta=dict(meta or {}),
    )
