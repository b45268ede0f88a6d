"""MuJoCo experts: TRPO on the full state (the paper's expert), trained, saved, checked and loaded.

The paper collects its MuJoCo-Image demonstrations with TRPO agents that see the
simulator's state vector (Sec. 5.1). This module trains one such agent per task
with sb3-contrib's ``TRPO``, observation and reward normalisation (``VecNormalize``)
and hyper-parameters in the spirit of rl-baselines3-zoo's MuJoCo TRPO settings.
Training keeps the best checkpoint by periodic evaluation (sb3's ``EvalCallback``),
stops early when evaluation stops improving, then evaluates that checkpoint on
fresh episodes and writes, under ``data/experts/``:

* ``<task>.zip`` - the policy, sb3's own ``save`` format (tens of KB);
* ``<task>.vecnormalize.pkl`` - the observation statistics the policy expects;
* ``<task>.json`` - how it was made (command, seed, steps, wall time, package
  versions, machine) and its measured return over at least 20 episodes.

Make one with ``python -m copycat_lite experts train Hopper-v5`` (about 10 minutes
per million steps on one core of a recent CPU); a run stopped by hand or by a machine's
end continues with ``--resume``. ``load_expert(task)`` refuses a missing or
mismatched expert with one :class:`ExpertFileError` that names that command.
Taught in ``notebooks/03_mujoco_image.ipynb``.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import signal
import threading
import time
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from ..paths import DATA_DIR, cache_dir, repo_relative
from ..presets import ALL_TASKS
from ..seeding import EXPERT_EVAL_SEED

EXPERTS_DIR = DATA_DIR / "experts"
# a training run longer than one machine's life (Humanoid) keeps its resumable state here, committed between
# sessions (`experts train TASK --work-dir data/experts/unfinished`), until it is published beside the others
UNFINISHED_DIR = EXPERTS_DIR / "unfinished"
EXPERT_FORMAT_VERSION = 1
# How a deterministic expert action is computed; every demonstration set's cache key names it.
# "exact-sum-1": the policy network's forward pass with every dot product summed exactly (below), the
# same bits on any CPU. Before it, sb3's own torch forward pass gave other bits on another CPU (its
# matrix products and tanh take AVX-512 or AVX2 paths), and a chaotic rollout diverged from there.
EXPERT_INFERENCE = "exact-sum-1"
MIN_EVAL_EPISODES = 20

# rl-baselines3-zoo's MuJoCo TRPO settings (normalised observations and rewards,
# 2 envs, 1024 steps per env per update, 20 critic updates, lr 1e-3, 64x64 MLPs).
ZOO_MUJOCO_TRPO = {
    "n_envs": 2,
    "n_steps": 1024,
    "batch_size": 128,
    "gamma": 0.99,
    "gae_lambda": 0.95,
    "sub_sampling_factor": 1,
    "cg_max_steps": 25,
    "cg_damping": 0.1,
    "n_critic_updates": 20,
    "learning_rate": 1e-3,
}

# Steps of training per task (an upper bound: training stops early once evaluation plateaus).
DEFAULT_STEPS = {
    "Hopper-v5": 1_000_000,
    "Walker2d-v5": 1_000_000,
    "HalfCheetah-v5": 1_000_000,
    "Ant-v5": 2_000_000,
    "Reacher-v5": 500_000,
    "Humanoid-v5": 5_000_000,
}

# The TRPO seed of each committed expert (0 where not named). On HalfCheetah the seed decides the
# gait: seeds 0 (400k steps) and 1 (ended by hand after 200k) learned to run on their backs, a well-known
# local optimum of this task, while seed 2 runs upright (notebook 03; data/experts/archive/ keeps
# both, the first for the records made with it).
DEFAULT_SEEDS = {"HalfCheetah-v5": 2}


def default_seed(task: str) -> int:
    return DEFAULT_SEEDS.get(task, 0)


PACKAGES = ("stable-baselines3", "sb3-contrib", "gymnasium", "mujoco", "torch", "numpy")


class ExpertFileError(FileNotFoundError):
    """A missing, corrupt or mismatched expert file."""


def train_command(task: str) -> str:
    """The command that makes ``task``'s expert: resuming the run kept in :data:`UNFINISHED_DIR`, if one is."""
    run = unfinished_run(task)
    if run is None:
        return f"python -m copycat_lite experts train {task}"
    return (f"python -m copycat_lite experts train {task} --work-dir {repo_relative(UNFINISHED_DIR)} --resume "
            f"(it has trained {run['num_timesteps']:,} of {run['total_timesteps']:,} steps)")


