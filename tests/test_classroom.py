"""Student copies: stubs replace solutions, nothing else changes, copies cannot drift."""

from __future__ import annotations

import copy
import json

import nbformat
import pytest
from nbclient import NotebookClient
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook, new_output

from copycat_lite import classroom
from copycat_lite.classroom import execute_student_copy, generate, list_exercises, make_student_copy, render
from copycat_lite.paths import REPO_ROOT

EXERCISE = """\
# Double every element of a list
def double(xs):
    ### BEGIN SOLUTION
    # HINT: a list comprehension does it in one line
    return [2 * x for x in xs]
    ### END SOLUTION"""

EXERCISE_STUB = """\
# Double every element of a list
def double(xs):
    # YOUR CODE HERE
    raise NotImplementedError("a list comprehension does it in one line")"""

CHECK = "assert double([1, 2]) == [2, 4]\nassert double([]) == []"

SECOND_EXERCISE = """\
# Sum of squares
### BEGIN SOLUTION
total = sum(x * x for x in range(4))
### END SOLUTION
print(total)"""


def lesson() -> nbformat.NotebookNode:
    """A tiny source notebook: intro, setup, two exercises with their check cells."""
    nb = new_notebook(metadata={"kernelspec": {"name": "python3", "display_name": "Python 3", "language": "python"}})
    nb.metadata["widgets"] = {"application/vnd.jupyter.widget-state+json": {"state": {}}}
    setup = new_code_cell("import math\nprint(math.pi)", execution_count=3, metadata={"tags": ["parameters"]})
    setup.outputs = [new_output("stream", name="stdout", text="3.14\n")]
    setup.metadata["execution"] = {"iopub.execute_input": "2024-01-01T00:00:00Z"}
    exercise = new_code_cell(EXERCISE, execution_count=4, metadata={"tags": ["exercise"], "ExecuteTime": {"x": 1}})
    nb.cells = [
        new_markdown_cell("# Lesson\nWrite `double`; the cell after it checks you."),
        setup,
        exercise,
        new_code_cell(CHECK),
        new_code_cell(SECOND_EXERCISE),
        new_code_cell("assert total == 14"),
    ]
    return nb


