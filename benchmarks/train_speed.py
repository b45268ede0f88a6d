"""Milliseconds per training iteration of every method at a preset's MuJoCo-Image sizes.

Each method takes ``--warmup`` untimed steps, then ``--steps`` timed ones, on batches
drawn from synthetic frames of the preset's size (the network and optimiser cost; the
sweep's records also include reading batches from the demonstrations). One torch
thread, as in the sweep. Prints the median and the interquartile range per method and
the ratio to BCSO. Usage::

    python benchmarks/train_speed.py                      # lite sizes (64 px, batch 64)
    python benchmarks/train_speed.py --preset paper --steps 20

Run it on an otherwise idle machine: on a shared or virtual CPU the figures move with
the load (the lite Hopper records show 60-146 ms for the same method).
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np
import torch

from copycat_lite.data import Batch
from copycat_lite.devices import autocast
from copycat_lite.experiments.worlds import make_world
from copycat_lite.methods import METHODS
from copycat_lite.presets import get_preset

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
    method = world.build_method(name, ACTION_DIM)
    if name == "Keyframe":  # its loss looks up per-row weights: give every row weight 1
        method.row_weights = torch.ones(settings.batch_size, device=device)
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
    args = parser.parse_args()
    torch.set_num_threads(1)
    settings = get_preset(args.preset).mujoco
    world = make_world("Hopper-v5", args.preset)
    print(f"{args.preset}: {settings.image_size} px, history {settings.history_frames}, batch {settings.batch_size}, "
          f"feature {settings.feature_dim}; torch {torch.__version__}, 1 thread, {platform.processor() or platform.machine()}")
    medians = {}
    print(f"{'method':9s} {'median ms':>10s} {'IQR':>14s} {'x BCSO':>7s}")
    for name in args.methods:
        ms = time_method(name, world, args.steps, args.warmup)
        medians[name] = float(np.median(ms))
        q1, q3 = np.percentile(ms, [25, 75])
        ratio = medians[name] / medians["BCSO"] if "BCSO" in medians else float("nan")
        print(f"{name:9s} {medians[name]:10.1f} {q1:6.1f} - {q3:5.1f} {ratio:7.2f}", flush=True)


if __name__ == "__main__":
    main()
