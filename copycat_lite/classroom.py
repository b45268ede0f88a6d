"""Student copies of the teaching notebooks: solutions out, stubs in, checks kept.

The notebooks in ``notebooks/`` are the source of truth and contain the
solutions. An exercise is a code cell whose solution sits between a line
``### BEGIN SOLUTION`` and a line ``### END SOLUTION`` (the markers nbgrader
uses); the cell after it checks the student's work with plain ``assert``s.
``generate()`` writes a student copy of every numbered notebook to
``notebooks/exercises/``, where each solution region becomes::

    # YOUR CODE HERE
    raise NotImplementedError("<hint>")

at the indentation of its ``BEGIN`` line. The hint is the text of a
``# HINT: ...`` comment inside the region, or else names the exercise.

A **clean copy** (``notebooks/exercises/clean/``, the habit of fastbook's ``clean/`` folder) is the
student copy with the prose taken out: every markdown cell is cut to its headings, except the
exercises' statements and the questionnaire, which stay whole; the code cells stay. A student
who has read the lesson once works through it there, from the questions.

A lesson's **questionnaire** is a markdown cell of questions; each answer sits
between the lines ``<!-- BEGIN ANSWER -->`` and ``<!-- END ANSWER -->`` and the
student copy shows ``*Your answer:*`` in its place (the instructor copy, the
source notebook, keeps the answers).

Why not nbgrader itself: nbgrader 0.9.6 installs on Python 3.11 and targets
JupyterLab 4, but it is a whole course-management system (a Jupyter server
extension, Notebook 7, a SQLAlchemy/Alembic grade database, nbconvert
pipelines). Its solution-clearing step by default expects nbgrader cell
metadata on every exercise cell, writes a stub without a hint, and reports marker errors
without the cell index. All this project needs is to swap text regions and
keep copies from drifting, so this module does that with what the project
already installs (nbformat, nbclient). The markers are the same, so a course
can still move to nbgrader later.

Command line (paths default to the repository, whatever the working directory)::

    python -m copycat_lite.classroom generate   # write/refresh notebooks/exercises/
    python -m copycat_lite.classroom check      # exit 1 if a copy is missing or stale
    python -m copycat_lite.classroom list       # the exercises in each notebook
"""

from __future__ import annotations

import argparse
import ast
import copy
import json
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import nbformat
from nbformat import NotebookNode

from .paths import REPO_ROOT, repo_relative

BEGIN_MARKER = "### BEGIN SOLUTION"
END_MARKER = "### END SOLUTION"
STUB_LINE = "# YOUR CODE HERE"
BEGIN_ANSWER = "<!-- BEGIN ANSWER -->"
END_ANSWER = "<!-- END ANSWER -->"
ANSWER_STUB = "*Your answer:*"
NOTEBOOK_GLOB = "[0-9][0-9]_*.ipynb"
DEFAULT_SOURCE_DIR = REPO_ROOT / "notebooks"
DEFAULT_OUT_DIR = DEFAULT_SOURCE_DIR / "exercises"
CLEAN_DIR = "clean"  # the clean copies' folder, inside the student copies' folder
FIX_COMMAND = "python -m copycat_lite.classroom generate"

# Metadata that records a particular run (timings, papermill status, widget
# state) rather than the lesson; it would make copies differ between runs.
_TRANSIENT_CELL_METADATA = ("execution", "ExecuteTime", "papermill")
_TRANSIENT_NOTEBOOK_METADATA = ("widgets", "papermill")

# Written with these settings (nbformat's own defaults, pinned here) so that
# generating twice gives byte-identical files and `check` can compare text.
_JSON_FORMAT = {"indent": 1, "sort_keys": True, "ensure_ascii": False}

_HINT = re.compile(r"^#\s*HINT:\s*(?P<hint>.*?)\s*$")
# Anything that looks like a marker; used to reject markers that share their
# line with code or are misspelt, which would otherwise leak a solution.
_MARKER_LIKE = re.compile(r"#+\s*(BEGIN|END)\s+SOLUTION", re.IGNORECASE)


@dataclass(frozen=True)
class _Region:
    begin: int  # line number of the BEGIN marker (0-based)
    end: int  # line number of the END marker
    indent: str
    hint: str | None


def _source_text(cell: NotebookNode) -> str:
    source = cell.get("source", "")
    return "".join(source) if isinstance(source, list) else source


