"""How long each lesson takes to run top to bottom, as a new user runs it: measured, then kept.

Runs the lesson notebooks one after another (``copycat_lite.notebook_runner``, executed copies in a
temporary folder), ``--passes`` times: the first pass finds the cache as it is (on a fresh clone:
empty, so lessons that train what they analyse train it), the next ones find what the first kept.
Writes ``data/reference/lesson_times.json`` (one entry per preset: the machine, the commit, each
pass's seconds per lesson and the models cached before it), from which
``python -m copycat_lite.reports.findings --write README.md`` fills the README's lesson-times block.
Usage::

    python benchmarks/lesson_times.py                       # lite, two passes, every lesson
    python benchmarks/lesson_times.py --preset smoke --passes 1
    COPYCAT_CACHE=$(mktemp -d) python benchmarks/lesson_times.py   # as on a fresh clone

Run it with nothing else on the machine: the lessons train on both cores.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from copycat_lite.notebook_runner import execute_notebook, lesson_notebooks
from copycat_lite.paths import cache_dir
from copycat_lite.presets import ENV_VAR, preset_name
from copycat_lite.records import git_commit, machine_description, now_iso
from copycat_lite.reports.costs import LESSON_TIMES_PATH as TIMES_PATH, read_lesson_times


def cached_models() -> int:
    return sum(1 for _ in (cache_dir() / "models").rglob("*.pt"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("prefixes", nargs="*", help="notebook number prefixes (default: every lesson)")
    parser.add_argument("--preset", default="lite")
    parser.add_argument("--passes", type=int, default=2)
    parser.add_argument("--out", type=Path, default=TIMES_PATH)
    args = parser.parse_args()
    os.environ[ENV_VAR] = preset_name(args.preset)
    paths = lesson_notebooks(args.prefixes)
    entry = {"preset": args.preset, "started": now_iso(), "git_commit": git_commit(),
             "machine": machine_description(), "cache_models_at_start": cached_models(), "passes": []}
    with tempfile.TemporaryDirectory() as executed:
        for number in range(args.passes):
            rows = []
            for path in paths:
                before = cached_models()
                start = time.perf_counter()
                execute_notebook(path, out_dir=Path(executed))
                seconds = time.perf_counter() - start
                rows.append({"lesson": path.name, "seconds": round(seconds, 1), "models_cached_before": before})
                print(f"pass {number + 1}: {path.name} in {seconds:.0f} s ({before} models cached before)", flush=True)
            entry["passes"].append(rows)
    kept = read_lesson_times(args.out)
    kept[args.preset] = entry
    args.out.write_text(json.dumps(kept, indent=2, sort_keys=True) + "\n")
    print(f"kept in {args.out}")


if __name__ == "__main__":
    main()
