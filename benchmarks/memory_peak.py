"""Peak memory of a MuJoCo-Image demonstration set's writing and of training on it, at full size.

Humanoid's set is the largest the paper asks for (200k transitions; about 2.5 GB at
64 px, 9.8 GB at 128 px). This writes a set of that many rows through the project's
own writer (random frames: the pixels do not change what memory holds, and no expert
or renderer is needed), then trains each method on it for ``--iterations`` iterations
through the sweep's own path (:func:`copycat_lite.experiments.runner.train_method`, the
task's validation split, one validation), each phase in a fresh process, and prints
each one's peak resident memory, time and the set's size on disk::

    python benchmarks/memory_peak.py                              # Humanoid-v5, lite
    python benchmarks/memory_peak.py --preset paper --iterations 20

The peak counts the pages of the memory-mapped frames the process touched (they are
resident while used and dropped under memory pressure): an upper bound, not what a
run would fail at. A real collection records its own peak in its ``meta.json``
(``collection.process_peak_rss_mb``), every run record in ``process_peak_rss_mb``.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

CHUNK = 2_000  # rows of random frames made at a time


def write_set(path: str, task: str, preset: str, rows: int, queue) -> None:
    from copycat_lite.data.storage import DemonstrationWriter
    from copycat_lite.presets import get_preset
    from copycat_lite.records import process_peak_rss_mb
    from copycat_lite.worlds.mujoco_image import MujocoImageEnv

    settings = get_preset(preset).mujoco
    env = MujocoImageEnv(task, image_size=settings.image_size, frames=False)  # the task's sizes, no renderer
    state_dim, nq, nv = env.state_space.shape[0], env.mj_model.nq, env.mj_model.nv
    action_dim = env.action_space.shape[0]
    env.close()
    specs = {"state": ((state_dim,), "<f4"), "qpos": ((nq,), "<f4"), "qvel": ((nv,), "<f4"), "reward": ((), "<f4"),
             "executed_action": ((action_dim,), "<f4")}
    meta = {"world": "mujoco_image", "task": task, "config": {"synthetic": True}, "config_hash": "synthetic"}
    size, episode_steps = settings.image_size, 1000
    rng = np.random.default_rng(0)
    started = time.perf_counter()
    with DemonstrationWriter(Path(path), rows, (size, size, 3), action_dim, specs, meta) as writer:
        for start in range(0, rows, CHUNK):
            frames = rng.integers(0, 256, (min(CHUNK, rows - start), size, size, 3), dtype=np.uint8)
            actions = rng.uniform(-0.4, 0.4, (len(frames), action_dim)).astype(np.float32)
            for k, (frame, action) in enumerate(zip(frames, actions)):
                row = start + k
                state = {"state": np.zeros(state_dim, np.float32), "qpos": np.zeros(nq, np.float32),
                         "qvel": np.zeros(nv, np.float32), "reward": 0.0, "executed_action": action}
                writer.append(frame, action, row % episode_steps, row // episode_steps, state)
        writer.finish()
    queue.put({"phase": "write", "seconds": time.perf_counter() - started, "peak_mb": process_peak_rss_mb()})


def train_on_set(path: str, task: str, preset: str, method: str, iterations: int, queue) -> None:
    import torch

    from copycat_lite.data.storage import load_demonstrations
    from copycat_lite.experiments.runner import train_method
    from copycat_lite.experiments.worlds import make_world
    from copycat_lite.records import process_peak_rss_mb

    torch.set_num_threads(1)  # as in the sweep
    world = make_world(task, preset, overrides={"iterations": iterations, "eval_every": iterations})
    demos = load_demonstrations(Path(path), verify=False)
    data = demos.split_transitions(world.settings.val_fraction)
    started = time.perf_counter()
    train_method(world, method, 0, data, progress=False)
    queue.put({"phase": method, "seconds": time.perf_counter() - started, "peak_mb": process_peak_rss_mb()})


def in_fresh_process(target, *args) -> dict:
    context = mp.get_context("spawn")  # nothing inherited: each phase's peak is its own
    queue = context.Queue()
    process = context.Process(target=target, args=(*args, queue))
    process.start()
    result = queue.get()
    process.join()
    if process.exitcode:
        raise SystemExit(f"{target.__name__} failed with exit code {process.exitcode}")
    return result


def main() -> None:
    from copycat_lite.data.collect import folder_megabytes
    from copycat_lite.presets import get_preset

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="Humanoid-v5")
    parser.add_argument("--preset", default="lite")
    parser.add_argument("--rows", type=int, default=None, help="rows to write (default: the preset's count for the task)")
    parser.add_argument("--iterations", type=int, default=200, help="training iterations per method")
    parser.add_argument("--methods", nargs="+", default=["BCSO", "BCOH", "Keyframe", "OURS"])
    parser.add_argument("--dir", default=None, help="where to write the set (default: a temporary folder, removed)")
    args = parser.parse_args()
    settings = get_preset(args.preset).mujoco
    rows = args.rows or settings.transitions(args.task)
    root = Path(args.dir or tempfile.mkdtemp(prefix="memory_peak-"))
    path = root / f"{args.task}-{settings.image_size}px-{rows}.demos"
    if path.exists():
        raise SystemExit(f"{path} exists; pass another --dir (nothing is overwritten)")
    try:
        written = in_fresh_process(write_set, str(path), args.task, args.preset, rows)
        print(f"{args.task}, {args.preset}: {rows:,d} rows at {settings.image_size} px, "
              f"{folder_megabytes(path):,.0f} MB on disk at {path}")
        print(f"{'phase':10s} {'peak resident (MB)':>18s} {'seconds':>9s}")
        print(f"{'write':10s} {written['peak_mb']:18,.0f} {written['seconds']:9.1f}", flush=True)
        for method in args.methods:
            result = in_fresh_process(train_on_set, str(path), args.task, args.preset, method, args.iterations)
            print(f"{method:10s} {result['peak_mb']:18,.0f} {result['seconds']:9.1f}  "
                  f"({args.iterations} iterations and one validation)", flush=True)
    finally:
        if args.dir is None:
            shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