def _find_regions(lines: list[str], cell_index: int) -> list[_Region]:
    """The solution regions of one cell, checking that markers pair up."""
    regions: list[_Region] = []
    open_at: int | None = None
    hints: list[str] = []
    for number, line in enumerate(lines):
        stripped = line.strip()
        if stripped == BEGIN_MARKER:
            if open_at is not None:
                raise ValueError(
                    f"cell {cell_index}: nested {BEGIN_MARKER!r} on line {number + 1}; "
                    f"the region opened on line {open_at + 1} has no {END_MARKER!r} yet"
                )
            open_at, hints = number, []
        elif stripped == END_MARKER:
            if open_at is None:
                raise ValueError(
                    f"cell {cell_index}: {END_MARKER!r} on line {number + 1} "
                    f"without a {BEGIN_MARKER!r} before it"
                )
            indent = lines[open_at][: len(lines[open_at]) - len(lines[open_at].lstrip())]
            regions.append(_Region(open_at, number, indent, " ".join(h for h in hints if h) or None))
            open_at = None
        elif _MARKER_LIKE.search(line):
            raise ValueError(
                f"cell {cell_index}, line {number + 1}: {line.strip()!r} looks like a solution "
                f"marker; write exactly {BEGIN_MARKER!r} or {END_MARKER!r} on a line of its own"
            )
        elif open_at is not None and (match := _HINT.match(stripped)):
            hints.append(match["hint"])
    if open_at is not None:
        raise ValueError(
            f"cell {cell_index}: {BEGIN_MARKER!r} on line {open_at + 1} is never closed by {END_MARKER!r}"
        )
    return regions


def _title(lines: list[str], regions: list[_Region]) -> str | None:
    """The first comment outside the solution regions (inside, it could give the answer away)."""
    hidden = {n for region in regions for n in range(region.begin, region.end + 1)}
    for number, line in enumerate(lines):
        stripped = line.strip()
        if number in hidden or not stripped.startswith("#") or _HINT.match(stripped):
            continue
        text = stripped.lstrip("#").strip()
        if text:
            return text
    return None


def _default_hint(number: int, title: str | None) -> str:
    name = f"Exercise {number} ({title})" if title else f"Exercise {number}"
    return f"{name}: replace this stub with your code"


def exercise_cells(nb: NotebookNode) -> list[tuple[int, list[str], list[_Region]]]:
    """``(cell index, source lines, solution regions)`` of each exercise cell, in order."""
    found = []
    for index, cell in enumerate(nb.cells):
        if cell.cell_type != "code":
            continue
        lines = _source_text(cell).split("\n")
        regions = _find_regions(lines, index)
        if regions:
            found.append((index, lines, regions))
    return found


def list_exercises(nb: NotebookNode) -> list[tuple[int, str]]:
    """``(cell index, title)`` for each exercise cell of a source notebook.

    The title is the cell's first comment line outside its solution regions,
    or ``"(untitled)"``. Raises ``ValueError`` on unbalanced or nested markers.
    """
    return [(index, _title(lines, regions) or "(untitled)") for index, lines, regions in exercise_cells(nb)]


def make_student_copy(source_nb: NotebookNode) -> NotebookNode:
    """A student copy of ``source_nb``; the source is left untouched.

    Each solution region (markers included) becomes a ``# YOUR CODE HERE`` /
    ``raise NotImplementedError("<hint>")`` stub at the indentation of its
    ``BEGIN`` line. All outputs and execution counts are cleared and run-specific
    metadata dropped; cell ids, tags, other metadata and every other cell stay as
    they are. Markdown and raw cells are copied verbatim.

    Raises ``ValueError`` naming the cell index when markers are unbalanced,
    nested, or not alone on their line.
    """
    student = copy.deepcopy(source_nb)
    for number, (index, lines, regions) in enumerate(exercise_cells(student), start=1):
        hint_default = _default_hint(number, _title(lines, regions))
        new_lines: list[str] = []
        start = 0
        for region in regions:
            literal = json.dumps(region.hint or hint_default, ensure_ascii=False)  # a valid Python string
            new_lines += lines[start : region.begin]
            new_lines += [f"{region.indent}{STUB_LINE}", f"{region.indent}raise NotImplementedError({literal})"]
            start = region.end + 1
        new_lines += lines[start:]
        student.cells[index].source = "\n".join(new_lines)

    for index, cell in enumerate(student.cells):
        if cell.cell_type == "markdown" and "ANSWER" in _source_text(cell):
            cell.source = strip_answers(_source_text(cell), index)
    for key in _TRANSIENT_NOTEBOOK_METADATA:
        student.metadata.pop(key, None)
    for cell in student.cells:
        for key in _TRANSIENT_CELL_METADATA:
            cell.metadata.pop(key, None)
        if cell.cell_type == "code":
            cell.outputs = []
            cell.execution_count = None
    return student


