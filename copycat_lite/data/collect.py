"""Collecting demonstrations: an expert drives, every step is recorded; each set cached once.

* :func:`collect_demonstrations` - any world whose expert is a callable of the env's state
  (the toy world), episode by episode, in memory;
* :func:`toy_demonstrations` - the toy world's set of a preset, cached as one ``.npz``;
* :func:`mujoco_demonstrations` - a MuJoCo-Image task's set of a preset: the TRPO expert
  drives on state, the recorder keeps the frames, row by row into a memory-mapped
  ``.demos`` folder (taught in ``notebooks/03_mujoco_image.ipynb``).

Every cache file is keyed by a hash of everything that shapes it; a corrupt or
mismatched one is refused (:class:`~copycat_lite.data.DemonstrationFileError`) and
collected again.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterator, Mapping

import numpy as np
from tqdm.auto import tqdm

from ..paths import cache_dir
from ..presets import MujocoSettings, ToySettings, mujoco_settings
from ..records import process_peak_rss_mb
from ..seeding import DEMO_SEED
from .demonstrations import DemonstrationFileError, Demonstrations, with_previous_actions
from .storage import FORMAT_VERSION, DemonstrationWriter, config_hash, load_demonstrations, save_demonstrations

if TYPE_CHECKING:  # MuJoCo loads only when a MuJoCo set is asked for
    from ..experts.policy import Expert

TOY_WORLD = "toy"
MUJOCO_WORLD = "mujoco_image"  # the "world" every MuJoCo-Image set's meta names (part of its cache key)


def collect_demonstrations(
    make_env: Callable[[], Any],
    make_expert: Callable[[Any], Callable[[], np.ndarray]],
    n_episodes: int,
    seed: int,
    state_keys: tuple[str, ...] = (),
    meta: Mapping[str, Any] | None = None,
    progress: bool = True,
) -> Demonstrations:
    """Run the expert for ``n_episodes`` (env seeds ``seed, seed+1, ...``) and record every step.

    ``make_expert(env)`` returns a callable giving the expert's action for the env's
    current state. ``state_keys`` names ``info`` entries to keep as hidden state.
    """
    if n_episodes < 1:
        raise ValueError(f"n_episodes must be at least 1, got {n_episodes}")
    env = make_env()
    expert = make_expert(env)
    frames, actions, timesteps, episodes = [], [], [], []
    state: dict[str, list] = {k: [] for k in state_keys}
    outcomes: dict[str, int] = {}
    for episode in tqdm(range(n_episodes), desc="collecting demonstrations", disable=not progress):
        obs, info = env.reset(seed=seed + episode)
        t, done = 0, False
        while not done:
            action = np.asarray(expert(), np.float32).reshape(-1)
            frames.append(obs)
            actions.append(action)
            timesteps.append(t)
            episodes.append(episode)
            for k in state_keys:
                state[k].append(info[k])
            obs, _, terminated, truncated, info = env.step(action)
            done, t = terminated or truncated, t + 1
        outcome = info.get("outcome") or ("terminated" if terminated else "truncated")
        outcomes[outcome] = outcomes.get(outcome, 0) + 1
    actions_arr = np.stack(actions).astype(np.float32)
    timesteps_arr = np.asarray(timesteps, np.int32)
    starts = timesteps_arr == 0
    prev = with_previous_actions(actions_arr, starts)
    return Demonstrations(
        frames=np.stack(frames).astype(np.uint8),
        actions=actions_arr,
        prev_actions=prev,
        episode_starts=starts,
        timesteps=timesteps_arr,
        episode_index=np.asarray(episodes, np.int32),
        state={k: np.asarray(v) for k, v in state.items()},
        meta={**(meta or {}), "seed": seed, "n_episodes": n_episodes, "expert_outcomes": outcomes},
    )



def toy_env(settings: ToySettings, **options):
    """The toy env of ``settings``: its image size and world (the crossing, the pedestrians' pace, its traffic);
    ``options``: the env's other arguments (weather, town; a traffic in place of the settings')."""
    from ..worlds.toy import CopycatDrivingEnv

    options.setdefault("traffic", settings.traffic)
    return CopycatDrivingEnv(image_size=settings.image_size, crossing=settings.crossing,
                             pedestrian_speed=settings.pedestrian_speed, crossing_share=settings.crossing_share,
                             pedestrian_size=settings.pedestrian_size, **options)


def toy_demonstrations(settings: ToySettings, progress: bool = True, verbose: bool = True
                       ) -> tuple[Demonstrations, Demonstrations]:
    """The toy expert's (train, validation) demonstrations of a preset, cached under the config's hash.

    The same demonstrations serve every method and seed of a preset: seeds vary the
    networks' initialisation and the batches, as in the paper.
    """
    from ..worlds.toy import ToyExpert, world_constants

    n_episodes = settings.train_episodes + settings.val_episodes
    config = {"world": TOY_WORLD, "image_size": settings.image_size, "episodes": n_episodes, "seed": DEMO_SEED,
              **({"crossing": True, "pedestrian_speed": settings.pedestrian_speed} if settings.crossing else {}),
              # a share below 1 is another collection; at 1 the key stays the one the committed records name
              **({"crossing_share": settings.crossing_share} if settings.crossing and settings.crossing_share < 1 else {}),
              **({"traffic": settings.traffic} if settings.traffic != "mixed" else {}),  # the same rule
              **({"pedestrian_size": settings.pedestrian_size}
                 if settings.crossing and settings.pedestrian_size != 1.0 else {}),
              "world_constants": world_constants()}
    path = cache_dir() / "demos" / f"toy-{config_hash(config)}.npz"
    expect = {"world": TOY_WORLD, "config_hash": config_hash(config)}
    demos = None
    if path.exists():
        try:
            demos = load_demonstrations(path, expect=expect)
            if verbose:
                print(f"reusing {len(demos)} cached toy demonstrations from {path}")
        except DemonstrationFileError as err:
            print(f"cached demonstrations unusable ({err}); collecting them again")
    if demos is None:
        demos = collect_demonstrations(
            lambda: toy_env(settings),
            ToyExpert,
            n_episodes=n_episodes,
            seed=DEMO_SEED,
            state_keys=("speed", "gap", "lead_speed", "closing_speed", "lead_acceleration", "dense", "crossing"),
            meta={**expect, "config": config},
            progress=progress,
        )
        save_demonstrations(demos, path)
        if verbose:
            print(f"collected {len(demos)} toy demonstrations ({n_episodes} episodes) into {path}")
    return demos.split_episodes(settings.val_episodes)


def demo_config(task: str, settings: MujocoSettings, expert: Expert) -> dict:
    """Everything that shapes a MuJoCo-Image demonstration set: its hash is the cache key."""
    from ..experts.policy import EXPERT_INFERENCE
    from ..worlds.mujoco_image import RENDERER_VERSION

    return {
        "world": MUJOCO_WORLD,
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
        "expert_inference": EXPERT_INFERENCE,  # how its actions were computed (the same bits on any CPU)
        "renderer_version": RENDERER_VERSION,
        "format_version": FORMAT_VERSION,
    }


def demo_path(config: dict) -> Path:
    name = f"{config['task']}-{config['image_size']}px-{config['transitions']}-{config_hash(config)}.demos"
    return cache_dir() / "demos" / MUJOCO_WORLD / name


@dataclass
class DrivenStep:
    """One step of an expert's drive: what a demonstration row holds, and how its episode ends if it does."""

    frame: np.ndarray | None  # o_t (None where the env renders no frames)
    info: dict  # the hidden state at t: ``state``, ``qpos``, ``qvel``
    action: np.ndarray  # the label: the expert's a_t, clipped to the action bounds
    executed: np.ndarray  # the action driven (the label unless DART-style noise is on)
    reward: float  # r_t
    t: int
    episode: int
    episode_end: str | None  # None, or "terminated", "truncated", "cut_by_episode_steps", "cut_by_budget"
    episode_return: float  # the episode's return so far, r_t included


