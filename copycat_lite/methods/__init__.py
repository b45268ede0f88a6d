"""Imitation methods behind one interface (:class:`~copycat_lite.methods.base.Method`), one file each."""

from __future__ import annotations

from .base import Method
from .bc import BCOH, BCSO
from .dagger import DAgger, DAggerResult, train_dagger
from .fca import FightingCopycatAgents
from .hd import HistoricalDropout
from .keyframe import KeyframeFocused, keyframe_weights
from .ours import ResidualActionPrediction, residual_target

METHODS: dict[str, type[Method]] = {
    "BCSO": BCSO,
    "BCOH": BCOH,
    "OURS": ResidualActionPrediction,
    "HD": HistoricalDropout,
    "FCA": FightingCopycatAgents,
    "Keyframe": KeyframeFocused,
    "DAgger": DAgger,  # an oracle: train it with train_dagger (it rolls out and queries the expert)
}


def make_method(name: str, **sizes) -> Method:
    """Build a method by its table name (``BCSO``, ``BCOH``, ``OURS``, ``HD``, ``FCA``, ``Keyframe``, ``DAgger``)."""
    if name not in METHODS:
        raise ValueError(f"Unknown method {name!r}. Known methods: {', '.join(METHODS)}")
    return METHODS[name](**sizes)


__all__ = [
    "METHODS", "Method", "BCSO", "BCOH", "ResidualActionPrediction", "HistoricalDropout", "FightingCopycatAgents",
    "KeyframeFocused", "DAgger", "DAggerResult", "make_method", "residual_target", "keyframe_weights", "train_dagger",
]