_EXERCISE_HEADING = re.compile(r"^#+\s*Exercise\b")
# "(work: about ten minutes...)" in an exercise's heading, "(about ten minutes)" in a questionnaire's text
_WORK = re.compile(r"\((?:work: )?about (?P<n>[a-z]+|\d+) minutes\b")
_NUMBER_WORDS = {"one": 1, "two": 2, "three": 3, "five": 5, "ten": 10, "fifteen": 15, "twenty": 20, "thirty": 30}


def _sections(text: str) -> list[tuple[bool, list[str]]]:
    """A markdown cell as (kept whole, lines) sections, one per heading (and any text before the first): an
    exercise's statement and the questionnaire are kept whole; of the rest the clean copy keeps the heading."""
    sections: list[tuple[bool, list[str]]] = []
    for line in text.split("\n"):
        if line.startswith("#") or not sections:
            whole = bool(_EXERCISE_HEADING.match(line)) or line.lstrip("#").strip().startswith("Questionnaire")
            sections.append((whole, [line]))
        else:
            sections[-1][1].append(line)
    return sections


def make_clean_copy(source_nb: NotebookNode) -> NotebookNode:
    """The student copy of ``source_nb`` with the prose out: markdown cells cut to their headings (a cell
    without one goes), exercise statements and the questionnaire kept whole, code cells kept."""
    return _without_prose(make_student_copy(source_nb))


def _without_prose(student: NotebookNode) -> NotebookNode:
    """:func:`make_clean_copy` of a student copy already made (the copy is left as it is)."""
    clean = copy.deepcopy(student)
    cells = []
    for cell in clean.cells:
        if cell.cell_type == "markdown":
            kept = []
            for whole, lines in _sections(_source_text(cell)):
                kept += lines if whole else [line for line in lines[:1] if line.startswith("#")]
            if not kept:
                continue
            cell.source = "\n".join(kept).strip("\n")
        cells.append(cell)
    clean.cells = cells
    return clean


def work_minutes(nb: NotebookNode) -> int:
    """The minutes of work a lesson's exercises and questionnaire say they take (``(work: about ten
    minutes)`` in an exercise's heading, ``(about ten minutes)`` in the questionnaire's text), summed."""
    total = 0
    for cell in nb.cells:
        if cell.cell_type != "markdown":
            continue
        for whole, lines in _sections(_source_text(cell)):
            if not whole:
                continue
            for match in _WORK.finditer("\n".join(lines)):
                word = match.group("n")
                if not word.isdigit() and word not in _NUMBER_WORDS:
                    raise ValueError(f"cannot read the work time {match.group(0)!r}: write it as a number or "
                                     f"one of {', '.join(_NUMBER_WORDS)}")
                total += int(word) if word.isdigit() else _NUMBER_WORDS[word]
    return total


def strip_answers(text: str, cell_index: int = 0) -> str:
    """A questionnaire's markdown with every answer block replaced by :data:`ANSWER_STUB`.

    Raises ``ValueError`` (naming the cell) for a block that is never closed, a stray
    ``END``, nested blocks, or a marker that shares its line with other text.
    """
    out, inside = [], False
    for number, line in enumerate(text.split("\n"), start=1):
        stripped = line.strip()
        if "ANSWER -->" in stripped and stripped not in (BEGIN_ANSWER, END_ANSWER):
            raise ValueError(f"cell {cell_index}, line {number}: write {BEGIN_ANSWER!r} or {END_ANSWER!r} alone "
                             "on its line")
        if stripped == BEGIN_ANSWER:
            if inside:
                raise ValueError(f"cell {cell_index}, line {number}: nested {BEGIN_ANSWER!r}")
            inside = True
            out.append(ANSWER_STUB)
        elif stripped == END_ANSWER:
            if not inside:
                raise ValueError(f"cell {cell_index}, line {number}: {END_ANSWER!r} without {BEGIN_ANSWER!r}")
            inside = False
        elif not inside:
            out.append(line)
    if inside:
        raise ValueError(f"cell {cell_index}: {BEGIN_ANSWER!r} is never closed by {END_ANSWER!r}")
    return "\n".join(out)


def render(nb: NotebookNode) -> str:
    """The exact text ``generate`` writes for ``nb`` (what ``check`` compares against)."""
    text = nbformat.writes(nb, version=4, **_JSON_FORMAT)
    return text if text.endswith("\n") else text + "\n"


