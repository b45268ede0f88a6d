"""Every lesson has a student copy, and a student who runs it top to bottom stops first at a stub.

Without running the lessons again: the lesson run (``tests/test_exercises.py``) executes
every lesson and, at each exercise, runs the cell as the student copy has it and requires
its stub's ``NotImplementedError``. What is left to show here is that everything a student
runs before the first stub is the lesson's own code, which that run executes.
"""

import ast

import nbformat
import pytest

from copycat_lite import classroom
from copycat_lite.paths import REPO_ROOT

LESSONS = sorted((REPO_ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb"))
COPIES = sorted((REPO_ROOT / "notebooks" / "exercises").glob("[0-9][0-9]_*.ipynb"))


def test_every_lesson_has_a_student_copy():
    assert [p.name for p in COPIES] == [p.name for p in LESSONS], f"run: {classroom.FIX_COMMAND}"


@pytest.mark.parametrize("copy", COPIES, ids=[p.stem for p in COPIES])
def test_a_student_copy_runs_the_lessons_code_until_its_first_stub(copy):
    lesson = nbformat.read(REPO_ROOT / "notebooks" / copy.name, as_version=4)
    student = nbformat.read(copy, as_version=4)
    exercises = classroom.exercise_cells(lesson)
    assert exercises, f"{copy.name} has no exercise stub"
    first = exercises[0][0]
    assert [c.get("id") for c in student.cells] == [c.get("id") for c in lesson.cells], f"run: {classroom.FIX_COMMAND}"
    before = [(i, c.source) for i, c in enumerate(student.cells[:first]) if c.cell_type == "code"]
    assert before == [(i, c.source) for i, c in enumerate(lesson.cells[:first]) if c.cell_type == "code"], (
        f"{copy.name}: a code cell before the first exercise differs from the lesson's; run: {classroom.FIX_COMMAND}")
    stub_cells = {index for index, _, _ in exercises}
    for index in stub_cells:
        source = student.cells[index].source
        assert classroom.STUB_LINE in source and "raise NotImplementedError(" in source, (copy.name, index)
        ast.parse(source)  # a stub cell is valid Python: it stops at its raise, not at a syntax error
    assert not {i for i, c in enumerate(student.cells) if c.cell_type == "code"
                and classroom.STUB_LINE in c.source} - stub_cells, f"{copy.name}: a stub outside the exercise cells"


# Notebooks beside the lessons that are not lessons (their names do not match NN_*.ipynb): research records such
# as 04b_research_record.ipynb, which read the committed records behind a lesson. They get no student copy, so
# they must hold nothing for a student to fill in; each links to its lesson and back, and trains nothing.
RECORDS = sorted(p for p in (REPO_ROOT / "notebooks").glob("*.ipynb") if p not in LESSONS)


def test_the_research_records_have_no_exercises_and_link_to_their_lesson():
    assert [p.name for p in RECORDS] == ["04b_research_record.ipynb"], "a new notebook beside the lessons: list it here"
    for path in RECORDS:
        record = classroom.read_source(path)
        assert not classroom.exercise_cells(record), f"{path.name}: an exercise outside a lesson gets no student copy"
        markdown = "\n".join(c.source for c in record.cells if c.cell_type == "markdown")
        assert classroom.BEGIN_ANSWER not in markdown, f"{path.name}: a questionnaire outside a lesson"
        assert not any("train_method(" in c.source for c in record.cells if c.cell_type == "code"), (
            f"{path.name} reads records; training belongs in the lesson or the sweep")
        (lesson,) = [p for p in LESSONS if p.name[:2] == path.name[:2]]
        assert f"]({lesson.name})" in markdown, f"{path.name} does not link to {lesson.name}"
        lesson_markdown = "\n".join(c.source for c in classroom.read_source(lesson).cells if c.cell_type == "markdown")
        assert f"]({path.name})" in lesson_markdown, f"{lesson.name} does not link to {path.name}"