def drive_expert(env, expert: Expert, transitions: int, settings: MujocoSettings,
                 progress: bool = True, desc: str | None = None) -> Iterator[DrivenStep]:
    """The demonstrations' procedure: ``expert`` drives ``env`` for ``transitions`` steps, yielded one by one.

    Episodes use env seeds ``demo_seed, demo_seed + 1, ...``; the last one is cut where the
    budget ends (as the paper counts samples, not episodes), or each after
    ``demo_episode_steps``. ``env`` is a :class:`~copycat_lite.worlds.mujoco_image.MujocoImageEnv`,
    with frames (a collection) or without (:func:`expert_rollout`):
    both read this one loop, so a rollout's actions are a collection's, row for row.

    With ``settings.stochastic_driver`` the expert *drives* with actions sampled from
    its own Gaussian policy while every step is *labelled* with its mean action:
    DART-style noise injection (Laskey et al. 2017), as the CARLA100 data the paper
    uses injects noise, with the expert's own exploration noise as the level.
    With ``settings.driver_noise = sigma`` the driven action is the expert's (mean or
    sampled) plus Gaussian noise of standard deviation ``sigma`` on every dimension,
    clipped to the action bounds, from a generator seeded by ``demo_seed``: DART with a
    chosen level (the expert's own std, 0.3-0.8 on Hopper, was measured too large).
    Labels are always the expert's action in the visited state.
    """
    if transitions < 1:
        raise ValueError(f"transitions must be at least 1, got {transitions}")
    if settings.driver_noise < 0:
        raise ValueError(f"driver_noise is a standard deviation, >= 0; got {settings.driver_noise}")
    # checked here, when called, not at the generator's first step: before a caller opens any file
    return _drive(env, expert, transitions, settings, progress, desc or f"{env.task} expert")


