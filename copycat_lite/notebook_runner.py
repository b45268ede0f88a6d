"""Execute the lesson notebooks top to bottom and keep executed copies (git-ignored).

    copycat-notebooks                 # every notebooks/NN_*.ipynb, preset from $COPYCAT_PRESET (default lite)
    copycat-notebooks 01 02           # only the notebooks whose names start with these numbers
    COPYCAT_PRESET=smoke copycat-notebooks

Executed copies land in ``notebooks/executed/``; the sources are never modified.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import nbformat
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError

from .paths import REPO_ROOT
from .presets import ENV_VAR, preset_name

NOTEBOOK_DIR = REPO_ROOT / "notebooks"
EXECUTED_DIR = NOTEBOOK_DIR / "executed"


def lesson_notebooks(prefixes: list[str] | None = None) -> list[Path]:
    paths = sorted(NOTEBOOK_DIR.glob("[0-9][0-9]_*.ipynb"))
    if prefixes:
        paths = [p for p in paths if any(p.name.startswith(prefix) for prefix in prefixes)]
    return paths


def execute_notebook(path: Path, out_dir: Path = EXECUTED_DIR, timeout: int = 1800) -> Path:
    """Run one notebook with its own folder as working directory; write the executed copy."""
    os.environ.setdefault("COPYCAT_NONINTERACTIVE", "1")  # unattended: no live widgets (copycat_lite/widgets.py)
    notebook = nbformat.read(path, as_version=4)
    client = NotebookClient(notebook, timeout=timeout, kernel_name="python3",
                            resources={"metadata": {"path": str(path.parent)}})
    out_dir.mkdir(parents=True, exist_ok=True)
    out = out_dir / path.name
    try:
        client.execute()
    finally:
        nbformat.write(notebook, out)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Execute the lesson notebooks in order.")
    parser.add_argument("prefixes", nargs="*", help="notebook number prefixes, e.g. 01 03 (default: all)")
    parser.add_argument("--preset", default=None, help="smoke, lite or paper (default: $COPYCAT_PRESET or lite)")
    parser.add_argument("--timeout", type=int, default=1800, help="seconds per cell")
    args = parser.parse_args(argv)
    os.environ[ENV_VAR] = preset_name(args.preset)  # fails early, with the valid names, on a typo
    paths = lesson_notebooks(args.prefixes)
    if not paths:
        parser.error(f"no notebooks match {args.prefixes} in {NOTEBOOK_DIR}")
    failed = []
    for path in paths:
        start = time.perf_counter()
        print(f"running {path.name} ({os.environ[ENV_VAR]}) ...", flush=True)
        try:
            out = execute_notebook(path, timeout=args.timeout)
            print(f"  done in {time.perf_counter() - start:.0f} s -> {out.relative_to(REPO_ROOT)}", flush=True)
        except CellExecutionError as err:
            failed.append(path.name)
            print(f"  FAILED after {time.perf_counter() - start:.0f} s: {str(err).splitlines()[0]}", flush=True)
    if failed:
        print(f"{len(failed)} notebook(s) failed: {', '.join(failed)}; see notebooks/executed/ for the outputs")
        return 1
    print(f"all {len(paths)} notebooks ran; open them with: jupyter lab notebooks/executed/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
