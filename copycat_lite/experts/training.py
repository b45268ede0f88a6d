"""MuJoCo experts offline: train one with TRPO on the full state, publish it, finalize a stopped run.

The paper collects its MuJoCo-Image demonstrations with TRPO agents that see the
simulator's state vector (Sec. 5.1). This module trains one such agent per task
with sb3-contrib's ``TRPO``, observation and reward normalisation (``VecNormalize``)
and hyper-parameters in the spirit of rl-baselines3-zoo's MuJoCo TRPO settings.
Training keeps the best checkpoint by periodic evaluation (sb3's ``EvalCallback``),
stops early when evaluation stops improving, then evaluates that checkpoint on
fresh episodes and writes the expert's three files under ``data/experts/``
(:mod:`copycat_lite.experts.policy` reads them).

What a run is asked for (budget, seed, how the checkpoint is chosen) is one
:class:`TrainingSettings`; what it did (start, stop, wall time) is one :class:`TrainingRun`.
Make an expert with ``python -m copycat_lite experts train Hopper-v5`` (about 10 minutes
per million steps on one core of a recent CPU); a run stopped by hand or by a machine's
end continues with ``--resume``, or is published as it stands with ``experts finalize``.
Importing this module imports numpy only: stable-baselines3, sb3-contrib, torch and
MuJoCo load when a run starts.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import threading
import time
from dataclasses import dataclass, replace
from importlib import metadata
from pathlib import Path

import numpy as np

from ..seeding import EXPERT_EVAL_SEED
from .policy import (
    EXPERT_FORMAT_VERSION,
    PITCH_QPOS_INDEX,
    Expert,
    ExpertFileError,
    check_task,
    default_seed,
    evaluate_expert,
    expert_paths,
    experts_dir,
    file_digest,
    load_expert,
    run_dir,
    train_command,
)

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

PACKAGES = ("stable-baselines3", "sb3-contrib", "gymnasium", "mujoco", "torch", "numpy")


@dataclass(frozen=True)
class TrainingSettings:
    """What a training run is asked for: its budget and seed, and how its checkpoint is chosen and judged.

    ``total_timesteps`` is an upper bound (None: the task's :data:`DEFAULT_STEPS`, or a resumed run's
    own budget); ``seed`` None is the task's :func:`~copycat_lite.experts.policy.default_seed`. Every
    ``eval_every`` steps, ``eval_episodes_during_training`` deterministic episodes pick the checkpoint;
    training stops after ``patience_evals`` evaluations without a new best. The chosen checkpoint is
    then evaluated afresh on ``final_eval_episodes`` episodes with unseen seeds: that is the return
    the JSON reports.
    """

    total_timesteps: int | None = None
    seed: int | None = None
    eval_every: int = 50_000
    eval_episodes_during_training: int = 5
    patience_evals: int = 8
    final_eval_episodes: int = 30

    @property
    def selection_rule(self) -> str:
        """How the checkpoint is chosen, in the words the expert's JSON records."""
        return (f"best mean return of {self.eval_episodes_during_training} deterministic episodes, evaluated every "
                f"{self.eval_every} steps (sb3 EvalCallback); stop after {self.patience_evals} evaluations without "
                f"improvement")

    def for_task(self, task: str) -> TrainingSettings:
        """These settings with ``task``'s seed and budget where they are None."""
        return replace(self, seed=default_seed(task) if self.seed is None else self.seed,
                       total_timesteps=int(self.total_timesteps or DEFAULT_STEPS[task]))


@dataclass(frozen=True)
class TrainingRun:
    """What a training run did, as the published expert's JSON records it."""

    started: str  # ISO time the run started
    stopped: str  # why it stopped
    train_wall_s: float
    steps_trained: int | None = None  # None: the last evaluation's step
    command: str | None = None  # the command that trained it; None: train_command(task)
    commit: str | None = None  # the code the run started from; None: the checkout's when publishing


def package_versions() -> dict[str, str]:
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def _write_info(path: Path, info: dict) -> None:
    """Write an expert's JSON atomically (a reader sees the old file or the new one, never half)."""
    tmp = path.with_suffix(".json.partial")
    tmp.write_text(json.dumps(info, indent=2) + "\n")
    os.replace(tmp, path)


# -- training -----------------------------------------------------------------

