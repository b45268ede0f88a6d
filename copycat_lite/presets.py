"""Presets: one switch (``COPYCAT_PRESET``) from CI to the paper's scale.

A preset changes *sizes* (episodes, iterations, seeds, image side), never code
paths: ``smoke`` runs the same functions as ``paper``, only smaller.

* ``smoke`` - seconds per notebook; CI executes every notebook this way.
* ``lite``  - the default: minutes on a 2-core laptop CPU, still shows the effect over seeds.
* ``paper`` - larger budgets for a GPU or a long CPU run.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field

ENV_VAR = "COPYCAT_PRESET"
DEFAULT_PRESET = "lite"


@dataclass(frozen=True)
class ToySettings:
    """Sizes of the copycat toy world experiment (notebook 01)."""

    image_size: int = 32
    history_frames: int = 3  # o_t, o_{t-1}, o_{t-2}: BCOH and OURS's memory stream see this many
    takeover_step: int = 15  # the expert drives the first steps; learners take over a moving car
    train_episodes: int = 30
    val_episodes: int = 10
    iterations: int = 1200
    batch_size: int = 64
    learning_rate: float = 1e-3
    feature_dim: int = 128
    eval_every: int = 200
    eval_episodes: int = 30
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    workers: int = 2  # (method, seed) runs trained at once, one process and one CPU core each


@dataclass(frozen=True)
class Preset:
    name: str
    description: str
    toy: ToySettings = field(default_factory=ToySettings)

    def to_dict(self) -> dict:
        return asdict(self)


PRESETS: dict[str, Preset] = {
    "smoke": Preset(
        name="smoke",
        description="seconds per notebook; what CI runs",
        toy=ToySettings(
            train_episodes=6,
            val_episodes=2,
            iterations=60,
            eval_every=30,
            eval_episodes=4,
            seeds=(0, 1),
        ),
    ),
    "lite": Preset(
        name="lite",
        description="the default: minutes per notebook on a 2-core CPU",
        toy=ToySettings(),
    ),
    "paper": Preset(
        name="paper",
        description="larger budgets for a GPU or a long CPU run",
        toy=ToySettings(
            train_episodes=200,
            val_episodes=30,
            iterations=20_000,
            batch_size=128,
            eval_every=1000,
            eval_episodes=100,
            seeds=(0, 1, 2, 3, 4),
        ),
    ),
}


class UnknownPresetError(ValueError):
    """Raised for a preset name that is not one of :data:`PRESETS`."""


def preset_name(name: str | None = None) -> str:
    """The preset asked for: ``name`` if given, else ``$COPYCAT_PRESET``, else ``lite``."""
    chosen = name if name is not None else os.environ.get(ENV_VAR, DEFAULT_PRESET)
    chosen = chosen.strip().lower()
    if chosen not in PRESETS:
        valid = ", ".join(PRESETS)
        raise UnknownPresetError(
            f"Unknown preset {chosen!r}. Valid presets are: {valid}. "
            f"Set {ENV_VAR} to one of them (or leave it unset for {DEFAULT_PRESET!r})."
        )
    return chosen


def get_preset(name: str | None = None) -> Preset:
    """Return the :class:`Preset` for ``name`` or for ``$COPYCAT_PRESET`` (default ``lite``)."""
    return PRESETS[preset_name(name)]
