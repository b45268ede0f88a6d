"""Lesson controls: unattended runs draw the default state and open no widget; live ones get the right controls."""

import pytest

from copycat_lite import widgets


def test_an_unattended_run_draws_the_defaults_and_creates_no_widget(monkeypatch):
    monkeypatch.setenv(widgets.NONINTERACTIVE_ENV, "1")
    monkeypatch.setattr(widgets, "_control", lambda spec: pytest.fail("no widget may be created unattended"))
    seen = []
    widgets.explore(lambda t, task: seen.append((t, task)), t=(3, 0, 10, 1), task=("b", ["a", "b"]))
    assert seen == [(3, "b")]


def test_a_live_session_gets_sliders_and_drop_downs(monkeypatch):
    monkeypatch.setenv(widgets.NONINTERACTIVE_ENV, "0")
    assert widgets.interactive_session()
    from ipywidgets import Dropdown, FloatSlider, IntSlider

    assert isinstance(widgets._control((3, 0, 10, 1)), IntSlider)
    assert isinstance(widgets._control((0.5, 0.0, 1.0, 0.1)), FloatSlider)
    drop = widgets._control(("b", ["a", "b"]))
    assert isinstance(drop, Dropdown) and drop.value == "b"
    with pytest.raises(ValueError, match="control 'x'"):
        widgets.explore(lambda x: None, x=(1, 2, 3))


def test_explore_returns_nothing_for_jupyter_to_print_under_the_widget(monkeypatch):
    """``interact`` returns the function it wraps: a cell ending in explore(...) printed ``<function ...>``."""
    import ipywidgets

    called = []
    monkeypatch.setattr(ipywidgets, "interact", lambda draw, **controls: called.append(sorted(controls)) or draw)
    monkeypatch.setenv(widgets.NONINTERACTIVE_ENV, "0")
    assert widgets.explore(lambda t: "figure", t=(3, 0, 10, 1)) is None and called == [["t"]]
    monkeypatch.setenv(widgets.NONINTERACTIVE_ENV, "1")
    assert widgets.explore(lambda t: "figure", t=(3, 0, 10, 1)) is None


def test_every_lesson_has_one_interactive_control():
    from pathlib import Path

    import nbformat

    # the lessons (NN_name.ipynb); a research record such as 04b_research_record.ipynb only reads records
    for path in sorted((Path(__file__).resolve().parent.parent / "notebooks").glob("[0-9][0-9]_*.ipynb")):
        nb = nbformat.read(path, as_version=4)
        assert any(c.cell_type == "code" and "explore(" in c.source for c in nb.cells), f"{path.name} has no control"
