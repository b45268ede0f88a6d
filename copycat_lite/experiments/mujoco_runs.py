"""Every method on MuJoCo-Image: train, evaluate in the real environment, record; the Table 3 grid.

One run = one (task, method, seed): the preset's demonstrations of the task (split
by transitions, the last ``val_fraction`` validating), the method trained by the
one loop of :func:`copycat_lite.train.train`, then ``eval_episodes`` closed-loop
episodes in :class:`~copycat_lite.worlds.mujoco_image.MujocoImageEnv`. Records go to
``data/results/<preset>/<task>/<method>/seed<k>.json``. From a shell::

    python -m copycat_lite.experiments.mujoco_image sweep --preset lite      # the whole grid, resumable
    python -m copycat_lite.experiments.mujoco_image table --preset lite      # Table 3 beside the paper
    python -m copycat_lite.experiments.mujoco_image sweep --preset lite --tasks Hopper-v5 --set iterations=12000
    python -m copycat_lite.experiments.mujoco_image variants --preset lite --task Hopper-v5   # what tuning measured

A sweep with ``--set KEY=VALUE`` (any training or collection setting of
:class:`~copycat_lite.presets.MujocoSettings`) is a *variant* of the preset: its
records go to the world ``<task>+KEY=VALUE`` (``data/results/lite/Hopper-v5+iterations=12000/``),
never into the preset's own grid, so Table 3 always shows the preset as it is and a
tuning study stays on record beside it.

Choices where the paper is silent or implausible (written here once, used everywhere):

* **Learning rate.** The paper's MuJoCo table gives Adam an initial LR of 0.1 (its
  CARLA table: 2e-4). Adam's steps are about LR in size whatever the gradient's scale,
  so 0.1 moves every weight by about 0.1 per step. Measured (lite, Hopper, BCSO, seed
  0, 500 iterations): validation MSE 0.365 at LR 0.1, which is the action variance
  (0.36): a constant policy; 0.073 at 1e-3. ``lite`` uses 1e-3, ``paper`` the paper's
  CARLA value 2e-4 (see ``presets.py``).
* **Evaluation.** Episodes on env seeds ``100000, 100001, ...`` (the demonstrations
  use ``0, 1, ...``), at most the task's 1000 steps; the return is the sum of the
  task's rewards. At t = 0 the history repeats ``o_0``, exactly as the demonstrations
  start (``o_{-1} = o_0``), and frames come from the same renderer, camera and size as
  the demonstrations (the cache key holds the renderer's version). The policy's action
  is clipped to the action bounds, as the expert's labels were.
* **Augmentation.** Random shifts of up to ``shift_pad`` pixels on training frames
  (:mod:`copycat_lite.augment`), the same for every method; never at evaluation.
* **DAgger** (an oracle: it drives and asks the expert): round 0 is BCOH on the
  demonstrations; then ``dagger_rounds`` rounds spend ``dagger_queries`` expert labels
  (the paper's 1k) on states the learner visits (env seeds ``50000, ...``), each round
  training ``dagger_round_iterations`` more iterations on the aggregated data,
  validated on the demonstrations' validation part.
"""

from __future__ import annotations

import concurrent.futures
import glob
import multiprocessing
import os
import shlex
import signal
import sys
import time
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from ..augment import shift_augmentation
from ..demos import Demonstrations, HistoryBatches
from ..evaluate import Evaluation, rollout_policy
from ..experts import load_expert
from ..methods import METHODS, Method, make_method, train_dagger
from ..mujoco_settings import MujocoSettings, mujoco_settings
from ..paper import paper_table
from ..paths import RESULTS_DIR, cache_dir
from ..presets import get_preset, preset_name
from ..records import git_commit, load_records, now_iso, record_path, summarise, summary_table, write_record
from ..seeding import seed_everything
from ..train import TrainResult, train
from ..worlds.mujoco_image import MujocoImageEnv
from .mujoco_image import mujoco_demonstrations

