"""The `paper` preset's cost on this machine: ms per training iteration of every method, and the grid's wall time.

Every method at the paper's MuJoCo-Image sizes (ResNet18 streams, 128 px, batch 128,
history 2), on the current device (``--device``, default auto: CUDA if present), in fp32
and in bf16 autocast side by side in one run (the ratio is the figure to quote; absolute
times move with the machine's load). Then the projected wall time of the paper's grid
(7 methods x 3 tasks x 5 seeds; ``--tasks``/``--seeds`` change it) for N workers, one run
per worker:

* training: the preset's full ``iterations`` (120k) per run, DAgger's four rounds of
  ``dagger_round_iterations`` on top (an upper bound: early stopping may end a run sooner);
* evaluation: ``eval_episodes`` (50) episodes of at most 1000 steps, the policy batched
  over episodes, plus the MuJoCo step and frame of each episode (measured here at 128 px).

Usage::

    python benchmarks/paper_scale.py                            # this machine's device, 1/8/32 workers
    python benchmarks/paper_scale.py --steps 10 --workers 4 16 --precision bf16
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np
import torch
from train_speed import time_method

from copycat_lite.devices import autocast, describe
from copycat_lite.experiments.worlds import make_world
from copycat_lite.methods import METHODS


def evaluation_step_ms(world, method_name: str, precision: str, repeats: int = 3) -> tuple[float, float]:
    """(policy ms per lockstep step over eval_episodes histories, env step + render ms per episode step)."""
    s = world.settings
    model = world.build_method(method_name, 3).eval()
    history = torch.rand(s.eval_episodes, s.history_frames, 3, s.image_size, s.image_size)
    times = []
    for _ in range(repeats + 1):
        start = time.perf_counter()
        with autocast(precision, world.device):
            model.act(history)
        times.append(time.perf_counter() - start)
    env = world.make_env()
    env.reset(seed=0)
    start, n = time.perf_counter(), 50
    for _ in range(n):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset(seed=1)
    env_ms = 1000 * (time.perf_counter() - start) / n
    env.close()
    return 1000 * float(np.median(times[1:])), env_ms


def hours(seconds: float) -> str:
    return f"{seconds / 3600:.1f} h" if seconds >= 3600 else f"{seconds / 60:.0f} min"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="auto")
    parser.add_argument("--steps", type=int, default=3, help="timed steps per method and precision")
    parser.add_argument("--warmup", type=int, default=1)
    parser.add_argument("--methods", nargs="+", default=list(METHODS))
    parser.add_argument("--precision", nargs="+", default=["fp32", "bf16"], choices=["fp32", "bf16"])
    parser.add_argument("--workers", nargs="+", type=int, default=[1, 8, 32])
    parser.add_argument("--tasks", type=int, default=3)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's own)")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    world = make_world("Hopper-v5", "paper", device=args.device)
    s = world.settings
    print(f"paper preset: {s.backbone}, {s.image_size} px, batch {s.batch_size}, history {s.history_frames}, "
          f"feature {s.feature_dim}, {s.iterations} iterations; device {describe(world.device)}, "
          f"{torch.get_num_threads()} torch threads, {platform.processor() or platform.machine()}, torch {torch.__version__}")
    medians: dict[tuple[str, str], float] = {}
    head = f"{'method':9s} {'parameters':>11s}" + "".join(f" {p + ' ms':>10s}" for p in args.precision)
    print(head + ("  fp32/bf16" if len(args.precision) == 2 else ""))
    for name in args.methods:
        parameters = sum(p.numel() for p in world.build_method(name, 3).parameters())
        row = f"{name:9s} {parameters:11,d}"
        for precision in args.precision:
            medians[(name, precision)] = float(np.median(time_method(name, world, args.steps, args.warmup, precision)))
            row += f" {medians[(name, precision)]:10.0f}"
        if len(args.precision) == 2:
            row += f"  {medians[(name, 'fp32')] / medians[(name, 'bf16')]:9.2f}"
        print(row, flush=True)
    for precision in args.precision:
        policy_ms, env_ms = evaluation_step_ms(world, "OURS", precision)
        eval_s = 1000 * (policy_ms + s.eval_episodes * env_ms) / 1000  # 1000 steps, episodes in lockstep
        per_run = {name: medians[(name, precision)] / 1000 * (s.iterations + (s.dagger_rounds * s.dagger_round_iterations
                                                                              if name == "DAgger" else 0)) + eval_s
                   for name in args.methods}
        total = sum(per_run.values()) * args.tasks * args.seeds
        runs = len(args.methods) * args.tasks * args.seeds
        print(f"\n{precision}: evaluation about {eval_s / 60:.0f} min a run (policy {policy_ms:.0f} ms a step over "
              f"{s.eval_episodes} episodes, env + frame {env_ms:.1f} ms); one run {hours(min(per_run.values()))} to "
              f"{hours(max(per_run.values()))}; the grid ({runs} runs) {hours(total)} of device time")
        for n in args.workers:  # runs are whole: no fewer than the longest one
            print(f"  {n:3d} workers (one run each): about {hours(max(total / min(n, runs), max(per_run.values())))} wall")


if __name__ == "__main__":
    main()