def write(nb: nbformat.NotebookNode, path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    nbformat.write(nb, path)


# --- the stubs ------------------------------------------------------------------------


def test_solution_region_becomes_a_stub_at_its_indentation_with_the_hint():
    student = make_student_copy(lesson())
    assert student.cells[2].source == EXERCISE_STUB
    namespace: dict = {}
    exec(student.cells[2].source, namespace)
    with pytest.raises(NotImplementedError, match="a list comprehension does it in one line"):
        namespace["double"]([1])


def test_default_hint_names_the_exercise_and_text_around_the_region_is_kept():
    source = lesson().cells[4].source
    stubbed = make_student_copy(lesson()).cells[4].source
    assert stubbed == (
        "# Sum of squares\n# YOUR CODE HERE\n"
        'raise NotImplementedError("Exercise 2 (Sum of squares): replace this stub with your code")\n'
        "print(total)"
    )
    assert "sum(x * x" in source and "sum(x * x" not in stubbed


def test_hint_with_quotes_and_several_regions_in_one_cell():
    nb = new_notebook()
    nb.cells = [
        new_code_cell(
            "a = 1\n"
            "### BEGIN SOLUTION\n# HINT: try \"zip\" and a backslash \\\nb = 2\n### END SOLUTION\n"
            "if a:\n    ### BEGIN SOLUTION\n    c = 3\n    ### END SOLUTION\n"
        )
    ]
    source = make_student_copy(nb).cells[0].source
    assert "b = 2" not in source and "c = 3" not in source and "HINT" not in source
    assert source.count("# YOUR CODE HERE") == 2
    assert "\n    # YOUR CODE HERE\n    raise NotImplementedError(\"Exercise 1: replace" in source
    with pytest.raises(NotImplementedError, match=r'try "zip" and a backslash \\'):
        exec(source, {})


def test_everything_else_is_identical_and_outputs_and_run_metadata_are_gone():
    source = lesson()
    pristine = copy.deepcopy(source)
    student = make_student_copy(source)
    assert source == pristine, "the source notebook must not be modified"

    assert [c.id for c in student.cells] == [c.id for c in source.cells]
    assert student.metadata == {"kernelspec": source.metadata.kernelspec}
    for index, (ours, theirs) in enumerate(zip(student.cells, source.cells)):
        assert ours.cell_type == theirs.cell_type
        if ours.cell_type == "code":
            assert ours.outputs == [] and ours.execution_count is None
        for key in ("execution", "ExecuteTime"):
            assert key not in ours.metadata
        if index not in (2, 4):
            assert ours.source == theirs.source
    assert student.cells[1].metadata == {"tags": ["parameters"]}
    assert student.cells[2].metadata == {"tags": ["exercise"]}
    assert student.cells[0] == source.cells[0]


def test_notebook_without_exercises_is_copied_minus_outputs():
    nb = lesson()
    nb.cells = nb.cells[:2]
    student = make_student_copy(nb)
    assert [c.source for c in student.cells] == [c.source for c in nb.cells]
    assert student.cells[1].outputs == []


@pytest.mark.parametrize(
    "source, message",
    [
        ("### BEGIN SOLUTION\nx = 1\n", "never closed"),
        ("x = 1\n### END SOLUTION\n", "without a '### BEGIN SOLUTION'"),
        ("### BEGIN SOLUTION\n### BEGIN SOLUTION\n### END SOLUTION\n### END SOLUTION", "nested"),
        ("x = 1  ### BEGIN SOLUTION\ny = 2\n### END SOLUTION", "on a line of its own"),
        ("## BEGIN SOLUTION\ny = 2\n### END SOLUTION", "looks like a solution marker"),
    ],
)
def test_bad_markers_raise_naming_the_cell(source, message):
    nb = new_notebook()
    nb.cells = [new_markdown_cell("intro"), new_code_cell(source)]
    with pytest.raises(ValueError, match=message) as error:
        make_student_copy(nb)
    assert str(error.value).startswith("cell 1")


def test_list_exercises():
    assert list_exercises(lesson()) == [(2, "Double every element of a list"), (4, "Sum of squares")]
    untitled = new_notebook()
    untitled.cells = [new_code_cell("### BEGIN SOLUTION\n# the answer\nx = 1\n### END SOLUTION")]
    assert list_exercises(untitled) == [(0, "(untitled)")], "a comment inside the solution is no title"


# --- generate and check ----------------------------------------------------------------


@pytest.fixture
def course(tmp_path):
    """notebooks/ with two lessons and a non-lesson notebook; returns (source, out)."""
    source, out = tmp_path / "notebooks", tmp_path / "notebooks" / "exercises"
    write(lesson(), source / "01_first.ipynb")
    plain = lesson()
    plain.cells = plain.cells[:2]
    write(plain, source / "02_no_exercises.ipynb")
    write(lesson(), source / "scratch.ipynb")
    return source, out


def test_generate_writes_numbered_copies_and_is_byte_identical_on_rerun(course):
    source, out = course
    written = generate(source)
    clean = out / classroom.CLEAN_DIR
    assert written == [out / "01_first.ipynb", clean / "01_first.ipynb", out / "02_no_exercises.ipynb",
                       clean / "02_no_exercises.ipynb"]
    assert sorted(p.name for p in out.iterdir()) == ["01_first.ipynb", "02_no_exercises.ipynb", "clean"]
    first = {p.name: p.read_bytes() for p in out.glob("*.ipynb")}
    expected = render(make_student_copy(nbformat.read(source / "01_first.ipynb", as_version=4)))
    assert first["01_first.ipynb"].decode("utf-8") == expected

    assert generate(source) == [] and generate(source, check=True) == []
    (out / "01_first.ipynb").unlink()
    generate(source, out)
    assert {p.name: p.read_bytes() for p in out.glob("*.ipynb")} == first


def test_check_reports_stale_missing_and_orphan_copies_and_writes_nothing(course):
    source, out = course
    generate(source)
    edited = nbformat.read(source / "01_first.ipynb", as_version=4)
    edited.cells[3].source += "\nassert double([3]) == [6]"
    write(edited, source / "01_first.ipynb")
    (out / "02_no_exercises.ipynb").unlink()
    (out / "07_renamed.ipynb").write_text("{}")
    (out / classroom.CLEAN_DIR / "07_renamed.ipynb").write_text("{}")
    before = {p: p.read_bytes() for p in out.rglob("*.ipynb")}

    stale = generate(source, check=True)
    clean = out / classroom.CLEAN_DIR
    assert stale == [out / "01_first.ipynb", clean / "01_first.ipynb", out / "02_no_exercises.ipynb",
                     out / "07_renamed.ipynb", clean / "07_renamed.ipynb"]
    assert {p: p.read_bytes() for p in out.rglob("*.ipynb")} == before

    assert generate(source) == stale
    assert generate(source, check=True) == []
    assert not (out / "07_renamed.ipynb").exists() and not (clean / "07_renamed.ipynb").exists()


def test_generate_names_the_notebook_with_bad_markers_and_refuses_to_overwrite_sources(tmp_path):
    nb = new_notebook()
    nb.cells = [new_code_cell("### BEGIN SOLUTION\nx = 1")]
    write(nb, tmp_path / "03_broken.ipynb")
    with pytest.raises(ValueError, match=r"^03_broken.ipynb: cell 0: .*never closed"):
        generate(tmp_path, tmp_path / "out")
    with pytest.raises(ValueError, match="overwrite their sources"):
        generate(tmp_path, tmp_path)
    with pytest.raises(FileNotFoundError):
        generate(tmp_path / "nowhere")


def test_cli_check_generate_list(course, capsys):
    source, out = course
    args = ["--source-dir", str(source)]
    assert classroom.main(["check", *args]) == 1
    text = capsys.readouterr().out
    assert "01_first.ipynb: missing" in text and "02_no_exercises.ipynb: missing" in text
    assert f"python -m copycat_lite.classroom generate --source-dir {source}" in text

    assert classroom.main(["generate", *args]) == 0
    assert "wrote" in capsys.readouterr().out
    assert classroom.main(["check", *args]) == 0
    assert "up to date" in capsys.readouterr().out

    nb = lesson()
    del nb.cells[5]  # the second exercise loses its check cell
    write(nb, source / "01_first.ipynb")
    assert classroom.main(["list", *args]) == 0
    text = capsys.readouterr().out
    assert "01_first.ipynb: 2 exercises" in text and "cell 2: Double every element of a list\n" in text
    assert "cell 4: Sum of squares  [no assert cell after it]" in text
    assert "02_no_exercises.ipynb: 0 exercises" in text and "scratch" not in text

    write(new_notebook(cells=[new_code_cell("### END SOLUTION")]), source / "04_bad.ipynb")
    assert classroom.main(["check", *args]) == 2
    assert "04_bad.ipynb: cell 0" in capsys.readouterr().err


def test_committed_student_copies_match_the_real_notebooks():
    """The copies handed to students are regenerated whenever a notebook changes."""
    if not (REPO_ROOT / "notebooks").is_dir():
        pytest.skip("no notebooks/ folder in this checkout")
    stale = generate(check=True)
    assert stale == [], (
        f"student copies out of date: {[p.name for p in stale]}; run: {classroom.FIX_COMMAND}"
    )


# --- running them ------------------------------------------------------------------------


def executable_lesson() -> nbformat.NotebookNode:
    nb = lesson()
    for cell in nb.cells:  # the synthetic outputs above are not what a run would produce
        if cell.cell_type == "code":
            cell.outputs, cell.execution_count = [], None
    return nb


def test_source_runs_cleanly_and_its_student_copy_stops_at_the_first_stub(tmp_path):
    source = executable_lesson()
    NotebookClient(source, timeout=60, kernel_name="python3").execute()
    assert [o.text for o in source.cells[4].outputs] == ["14\n"]

    path = tmp_path / "exercises" / "01_first.ipynb"
    write(make_student_copy(executable_lesson()), path)
    assert execute_student_copy(path, timeout=60) == 3, "the check cell calls the stub and must raise"


def test_execute_student_copy_rejects_other_errors_before_the_first_exercise(tmp_path):
    broken = executable_lesson()
    broken.cells[1].source = "import math\nmath.no_such_thing"
    path = tmp_path / "01_broken.ipynb"
    write(make_student_copy(broken), path)
    with pytest.raises(RuntimeError, match=r"cell 1 raised AttributeError.*before reaching the first exercise \(cell 2\)"):
        execute_student_copy(path, timeout=60)


def test_source_cells_without_ids_are_refused_rather_than_given_random_ones(tmp_path):
    raw = json.loads(nbformat.writes(lesson()))
    for cell in raw["cells"]:
        del cell["id"]
    (tmp_path / "05_no_ids.ipynb").write_text(json.dumps(raw), encoding="utf-8")
    with pytest.raises(ValueError, match=r"05_no_ids.ipynb: cells \[0, 1, 2, 3, 4, 5\] have no id"):
        generate(tmp_path, check=True)


def test_questionnaire_answers_are_stripped_and_bad_markers_refused():
    from copycat_lite.classroom import ANSWER_STUB, BEGIN_ANSWER, END_ANSWER, strip_answers

    text = f"## Questionnaire\n\n1. Why?\n\n{BEGIN_ANSWER}\nBecause the history shows a_(t-1).\n{END_ANSWER}\n\n2. Next?"
    student = strip_answers(text)
    assert "Because" not in student and ANSWER_STUB in student and "2. Next?" in student
    for bad in (f"{BEGIN_ANSWER}\nopen", f"{END_ANSWER}", f"{BEGIN_ANSWER}\n{BEGIN_ANSWER}\n{END_ANSWER}",
                f"x {BEGIN_ANSWER}\ny\n{END_ANSWER}"):
        with pytest.raises(ValueError, match="cell 3"):
            strip_answers(bad, 3)


def test_every_lesson_from_02_ends_with_a_questionnaire_whose_answers_the_student_copy_lacks():
    from copycat_lite.classroom import ANSWER_STUB, BEGIN_ANSWER, make_student_copy, read_source

    for path in sorted((REPO_ROOT / "notebooks").glob("0[2-7]_*.ipynb")):
        nb = read_source(path)
        questionnaires = [c for c in nb.cells if c.cell_type == "markdown" and BEGIN_ANSWER in c.source]
        assert questionnaires, f"{path.name} has no questionnaire with answers"
        answers = questionnaires[-1].source.count(BEGIN_ANSWER)
        assert answers >= 4, f"{path.name}: a handful of questions, each with its answer"
        student = make_student_copy(nb)
        text = "\n".join(c.source for c in student.cells if c.cell_type == "markdown")
        assert BEGIN_ANSWER not in text and text.count(ANSWER_STUB) >= answers


def test_the_clean_copy_keeps_headings_exercises_questionnaire_and_code_and_drops_the_prose():
    nb = new_notebook(cells=[
        new_markdown_cell("# 09 · A lesson\n\nA long introduction the student has read once."),
        new_markdown_cell("Prose without a heading."),
        new_code_cell("x = 1"),
        new_markdown_cell("## 1 · A section\n\nMore prose.\n\n### Exercise 1 — double it (work: about five minutes)\n\n"
                          "Write `double(xs)`."),
        new_code_cell("def double(xs):\n    ### BEGIN SOLUTION\n    return [2 * x for x in xs]\n    ### END SOLUTION"),
        new_markdown_cell("## Questionnaire\n\nA few questions (about ten minutes).\n\n1. Why?\n\n"
                          "<!-- BEGIN ANSWER -->\nBecause.\n<!-- END ANSWER -->"),
    ])
    for k, cell in enumerate(nb.cells):
        cell["id"] = f"c{k}"
    clean = classroom.make_clean_copy(nb)
    texts = [(c.cell_type, c.source) for c in clean.cells]
    assert texts[0] == ("markdown", "# 09 · A lesson")  # the heading, not the prose
    assert ("markdown", "Prose without a heading.") not in texts and len(clean.cells) == len(nb.cells) - 1
    assert texts[1] == ("code", "x = 1")
    assert texts[2] == ("markdown", "## 1 · A section\n### Exercise 1 — double it (work: about five minutes)\n\n"
                                    "Write `double(xs)`.")
    assert "NotImplementedError" in texts[3][1] and "2 * x" not in texts[3][1]  # a student copy's stub
    assert "A few questions" in texts[4][1] and "Because." not in texts[4][1]  # the questionnaire, answers out
    assert classroom.work_minutes(nb) == 15  # five for the exercise, ten for the questionnaire
    nb.cells[3].source = nb.cells[3].source.replace("five", "several")
    with pytest.raises(ValueError, match="cannot read the work time"):
        classroom.work_minutes(nb)