def unfinished_run(task: str, seed: int | None = None) -> dict | None:
    """The committed state of ``task``'s training run that spans sessions (``--work-dir data/experts/unfinished``),
    as its ``progress.json`` has it, with ``work_dir``; None if there is none."""
    work_dir = run_dir(task, seed, UNFINISHED_DIR)
    path = work_dir / "progress.json"
    if not path.exists():
        return None
    try:
        progress = json.loads(path.read_text())
        if not {"num_timesteps", "total_timesteps"} <= progress.keys():
            raise ValueError("no step counts")
    except (OSError, ValueError, AttributeError) as error:
        raise ExpertFileError(f"{path} is not a training run's progress ({error}): restore it with "
                              f"`git checkout -- {repo_relative(work_dir)}`, or remove that folder to start {task} anew")
    return {**progress, "work_dir": work_dir}


def expert_paths(task: str, root: Path | None = None) -> dict[str, Path]:
    root = EXPERTS_DIR if root is None else Path(root)
    return {"model": root / f"{task}.zip", "vecnormalize": root / f"{task}.vecnormalize.pkl", "info": root / f"{task}.json"}


def package_versions() -> dict[str, str]:
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def file_digest(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _write_info(path: Path, info: dict) -> None:
    """Write an expert's JSON atomically (a reader sees the old file or the new one, never half)."""
    tmp = path.with_suffix(".json.partial")
    tmp.write_text(json.dumps(info, indent=2) + "\n")
    os.replace(tmp, path)


def _check_task(task: str) -> str:
    if task not in ALL_TASKS:
        raise ValueError(f"unknown MuJoCo task {task!r}; choose one of {', '.join(ALL_TASKS)}")
    return task


# -- the expert a collector or an analysis uses -------------------------------

@dataclass
class Expert:
    """A trained TRPO policy with its observation normalisation: state in, action out."""

    task: str
    model: Any  # sb3_contrib.TRPO
    normalizer: Any  # stable_baselines3 VecNormalize (evaluation mode)
    info: dict = field(default_factory=dict)
    _layers: list | None = field(default=None, init=False, repr=False, compare=False)

    def act(self, state: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """The expert's action for one state vector (or a batch), clipped to the action bounds.

        The deterministic action is the policy's mean, computed by :func:`exact_mean_action`: the
        same bits on any x86-64 CPU (with the same C library), so a collection made again elsewhere
        is the same collection. A sampled action (``deterministic=False``, the ``stochastic_driver``
        variant) comes from sb3's own ``predict`` and its torch generator: not CPU-independent.
        """
        state = np.asarray(state, np.float32)
        batch = state.ndim == 2
        obs = self.normalizer.normalize_obs(state if batch else state[None])
        if deterministic:
            obs = np.asarray(obs, np.float32)
            action = np.stack([exact_mean_action(self.layers, row) for row in obs]) if len(obs) else (
                np.zeros((0, self.model.action_space.shape[0]), np.float32))
        else:
            action, _ = self.model.predict(obs, deterministic=False)
        space = self.model.action_space
        action = np.clip(action, space.low, space.high).astype(np.float32)
        return action if batch else action[0]

    @property
    def layers(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The policy network as (weight, bias) pairs in float64, read once from the sb3 model."""
        if self._layers is None:
            self._layers = policy_layers(self.model.policy, self.task)
        return self._layers

    @property
    def measured_return(self) -> tuple[float, float, int]:
        """(mean, std, episodes) of the recorded evaluation in the expert's JSON."""
        ev = self.info["evaluation"]
        return ev["mean_return"], ev["std_return"], ev["episodes"]


def policy_layers(policy: Any, task: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """An sb3 ``MlpPolicy``'s path from state to mean action, as (weight, bias) pairs in float64.

    The path is ``mlp_extractor.policy_net`` (Linear and Tanh, alternating) then ``action_net``
    (Linear): the deterministic action of a Gaussian policy. Anything else (another activation,
    a squashed or non-Gaussian policy, a features extractor that is not a flatten) is refused.
    """
    import torch
    from stable_baselines3.common.distributions import DiagGaussianDistribution
    from stable_baselines3.common.torch_layers import FlattenExtractor

    modules = [*policy.mlp_extractor.policy_net, policy.action_net]
    kinds = ["Linear" if isinstance(m, torch.nn.Linear) else "Tanh" if isinstance(m, torch.nn.Tanh) else type(m).__name__
             for m in modules]
    expected = ["Linear", "Tanh"] * ((len(modules) - 1) // 2) + ["Linear"]
    if (kinds != expected or not isinstance(policy.action_dist, DiagGaussianDistribution) or policy.squash_output
            or not isinstance(policy.features_extractor, FlattenExtractor)):
        raise ExpertFileError(f"The expert for {task} is not a Gaussian MLP of Linear and Tanh layers ({' > '.join(kinds)}); "
                              f"its exact forward pass ({EXPERT_INFERENCE}) reads only that kind. Make one with: {train_command(task)}")
    return [(m.weight.detach().cpu().double().numpy(), m.bias.detach().cpu().double().numpy())
            for m in modules if isinstance(m, torch.nn.Linear)]


def exact_mean_action(layers: list[tuple[np.ndarray, np.ndarray]], obs: np.ndarray) -> np.ndarray:
    """The mean action of a Tanh MLP for one float32 observation, the same bits on every CPU.

    Weights and activations are float32 numbers, so each product is exact in float64 (24 + 24
    bits of mantissa fit in 53); ``math.fsum`` then rounds each neuron's sum of products and bias
    once, whatever the order; ``math.tanh`` is the C library's (glibc picks its variant by CPU
    feature, FMA or not, and every CPU with AVX2 has FMA); every layer's output is rounded to float32,
    as the torch network rounds it. No sum depends on vector width or summation order, the two things
    that made sb3's forward pass give other bits on another CPU. The result agrees with sb3's float32
    forward pass to about 1e-6. ``benchmarks/collection_digests.py`` checks a machine against the
    others recorded.
    """
    h = np.asarray(obs, np.float32).astype(np.float64)
    for k, (weight, bias) in enumerate(layers):
        products = weight * h  # exact
        z = [math.fsum((*row, b)) for row, b in zip(products, bias)]
        h = np.array([math.tanh(v) for v in z] if k < len(layers) - 1 else z, np.float64)
        h = h.astype(np.float32).astype(np.float64)
    return h.astype(np.float32)


def read_expert_info(task: str, root: Path | None = None) -> dict:
    """The JSON written next to an expert, validated; raises :class:`ExpertFileError`."""
    _check_task(task)
    paths = expert_paths(task, root)
    remedy = f"Make it with: {train_command(task)}"
    missing = [str(p) for p in paths.values() if not p.exists()]
    if missing:
        raise ExpertFileError(f"No trained expert for {task}: missing {', '.join(missing)}. {remedy}")
    try:
        info = json.loads(paths["info"].read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ExpertFileError(f"{paths['info']} is not valid JSON ({err}). {remedy}") from None
    problems = []
    if not isinstance(info, dict):
        raise ExpertFileError(f"{paths['info']} does not hold a JSON object. {remedy}")
    if info.get("format_version") != EXPERT_FORMAT_VERSION:
        problems.append(f"format_version is {info.get('format_version')!r}, this package reads {EXPERT_FORMAT_VERSION}")
    if not isinstance(info.get("evaluation"), dict):
        problems.append("it has no recorded evaluation (training was interrupted before the final evaluation)")
    if info.get("task") != task:
        problems.append(f"it was trained on {info.get('task')!r}, not {task!r}")
    for kind in ("model", "vecnormalize"):
        want = info.get("files", {}).get(kind, {}).get("sha256")
        if want != file_digest(paths[kind]):
            problems.append(f"{paths[kind].name} does not match the sha256 recorded in {paths['info'].name}")
    if problems:
        raise ExpertFileError(f"Expert for {task} in {paths['info'].parent} is mismatched: {'; '.join(problems)}. {remedy}")
    return info


def load_expert(task: str, root: Path | None = None) -> Expert:
    """Load the committed TRPO expert of ``task`` (sb3's own ``load``), after checking its files."""
    import gymnasium as gym
    from sb3_contrib import TRPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    info = read_expert_info(task, root)
    paths = expert_paths(task, root)
    remedy = f"Make it again with: {train_command(task)}"
    venv = DummyVecEnv([lambda: gym.make(task)])
    try:
        model = TRPO.load(paths["model"], device="cpu")
        normalizer = VecNormalize.load(str(paths["vecnormalize"]), venv)
    except Exception as err:  # sb3 raises many kinds here (zip, pickle, space mismatch)
        raise ExpertFileError(f"Could not load the expert for {task} ({type(err).__name__}: {err}). {remedy}") from None
    finally:
        venv.close()
    normalizer.training = False
    normalizer.norm_reward = False
    if model.observation_space.shape != venv.observation_space.shape or model.action_space.shape != venv.action_space.shape:
        raise ExpertFileError(
            f"Expert for {task} expects observations {model.observation_space.shape} and actions "
            f"{model.action_space.shape}, but {task} has {venv.observation_space.shape} and {venv.action_space.shape}. {remedy}"
        )
    return Expert(task=task, model=model, normalizer=normalizer, info=info)


# The planar tasks' torso pitch is qpos[2] (the "rooty" hinge). Hopper and Walker2d end an episode
# once the torso tilts too far, but HalfCheetah never ends early, and TRPO often finds a gait on its
# back there (a known local optimum): how much of the time the torso is upright says which gait an
# expert learned, where the return alone does not.
PITCH_QPOS_INDEX = {"Hopper-v5": 2, "Walker2d-v5": 2, "HalfCheetah-v5": 2}


def is_upright(pitch: np.ndarray | float) -> np.ndarray:
    """True where a torso pitch (radians, any number of turns) is within a quarter turn of level."""
    wrapped = (np.asarray(pitch, np.float64) + np.pi) % (2 * np.pi) - np.pi
    return np.abs(wrapped) < np.pi / 2


def evaluate_expert(expert: Expert, episodes: int, seed: int = EXPERT_EVAL_SEED, deterministic: bool = True,
                    progress: bool = True) -> dict[str, list]:
    """Run ``expert`` on the state env for ``episodes`` episodes (env seeds ``seed, seed+1, ...``).

    For the planar tasks the result also holds ``upright_share``: per episode, the share of
    steps whose torso is within a quarter turn of level (see :func:`is_upright`).
    """
    import gymnasium as gym
    from tqdm.auto import tqdm

    env = gym.make(expert.task)
    pitch_index = PITCH_QPOS_INDEX.get(expert.task)
    returns, lengths, upright = [], [], []
    for k in tqdm(range(episodes), desc=f"evaluating {expert.task} expert", disable=not progress):
        state, _ = env.reset(seed=seed + k)
        total, steps, done, pitches = 0.0, 0, False, []
        while not done:
            state, reward, terminated, truncated, _ = env.step(expert.act(state, deterministic))
            total, steps, done = total + float(reward), steps + 1, terminated or truncated
            if pitch_index is not None:
                pitches.append(float(env.unwrapped.data.qpos[pitch_index]))
        returns.append(total)
        lengths.append(steps)
        if pitch_index is not None:
            upright.append(float(is_upright(np.asarray(pitches)).mean()))
    env.close()
    result = {"returns": returns, "lengths": lengths, "seeds": [seed + k for k in range(episodes)]}
    if pitch_index is not None:
        result["upright_share"] = upright
    return result


# -- training -----------------------------------------------------------------

def run_dir(task: str, seed: int | None = None, root: Path | None = None) -> Path:
    """The folder a training run keeps its state in between evaluations, ``<root>/<task>-seed<seed>``:
    under the cache unless ``root`` is given (``--work-dir``); ``seed`` defaults to the task's."""
    root = cache_dir() / "experts" if root is None else Path(root)
    return root / f"{task}-seed{default_seed(task) if seed is None else seed}"


def train_expert(
    task: str,
    total_timesteps: int | None = None,
    seed: int | None = None,
    eval_every: int = 50_000,
    eval_episodes_during_training: int = 5,
    patience_evals: int = 8,
    final_eval_episodes: int = 30,
    out_dir: Path | None = None,
    work_dir: Path | None = None,
    command: str | None = None,
    verbose: int = 1,
    resume: bool = False,
) -> dict:
    """Train a TRPO expert on ``task``'s state, keep the best checkpoint, evaluate it, write its files.

    Evaluation during training (every ``eval_every`` steps, ``eval_episodes_during_training``
    deterministic episodes) picks the checkpoint; training stops early after
    ``patience_evals`` evaluations without a new best. The chosen checkpoint is then
    evaluated afresh on ``final_eval_episodes`` episodes with unseen seeds: that is the
    return the JSON reports.

    After every evaluation the run also keeps its latest state in ``work_dir`` (policy, value
    function and optimiser, observation statistics, the evaluation log and the early-stopping
    count). ``resume=True`` continues a run stopped by hand or by a machine's end from there,
    up to its budget or a larger ``total_timesteps`` (a task like Humanoid needs several sessions): its training
    curve, best checkpoint, patience and wall time carry on. Evaluations fall inside a rollout,
    so the unfinished rollout (under ``n_envs * n_steps`` = 2,048 steps) is dropped, and the
    environments are re-seeded at the resume point: a resumed run is not bit-identical to an
    uninterrupted one. The JSON says how many times it was resumed. SIGTERM stops a run as
    Ctrl-C does (the best checkpoint so far is evaluated and published).
    """
    import torch
    from sb3_contrib import TRPO
    from stable_baselines3.common.callbacks import BaseCallback, EvalCallback, StopTrainingOnNoModelImprovement
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    from ..records import git_commit, now_iso

    _check_task(task)
    seed = default_seed(task) if seed is None else seed
    if final_eval_episodes < MIN_EVAL_EPISODES:
        raise ValueError(f"final_eval_episodes must be at least {MIN_EVAL_EPISODES}, got {final_eval_episodes}")
    torch.set_num_threads(1)
    total_timesteps_asked, total_timesteps = total_timesteps, int(total_timesteps or DEFAULT_STEPS[task])
    hyper = dict(ZOO_MUJOCO_TRPO)
    n_envs = hyper.pop("n_envs")
    out_dir = EXPERTS_DIR if out_dir is None else Path(out_dir)
    explicit_work_dir = work_dir is not None
    work_dir = run_dir(task, seed) if work_dir is None else Path(work_dir)
    last = {"model": work_dir / "last_model.zip", "vecnormalize": work_dir / "last_vecnormalize.pkl",
            "progress": work_dir / "progress.json"}
    t0 = time.perf_counter()
    if resume:
        missing = [str(p) for p in last.values() if not p.exists()]
        if missing:
            raise ExpertFileError(f"nothing to resume for {task} (seed {seed}): missing {', '.join(missing)}. "
                                  f"Start it anew with: {train_command(task)}")
        progress = json.loads(last["progress"].read_text())
        if total_timesteps_asked is None:
            total_timesteps = progress["total_timesteps"]  # the budget it was started with
        if total_timesteps <= progress["num_timesteps"]:
            raise ValueError(f"the {task} run to resume has trained {progress['num_timesteps']} steps already; "
                             f"give a larger budget (--steps) to train on")
        progress["total_timesteps"] = total_timesteps
    else:
        if explicit_work_dir and work_dir.exists() and any(work_dir.iterdir()):
            # the cache's folder is the cache's to clear; a folder the caller named may hold a run kept on purpose
            raise ExpertFileError(f"{work_dir} is not empty: continue the run it holds with --resume, "
                                  f"or remove the folder to start {task} anew")
        if work_dir.exists() and any(work_dir.iterdir()):
            # the cache's folder: the earlier run's state moves aside (it could still be resumed by hand), never deleted
            # unseen; only the one before it is dropped
            previous = work_dir.with_name(work_dir.name + "-previous")
            shutil.rmtree(previous, ignore_errors=True)
            work_dir.rename(previous)
            print(f"starting {task} anew: the earlier run's state in {work_dir} is moved to {previous} "
                  f"(--resume would have continued it)")
        work_dir.mkdir(parents=True, exist_ok=True)
        progress = {"started": now_iso(), "git_commit": git_commit(), "seed": seed, "total_timesteps": total_timesteps,
                    "num_timesteps": 0,
                    "train_wall_s": 0.0, "evaluations": 0, "no_improvement_evals": 0, "resumed": 0}
        (work_dir / "started.json").write_text(json.dumps({"started": progress["started"], "unix_time": time.time(),
                                                           "seed": seed, "total_timesteps": total_timesteps}))
    started, evals_done, wall_before = progress["started"], progress["evaluations"], progress["train_wall_s"]
    # resumed: new env seeds (the episodes after the resume point are not the ones before it)
    env_seed = seed + 7919 * evals_done
    train_env = make_vec_env(task, n_envs=n_envs, seed=env_seed)
    train_env = (VecNormalize.load(str(last["vecnormalize"]), train_env) if resume
                 else VecNormalize(train_env, gamma=hyper["gamma"]))
    eval_env = VecNormalize(make_vec_env(task, n_envs=1, seed=seed + 1000 + evals_done), training=False,
                            norm_reward=False)

    class SaveNormalizerOnBest(BaseCallback):
        """Saves the observation statistics together with each new best policy."""

        def _on_step(self) -> bool:
            self.model.get_vec_normalize_env().save(str(work_dir / "best_vecnormalize.pkl"))
            return True

    class StopOrKeepLast(StopTrainingOnNoModelImprovement):
        """sb3's early stop after each evaluation, then the run's latest state, so it can be resumed."""

        def _on_step(self) -> bool:
            keep_going = super()._on_step()
            self.model.save(str(last["model"]))
            self.model.get_vec_normalize_env().save(str(last["vecnormalize"]))
            progress.update(num_timesteps=int(self.model.num_timesteps), evaluations=self.n_calls,
                            no_improvement_evals=self.no_improvement_evals,
                            train_wall_s=round(wall_before + time.perf_counter() - t0, 1))
            tmp = last["progress"].with_suffix(".partial")
            tmp.write_text(json.dumps(progress))
            os.replace(tmp, last["progress"])
            return keep_going

    on_best = SaveNormalizerOnBest()
    stopper = StopOrKeepLast(patience_evals, min_evals=patience_evals, verbose=verbose)
    evaluator = EvalCallback(
        eval_env,
        callback_on_new_best=on_best,
        callback_after_eval=stopper,
        n_eval_episodes=eval_episodes_during_training,
        eval_freq=max(eval_every // n_envs, 1),
        best_model_save_path=str(work_dir),
        log_path=str(work_dir),
        deterministic=True,
        verbose=verbose,
    )
    if resume:
        model = TRPO.load(str(last["model"]), env=train_env, device="cpu")
        log = np.load(work_dir / "evaluations.npz")  # the curve so far continues in the same file
        evaluator.evaluations_timesteps = log["timesteps"].tolist()
        evaluator.evaluations_results = log["results"].tolist()
        evaluator.evaluations_length = log["ep_lengths"].tolist()
        evaluator.best_mean_reward = float(log["results"].mean(axis=1).max())
        stopper.last_best_mean_reward = evaluator.best_mean_reward
        stopper.no_improvement_evals = progress["no_improvement_evals"]
        stopper.n_calls = evals_done  # evaluations so far: the patience and the count carry on
        progress["resumed"] += 1
    else:
        model = TRPO("MlpPolicy", train_env, seed=seed, device="cpu", verbose=0, **hyper)
    stopped = None
    # SIGTERM (a background run's `kill`) stops it as Ctrl-C does: the best checkpoint so far is published
    previous = signal.signal(signal.SIGTERM, _raise_interrupt) if threading.current_thread() is threading.main_thread() \
        else None
    try:
        model.learn(total_timesteps=total_timesteps - int(model.num_timesteps), callback=evaluator,
                    progress_bar=False, reset_num_timesteps=not resume)
    except KeyboardInterrupt:  # Ctrl-C keeps the best checkpoint so far and still evaluates it
        stopped = "interrupted by hand (Ctrl-C or SIGTERM); the best checkpoint so far was kept"
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    steps_trained = int(model.num_timesteps)
    train_wall = wall_before + time.perf_counter() - t0
    train_env.close()
    eval_env.close()
    if not (work_dir / "best_model.zip").exists():  # no evaluation ran (a tiny budget): the final policy is the expert
        model.save(work_dir / "best_model.zip")
        model.get_vec_normalize_env().save(str(work_dir / "best_vecnormalize.pkl"))
    if stopped is None:
        stopped = ("budget reached" if steps_trained >= total_timesteps else
                   f"early stop: {patience_evals} evaluations without a new best")
    if progress["resumed"]:
        stopped += f" (resumed {progress['resumed']} time(s) from the state kept after an evaluation)"
    return publish_expert(
        task, work_dir, out_dir, seed=seed, total_timesteps=total_timesteps, steps_trained=steps_trained,
        train_wall_s=train_wall, started=started, stopped=stopped, command=command, commit=progress.get("git_commit"),
        selection_rule=_selection_rule(eval_episodes_during_training, eval_every, patience_evals),
        final_eval_episodes=final_eval_episodes, verbose=verbose,
    )


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


def _selection_rule(episodes: int, every: int, patience: int) -> str:
    return (f"best mean return of {episodes} deterministic episodes, evaluated every {every} steps "
            f"(sb3 EvalCallback); stop after {patience} evaluations without improvement")


def publish_expert(task: str, work_dir: Path, out_dir: Path | None, *, seed: int, total_timesteps: int,
                   steps_trained: int | None, train_wall_s: float, started: str, stopped: str, command: str | None,
                   selection_rule: str, final_eval_episodes: int = 30, verbose: int = 1,
                   commit: str | None = None) -> dict:
    """Evaluate the best checkpoint in ``work_dir`` on fresh episodes and write the expert's three files.

    Used at the end of :func:`train_expert`, and by ``python -m copycat_lite experts finalize``
    for a training run that was stopped before it could do this itself.
    """
    from ..records import git_commit, machine_description

    t_publish = time.perf_counter()
    work_dir = Path(work_dir)
    out_dir = EXPERTS_DIR if out_dir is None else Path(out_dir)
    staged = {"model": work_dir / "best_model.zip", "vecnormalize": work_dir / "best_vecnormalize.pkl"}
    missing = [str(p) for p in staged.values() if not p.exists()]
    if missing:
        raise ExpertFileError(f"no checkpoint to publish: missing {', '.join(missing)}. Train with: {train_command(task)}")
    curve = np.load(work_dir / "evaluations.npz") if (work_dir / "evaluations.npz").exists() else None
    curve_steps = curve["timesteps"].tolist() if curve is not None else []
    curve_mean = curve["results"].mean(axis=1) if curve is not None else np.array([])
    # EvalCallback keeps a new best only when the mean return is strictly higher: the first maximum.
    best_step = int(curve_steps[int(np.argmax(curve_mean))]) if curve_steps else int(steps_trained or 0)
    steps_trained = int(steps_trained if steps_trained is not None else (curve_steps[-1] if curve_steps else 0))
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = expert_paths(task, out_dir)
    info = {
        "format_version": EXPERT_FORMAT_VERSION,
        "task": task,
        "algorithm": "TRPO (sb3-contrib), MlpPolicy 64x64 tanh, VecNormalize(obs, reward)",
        "hyperparameters": {**ZOO_MUJOCO_TRPO, "seed": seed, "total_timesteps_budget": int(total_timesteps)},
        "selection": {
            "rule": selection_rule,
            "stopped": stopped,
            "best_step": best_step,
            "steps_trained": steps_trained,
            "curve_steps": curve_steps,
            "curve_mean_return": curve_mean.round(1).tolist(),
        },
        "files": {kind: {"name": paths[kind].name, "sha256": file_digest(p), "bytes": p.stat().st_size}
                  for kind, p in staged.items()},
    }
    for kind, p in staged.items():
        shutil.copyfile(p, paths[kind])
    _write_info(paths["info"], {**info, "evaluation": None})  # until the evaluation is in, read_expert_info refuses it

    expert = _load_unchecked(task, out_dir, info)
    t_eval = time.perf_counter()
    result = evaluate_expert(expert, final_eval_episodes, progress=verbose > 1)
    returns = np.asarray(result["returns"])
    info["evaluation"] = {
        "episodes": final_eval_episodes,
        "deterministic": True,
        "mean_return": round(float(returns.mean()), 1),
        "std_return": round(float(returns.std(ddof=1)), 1),
        "min_return": round(float(returns.min()), 1),
        "max_return": round(float(returns.max()), 1),
        "mean_length": round(float(np.mean(result["lengths"])), 1),
        "returns": [round(r, 2) for r in result["returns"]],
        "lengths": result["lengths"],
        "seeds": f"{EXPERT_EVAL_SEED}..{EXPERT_EVAL_SEED + final_eval_episodes - 1}",
        "wall_s": round(time.perf_counter() - t_eval, 1),
    }
    if "upright_share" in result:
        info["evaluation"]["upright_share"] = round(float(np.mean(result["upright_share"])), 3)
    info["provenance"] = {
        "command": command or train_command(task),
        "git_commit": commit or git_commit(),  # the code the training started from, where known
        "started": started,
        "train_wall_s": round(train_wall_s, 1),
        "steps_per_s": round(steps_trained / train_wall_s, 1) if train_wall_s > 0 else None,
        "publish_wall_s": round(time.perf_counter() - t_publish, 1),
        "packages": package_versions(),
        "machine": machine_description(),
        "niceness": os.nice(0) if hasattr(os, "nice") else None,
        "omp_num_threads": os.environ.get("OMP_NUM_THREADS"),
    }
    _write_info(paths["info"], info)
    return info


def add_upright_share(task: str, root: Path | None = None) -> float:
    """Measure a published expert's ``upright_share`` on its recorded evaluation and add it to its JSON.

    For experts published before the share was measured. The recorded episodes are re-run
    (same seeds, deterministic). They are not bit-identical on another machine (measured: the
    HalfCheetah expert's first three episodes 1536/1498/1577 here against 1591/1513/1553 recorded,
    same package versions), so the check is on the mean: it must lie within three standard errors
    of the recorded mean, else the files are left untouched and :class:`ExpertFileError` says so.
    The re-run's mean return is written beside the share.
    """
    from ..records import git_commit, now_iso

    if task not in PITCH_QPOS_INDEX:
        raise ValueError(f"upright_share is measured for the planar tasks only ({', '.join(PITCH_QPOS_INDEX)}), not {task}")
    expert = load_expert(task, root)
    ev = expert.info["evaluation"]
    first_seed = int(str(ev["seeds"]).split("..")[0])
    result = evaluate_expert(expert, ev["episodes"], seed=first_seed, progress=False)
    rerun_mean = float(np.mean(result["returns"]))
    tolerance = 3 * ev["std_return"] / np.sqrt(ev["episodes"])
    if abs(rerun_mean - ev["mean_return"]) > tolerance:
        raise ExpertFileError(f"re-running {task}'s recorded evaluation gave mean return {rerun_mean:.1f}, not "
                              f"{ev['mean_return']} (± {tolerance:.1f}) as its JSON records: these are not the files it "
                              f"describes; nothing was written. Re-make the expert with: {train_command(task)}")
    share = round(float(np.mean(result["upright_share"])), 3)
    path = expert_paths(task, root)["info"]
    info = json.loads(path.read_text())
    info["evaluation"]["upright_share"] = share
    info["evaluation"]["upright_share_measured"] = {"on": now_iso(), "git_commit": git_commit(),
                                                    "mean_return_of_rerun": round(rerun_mean, 1)}
    _write_info(path, info)
    return share


def _load_unchecked(task: str, root: Path, info: dict) -> Expert:
    """Load freshly written files before their JSON is final (used only by :func:`train_expert`)."""
    import gymnasium as gym
    from sb3_contrib import TRPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    paths = expert_paths(task, root)
    venv = DummyVecEnv([lambda: gym.make(task)])
    normalizer = VecNormalize.load(str(paths["vecnormalize"]), venv)
    normalizer.training, normalizer.norm_reward = False, False
    return Expert(task=task, model=TRPO.load(paths["model"], device="cpu"), normalizer=normalizer, info=info)


def expert_table(tasks=ALL_TASKS, root: Path | None = None) -> list[dict]:
    """One row per task with a committed expert: measured return and how it was made."""
    rows = []
    for task in tasks:
        try:
            info = read_expert_info(task, root)
        except ExpertFileError:
            continue
        ev, prov = info["evaluation"], info["provenance"]
        rows.append({
            "task": task,
            "return_mean": ev["mean_return"],
            "return_std": ev["std_return"],
            "episodes": ev["episodes"],
            "mean_length": ev["mean_length"],
            "best_step": info["selection"]["best_step"],
            "steps_trained": info["selection"]["steps_trained"],
            "train_wall_s": prov["train_wall_s"],
            "upright_share": ev.get("upright_share"),  # None for non-planar tasks and experts published before it was measured
        })
    return rows
