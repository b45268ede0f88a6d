"""Demonstrations on disk: two formats, a writer that fills one row by row, and a lock.

A demonstration set takes one of two forms, chosen by the path's suffix:

* ``<name>.npz`` - one ``numpy.savez`` file (uncompressed, so it loads at disk
  speed) with a JSON ``meta`` entry holding the format version, the world and
  the config that made it. For small sets (the toy world) that fit in memory.
* ``<name>.demos/`` - a folder with one standard ``.npy`` file per array
  (``frames.npy``, ``actions.npy``, ..., ``state__<key>.npy``) and ``meta.json``
  (format, version, each array's shape and dtype and sha256, world, config).
  ``frames.npy`` is memory-mapped on load, so a 128 px MuJoCo-Image set (1 GB for
  20k frames) is read from disk only as batches touch it, and
  :class:`DemonstrationWriter` fills it row by row during collection, so it is
  never held in memory whole either. Any tool that reads ``.npy`` can open it.

Loading checks all of it: a corrupt, truncated or mismatched file raises
:class:`DemonstrationFileError` and is never used silently. Both forms are written
under a temporary ``.partial`` name and renamed at the end, so an interrupted
collection leaves nothing that looks complete.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import zipfile
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..locks import LockHeld, describe_holder, hold
from .demonstrations import DemonstrationFileError, Demonstrations

FORMAT_VERSION = 1
ARRAY_KEYS = ("frames", "actions", "prev_actions", "episode_starts", "timesteps", "episode_index")
FOLDER_SUFFIX = ".demos"  # the memory-mapped folder form; anything else is the single-file .npz form
FOLDER_FORMAT = "copycat-lite demonstrations, npy folder"
ARRAY_DTYPES = {"frames": "uint8", "actions": "float32", "prev_actions": "float32", "episode_starts": "bool",
                "timesteps": "int32", "episode_index": "int32"}


def config_hash(config: Mapping[str, Any]) -> str:
    """A short stable hash of a JSON-able config: the cache key of what it makes."""
    blob = json.dumps(config, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:12]


def save_demonstrations(demos: Demonstrations, path: Path) -> Path:
    """Write ``demos`` to ``path`` atomically (temp name, then rename).

    ``path`` ending in ``.demos`` gives the memory-mappable folder form, anything
    else one ``.npz`` file (see the module's docstring).
    """
    path = Path(path)
    if path.suffix == FOLDER_SUFFIX:
        state_specs = {k: (v.shape[1:], v.dtype.str) for k, v in demos.state.items()}
        writer = DemonstrationWriter(path, len(demos), demos.frames.shape[1:], demos.actions.shape[1],
                                     state_specs=state_specs, meta=demos.meta)
        with writer:
            for name in ("frames", "actions", "timesteps", "episode_index"):
                writer.arrays[name][:] = getattr(demos, name)
            for key, values in demos.state.items():
                writer.arrays[f"state__{key}"][:] = values
            writer.rows = len(demos)
            return writer.finish()
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {**demos.meta, "format_version": FORMAT_VERSION, "state_keys": sorted(demos.state)}
    arrays = {k: getattr(demos, k) for k in ARRAY_KEYS}
    arrays.update({f"state__{k}": v for k, v in demos.state.items()})
    tmp = path.with_name(path.name + ".partial")
    with open(tmp, "wb") as handle:
        np.savez(handle, meta=np.array(json.dumps(meta, sort_keys=True)), **arrays)
    os.replace(tmp, path)
    return path


def load_demonstrations(path: Path, expect: Mapping[str, Any] | None = None, verify: bool = True) -> Demonstrations:
    """Load and validate a demonstration file (``.npz``) or folder (``.demos``).

    ``expect`` lists meta entries that must match (for example the world and the
    config): a file made for something else is refused, never silently used. For
    a folder, ``verify`` also checks every array's sha256 against ``meta.json``
    (about a second per GB); the folder's frames come back memory-mapped.
    """
    path = Path(path)
    remedy = f"Delete {path} and run the collection again."
    if not path.exists():
        raise DemonstrationFileError(f"no demonstration file at {path}")
    if path.suffix == FOLDER_SUFFIX or path.is_dir():
        return _load_folder(path, expect, verify)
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


def _check_expected(path: Path, meta: Mapping[str, Any], expect: Mapping[str, Any] | None, remedy: str) -> None:
    for key, value in (expect or {}).items():
        if meta.get(key) != value:
            raise DemonstrationFileError(
                f"{path} was made with {key}={meta.get(key)!r}, but {value!r} was asked for. {remedy}"
            )


def _sha256(path: Path) -> str:
    with open(path, "rb") as handle:
        return hashlib.file_digest(handle, "sha256").hexdigest()


class DemonstrationWriter:
    """Fills a ``.demos`` folder row by row; only :meth:`finish` makes it visible under its name.

    Every array is a memory-mapped ``.npy`` file inside ``<path>.partial/`` while it
    is written, so a large set never sits in memory whole. ``finish()`` derives
    ``prev_actions`` (zero at an episode start) and ``episode_starts`` from the
    actions and time steps, validates, writes ``meta.json`` with each array's
    sha256, and renames the folder. Used as a context manager, an exception
    removes the partial folder.
    """

    def __init__(self, path: Path, n_rows: int, frame_shape: tuple[int, ...], action_dim: int,
                 state_specs: Mapping[str, tuple[tuple[int, ...], str]] | None = None,
                 meta: Mapping[str, Any] | None = None):
        self.path = Path(path)
        if self.path.suffix != FOLDER_SUFFIX:
            raise ValueError(f"a demonstrations folder must end in {FOLDER_SUFFIX!r}, got {self.path}")
        if n_rows < 1:
            raise ValueError(f"n_rows must be at least 1, got {n_rows}")
        self.n_rows, self.rows, self.meta = int(n_rows), 0, dict(meta or {})
        self.state_keys = tuple(sorted(state_specs or {}))
        self.partial = self.path.with_name(self.path.name + ".partial")
        try:  # one writer per folder: a second process collecting the same set would destroy the first's
            self.lock = hold(self.path.with_name(self.path.name + ".lock"))
        except LockHeld as held:
            raise DemonstrationFileError(
                f"another process ({describe_holder(held.holder)}) is collecting these demonstrations into "
                f"{self.path}. Wait for it to finish (its result will then be reused), or stop it and run again."
            ) from None
        if self.partial.exists():  # left by an interrupted run: never resumed, always redone
            shutil.rmtree(self.partial)
        self.partial.mkdir(parents=True)
        specs = {
            "frames": ((self.n_rows, *frame_shape), "uint8"),
            "actions": ((self.n_rows, action_dim), "float32"),
            "prev_actions": ((self.n_rows, action_dim), "float32"),
            "episode_starts": ((self.n_rows,), "bool"),
            "timesteps": ((self.n_rows,), "int32"),
            "episode_index": ((self.n_rows,), "int32"),
        }
        for key, (shape, dtype) in (state_specs or {}).items():
            specs[f"state__{key}"] = ((self.n_rows, *shape), dtype)
        self.arrays = {
            name: np.lib.format.open_memmap(self.partial / f"{name}.npy", mode="w+", dtype=np.dtype(dtype), shape=shape)
            for name, (shape, dtype) in specs.items()
        }

    def __enter__(self) -> "DemonstrationWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.abort()

    def append(self, frame: np.ndarray, action: np.ndarray, timestep: int, episode: int,
               state: Mapping[str, Any] | None = None) -> None:
        """Record one transition: the frame seen, the action taken, and its hidden state."""
        row = self.rows
        if row >= self.n_rows:
            raise IndexError(f"the writer holds {self.n_rows} rows; it is full")
        self.arrays["frames"][row] = frame
        self.arrays["actions"][row] = action
        self.arrays["timesteps"][row] = timestep
        self.arrays["episode_index"][row] = episode
        for key in self.state_keys:
            self.arrays[f"state__{key}"][row] = state[key]
        self.rows += 1

    def finish(self) -> Path:
        if self.rows != self.n_rows:
            raise ValueError(f"only {self.rows} of {self.n_rows} rows were written; the folder stays partial")
        a = self.arrays
        starts = a["timesteps"] == 0
        a["episode_starts"][:] = starts
        a["prev_actions"][1:] = a["actions"][:-1]
        a["prev_actions"][starts] = 0.0
        Demonstrations(  # one validation of the bookkeeping before anything is published
            frames=a["frames"], actions=a["actions"], prev_actions=a["prev_actions"],
            episode_starts=a["episode_starts"], timesteps=a["timesteps"], episode_index=a["episode_index"],
            state={k: a[f"state__{k}"] for k in self.state_keys},
        )
        for array in a.values():
            array.flush()
        described = {name: {"shape": list(array.shape), "dtype": array.dtype.str} for name, array in a.items()}
        self.arrays = {}
        for name in described:
            described[name]["sha256"] = _sha256(self.partial / f"{name}.npy")
        meta = {**self.meta, "format": FOLDER_FORMAT, "format_version": FORMAT_VERSION, "n_rows": self.n_rows,
                "state_keys": list(self.state_keys), "arrays": described}
        (self.partial / "meta.json").write_text(json.dumps(meta, indent=1, sort_keys=True, default=str) + "\n")
        if self.path.exists():
            shutil.rmtree(self.path)
        os.replace(self.partial, self.path)
        self.lock.release()
        return self.path

    def abort(self) -> None:
        self.arrays = {}
        shutil.rmtree(self.partial, ignore_errors=True)
        self.lock.release()


def _load_folder(path: Path, expect: Mapping[str, Any] | None, verify: bool) -> Demonstrations:
    remedy = f"Delete {path} and run the collection again."
    try:
        meta = json.loads((path / "meta.json").read_text())
    except FileNotFoundError:
        raise DemonstrationFileError(f"{path} has no meta.json: it is incomplete or not a demonstrations folder. {remedy}") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise DemonstrationFileError(f"{path}/meta.json is corrupt ({type(err).__name__}: {err}). {remedy}") from None
    if not isinstance(meta, dict) or meta.get("format") != FOLDER_FORMAT:
        raise DemonstrationFileError(f"{path} is not a {FOLDER_FORMAT!r} folder. {remedy}")
    if meta.get("format_version") != FORMAT_VERSION:
        raise DemonstrationFileError(
            f"{path} has format version {meta.get('format_version')!r}, this package reads {FORMAT_VERSION}. {remedy}"
        )
    _check_expected(path, meta, expect, remedy)
    described = meta.get("arrays", {})
    names = list(ARRAY_KEYS) + [f"state__{k}" for k in meta.get("state_keys", [])]
    arrays = {}
    for name in names:
        file = path / f"{name}.npy"
        want = described.get(name)
        if want is None or not file.exists():
            raise DemonstrationFileError(f"{path} lacks {name}.npy or its entry in meta.json. {remedy}")
        try:
            array = np.load(file, mmap_mode="r", allow_pickle=False)
        except (OSError, ValueError, EOFError) as err:
            raise DemonstrationFileError(f"{file} is corrupt or truncated ({type(err).__name__}: {err}). {remedy}") from None
        expected_dtype = ARRAY_DTYPES.get(name, want["dtype"])
        if list(array.shape) != want["shape"] or array.dtype != np.dtype(expected_dtype) or array.dtype.str != want["dtype"]:
            raise DemonstrationFileError(
                f"{file} holds {array.shape} {array.dtype}, meta.json says {tuple(want['shape'])} {want['dtype']}"
                f" (expected dtype {expected_dtype}). {remedy}"
            )
        if verify and _sha256(file) != want.get("sha256"):
            raise DemonstrationFileError(f"{file} is corrupt: its sha256 differs from meta.json's. {remedy}")
        # Frames and states stay memory-mapped (they are the large ones); the bookkeeping is read in.
        arrays[name] = array if name == "frames" or name.startswith("state__") else np.array(array)
    state = {k: arrays.pop(f"state__{k}") for k in meta.get("state_keys", [])}
    try:
        return Demonstrations(**arrays, state=state, meta=meta)
    except DemonstrationFileError as err:
        raise DemonstrationFileError(f"{path}: {err}. {remedy}") from None

