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


from .ablations import ABLATIONS, Ablation  # they build on the classes above

KNOWN_METHODS: tuple[str, ...] = (*METHODS, *ABLATIONS)  # the seven, then the ablations (lesson 7)


def method_class(name: str) -> type[Method]:
    """The class that builds method ``name`` (one of the seven or an ablation)."""
    if name in METHODS:
        return METHODS[name]
    if name in ABLATIONS:
        return ABLATIONS[name].cls
    raise ValueError(f"Unknown method {name!r}. The methods: {', '.join(METHODS)}; the ablations: "
                     f"{', '.join(ABLATIONS)}")


def is_oracle(name: str) -> bool:
    """Whether method ``name`` asks the expert for labels while it trains (DAgger); False for a name no
    method has (a record of a method since removed is no oracle)."""
    return name in KNOWN_METHODS and method_class(name).oracle


def make_method(name: str, **sizes) -> Method:
    """Build a method by its table name (``BCSO``, ``BCOH``, ``OURS``, ``HD``, ``FCA``, ``Keyframe``, ``DAgger``)
    or an ablation's (:data:`ABLATIONS`)."""
    method_class(name)  # a clear error for an unknown name
    if name in ABLATIONS:
        return ABLATIONS[name].build(name, **sizes)
    return METHODS[name](**sizes)


__all__ = [
    "METHODS", "ABLATIONS", "Ablation", "KNOWN_METHODS", "method_class", "is_oracle", "Method", "BCSO", "BCOH", "ResidualActionPrediction", "HistoricalDropout", "FightingCopycatAgents",
    "KeyframeFocused", "DAgger", "DAggerResult", "make_method", "residual_target", "keyframe_weights", "train_dagger",
]
