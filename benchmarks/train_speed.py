"""Milliseconds per training iteration of every method at a preset's MuJoCo-Image sizes.

Each method takes ``--warmup`` untimed steps, then ``--steps`` timed ones, on batches
drawn from synthetic frames of the preset's size (the network and optimiser cost; the
sweep's records also include reading batches from the demonstrations). One torch
thread, as in the sweep. Prints, per precision (fp32, and bf16 autocast with
channels-last weights, side by side in one run), the median and the interquartile
range per method, the ratio to BCSO, and the fp32/bf16 speed-up. Usage::

    python benchmarks/train_speed.py                      # lite sizes (64 px, batch 64)
    python benchmarks/train_speed.py --preset paper --steps 20 --precision fp32
    python benchmarks/train_speed.py --save    # keep the medians in data/reference/train_speed.json

``--save`` keeps this machine's medians under its CPU kind (model and widest vector unit), with the
machine, the commit and the date, replacing an earlier measurement of the same kind and preset: the
precision choice of issue 41 reads them from there.

Run it on an otherwise idle machine: on a shared or virtual CPU the figures move with
the load (the lite Hopper records show 60-146 ms for the same method).
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np
import torch

from copycat_lite.data import Batch
from copycat_lite.devices import autocast, cpu_has_bf16, prepare_model
from copycat_lite.experiments.worlds import make_world
from copycat_lite.methods import METHODS
from copycat_lite.devices import cpu_kind
from copycat_lite.paths import DATA_DIR
from copycat_lite.presets import get_preset
from copycat_lite.reports.costs import TRAIN_SPEED_PATH as SPEED_PATH, read_train_speed
from copycat_lite.records import git_commit, machine_description, now_iso

ACTION_DIM = 3  # Hopper's


def synthetic_batch(settings, generator: torch.Generator, device: torch.device | str = "cpu") -> Batch:
    b, k, s = settings.batch_size, settings.history_frames, settings.image_size
    return Batch(history=torch.rand(b, k, 3, s, s, generator=generator).to(device),
                 action=(torch.rand(b, ACTION_DIM, generator=generator) * 2 - 1).to(device),
                 prev_action=(torch.rand(b, ACTION_DIM, generator=generator) * 2 - 1).to(device),
                 rows=torch.arange(b, device=device))


def time_method(name: str, world, steps: int, warmup: int, precision: str = "fp32") -> np.ndarray:
    """Milliseconds of each timed training step of ``name`` at ``world``'s sizes, on its device."""
    settings, device = world.settings, world.device
    generator = torch.Generator().manual_seed(0)
    method = prepare_model(world.build_method(name, ACTION_DIM), precision)
    if name == "Keyframe":  # its loss looks up per-row weights: give every row weight 1
        method.row_weights = torch.ones(settings.batch_size, device=device)
    if method.regularises_velocity:  # the preset's speed regularisation: standardised targets, one per row
        method.velocity_targets = torch.randn(settings.batch_size, method.velocity_dim, generator=generator).to(device)
    optimizer = method.configure_optimizer(settings.learning_rate, settings.weight_decay)
    method.train()
    times = []
    for i in range(warmup + steps):
        batch = synthetic_batch(settings, generator, device)
        if device.type == "cuda":
            torch.cuda.synchronize()
        start = time.perf_counter()
        with autocast(precision, device):
            method.train_step(batch, optimizer)
        if device.type == "cuda":
            torch.cuda.synchronize()
        if i >= warmup:
            times.append(time.perf_counter() - start)
    return 1000.0 * np.asarray(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="lite")
    parser.add_argument("--steps", type=int, default=50)
    parser.add_argument("--warmup", type=int, default=5)
    parser.add_argument("--methods", nargs="+", default=list(METHODS))
    parser.add_argument("--precision", nargs="+", default=["fp32", "bf16"], choices=["fp32", "bf16"])
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1, as in the sweep)")
    parser.add_argument("--save", action="store_true", help=f"keep the medians in {SPEED_PATH.relative_to(DATA_DIR.parent)}")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    settings = get_preset(args.preset).mujoco
    world = make_world("Hopper-v5", args.preset, device="cpu")
    print(f"{args.preset}: {settings.image_size} px, history {settings.history_frames}, batch {settings.batch_size}, "
          f"feature {settings.feature_dim}, {settings.backbone}; torch {torch.__version__}, {args.threads} thread(s), "
          f"{platform.processor() or platform.machine()}, native bf16: {cpu_has_bf16()}")
    medians: dict[tuple[str, str], float] = {}
    head = f"{'method':9s}" + "".join(f" {p + ' median ms':>17s} {'IQR':>14s} {'x BCSO':>7s}" for p in args.precision)
    print(head + ("  fp32/bf16" if len(args.precision) == 2 else ""))
    for name in args.methods:
        row = f"{name:9s}"
        for precision in args.precision:  # interleaved per method: both precisions see the same machine load
            ms = time_method(name, world, args.steps, args.warmup, precision)
            medians[(name, precision)] = float(np.median(ms))
            q1, q3 = np.percentile(ms, [25, 75])
            base = medians.get(("BCSO", precision))
            ratio = medians[(name, precision)] / base if base else float("nan")
            row += f" {medians[(name, precision)]:17.1f} {q1:6.1f} - {q3:5.1f} {ratio:7.2f}"
        if len(args.precision) == 2:
            row += f"  {medians[(name, 'fp32')] / medians[(name, 'bf16')]:9.2f}"
        print(row, flush=True)
    if args.save:
        machine = machine_description()
        kind = cpu_kind(machine)
        kept = read_train_speed()
        kept.setdefault(args.preset, {})[kind] = {
            "median_ms": {name: {p: round(medians[(name, p)], 2) for p in args.precision} for name in args.methods},
            "steps": args.steps, "warmup": args.warmup, "threads": args.threads, "started": now_iso(),
            "git_commit": git_commit(), "machine": machine}
        SPEED_PATH.write_text(json.dumps(kept, indent=2, sort_keys=True) + "\n")
        print(f"kept under {kind!r} in {SPEED_PATH}")


if __name__ == "__main__":
    main()
