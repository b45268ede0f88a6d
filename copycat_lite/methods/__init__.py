"""Imitation methods behind one interface (:class:`~copycat_lite.methods.base.Method`), one file each."""

from __future__ import annotations

from .base import Method
from .bc import BCOH, BCSO
from .ours import ResidualActionPrediction, residual_target

METHODS: dict[str, type[Method]] = {
    "BCSO": BCSO,
    "BCOH": BCOH,
    "OURS": ResidualActionPrediction,
}


def make_method(name: str, **sizes) -> Method:
    """Build a method by its table name (``BCSO``, ``BCOH``, ``OURS``, ...)."""
    if name not in METHODS:
        raise ValueError(f"Unknown method {name!r}. Known methods: {', '.join(METHODS)}")
    return METHODS[name](**sizes)


__all__ = ["METHODS", "Method", "BCSO", "BCOH", "ResidualActionPrediction", "make_method", "residual_target"]
