"""How long CI takes on this machine, as CI runs it: a clean clone of a commit, then ``.ci/run``; kept.

Clones the repository at ``--commit`` (default ``HEAD``) into a temporary folder, runs its ``.ci/run``
(a fresh virtual environment from the project's files, then the README's test command), reads the phase
times it prints (``ci phase: install took 35 s``) and pytest's summary line, and keeps them in
``data/reference/ci_times.json``, one entry per CPU kind (``devices.cpu_kind``): the newest run there
replaces the one before. ``python -m copycat_lite.reports.findings --write README.md`` fills the README's
ci-times block from it. Usage::

    python benchmarks/ci_time.py                 # HEAD
    python benchmarks/ci_time.py --commit main

Run it with nothing else on the machine (CI's two test workers use both cores); the entry says how many
other processes were using a CPU when it started, so a busy run shows as one.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from copycat_lite.devices import cpu_kind
from copycat_lite.paths import REPO_ROOT
from copycat_lite.records import machine_description, now_iso
from copycat_lite.reports.costs import CI_TIMES_PATH, read_ci_times

PHASE = re.compile(r"^ci phase: (?P<name>\w+) took (?P<seconds>\d+) s$", re.M)
SUMMARY = re.compile(r"=+ (?P<summary>(?:\d+ \w+(?:, )?)+) in [\d.]+s")


def parse_ci_output(text: str) -> dict:
    """The phases (``{name: seconds}``) and pytest's counts (``{"passed": 640, ...}``) of one ``.ci/run``."""
    phases = {m["name"]: int(m["seconds"]) for m in PHASE.finditer(text)}
    found = SUMMARY.findall(text)
    counts = {word: int(n) for n, word in (part.split() for part in found[-1].split(", "))} if found else {}
    return {"phases": phases, "counts": counts}


def busy_processes() -> int:
    """Processes other than this one's own using a CPU now (``ps``'s %CPU over 10), a rough sign of a busy machine."""
    out = subprocess.run(["ps", "-eo", "pid,pcpu"], capture_output=True, text=True).stdout.split("\n")[1:]
    return sum(1 for line in out if line.split() and int(line.split()[0]) != os.getpid()
               and float(line.split()[1]) > 10)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--commit", default="HEAD", help="the commit to clone and test (default HEAD)")
    parser.add_argument("--out", type=Path, default=CI_TIMES_PATH)
    args = parser.parse_args()
    commit = subprocess.run(["git", "-C", str(REPO_ROOT), "rev-parse", args.commit], capture_output=True,
                            text=True, check=True).stdout.strip()
    entry = {"started": now_iso(), "git_commit": commit, "machine": machine_description(),
             "busy_processes_at_start": busy_processes()}
    with tempfile.TemporaryDirectory() as folder:
        clone = Path(folder) / "ci"
        subprocess.run(["git", "clone", "--quiet", str(REPO_ROOT), str(clone)], check=True)
        subprocess.run(["git", "-C", str(clone), "checkout", "--quiet", commit], check=True)
        start = time.perf_counter()
        run = subprocess.run([str(clone / ".ci" / "run")], cwd=clone, capture_output=True, text=True)
        entry["wall_s"] = round(time.perf_counter() - start, 1)
    sys.stdout.write(run.stdout[-3000:])
    entry.update(parse_ci_output(run.stdout + run.stderr), returncode=run.returncode)
    if run.returncode != 0:
        sys.stderr.write(run.stderr[-3000:])
        sys.exit(f"CI failed (exit {run.returncode}); nothing kept")
    kept = read_ci_times(args.out)
    kept[cpu_kind(entry["machine"])] = entry
    args.out.write_text(json.dumps(kept, indent=2, sort_keys=True) + "\n")
    print(f"kept in {args.out}")


if __name__ == "__main__":
    main()
