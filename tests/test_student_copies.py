"""Every generated student copy runs as a student receives it, and stops only at a stub.

This executes the real lessons (in the ``smoke`` preset), so it is the slowest test
here: about as long as the notebooks themselves.
"""

import pytest

from copycat_lite import classroom
from copycat_lite.paths import REPO_ROOT

COPIES = sorted((REPO_ROOT / "notebooks" / "exercises").glob("[0-9][0-9]_*.ipynb"))


def test_every_lesson_has_a_student_copy():
    lessons = sorted((REPO_ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb"))
    assert [p.name for p in COPIES] == [p.name for p in lessons], f"run: {classroom.FIX_COMMAND}"


@pytest.mark.parametrize("copy", COPIES, ids=[p.stem for p in COPIES])
def test_student_copy_fails_first_at_a_stub(copy, monkeypatch, tmp_path):
    monkeypatch.setenv("COPYCAT_PRESET", "smoke")
    monkeypatch.setenv("COPYCAT_CACHE", str(tmp_path / "cache"))
    failed_cell = classroom.execute_student_copy(copy, timeout=600, kernel_name="python3")
    assert failed_cell is not None, f"{copy.name} has no exercise stub"