EVAL_SEED = 100_000  # evaluation episodes use env seeds 100000, 100001, ...
DAGGER_ENV_SEED = 50_000  # DAgger's own rollouts (neither the demonstrations' nor the evaluation's seeds)
MUJOCO_METHODS = tuple(METHODS)  # all seven: BCSO, BCOH, OURS, HD, FCA, Keyframe, DAgger
PAPER_TASK_NAMES = {"Hopper-v5": "Hopper", "Walker2d-v5": "Walker2D", "HalfCheetah-v5": "HalfCheetah"}
# settings a variant may not change: they name the grid (preset, tasks, seeds), size the machine, or only feed notebook 03
FIXED_SETTINGS = ("name", "tasks", "seeds", "workers", "demo_transitions", "expert_eval_episodes", "rollout_steps")
# settings that change the demonstrations or their split: a variant of these is validated on other rows
DEMONSTRATION_SETTINGS = ("image_size", "deterministic_expert", "stochastic_driver", "driver_noise", "demo_episode_steps",
                          "demo_seed", "val_fraction")


def tunable_settings() -> dict[str, object]:
    """The settings a variant may change, with the ``lite`` value of each (its type is the value's type)."""
    lite = get_preset("lite").mujoco
    return {f.name: getattr(lite, f.name) for f in fields(MujocoSettings) if f.name not in FIXED_SETTINGS}


def parse_overrides(pairs) -> dict[str, object]:
    """``["iterations=12000", "shift_pad=4"]`` -> ``{"iterations": 12000, "shift_pad": 4}``; one clear error otherwise."""
    tunable = tunable_settings()
    optional = {f.name for f in fields(MujocoSettings) if "None" in str(f.type)}  # ``int | None``: "none" allowed
    overrides: dict[str, object] = {}
    for pair in pairs or ():
        key, sep, text = str(pair).partition("=")
        key, text = key.strip(), text.strip()
        if not sep or key not in tunable:
            raise ValueError(f"a setting is KEY=VALUE with KEY one of {', '.join(tunable)}; got {pair!r}")
        default = tunable[key]
        try:
            if text.lower() == "none" and key in optional:
                value = None
            elif isinstance(default, str):
                value = text
            elif isinstance(default, bool):
                if text.lower() not in ("true", "false"):
                    raise ValueError
                value = text.lower() == "true"
            elif isinstance(default, int) or default is None:
                value = int(text)
            else:
                value = float(text)
        except ValueError:
            kind = ("true or false" if isinstance(default, bool)
                    else "a whole number" if isinstance(default, int) or default is None else "a number")
            raise ValueError(f"{key} must be {kind}, got {text!r} (in {pair!r})") from None
        overrides[key] = value
    return overrides


def variant_world(task: str, overrides: dict | None = None) -> str:
    """The record world of a variant: ``task`` itself without overrides, else ``task+k1=v1,k2=v2`` (sorted)."""
    if not overrides:
        return task
    return task + "+" + ",".join(f"{key}={overrides[key]}" for key in sorted(overrides))


def mujoco_splits(task: str, settings: MujocoSettings) -> tuple[Demonstrations, Demonstrations]:
    """The preset's (train, validation) demonstrations of ``task``: the last ``val_fraction`` validate."""
    return mujoco_demonstrations(task, settings, progress=False, verbose=False).split_transitions(settings.val_fraction)


def make_image_env(task: str, settings: MujocoSettings) -> MujocoImageEnv:
    """The environment evaluation runs in: the demonstrations' renderer, camera and frame size.

    ``settings.eval_max_steps`` shortens episodes (``smoke`` only, to keep CI fast).
    """
    limit = {} if settings.eval_max_steps is None else {"max_episode_steps": settings.eval_max_steps}
    return MujocoImageEnv(task, image_size=settings.image_size, **limit)


def build_mujoco_method(name: str, settings: MujocoSettings, action_dim: int) -> Method:
    sizes = dict(history_frames=settings.history_frames, action_dim=action_dim, image_size=settings.image_size,
                 feature_dim=settings.feature_dim)
    if name == "DAgger":
        sizes.update(rounds=settings.dagger_rounds, query_budget=settings.dagger_queries)
    return make_method(name, **sizes)


def checkpoint_path(preset: str, task: str, method: str, seed: int) -> Path:
    """Where a run's training state is kept until its record is written (git-ignored cache)."""
    return cache_dir() / "checkpoints" / preset / task / method / f"seed{seed}.ckpt"


def model_path(preset: str, task: str, method: str, seed: int) -> Path:
    """Where the sweep keeps a run's trained weights for the analyses (git-ignored cache, not committed)."""
    return cache_dir() / "models" / preset / task / method / f"seed{seed}.pt"