def train_expert(task: str, settings: TrainingSettings = TrainingSettings(), *, out_dir: Path | None = None,
                 work_dir: Path | None = None, command: str | None = None, verbose: int = 1,
                 resume: bool = False) -> dict:
    """Train a TRPO expert on ``task``'s state, keep the best checkpoint, evaluate it, write its files.

    ``settings`` says the budget, the seed and how the checkpoint is chosen (:class:`TrainingSettings`);
    the files go to ``out_dir`` (default ``data/experts/``), the run's state to ``work_dir`` (default
    :func:`~copycat_lite.experts.policy.run_dir` in the cache).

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

    check_task(task)
    seed = default_seed(task) if settings.seed is None else settings.seed
    eval_every, patience_evals = settings.eval_every, settings.patience_evals
    eval_episodes_during_training = settings.eval_episodes_during_training
    final_eval_episodes = settings.final_eval_episodes
    if final_eval_episodes < MIN_EVAL_EPISODES:
        raise ValueError(f"final_eval_episodes must be at least {MIN_EVAL_EPISODES}, got {final_eval_episodes}")
    torch.set_num_threads(1)
    total_timesteps_asked = settings.total_timesteps
    total_timesteps = int(total_timesteps_asked or DEFAULT_STEPS[task])
    hyper = dict(ZOO_MUJOCO_TRPO)
    n_envs = hyper.pop("n_envs")
    out_dir = experts_dir(out_dir)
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
    run = TrainingRun(started=started, stopped=stopped, train_wall_s=train_wall, steps_trained=steps_trained,
                      command=command, commit=progress.get("git_commit"))
    return publish_expert(task, work_dir, run, replace(settings, seed=seed, total_timesteps=total_timesteps),
                          out_dir=out_dir, verbose=verbose)


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


# -- publishing ---------------------------------------------------------------

def publish_expert(task: str, work_dir: Path, run: TrainingRun, settings: TrainingSettings = TrainingSettings(), *,
                   out_dir: Path | None = None, verbose: int = 1) -> dict:
    """Evaluate the best checkpoint in ``work_dir`` on fresh episodes and write the expert's three files.

    ``run`` is what the training did, ``settings`` what it was asked for (a None seed or budget is the
    task's default). Used at the end of :func:`train_expert`, and by :func:`finalize_expert` for a
    training run that was stopped before it could do this itself.
    """
    from ..records import git_commit, machine_description

    t_publish = time.perf_counter()
    settings = settings.for_task(task)
    final_eval_episodes, steps_trained = settings.final_eval_episodes, run.steps_trained
    work_dir = Path(work_dir)
    out_dir = experts_dir(out_dir)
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
        "hyperparameters": {**ZOO_MUJOCO_TRPO, "seed": settings.seed,
                            "total_timesteps_budget": settings.total_timesteps},
        "selection": {
            "rule": settings.selection_rule,
            "stopped": run.stopped,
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
        "command": run.command or train_command(task),
        "git_commit": run.commit or git_commit(),  # the code the training started from, where known
        "started": run.started,
        "train_wall_s": round(run.train_wall_s, 1),
        "steps_per_s": round(steps_trained / run.train_wall_s, 1) if run.train_wall_s > 0 else None,
        "publish_wall_s": round(time.perf_counter() - t_publish, 1),
        "packages": package_versions(),
        "machine": machine_description(),
        "niceness": os.nice(0) if hasattr(os, "nice") else None,
        "omp_num_threads": os.environ.get("OMP_NUM_THREADS"),
    }
    _write_info(paths["info"], info)
    return info


def finalize_expert(task: str, settings: TrainingSettings = TrainingSettings(), *, work_root: Path | None = None,
                    out_dir: Path | None = None, started: str | None = None, train_wall_s: float | None = None,
                    command: str | None = None, finalized_by: str = "python -m copycat_lite experts finalize") -> dict:
    """Evaluate and publish the best checkpoint of a training run that was stopped before it could.

    The run's folder is ``run_dir(task, settings.seed, work_root)`` (the cache's, or the one given to
    ``experts train --work-dir``). ``started`` defaults to its ``started.json``; ``train_wall_s`` to
    the last evaluation file's time minus the start; ``settings`` are the ones the run was trained
    with (its budget, evaluation interval and patience), which the JSON records. ``finalized_by``
    (the command that called this) is named in the JSON's reason for the stop.
    ``python -m copycat_lite experts finalize`` is this function.
    """
    from datetime import datetime

    check_task(task)
    settings = settings.for_task(task)
    work_dir = run_dir(task, settings.seed, work_root)
    started_file = work_dir / "started.json"
    started = started or (json.loads(started_file.read_text())["started"] if started_file.exists() else None)
    if started is None:
        raise ExpertFileError("no started.json in the work folder: pass --started")
    wall = train_wall_s
    if wall is None:
        wall = (work_dir / "evaluations.npz").stat().st_mtime - datetime.fromisoformat(started).timestamp()
    run = TrainingRun(started=started, train_wall_s=wall, steps_trained=None, command=command,
                      stopped=f"stopped by hand (process ended) before the budget; finalized from the best checkpoint "
                              f"by {finalized_by}")
    return publish_expert(task, work_dir, run, settings, out_dir=out_dir)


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
    """Load freshly written files before their JSON is final (used only by :func:`publish_expert`)."""
    from sb3_contrib import TRPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from ..worlds.mujoco_log import make_state_env

    paths = expert_paths(task, root)
    venv = DummyVecEnv([lambda: make_state_env(task)])
    normalizer = VecNormalize.load(str(paths["vecnormalize"]), venv)
    normalizer.training, normalizer.norm_reward = False, False
    return Expert(task=task, model=TRPO.load(paths["model"], device="cpu"), normalizer=normalizer, info=info)