@dataclass
class ExpertRollout:
    """The expert's actions over a budget of steps on the state env, row for row as a demonstration set has them."""

    task: str
    actions: np.ndarray  # (N, action_dim) float32, the expert's a_t, clipped to the action bounds
    prev_actions: np.ndarray  # a_{t-1}, zero where an episode starts (as in the demonstrations)
    episode_starts: np.ndarray  # (N,) bool
    episode_returns: list[float]  # per episode (the last one cut where the budget ends)
    episode_lengths: list[int]


def expert_rollout(expert: Expert, transitions: int, settings: MujocoSettings | None = None,
                   progress: bool = False) -> ExpertRollout:
    """The actions the demonstrations of ``transitions`` rows would hold, without rendering a frame.

    The expert drives the state env through the demonstrations' own loop
    (:func:`drive_expert`, with ``settings``: the active preset's
    when None), so the actions are a collection's, row for row (tested). Rendering is the
    slow part of a collection (Humanoid: about 20 ms a frame here); the paper's Table 1
    statistic needs the actions only, so
    :func:`copycat_lite.analysis.action_change.action_change_fractions` takes this in place of a set.
    """
    from ..worlds.mujoco_image import MujocoImageEnv

    env = MujocoImageEnv(expert.task, frames=False)
    actions, starts, returns, lengths = [], [], [], []
    for step in drive_expert(env, expert, transitions, settings or mujoco_settings(), progress=progress):
        actions.append(step.action)
        starts.append(step.t == 0)
        if step.episode_end is not None:
            returns.append(round(step.episode_return, 2))
            lengths.append(step.t + 1)
    env.close()
    actions_arr, starts_arr = np.asarray(actions, np.float32), np.asarray(starts, bool)
    return ExpertRollout(expert.task, actions_arr, with_previous_actions(actions_arr, starts_arr), starts_arr,
                         returns, lengths)