def save_trained(model: Method, preset: str, world: str, seed: int, settings: MujocoSettings) -> Path:
    """Keep a trained model for the analyses; ``world`` is the task, or a variant of it (:func:`variant_world`)."""
    path = model_path(preset, world, model.name, seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save({"method": model.name, "world": world, "seed": seed, "action_dim": model.action_dim,
                "settings": asdict(settings),
                "state_dict": model.state_dict()}, tmp)
    tmp.replace(path)
    return path


def load_trained(preset: str, task: str, method: str, seed: int) -> Method:
    """A model the sweep trained (from the cache), in eval mode; a clear error if it was never trained here."""
    path = model_path(preset, task, method, seed)
    if not path.exists():
        raise FileNotFoundError(
            f"no trained {method} for {task} seed {seed} ({preset}) at {path}: the sweep keeps the weights of the "
            f"runs it trains on this machine. Train it with: python -m copycat_lite.experiments.mujoco_image sweep "
            f"--preset {preset} --tasks {task} --methods {method} --seeds {seed} (delete its record first if one "
            f"exists, or train it live with copycat_lite.experiments.mujoco_runs.train_mujoco_method)"
        )
    saved = torch.load(path, weights_only=False)
    settings = MujocoSettings(**{**saved["settings"], "seeds": tuple(saved["settings"]["seeds"]),
                                 "tasks": tuple(saved["settings"]["tasks"])})
    model = build_mujoco_method(method, settings, saved["action_dim"])
    model.load_state_dict(saved["state_dict"])
    return model.eval()


def _fit(method: Method, train_demos: Demonstrations, val_batches: HistoryBatches, settings: MujocoSettings,
         generator: torch.Generator, iterations: int, checkpoint: Path | None, progress: bool, desc: str) -> TrainResult:
    batches = HistoryBatches(train_demos, settings.history_frames)
    return train(
        method, batches, val_batches, iterations=iterations, batch_size=settings.batch_size,
        learning_rate=settings.learning_rate, weight_decay=settings.weight_decay, generator=generator,
        eval_every=settings.eval_every, lr_patience=settings.lr_patience,
        early_stop_patience=settings.early_stop_patience, augment=shift_augmentation(settings.shift_pad),
        checkpoint_path=checkpoint, progress=progress, desc=desc, select_on=settings.select_on,
    )


def train_mujoco_method(name: str, task: str, seed: int, settings: MujocoSettings,
                        data: tuple[Demonstrations, Demonstrations] | None = None,
                        checkpoint: Path | None = None, progress: bool = True) -> tuple[Method, TrainResult, dict]:
    """Train one method on one task with one seed: (model, its last TrainResult, extra metrics).

    ``checkpoint``: a path to make the run resumable (DAgger keeps one file per round).
    """
    train_demos, val_demos = data if data is not None else mujoco_splits(task, settings)
    generator = seed_everything(seed)
    method = build_mujoco_method(name, settings, train_demos.actions.shape[1])
    val_batches = HistoryBatches(val_demos, settings.history_frames)
    desc = f"{name} {task} seed {seed}"
    if name != "DAgger":
        method.prepare(train_demos)  # Keyframe's sample weights; a no-op for the others
        result = _fit(method, train_demos, val_batches, settings, generator, settings.iterations, checkpoint,
                      progress, desc)
        return method, result, {}
    expert = load_expert(task)
    fits = []

    def fit(model, demos):  # round 0: the full budget on the demonstrations; later rounds: a shorter one
        round_index = len(fits)
        iterations = settings.iterations if round_index == 0 else settings.dagger_round_iterations
        path = None if checkpoint is None else checkpoint.with_name(f"{checkpoint.stem}-round{round_index}.ckpt")
        fits.append(path)
        return _fit(model, demos, val_batches, settings, generator, iterations, path, progress,
                    f"{desc} round {round_index}")

    dagger = train_dagger(method, train_demos, fit, lambda: make_image_env(task, settings),
                          expert_action=lambda env, info: expert.act(info["state"], deterministic=True),
                          env_seed=DAGGER_ENV_SEED, progress=progress)
    extra = {"expert_queries": dagger.expert_queries, "dagger_rounds": len(dagger.rounds),
             "dagger_train_s": round(sum(r.wall_s for r in dagger.train_results), 2),
             "dagger_rows_added": sum(r["rows"] for r in dagger.rounds)}
    return dagger.method, dagger.train_results[-1], extra


def evaluate_mujoco(policy, task: str, settings: MujocoSettings, episodes: int | None = None,
                    keep_frames: bool = False, progress: bool = True, desc: str = "evaluating") -> Evaluation:
    """``episodes`` closed-loop episodes of ``policy`` (a method's ``act``) on the evaluation seeds."""
    episodes = settings.eval_episodes if episodes is None else episodes
    return rollout_policy(policy, lambda: make_image_env(task, settings),
                          seeds=[EVAL_SEED + i for i in range(episodes)], history_frames=settings.history_frames,
                          keep_frames=keep_frames, progress=progress, desc=desc)


@dataclass
class MujocoRun:
    task: str
    method: str
    seed: int
    model: Method
    training: TrainResult
    evaluation: Evaluation
    metrics: dict


def run_one(name: str, task: str, seed: int, settings: MujocoSettings, checkpoint: Path | None = None,
            progress: bool = True) -> MujocoRun:
    """Train, evaluate and measure one (method, task, seed)."""
    model, result, extra = train_mujoco_method(name, task, seed, settings, checkpoint=checkpoint, progress=progress)
    started = time.perf_counter()
    evaluation = evaluate_mujoco(model.act, task, settings, progress=progress, desc=f"evaluating {name} on {task}")
    returns = np.array([r.total_reward for r in evaluation.rollouts])
    best_val = next(r for r in result.val_log if r["iteration"] == result.best_iteration)
    metrics = {
        "mean_return": float(returns.mean()),
        "std_return": float(returns.std()),
        "episode_returns": [round(float(r), 2) for r in returns],
        "episode_lengths": [r.steps for r in evaluation.rollouts],
        "eval_episodes": len(evaluation.rollouts),
        "eval_s": round(time.perf_counter() - started, 2),
        "val_action_mse": best_val.get("action_mse", best_val["loss"]),
        "best_val_loss": result.best_val_loss,
        "best_iteration": result.best_iteration,
        "iterations_run": result.iterations,
        "train_s": round(result.wall_s, 2),
        "ms_per_iteration": round(result.ms_per_iteration, 2),
        **extra,
    }
    return MujocoRun(task, name, seed, model, result, evaluation, metrics)


def interrupt_on_sigterm() -> None:
    """Turn SIGTERM (``kill``, a job scheduler's stop) into KeyboardInterrupt, so a run saves its checkpoint."""
    def handler(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    signal.signal(signal.SIGTERM, handler)


@dataclass(frozen=True)
class _Job:
    """One run of a sweep, as a worker process receives it."""

    method: str
    task: str
    seed: int
    preset: str
    settings: MujocoSettings
    overrides: dict
    command: str
    commit: str
    results_root: Path | None
    write: bool

    @property
    def world(self) -> str:
        """Where its record, checkpoint and weights go: the task, or a variant of it."""
        return variant_world(self.task, self.overrides)


def _run_job(job: _Job) -> Path | None:
    """One run in a worker process (one torch thread): train, evaluate, write its record, drop its checkpoint."""
    torch.set_num_threads(1)
    interrupt_on_sigterm()
    started, t0 = now_iso(), time.perf_counter()
    checkpoint = checkpoint_path(job.preset, job.world, job.method, job.seed) if job.write else None
    try:
        run = run_one(job.method, job.task, job.seed, job.settings, checkpoint=checkpoint, progress=False)
    except KeyboardInterrupt:  # stopped: train() has saved the checkpoint; leave now, take no further job
        os._exit(130)
    if not job.write:
        return None
    save_trained(run.model, job.preset, job.world, job.seed, job.settings)
    config = {"mujoco": asdict(job.settings), "eval_seed": EVAL_SEED, "task": job.task, "overrides": job.overrides}
    path = write_record(world=job.world, method=job.method, preset=job.preset, seed=job.seed, metrics=run.metrics,
                        config=config, command=job.command, started=started, wall_s=time.perf_counter() - t0,
                        root=job.results_root, commit=job.commit)
    for stale in checkpoint.parent.glob(f"{checkpoint.stem}*.ckpt"):  # the record is safe: drop the state
        stale.unlink()
    return path


def sweep(preset: str | None = None, methods=MUJOCO_METHODS, tasks=None, seeds=None, workers: int | None = None,
          results_root: Path | None = None, write_records: bool = True, progress: bool = True,
          command: str | None = None, overrides: dict | None = None) -> list[Path]:
    """Every (task, method, seed) of a grid whose record does not exist yet; returns the records written.

    Runs go to ``workers`` processes (one core each); each record is written as soon
    as its run ends and a run interrupted part-way resumes from its checkpoint, so an
    interrupted sweep loses at most the iterations since the runs' last validation.
    ``overrides`` (``{"iterations": 12000}``, see :func:`parse_overrides`) makes it a
    variant of the preset, recorded under :func:`variant_world`.
    """
    name = preset_name(preset)
    base = get_preset(name).mujoco
    overrides = parse_overrides(f"{k}={v}" for k, v in (overrides or {}).items())
    unchanged = [f"{k}={v}" for k, v in overrides.items() if getattr(base, k) == v]
    if unchanged:
        raise ValueError(f"{', '.join(unchanged)}: already the {name} preset's value; a variant must change a setting")
    settings = replace(base, **overrides)
    tasks = tuple(settings.tasks if tasks is None else tasks)
    seeds = tuple(settings.seeds if seeds is None else seeds)
    workers = settings.workers if workers is None else workers
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise ValueError(f"Unknown method(s) {unknown}. Known methods: {', '.join(METHODS)}")
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    for task in tasks:  # collect (or find) each task's demonstrations once, before any worker starts
        load_expert(task)
        mujoco_demonstrations(task, settings, progress=progress, verbose=progress)
    command = command or "python -m copycat_lite.experiments.mujoco_image " + shlex.join(sys.argv[1:])
    commit = git_commit()  # the code the workers run, read before the first run (commits may land meanwhile)
    jobs = []
    for seed in seeds:
        for task in tasks:
            world = variant_world(task, overrides)
            for method in methods:
                if write_records and record_path(name, world, method, seed, results_root).exists():
                    continue
                jobs.append(_Job(method, task, seed, name, settings, overrides, command, commit, results_root,
                                 write_records))
    skipped = len(seeds) * len(tasks) * len(methods) - len(jobs)
    if skipped and progress:
        print(f"{skipped} runs already have records and are skipped")
    written: list[Path] = []
    bar = tqdm(total=len(jobs), desc=f"MuJoCo-Image sweep ({name})", disable=not progress)
    if workers == 1 or len(jobs) <= 1:
        for job in jobs:
            written.append(_run_job(job))
            bar.update()
    else:
        context = multiprocessing.get_context("spawn")  # no forked torch or Jupyter state in workers
        with concurrent.futures.ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
            try:
                for future in concurrent.futures.as_completed([pool.submit(_run_job, job) for job in jobs]):
                    written.append(future.result())
                    bar.update()
            except BaseException:  # Ctrl-C, SIGTERM or a failed run: stop the workers, each saving its checkpoint
                processes = list((getattr(pool, "_processes", None) or {}).values())
                pool.shutdown(wait=False, cancel_futures=True)
                for process in processes:
                    if process.is_alive():
                        process.terminate()  # SIGTERM: the worker's handler saves the run's checkpoint
                for process in processes:
                    process.join(timeout=60)
                raise
    bar.close()
    return [p for p in written if p is not None]


def reward_table(preset: str | None = None, tasks=None, root: Path | None = None) -> list[dict]:
    """Table 3 rows: per (task, method), our mean ± std over seeds beside the paper's, from the records."""
    name = preset_name(preset)
    tasks = tuple(get_preset(name).mujoco.tasks if tasks is None else tasks)
    paper = paper_table("table3_mujoco_image_reward")
    rows = []
    for task in tasks:
        table = summary_table(load_records(name, task, root=root), ["mean_return"])
        paper_task = paper.get(PAPER_TASK_NAMES.get(task, task))
        for method in MUJOCO_METHODS:
            ours = table.get(method, {}).get("mean_return")
            row = {"task": task, "method": method, "mean": None, "std": None, "seeds": 0,
                   "paper_mean": None, "paper_std": None}
            if ours is not None and ours.n:
                row.update(mean=ours.mean, std=ours.std, seeds=ours.n)
            if paper_task is not None and method in paper["methods"]:
                k = paper["methods"].index(method)
                row.update(paper_mean=paper_task["mean"][k], paper_std=paper_task["std"][k])
            rows.append(row)
    return rows


def format_reward_table(rows: list[dict]) -> str:
    """Markdown: one row per method, one column per task, ``ours | paper`` in each cell."""
    tasks = list(dict.fromkeys(r["task"] for r in rows))
    methods = list(dict.fromkeys(r["method"] for r in rows))
    cell = {(r["task"], r["method"]): r for r in rows}

    def show(mean, std, n=None):
        if mean is None:
            return "n/a"
        return f"{mean:.0f} ± {std:.0f}" + (f" (n={n})" if n is not None else "")

    head = "| method | " + " | ".join(f"{t} (ours) | {t} (paper)" for t in tasks) + " |"
    rule = "|---|" + "---|---|" * len(tasks)
    lines = [head, rule]
    for method in methods:
        parts = []
        for task in tasks:
            r = cell[(task, method)]
            parts += [show(r["mean"], r["std"], r["seeds"] or None), show(r["paper_mean"], r["paper_std"])]
        label = f"{method} (oracle)" if method == "DAgger" else method
        lines.append(f"| {label} | " + " | ".join(parts) + " |")
    return "\n".join(lines)


def variant_rows(preset: str | None, task: str, methods=MUJOCO_METHODS, root: Path | None = None) -> list[dict]:
    """The preset's grid on ``task`` and every recorded variant of it (a tuning study), from the records.

    One row per (variant, method) with records: the returns and validation action MSE
    per seed, and, for a variant, the preset's own runs *on the same seeds* beside it
    (seeds differ in data order and initialisation: only a paired comparison says
    what the setting changed). ``same_validation_rows`` is false for a variant of the
    demonstrations (:data:`DEMONSTRATION_SETTINGS`): its validation MSE is measured on
    other rows and is not comparable with the preset's.
    """
    name = preset_name(preset)
    base = (RESULTS_DIR if root is None else Path(root)) / name
    worlds = [task] + sorted(p.name for p in base.glob(glob.escape(task) + "+*") if p.is_dir())
    records = {world: load_records(name, world, root=root) for world in worlds}
    by_world = {world: {(r["method"], r["seed"]): r["metrics"] for r in recs} for world, recs in records.items()}
    # every record of a variant holds the same overrides (they name its world)
    changed = {world: set(recs[0]["config"].get("overrides") or {}) if recs else set() for world, recs in records.items()}
    rows = []
    for world in worlds:
        for method in methods:
            runs = {seed: m for (meth, seed), m in by_world[world].items() if meth == method}
            if not runs:
                continue
            seeds = sorted(runs)
            preset_runs = [by_world[task].get((method, seed)) for seed in seeds]
            rows.append({
                "variant": world[len(task) + 1:] if world != task else "(the preset)",
                "world": world, "is_variant": world != task, "method": method, "seeds": seeds,
                "same_validation_rows": not changed[world] & set(DEMONSTRATION_SETTINGS),
                "returns": [runs[seed]["mean_return"] for seed in seeds],
                "val_action_mse": [runs[seed]["val_action_mse"] for seed in seeds],
                "best_iteration": [runs[seed]["best_iteration"] for seed in seeds],
                "preset_returns": None if world == task or None in preset_runs
                else [m["mean_return"] for m in preset_runs],
                "preset_val_action_mse": None if world == task or None in preset_runs
                else [m["val_action_mse"] for m in preset_runs],
            })
    return rows


def format_variant_rows(rows: list[dict]) -> str:
    """Markdown: each variant's return and validation MSE beside the preset's on the same seeds."""
    def show(values, digits=0):
        if values is None:
            return "n/a"
        s = summarise(values)
        return f"{s.mean:.{digits}f} ± {s.std:.{digits}f}"

    lines = ["| variant | method | seeds | return | the preset, same seeds | val. action MSE | the preset, same seeds "
             "| best iteration |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['variant']} | {r['method']} | {','.join(map(str, r['seeds']))} | {show(r['returns'])} | "
                     f"{show(r['preset_returns']) if r['is_variant'] else ''} | "
                     f"{show(r['val_action_mse'], 4)}{'' if r['same_validation_rows'] else ' (other rows)'} | "
                     f"{show(r['preset_val_action_mse'], 4) if r['is_variant'] else ''} | "
                     f"{', '.join(map(str, r['best_iteration']))} |")
    return "\n".join(lines)
