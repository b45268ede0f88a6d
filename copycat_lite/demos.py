"""Demonstrations: collecting, saving, loading, validating, and slicing them into histories.

One :class:`Demonstrations` holds a flat sequence of expert transitions from many
episodes: frames (uint8), actions, previous actions (zero at an episode start),
episode starts, time steps, and the hidden state (e.g. the car's speed) that the
analyses may read and the image policies never see.

On disk a demonstration set is one ``.npz`` file (``numpy.savez``, uncompressed,
so it loads at disk speed) with a JSON ``meta`` entry holding the format version,
the world and the config that made it. Loading checks all of it: a corrupt,
truncated or mismatched file raises :class:`DemonstrationFileError` and is never
used silently. Files are written to a temporary name and renamed at the end, so an
interrupted collection leaves no file that looks complete.
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np
import torch
from tqdm.auto import tqdm

FORMAT_VERSION = 1
ARRAY_KEYS = ("frames", "actions", "prev_actions", "episode_starts", "timesteps", "episode_index")


class DemonstrationFileError(ValueError):
    """A demonstration file that is corrupt, truncated, or made for another config."""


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


# -- collection --------------------------------------------------------------

def collect_demonstrations(
    make_env: Callable[[], Any],
    make_expert: Callable[[Any], Callable[[], np.ndarray]],
    n_episodes: int,
    seed: int,
    state_keys: tuple[str, ...] = (),
    meta: Mapping[str, Any] | None = None,
    progress: bool = True,
) -> Demonstrations:
    """Run the expert for ``n_episodes`` (env seeds ``seed, seed+1, ...``) and record every step.

    ``make_expert(env)`` returns a callable giving the expert's action for the env's
    current state. ``state_keys`` names ``info`` entries to keep as hidden state.
    """
    if n_episodes < 1:
        raise ValueError(f"n_episodes must be at least 1, got {n_episodes}")
    env = make_env()
    expert = make_expert(env)
    frames, actions, timesteps, episodes = [], [], [], []
    state: dict[str, list] = {k: [] for k in state_keys}
    outcomes: dict[str, int] = {}
    for episode in tqdm(range(n_episodes), desc="collecting demonstrations", disable=not progress):
        obs, info = env.reset(seed=seed + episode)
        t, done = 0, False
        while not done:
            action = np.asarray(expert(), np.float32).reshape(-1)
            frames.append(obs)
            actions.append(action)
            timesteps.append(t)
            episodes.append(episode)
            for k in state_keys:
                state[k].append(info[k])
            obs, _, terminated, truncated, info = env.step(action)
            done, t = terminated or truncated, t + 1
        outcome = info.get("outcome") or ("terminated" if terminated else "truncated")
        outcomes[outcome] = outcomes.get(outcome, 0) + 1
    actions_arr = np.stack(actions).astype(np.float32)
    timesteps_arr = np.asarray(timesteps, np.int32)
    starts = timesteps_arr == 0
    prev = np.zeros_like(actions_arr)
    prev[1:] = actions_arr[:-1]
    prev[starts] = 0.0
    return Demonstrations(
        frames=np.stack(frames).astype(np.uint8),
        actions=actions_arr,
        prev_actions=prev,
        episode_starts=starts,
        timesteps=timesteps_arr,
        episode_index=np.asarray(episodes, np.int32),
        state={k: np.asarray(v) for k, v in state.items()},
        meta={**(meta or {}), "seed": seed, "n_episodes": n_episodes, "expert_outcomes": outcomes},
    )


# -- files -------------------------------------------------------------------

def config_hash(config: Mapping[str, Any]) -> str:
    """A short stable hash of a JSON-able config: the cache key of what it makes."""
    blob = json.dumps(config, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:12]


def save_demonstrations(demos: Demonstrations, path: Path) -> Path:
    """Write ``demos`` to ``path`` (``.npz``) atomically: temp file, then rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {**demos.meta, "format_version": FORMAT_VERSION, "state_keys": sorted(demos.state)}
    arrays = {k: getattr(demos, k) for k in ARRAY_KEYS}
    arrays.update({f"state__{k}": v for k, v in demos.state.items()})
    tmp = path.with_name(path.name + ".partial")
    with open(tmp, "wb") as handle:
        np.savez(handle, meta=np.array(json.dumps(meta, sort_keys=True)), **arrays)
    os.replace(tmp, path)
    return path


def load_demonstrations(path: Path, expect: Mapping[str, Any] | None = None) -> Demonstrations:
    """Load and validate a demonstration file.

    ``expect`` lists meta entries that must match (for example the world and the
    config): a file made for something else is refused, never silently used.
    """
    path = Path(path)
    remedy = f"Delete {path} and run the collection again."
    if not path.exists():
        raise DemonstrationFileError(f"no demonstration file at {path}")
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            missing = [k for k in ARRAY_KEYS if k not in data.files]
            if missing:
                raise DemonstrationFileError(f"{path} lacks arrays {missing}. {remedy}")
            arrays = {k: data[k] for k in ARRAY_KEYS}
            state = {k: data[f"state__{k}"] for k in meta.get("state_keys", [])}
    except DemonstrationFileError:
        raise
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError, json.JSONDecodeError) as err:
        raise DemonstrationFileError(f"{path} is corrupt or truncated ({type(err).__name__}: {err}). {remedy}") from None
    if meta.get("format_version") != FORMAT_VERSION:
        raise DemonstrationFileError(
            f"{path} has format version {meta.get('format_version')!r}, this package reads {FORMAT_VERSION}. {remedy}"
        )
    for key, value in (expect or {}).items():
        if meta.get(key) != value:
            raise DemonstrationFileError(
                f"{path} was made with {key}={meta.get(key)!r}, but {value!r} was asked for. {remedy}"
            )
    try:
        return Demonstrations(**arrays, state=state, meta=meta)
    except DemonstrationFileError as err:
        raise DemonstrationFileError(f"{path}: {err}. {remedy}") from None


# -- batches -----------------------------------------------------------------

class HistoryBatches:
    """Serves batches of ``{"history", "action", "prev_action"}`` tensors from demonstrations.

    ``history`` is ``(B, K, C, H, W)`` float in [0, 1], frame 0 the current one.
    The frames stay uint8 in memory and are converted batch by batch.
    """

    def __init__(self, demos: Demonstrations, history_frames: int, device: str | torch.device = "cpu"):
        self.demos = demos
        self.history_frames = history_frames
        self.device = torch.device(device)
        self.frames = torch.from_numpy(np.ascontiguousarray(demos.frames.transpose(0, 3, 1, 2))).to(self.device)
        self.actions = torch.from_numpy(demos.actions).to(self.device)
        self.prev_actions = torch.from_numpy(demos.prev_actions).to(self.device)
        self.indices = torch.from_numpy(demos.history_indices(history_frames)).long().to(self.device)

    def __len__(self) -> int:
        return len(self.demos)

    def batch(self, rows: torch.Tensor) -> dict[str, torch.Tensor]:
        history = self.frames[self.indices[rows]].float().div_(255.0)
        return {"history": history, "action": self.actions[rows], "prev_action": self.prev_actions[rows], "rows": rows}

    def sample(self, batch_size: int, generator: torch.Generator) -> dict[str, torch.Tensor]:
        rows = torch.randint(len(self), (batch_size,), generator=generator).to(self.device)
        return self.batch(rows)

    def iterate(self, batch_size: int = 512):
        """All rows in order, in batches (for validation and analyses)."""
        for start in range(0, len(self), batch_size):
            yield self.batch(torch.arange(start, min(start + batch_size, len(self)), device=self.device))
