"""Every notebook pytest runs here runs unattended (no live widgets: copycat_lite/widgets.py), and each lesson once.

``tests/test_exercises.py`` runs each lesson top to bottom in one kernel, as nbmake does, and
tries wrong answers at each of its exercises on the way. When both are collected (the README's
``pytest --nbmake``), nbmake's own run of that lesson would be a second execution of the same
cells, so it is deselected; ``pytest --nbmake notebooks/`` alone still runs every lesson.
"""

import os
from pathlib import Path

os.environ.setdefault("COPYCAT_NONINTERACTIVE", "1")

NOTEBOOKS = Path(__file__).resolve().parent / "notebooks"
LESSON_RUN = "test_lesson_runs_and_every_check_fails_for_wrong_answers"


def pytest_collection_modifyitems(config, items):
    run_by_the_lesson_test = {item.callspec.params["name"] for item in items
                              if getattr(item, "originalname", None) == LESSON_RUN}
    duplicate = [item for item in items if item.path.suffix == ".ipynb" and item.path.parent == NOTEBOOKS
                 and item.path.stem in run_by_the_lesson_test]
    if duplicate:
        config.hook.pytest_deselected(items=duplicate)
        items[:] = [item for item in items if item not in duplicate]


_durations: dict[str, float] = {}


def pytest_runtest_logreport(report):
    _durations[report.nodeid] = _durations.get(report.nodeid, 0.0) + report.duration  # setup, call, teardown


def pytest_terminal_summary(terminalreporter):
    """Where the test time went: the lessons' runs (notebooks) and everything else, summed over the workers."""
    if not _durations:
        return
    lessons = {k: v for k, v in _durations.items() if LESSON_RUN in k or k.endswith(".ipynb")}
    rest = sum(v for k, v in _durations.items() if k not in lessons)
    terminalreporter.write_line(f"time by part (summed over workers): notebooks (lesson runs, {len(lessons)}) "
                                f"{sum(lessons.values()):.0f} s; other tests ({len(_durations) - len(lessons)}) {rest:.0f} s")
