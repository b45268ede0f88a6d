"""Does this CPU make the same demonstrations as the machines before it? A check in a minute or two.

The lite grid trains each column on one collection, and a cache does not outlive a machine, so
a grid finished over several sessions relies on every machine collecting the same set. The
expert's exact forward pass (``expert_inference`` in every set's key) is built for that. This
script collects a short set of every task (the ``smoke`` preset's counts, into a throw-away cache),
prints its actions and frames digests, and compares them with the ones other CPUs got, kept in
``data/reference/collection_digests.json``::

    python benchmarks/collection_digests.py            # compare
    python benchmarks/collection_digests.py --record   # and add this CPU's digests to the file

A mismatch names the task and whether the actions (the expert or the physics) or only the frames
(the renderer) differ. A full collection made on a machine that matches here still has to be
checked against the records' digests: ``python -m copycat_lite collect TASK`` prints its four digests
and whether the committed records trained on the same set (``table`` lists each task's sets).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import tempfile
from importlib import metadata
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

REFERENCE = Path(__file__).resolve().parents[1] / "data" / "reference" / "collection_digests.json"
FEATURES = ("avx", "avx2", "fma", "avx512f", "avx512_bf16", "amx_bf16")  # the vector paths float code may take


def cpu_features() -> list[str]:
    """Which of :data:`FEATURES` this CPU has (Linux's /proc/cpuinfo; empty elsewhere)."""
    try:
        flags = next(line for line in Path("/proc/cpuinfo").read_text().splitlines() if line.startswith("flags")).split()
    except (OSError, StopIteration):
        return []
    return [f for f in FEATURES if f in flags]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--record", action="store_true", help="add this CPU's digests to the reference file")
    args = parser.parse_args(argv)
    cache = tempfile.mkdtemp(prefix="copycat-digests-")
    os.environ["COPYCAT_CACHE"] = cache  # before the package reads it
    try:
        return compare(args.record)
    finally:
        shutil.rmtree(cache, ignore_errors=True)


def libraries() -> dict[str, str]:
    """The versions whose float code a collection runs: the C library (libm), MuJoCo and NumPy."""
    libc = " ".join(platform.libc_ver()) or "unknown"
    return {"libc": libc, **{name: metadata.version(name) for name in ("mujoco", "numpy")}}


def compare(record: bool) -> int:

    from copycat_lite.data.collect import mujoco_demonstrations
    from copycat_lite.presets import ALL_TASKS, get_preset
    from copycat_lite.records import machine_description
    from copycat_lite.experts.policy import EXPERT_INFERENCE

    smoke = get_preset("smoke").mujoco
    cpu = f"{machine_description()['cpu_model']} ({' '.join(cpu_features()) or 'features unknown'})"
    libs = libraries()
    here = {}
    for task in ALL_TASKS:
        demos = mujoco_demonstrations(task, smoke, progress=False, verbose=False)
        here[task] = {"rows": len(demos), "actions_sha256": demos.actions_digest(), "frames_sha256": demos.frames_digest()}
    known = json.loads(REFERENCE.read_text()) if REFERENCE.exists() else []
    others = [k for k in known if k["expert_inference"] == EXPERT_INFERENCE
              and (k["cpu_model"], k.get("libraries")) != (cpu, libs)]
    print(f"{cpu}, {', '.join(f'{k} {v}' for k, v in libs.items())}, expert inference {EXPERT_INFERENCE}, smoke counts")
    mismatches = 0
    for task, mine in here.items():
        line = f"  {task:15s} {mine['rows']:4d} rows  actions {mine['actions_sha256']}  frames {mine['frames_sha256']}"
        for other in others:
            theirs = other["digests"].get(task)
            if theirs is None:
                continue
            same_actions = theirs["actions_sha256"] == mine["actions_sha256"]
            same_frames = theirs["frames_sha256"] == mine["frames_sha256"]
            mismatches += not (same_actions and same_frames)
            verdict = "same" if same_actions and same_frames else (
                "OTHER FRAMES (same actions: the renderer differs)" if same_actions else "OTHER ACTIONS")
            line += f"\n      against {other['cpu_model']} ({other.get('libraries')}): {verdict}"
        print(line)
    if not others:
        print("no other machine's digests to compare with yet")
    if record:
        known = [k for k in known if not ((k["cpu_model"], k.get("libraries")) == (cpu, libs)
                                          and k["expert_inference"] == EXPERT_INFERENCE)]
        known.append({"cpu_model": cpu, "libraries": libs, "expert_inference": EXPERT_INFERENCE, "digests": here})
        REFERENCE.parent.mkdir(parents=True, exist_ok=True)
        REFERENCE.write_text(json.dumps(known, indent=1) + "\n")
        print(f"recorded in {REFERENCE}")
    return 1 if mismatches else 0


if __name__ == "__main__":
    raise SystemExit(main())