def _drive(env, expert: Expert, transitions: int, settings: MujocoSettings, progress: bool,
           desc: str) -> Iterator[DrivenStep]:
    if settings.stochastic_driver:
        import torch  # sb3 samples the expert's actions from torch's global generator

        torch.manual_seed(settings.demo_seed)
    noise = np.random.default_rng(settings.demo_seed)
    low, high = env.action_space.low, env.action_space.high
    cap = settings.demo_episode_steps or np.iinfo(np.int64).max
    rows, episode = 0, 0
    with tqdm(total=transitions, desc=desc, disable=not progress) as bar:
        while rows < transitions:
            frame, info = env.reset(seed=settings.demo_seed + episode)
            t, total = 0, 0.0
            while True:
                action = expert.act(info["state"], deterministic=settings.deterministic_expert)
                executed = expert.act(info["state"], deterministic=False) if settings.stochastic_driver else action
                if settings.driver_noise:
                    executed = np.clip(executed + noise.normal(0.0, settings.driver_noise, executed.shape), low, high
                                       ).astype(np.float32)
                next_frame, reward, terminated, truncated, next_info = env.step(executed)
                rows, total = rows + 1, total + reward
                end = ("terminated" if terminated else "truncated" if truncated
                       else "cut_by_episode_steps" if t + 1 >= cap else "cut_by_budget" if rows >= transitions
                       else None)
                bar.update(1)
                yield DrivenStep(frame, info, action, executed, reward, t, episode, end, total)
                if end is not None:
                    break
                frame, info, t = next_frame, next_info, t + 1
            episode += 1


def collect_mujoco_demonstrations(task: str, settings: MujocoSettings, expert: Expert, path: Path,
                                  progress: bool = True) -> Demonstrations:
    """Run ``expert`` on ``task`` until ``settings.transitions(task)`` transitions are recorded.

    The drive is :func:`drive_expert`'s (its seeds, budget cut and DART-style driver noise).
    Each row holds the frame o_t the expert's state s_t was rendered to, the expert's a_t
    (clipped to the action bounds), the action executed, and s_t, qpos, qvel and the reward r_t.
    """
    from ..worlds.mujoco_image import MujocoImageEnv

    n = settings.transitions(task)
    config = demo_config(task, settings, expert)
    env = MujocoImageEnv(task, image_size=settings.image_size)
    state_specs = {
        "state": (env.state_space.shape, "<f4"),
        "qpos": ((env.mj_model.nq,), "<f4"),
        "qvel": ((env.mj_model.nv,), "<f4"),
        "reward": ((), "<f4"),
        "executed_action": (env.action_space.shape, "<f4"),
    }
    meta = {"world": MUJOCO_WORLD, "task": task, "config": config, "config_hash": config_hash(config)}
    started = time.perf_counter()
    episode_returns, episode_lengths = [], []
    outcomes = {"terminated": 0, "truncated": 0, "cut_by_budget": 0, "cut_by_episode_steps": 0}
    with DemonstrationWriter(path, n, env.observation_space.shape, env.action_space.shape[0], state_specs, meta) as writer:
        for step in drive_expert(env, expert, n, settings, progress, desc=f"collecting {task} demonstrations"):
            writer.append(step.frame, step.action, step.t, step.episode,
                          {**{k: step.info[k] for k in ("state", "qpos", "qvel")},
                           "reward": step.reward, "executed_action": step.executed})
            if step.episode_end is not None:
                outcomes[step.episode_end] += 1
                episode_returns.append(round(step.episode_return, 2))
                episode_lengths.append(step.t + 1)
        writer.meta["collection"] = {
            "episodes": len(episode_lengths),
            "episode_returns": episode_returns,
            "episode_lengths": episode_lengths,
            "outcomes": outcomes,
            "wall_s": round(time.perf_counter() - started, 1),
            "process_peak_rss_mb": process_peak_rss_mb(),  # the collecting process's peak so far
        }
        writer.finish()
    env.close()
    return load_demonstrations(path, expect={"world": MUJOCO_WORLD, "config_hash": meta["config_hash"]}, verify=False)


def mujoco_demonstrations(task: str, settings: MujocoSettings | None = None, progress: bool = True,
                          verbose: bool = True) -> Demonstrations:
    """The preset's demonstrations of ``task``: from the cache if there, else collected (and cached)."""
    from ..experts.policy import load_expert

    settings = settings or mujoco_settings()
    expert = load_expert(task)
    config = demo_config(task, settings, expert)
    path = demo_path(config)
    expect = {"world": MUJOCO_WORLD, "task": task, "config_hash": config_hash(config)}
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
