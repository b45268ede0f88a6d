"""Frames per second: MuJoCo-Image's fast renderer against gymnasium's default ``rgb_array`` renderer.

Both renderers draw the same simulation states (a short random-action rollout per
task) in the same process, at each image size, so the ratio compares like with
like. Only the rendering is timed, not the physics. Usage::

    python benchmarks/render_speed.py                       # Hopper, 64 and 128 px
    python benchmarks/render_speed.py --tasks Hopper-v5 Walker2d-v5 HalfCheetah-v5 --frames 300

``MUJOCO_GL`` defaults to ``egl`` (set before mujoco is imported). The fast renderer
switches off shadows, reflections, the skybox and multisampling; gymnasium's renderer
keeps the model's defaults (both at the same resolution and with the same tracking camera).
"""

from __future__ import annotations

import argparse
import os
import platform
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from copycat_lite.worlds.mujoco_image import TASK_CAMERAS, FastRenderer  # noqa: E402


def recorded_states(task: str, n: int, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` (qpos, qvel) pairs from a random-action rollout (reset when an episode ends)."""
    env = gym.make(task)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    data = env.unwrapped.data
    states = []
    while len(states) < n:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        states.append((data.qpos.copy(), data.qvel.copy()))
        if terminated or truncated:
            env.reset()
    env.close()
    return states


def frames_per_second(render, model, data, states, warmup: int = 10) -> float:
    for qpos, qvel in states[:warmup]:
        data.qpos[:], data.qvel[:] = qpos, qvel
        mujoco.mj_forward(model, data)
        render()
    elapsed = 0.0
    for qpos, qvel in states:
        data.qpos[:], data.qvel[:] = qpos, qvel
        mujoco.mj_forward(model, data)
        start = time.perf_counter()
        render()
        elapsed += time.perf_counter() - start
    return len(states) / elapsed


def measure(task: str, size: int, n_frames: int) -> tuple[float, float]:
    states = recorded_states(task, n_frames)
    # gymnasium's default renderer, with the same tracking camera and size
    camera = TASK_CAMERAS[task].name
    kwargs = {"camera_name": camera} if camera else {}
    default_env = gym.make(task, render_mode="rgb_array", width=size, height=size, **kwargs)
    default_env.reset(seed=0)
    inner = default_env.unwrapped
    default_fps = frames_per_second(default_env.render, inner.model, inner.data, states)
    assert default_env.render().shape == (size, size, 3)
    default_env.close()
    # the fast renderer on its own copy of the model
    fast_env = gym.make(task)
    fast_env.reset(seed=0)
    inner = fast_env.unwrapped
    fast = FastRenderer(inner.model, size, TASK_CAMERAS[task])
    fast_fps = frames_per_second(lambda: fast.render(inner.data), inner.model, inner.data, states)
    fast.close()
    fast_env.close()
    return fast_fps, default_fps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", nargs="+", default=["Hopper-v5"])
    parser.add_argument("--sizes", nargs="+", type=int, default=[64, 128])
    parser.add_argument("--frames", type=int, default=200, help="frames timed per renderer, task and size")
    args = parser.parse_args()
    print(f"MUJOCO_GL={os.environ['MUJOCO_GL']}  mujoco {mujoco.__version__}  gymnasium {gym.__version__}  "
          f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs")
    print(f"{'task':16s} {'size':>5s} {'fast fps':>10s} {'default fps':>12s} {'ratio':>7s}")
    ratios = []
    for task in args.tasks:
        for size in args.sizes:
            fast_fps, default_fps = measure(task, size, args.frames)
            ratios.append(fast_fps / default_fps)
            print(f"{task:16s} {size:5d} {fast_fps:10.1f} {default_fps:12.1f} {fast_fps / default_fps:6.1f}x", flush=True)
    print(f"smallest ratio {min(ratios):.1f}x (goal: at least 10x)")


if __name__ == "__main__":
    main()
