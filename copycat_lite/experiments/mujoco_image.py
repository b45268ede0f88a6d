"""MuJoCo-Image demonstrations: the TRPO expert drives on state, the recorder keeps the frames.

``mujoco_demonstrations(task)`` returns the preset's demonstrations of one task,
collected once into the git-ignored cache (a ``.demos`` folder keyed by a hash of
everything that shapes it: task, image size, transitions, seed, expert files,
renderer) and reused afterwards. Taught in ``notebooks/03_mujoco_image.ipynb``.

Command line::

    COPYCAT_PRESET=lite python -m copycat_lite.experiments.mujoco_image collect   # demonstrations (notebook 03)
    python -m copycat_lite.experiments.mujoco_image sweep --preset lite            # every method (notebook 04)
    python -m copycat_lite.experiments.mujoco_image table --preset lite            # Table 3 beside the paper
    python -m copycat_lite.experiments.mujoco_image variants --task Hopper-v5      # tuning runs (sweep --set)

Training and evaluation live in :mod:`copycat_lite.experiments.mujoco_runs`.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from ..demos import (
    FORMAT_VERSION,
    Demonstrations,
    DemonstrationFileError,
    DemonstrationWriter,
    config_hash,
    load_demonstrations,
)
from ..experts import Expert, load_expert
from ..mujoco_settings import MujocoSettings, mujoco_settings
from ..paths import cache_dir
from ..worlds.mujoco_image import RENDERER_VERSION, MujocoImageEnv

WORLD = "mujoco_image"
STATE_KEYS = ("state", "qpos", "qvel", "reward", "executed_action")  # hidden per-row side information (never an image policy's input)


def demo_config(task: str, settings: MujocoSettings, expert: Expert) -> dict:
    """Everything that shapes a demonstration set: its hash is the cache key."""
    return {
        "world": WORLD,
        "task": task,
        "image_size": settings.image_size,
        "transitions": settings.transitions(task),
        "seed": settings.demo_seed,
        "deterministic_expert": settings.deterministic_expert,
        "stochastic_driver": settings.stochastic_driver,
        "episode_steps": settings.demo_episode_steps,
        # only when used, so the cache keys (and demonstrations) of sets made before the setting existed stay valid
        **({"driver_noise": settings.driver_noise} if settings.driver_noise else {}),
        "expert_sha256": expert.info["files"]["model"]["sha256"],
        "renderer_version": RENDERER_VERSION,
        "format_version": FORMAT_VERSION,
    }


def demo_path(config: dict) -> Path:
    name = f"{config['task']}-{config['image_size']}px-{config['transitions']}-{config_hash(config)}.demos"
    return cache_dir() / "demos" / WORLD / name


def collect_mujoco_demonstrations(task: str, settings: MujocoSettings, expert: Expert, path: Path,
                                  progress: bool = True) -> Demonstrations:
    """Run ``expert`` on ``task`` until ``settings.transitions(task)`` transitions are recorded.

    Episodes use env seeds ``demo_seed, demo_seed + 1, ...``; the last one is cut
    where the budget ends (as the paper counts samples, not episodes). Each row
    holds the frame o_t the expert's state s_t was rendered to, the expert's a_t
    (clipped to the action bounds), and s_t, qpos, qvel and the reward r_t.

    With ``settings.stochastic_driver`` the expert *drives* with actions sampled from
    its own Gaussian policy while every row is *labelled* with its mean action (the
    ``executed_action`` is kept beside it). The demonstrations then visit states a
    little off the expert's ideal path, each labelled with the expert's correction:
    DART-style noise injection (Laskey et al. 2017), as the CARLA100 data the paper
    uses injects noise, with the expert's own exploration noise as the level.

    With ``settings.driver_noise = sigma`` the driven action is the expert's (mean or
    sampled) plus Gaussian noise of standard deviation ``sigma`` on every dimension,
    clipped to the action bounds, from a generator seeded by ``demo_seed``: DART with a
    chosen level (the expert's own std, 0.3-0.8 on Hopper, was measured too large).
    Labels are always the expert's action in the visited state.
    """
    if settings.driver_noise < 0:
        raise ValueError(f"driver_noise is a standard deviation, >= 0; got {settings.driver_noise}")
    n = settings.transitions(task)
    config = demo_config(task, settings, expert)
    env = MujocoImageEnv(task, image_size=settings.image_size)
    state_specs = {
        "state": (env.state_space.shape, "<f4"),
        "qpos": ((env.mj_model.nq,), "<f4"),
        "qvel": ((env.mj_model.nv,), "<f4"),
        "reward": ((), "<f4"),
    }
    meta = {"world": WORLD, "task": task, "config": config, "config_hash": config_hash(config)}
    started = time.perf_counter()
    episode_returns, episode_lengths = [], []
    outcomes = {"terminated": 0, "truncated": 0, "cut_by_budget": 0, "cut_by_episode_steps": 0}
    cap = settings.demo_episode_steps or np.iinfo(np.int64).max
    state_specs["executed_action"] = (env.action_space.shape, "<f4")
    if settings.stochastic_driver:
        import torch  # sb3 samples the expert's actions from torch's global generator

        torch.manual_seed(settings.demo_seed)
    noise = np.random.default_rng(settings.demo_seed)
    low, high = env.action_space.low, env.action_space.high
    with DemonstrationWriter(path, n, env.observation_space.shape, env.action_space.shape[0], state_specs, meta) as writer:
        episode, bar = 0, tqdm(total=n, desc=f"collecting {task} demonstrations", disable=not progress)
        while writer.rows < n:
            frame, info = env.reset(seed=settings.demo_seed + episode)
            t, total, done = 0, 0.0, False
            while not done and writer.rows < n and t < cap:
                action = expert.act(info["state"], deterministic=settings.deterministic_expert)
                executed = expert.act(info["state"], deterministic=False) if settings.stochastic_driver else action
                if settings.driver_noise:
                    executed = np.clip(executed + noise.normal(0.0, settings.driver_noise, executed.shape), low, high
                                       ).astype(np.float32)
                next_frame, reward, terminated, truncated, next_info = env.step(executed)
                writer.append(frame, action, t, episode, {**{k: info[k] for k in ("state", "qpos", "qvel")},
                                                          "reward": reward, "executed_action": executed})
                bar.update(1)
                frame, info, t, total = next_frame, next_info, t + 1, total + reward
                done = terminated or truncated
            outcomes["terminated" if done and terminated else "truncated" if done
                     else "cut_by_episode_steps" if t >= cap else "cut_by_budget"] += 1
            episode_returns.append(round(total, 2))
            episode_lengths.append(t)
            episode += 1
        bar.close()
        writer.meta["collection"] = {
            "episodes": episode,
            "episode_returns": episode_returns,
            "episode_lengths": episode_lengths,
            "outcomes": outcomes,
            "wall_s": round(time.perf_counter() - started, 1),
        }
        writer.finish()
    env.close()
    return load_demonstrations(path, expect={"world": WORLD, "config_hash": meta["config_hash"]}, verify=False)


def mujoco_demonstrations(task: str, settings: MujocoSettings | None = None, progress: bool = True,
                          verbose: bool = True) -> Demonstrations:
    """The preset's demonstrations of ``task``: from the cache if there, else collected (and cached)."""
    settings = settings or mujoco_settings()
    expert = load_expert(task)
    config = demo_config(task, settings, expert)
    path = demo_path(config)
    expect = {"world": WORLD, "task": task, "config_hash": config_hash(config)}
    if path.exists():
        try:
            demos = load_demonstrations(path, expect=expect)
            if verbose:
                print(f"reusing {len(demos)} cached {task} demonstrations ({settings.image_size} px) from {path}")
            return demos
        except DemonstrationFileError as err:
            print(f"cached demonstrations unusable ({err}); collecting them again")
    demos = collect_mujoco_demonstrations(task, settings, expert, path, progress=progress)
    if verbose:
        wall = demos.meta["collection"]["wall_s"]
        print(f"collected {len(demos)} {task} demonstrations ({demos.num_episodes} episodes, {settings.image_size} px) "
              f"in {wall:.0f} s into {path} ({folder_megabytes(path):.0f} MB)")
    return demos


def folder_megabytes(path: Path) -> float:
    return sum(f.stat().st_size for f in Path(path).iterdir()) / 1e6


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m copycat_lite.experiments.mujoco_image",
                                     description="MuJoCo-Image: collect demonstrations, train every method, show Table 3.")
    sub = parser.add_subparsers(dest="cmd", required=True)
    collect = sub.add_parser("collect", help="collect the preset's demonstrations into the cache")
    collect.add_argument("tasks", nargs="*", help="tasks (default: the preset's)")
    collect.add_argument("--preset", default=None, help="smoke, lite or paper (default: $COPYCAT_PRESET, else lite)")
    sweep = sub.add_parser("sweep", help="train and evaluate a grid of methods x tasks x seeds; one record per run, "
                                         "runs with a record are skipped, an interrupted run resumes")
    sweep.add_argument("--preset", default=None, help="smoke, lite or paper (default: $COPYCAT_PRESET, else lite)")
    sweep.add_argument("--methods", nargs="+", default=None, help="methods (default: all seven)")
    sweep.add_argument("--tasks", nargs="+", default=None, help="tasks (default: the preset's)")
    sweep.add_argument("--seeds", nargs="+", type=int, default=None, help="seeds (default: the preset's)")
    sweep.add_argument("--workers", type=int, default=None, help="runs at once, one core each (default: the preset's)")
    sweep.add_argument("--set", nargs="+", default=None, metavar="KEY=VALUE", dest="overrides",
                       help="a variant of the preset (e.g. iterations=12000 shift_pad=4): its records go to "
                            "data/results/<preset>/<task>+KEY=VALUE/, never into the preset's grid")
    table = sub.add_parser("table", help="print the recorded Table 3 (mean ± std over seeds) beside the paper's")
    table.add_argument("--preset", default=None, help="smoke, lite or paper (default: $COPYCAT_PRESET, else lite)")
    table.add_argument("--tasks", nargs="+", default=None, help="tasks (default: the preset's)")
    variants = sub.add_parser("variants", help="print every recorded variant of a task (sweep --set) beside the "
                                               "preset's runs on the same seeds")
    variants.add_argument("--preset", default=None, help="smoke, lite or paper (default: $COPYCAT_PRESET, else lite)")
    variants.add_argument("--task", default="Hopper-v5", help="the task (default: Hopper-v5)")
    args = parser.parse_args(argv)
    if args.cmd == "collect":
        settings = mujoco_settings(args.preset)
        for task in args.tasks or settings.tasks:
            demos = mujoco_demonstrations(task, settings)
            rewards = demos.rewards
            print(f"  {task}: {len(demos)} transitions, {demos.num_episodes} episodes, frames {demos.frames.shape[1:]}, "
                  f"mean reward per step {float(np.mean(rewards)):.2f}", flush=True)
        return 0
    from . import mujoco_runs  # training pulls in torch and every method: only when asked for

    if args.cmd == "sweep":
        import torch

        torch.set_num_threads(1)
        mujoco_runs.interrupt_on_sigterm()  # `kill <pid>` stops the workers too, each saving its checkpoint
        t0 = time.perf_counter()
        try:
            overrides = mujoco_runs.parse_overrides(args.overrides)
        except ValueError as err:
            parser.error(str(err))
        try:
            written = mujoco_runs.sweep(args.preset, methods=tuple(args.methods or mujoco_runs.MUJOCO_METHODS),
                                        tasks=args.tasks, seeds=args.seeds, workers=args.workers, overrides=overrides)
        except ValueError as err:  # a bad grid (method, task, value): one line, no traceback
            parser.error(str(err))
        print(f"{len(written)} records written in {time.perf_counter() - t0:.0f} s")
        for path in written:
            print(f"  {path}")
        return 0
    if args.cmd == "variants":
        rows = mujoco_runs.variant_rows(args.preset, args.task)
        if not any(r["is_variant"] for r in rows):
            print(f"no recorded variants of {args.task}: run e.g. python -m copycat_lite.experiments.mujoco_image "
                  f"sweep --tasks {args.task} --methods BCSO --seeds 0 --set iterations=12000")
            return 1
        print(mujoco_runs.format_variant_rows(rows))
        return 0
    rows = mujoco_runs.reward_table(args.preset, tasks=args.tasks)
    if not any(r["seeds"] for r in rows):
        name = mujoco_settings(args.preset).name
        print(f"no {name} MuJoCo-Image records under data/results/{name}/: run the sweep first")
        return 1
    print("Average return, mean ± std over seeds (ours: data/results; paper: Table 3, 5 seeds). DAgger is an oracle.")
    print(mujoco_runs.format_reward_table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
