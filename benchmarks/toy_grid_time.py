"""How long the toy world's 7 methods x 5 seeds take on this machine, as a new user makes them: measured, kept.

Runs the lite grid (every method, the preset's seeds, the preset's two workers) of each world asked for,
writing no records, in a fresh cache (the toy demonstrations are collected first, as on a fresh clone),
and keeps each grid's wall time with the machine and the commit in ``data/reference/toy_grid_times.json``,
from which ``python -m copycat_lite.reports.findings --write README.md`` fills the README's toy-grid block.
Issue 40's goal is the grid in at most 10 minutes on a 2-core CPU. Usage::

    python benchmarks/toy_grid_time.py                                  # toy, and toy with the crossing
    python benchmarks/toy_grid_time.py --set crossing=true pedestrian_size=2   # one variant

Run it with nothing else on the machine: the grid trains on both cores.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

from copycat_lite.experiments import runner
from copycat_lite.experiments.worlds import make_world, parse_overrides
from copycat_lite.methods import METHODS
from copycat_lite.records import git_commit, machine_description, now_iso
from copycat_lite.reports.costs import TOY_GRID_TIMES_PATH as TIMES_PATH, read_toy_grid_times
DEFAULT_VARIANTS = ((), ("crossing=true",))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--set", nargs="*", default=None, metavar="KEY=VALUE",
                        help="one variant of the toy world (default: the preset's world, then its crossing)")
    parser.add_argument("--preset", default="lite")
    args = parser.parse_args()
    variants = DEFAULT_VARIANTS if args.set is None else (tuple(args.set),)
    kept = read_toy_grid_times()
    for pairs in variants:
        world = make_world("toy", args.preset, parse_overrides("toy", pairs, args.preset))
        with tempfile.TemporaryDirectory() as cache:
            os.environ["COPYCAT_CACHE"] = cache  # a fresh clone's: the demonstrations are collected first
            start = time.perf_counter()
            runs = runner.sweep([world], tuple(METHODS), write_records=False, keep_models=False, progress=False)
            wall = time.perf_counter() - start
        kept.setdefault(args.preset, {})[world.record_world] = {
            "wall_s": round(wall, 1), "runs": len(runs), "methods": list(METHODS), "seeds": list(world.settings.seeds),
            "workers": world.settings.workers, "started": now_iso(), "git_commit": git_commit(),
            "machine": machine_description()}
        print(f"{world.record_world}: {len(runs)} runs in {wall:.0f} s ({wall / 60:.1f} min)", flush=True)
    TIMES_PATH.write_text(json.dumps(kept, indent=2, sort_keys=True) + "\n")
    print(f"kept in {TIMES_PATH}")


if __name__ == "__main__":
    main()
