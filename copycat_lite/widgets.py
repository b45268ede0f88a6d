"""One interactive control per lesson, that never blocks an unattended run.

``explore(draw, t=(0, 0, 100, 1), task=("Hopper-v5", ["Hopper-v5", "Walker2d-v5"]))`` draws
``draw(**defaults)`` at once; in a live notebook it also puts sliders (a ``(value, min, max,
step)`` tuple; integers give an ``IntSlider``) and drop-downs (a ``(value, options)`` pair)
above the figure, through ``ipywidgets.interact``, and redraws on every change.

When a notebook runs without anyone watching (nbmake, ``copycat-notebooks``, the
student-copy checks: they set ``COPYCAT_NONINTERACTIVE=1``), no widget is created at
all and only the default state is drawn: executing cells that open widget comms can
block nbclient (jupyter/nbclient#312, seen here once in CI: an ``interact`` cell that
never returned).
"""

from __future__ import annotations

import os
from typing import Any, Callable

NONINTERACTIVE_ENV = "COPYCAT_NONINTERACTIVE"


def interactive_session() -> bool:
    """False when the notebook runs unattended (``$COPYCAT_NONINTERACTIVE`` is set and not ``0``)."""
    return os.environ.get(NONINTERACTIVE_ENV, "0") in ("", "0")


def _control(spec: tuple):
    from ipywidgets import Dropdown, FloatSlider, IntSlider

    if len(spec) == 2:
        value, options = spec
        return Dropdown(value=value, options=list(options))
    if len(spec) == 4:
        value, low, high, step = spec
        if all(isinstance(v, int) and not isinstance(v, bool) for v in spec):
            return IntSlider(value=value, min=low, max=high, step=step)
        return FloatSlider(value=value, min=low, max=high, step=step)
    raise ValueError(f"a control is (value, min, max, step) or (value, options), got {spec!r}")


def explore(draw: Callable[..., Any], **controls: tuple) -> None:
    """Draw ``draw`` at the controls' default values; add live controls only in an interactive session.

    Returns None, so that a cell ending in ``explore(...)`` shows the drawing and the controls only
    (``interact`` returns the function it wraps, which Jupyter would print under the widget).
    """
    for name, spec in controls.items():
        if not isinstance(spec, tuple) or len(spec) not in (2, 4):
            raise ValueError(f"control {name!r}: (value, min, max, step) or (value, options), got {spec!r}")
    if not interactive_session():
        draw(**{name: spec[0] for name, spec in controls.items()})
        return None
    from ipywidgets import interact

    interact(draw, **{name: _control(spec) for name, spec in controls.items()})
    return None