def _write(nb: NotebookNode, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", encoding="utf-8", newline="\n") as handle:
        nbformat.write(nb, handle, version=4, **_JSON_FORMAT)


def read_source(path: Path | str) -> NotebookNode:
    """Read a source notebook, refusing one whose cells lack ids.

    nbformat fills missing ids with random ones as it reads, which would make
    every generated copy differ from the last; saving the notebook once in
    JupyterLab (or ``nbformat.validator.normalize``) gives it lasting ids.
    """
    path = Path(path)
    text = path.read_text(encoding="utf-8")
    raw = json.loads(text)
    if (raw.get("nbformat", 0), raw.get("nbformat_minor", 0)) >= (4, 5):
        missing = [index for index, cell in enumerate(raw.get("cells", [])) if "id" not in cell]
        if missing:
            raise ValueError(
                f"{path.name}: cells {missing} have no id; open and save the notebook in JupyterLab "
                "so that its cells get lasting ids"
            )
    return nbformat.reads(text, as_version=4)


@dataclass(frozen=True)
class _Change:
    path: Path
    reason: str  # "missing", "out of date" or "no source notebook"
    student: NotebookNode | None  # None: the copy should be removed


def _resolve_dirs(source_dir: Path | str | None, out_dir: Path | str | None) -> tuple[Path, Path]:
    source = Path(source_dir) if source_dir is not None else DEFAULT_SOURCE_DIR
    out = Path(out_dir) if out_dir is not None else source / "exercises"
    if not source.is_dir():
        raise FileNotFoundError(f"no notebook folder at {source}")
    if out.resolve() == source.resolve():
        raise ValueError(f"the student copies would overwrite their sources in {source}; pick another out_dir")
    return source, out


def _plan(source: Path, out: Path) -> list[_Change]:
    changes: list[_Change] = []
    sources = sorted(source.glob(NOTEBOOK_GLOB))
    for path in sources:
        source_nb = read_source(path)
        try:
            student = make_student_copy(source_nb)
        except ValueError as error:
            raise ValueError(f"{path.name}: {error}") from error
        for target, copy_nb in ((out / path.name, student), (out / CLEAN_DIR / path.name, _without_prose(student))):
            if not target.exists():
                changes.append(_Change(target, "missing", copy_nb))
            elif target.read_text(encoding="utf-8") != render(copy_nb):
                changes.append(_Change(target, "out of date", copy_nb))
    names = {path.name for path in sources}
    for folder in (out, out / CLEAN_DIR):
        for orphan in sorted(folder.glob(NOTEBOOK_GLOB)) if folder.is_dir() else []:
            if orphan.name not in names:
                changes.append(_Change(orphan, "no source notebook", None))
    return sorted(changes, key=lambda change: change.path.name)


def generate(
    source_dir: Path | str | None = None,
    out_dir: Path | str | None = None,
    check: bool = False,
) -> list[Path]:
    """Bring the student copies in ``out_dir`` in step with ``source_dir``.

    Every ``NN_*.ipynb`` in ``source_dir`` (default ``notebooks/`` of the
    repository) gets a copy of the same name in ``out_dir`` (default
    ``<source_dir>/exercises/``). Returns the copies that were missing, out of
    date, or left over from a notebook that no longer exists. With
    ``check=False`` those are written (or, for left-overs, deleted); with
    ``check=True`` nothing is touched, so an empty list means all is up to date.
    """
    source, out = _resolve_dirs(source_dir, out_dir)
    changes = _plan(source, out)
    if not check:
        _apply(changes)
    return [change.path for change in changes]


def _apply(changes: list[_Change]) -> None:
    for change in changes:
        if change.student is None:
            change.path.unlink()
        else:
            _write(change.student, change.path)


def _stub_hints(nb: NotebookNode) -> dict[int, list[str]]:
    """``{cell index: [hint, ...]}`` for the cells of a student copy that hold stubs."""
    stub = re.compile(
        rf"^[ \t]*{re.escape(STUB_LINE)}[ \t]*\n[ \t]*raise NotImplementedError\((?P<literal>.*)\)[ \t]*$",
        re.MULTILINE,
    )
    found: dict[int, list[str]] = {}
    for index, cell in enumerate(nb.cells):
        if cell.cell_type == "code":
            hints = []
            for match in stub.finditer(_source_text(cell)):
                try:
                    hints.append(str(ast.literal_eval(match["literal"] or "''")))
                except (ValueError, SyntaxError):
                    continue  # not a stub this module wrote
            if hints:
                found[index] = hints
    return found


def execute_student_copy(path: Path | str, timeout: int = 300, kernel_name: str = "") -> int | None:
    """Run a student copy top to bottom, as a student would before writing any code.

    A good copy runs cleanly until a stub is reached: either the exercise cell
    itself or, when the exercise defines a function, the check cell that calls
    it, raises one of the stubs' ``NotImplementedError``s. Returns the index of
    that cell, or ``None`` for a copy without exercises that ran to the end.
    Raises ``RuntimeError`` when any other error comes first (a broken lesson,
    not a missing answer), or when a copy with stubs runs to the end.

    ``timeout`` is per cell, in seconds; the kernel (``kernel_name``, default
    the notebook's own) runs in the notebook's folder, as under nbmake. This
    runs the lesson's real code, so it is slow for the real notebooks.
    """
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError

    path = Path(path)
    nb = nbformat.read(path, as_version=4)
    stubs = _stub_hints(nb)
    hints = {hint for cell_hints in stubs.values() for hint in cell_hints}
    client = NotebookClient(
        nb, timeout=timeout, kernel_name=kernel_name, resources={"metadata": {"path": str(path.parent)}}
    )
    try:
        client.execute()
    except CellExecutionError as error:
        failed = next(
            index
            for index, cell in enumerate(nb.cells)
            if cell.cell_type == "code" and any(out.output_type == "error" for out in cell.outputs)
        )
        if error.ename == "NotImplementedError" and error.evalue in hints and failed >= min(stubs):
            return failed
        expected = f"the first exercise (cell {min(stubs)})" if stubs else "the end (it has no exercises)"
        raise RuntimeError(
            f"{path.name}: cell {failed} raised {error.ename}: {error.evalue!r} before reaching {expected}"
        ) from error
    if stubs:
        raise RuntimeError(f"{path.name}: ran to the end, but the stub in cell {min(stubs)} should have raised")
    return None



def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m copycat_lite.classroom",
        description="Generate and check the student copies of the teaching notebooks.",
    )
    parser.add_argument("command", choices=["generate", "check", "list"])
    parser.add_argument("--source-dir", type=Path, default=None, help="default: notebooks/ of the repository")
    parser.add_argument("--out-dir", type=Path, default=None, help="default: <source-dir>/exercises/")
    args = parser.parse_args(argv)

    try:
        source, out = _resolve_dirs(args.source_dir, args.out_dir)
        if args.command == "list":
            if not any(source.glob(NOTEBOOK_GLOB)):
                print(f"no numbered notebooks ({NOTEBOOK_GLOB}) in {repo_relative(source)}")
            for path in sorted(source.glob(NOTEBOOK_GLOB)):
                nb = nbformat.read(path, as_version=4)
                try:
                    exercises = list_exercises(nb)
                except ValueError as error:
                    raise ValueError(f"{path.name}: {error}") from error
                print(f"{path.name}: {len(exercises)} exercise{'s' * (len(exercises) != 1)}, about "
                      f"{work_minutes(nb)} minutes of work (exercises and questionnaire, as the lesson states them)")
                for index, title in exercises:
                    after = nb.cells[index + 1] if index + 1 < len(nb.cells) else None
                    has_check = after is not None and after.cell_type == "code" and "assert" in _source_text(after)
                    print(f"  cell {index}: {title}" + ("" if has_check else "  [no assert cell after it]"))
            return 0

        changes = _plan(source, out)
        if args.command == "check":
            if not changes:
                count = len(list(source.glob(NOTEBOOK_GLOB)))
                print(f"student copies up to date ({count} notebook{'s' * (count != 1)} in {repo_relative(source)})")
                return 0
            fix = FIX_COMMAND
            if args.source_dir is not None:
                fix += f" --source-dir {args.source_dir}"
            if args.out_dir is not None:
                fix += f" --out-dir {args.out_dir}"
            print(f"{len(changes)} student cop{'ies are' if len(changes) != 1 else 'y is'} out of step with the notebooks:")
            for change in changes:
                print(f"  {repo_relative(change.path)}: {change.reason}")
            print(f"Fix with: {fix}")
            return 1

        _apply(changes)
        for change in changes:
            verb = "removed" if change.student is None else "wrote"
            print(f"{verb} {repo_relative(change.path)} ({change.reason})")
        print(f"{len(changes)} change{'s' * (len(changes) != 1)}; copies in {repo_relative(out)}")
        return 0
    except (ValueError, FileNotFoundError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
