"""The one experiment runner: a grid of (world, method, seed) runs, each trained, evaluated and recorded.

One run = one method trained with one seed on a world's demonstrations by the one loop
of :func:`copycat_lite.train.train`, then evaluated in closed loop in the world's
environment (:class:`~copycat_lite.experiments.worlds.World` says how). A sweep:

* checks the grid (worlds, methods, seeds) before anything runs, and collects (or finds)
  each world's demonstrations once;
* skips every run whose record exists (``overwrite=True`` replaces them), so an
  interrupted sweep resumes; each record is written by its run as soon as it ends,
  under ``data/results/<preset>/<world>/<method>/seed<k>.json`` (a record that another
  sweep wrote meanwhile is kept, with a warning, and the sweep goes on);
* lets two sweeps share a grid: a run holds an OS file lock beside its checkpoint while it trains
  (:mod:`copycat_lite.locks`; the kernel releases it if the sweep dies), and a run that another
  live sweep is training, or that another sweep recorded after this one was planned, is skipped
  with a message (:class:`Skipped`), never trained twice;
* keeps each run's training state in ``.cache/checkpoints/`` while it trains (a run
  stopped part-way, by Ctrl-C or SIGTERM, continues from there) and its trained
  weights in ``.cache/models/`` for the analyses;
* records a *variant* of the preset (``make_world(..., overrides=...)``) under its own
  world ``<world>+KEY=VALUE``, never in the preset's grid;
* hands the runs to an executor (:mod:`copycat_lite.experiments.executors`): local
  processes by default, or a Ray cluster. A run's trained weights (and its checkpoint while
  it trains) stay on the disk of the machine that ran it; its record is written here, by
  the sweep, as soon as the run comes back.

**DAgger** (an oracle, ``Method.oracle``: it drives and asks the expert; the world says how,
:meth:`~copycat_lite.experiments.worlds.World.train_oracle`), the same in every world: round 0
is BCOH on the demonstrations for ``iterations``; then ``dagger_rounds`` rounds spend
``dagger_queries`` expert labels (the paper's 1k) on states the learner visits (env
seeds ``DAGGER_ENV_SEED, ...``), each round training ``dagger_round_iterations`` more
iterations on the aggregated data (continuing from the weights, with a fresh Adam), validated on the
demonstrations' validation part. Each later round's learning rate starts at the preset's
(``dagger_round_lr="reset"``, every record so far) or where the round before was when it made the
weights it kept (``"continue"``, :func:`kept_weights_lr`: the plateau schedule's decays stay).
"""

from __future__ import annotations

import inspect
import numbers
import shlex
import sys
import time
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Sequence

import torch
from tqdm.auto import tqdm

from ..augment import shift_augmentation
from ..data import Demonstrations, HistoryBatches, config_hash
from ..devices import describe
from ..evaluate import Evaluation
from ..locks import LockHeld, describe_holder, hold
from ..methods import ABLATIONS, KNOWN_METHODS, METHODS, Method, method_class
from ..paths import checkpoint_path, model_path
from ..records import (analysis_world, git_commit, machine_description, now_iso, process_peak_rss_mb, record_path,
                       write_record)
from ..seeding import seed_everything
from ..train import CheckpointError, TrainResult, train
from .executors import Executor, LocalExecutor
from .model_analysis import analyse_run, keep_analysis_record
from .worlds import World

# differ between machines and runs, not models
TIMING_KEYS = ("train_s", "ms_per_iteration", "dagger_train_s", "eval_s", "curve_eval_s", "process_peak_rss_mb")


class UnknownMethodError(ValueError):
    """A method name that is neither one of :data:`copycat_lite.methods.METHODS` nor an ablation."""


def check_methods(methods: Sequence[str]) -> tuple[str, ...]:
    unknown = [m for m in methods if m not in KNOWN_METHODS]
    if unknown:
        raise UnknownMethodError(f"unknown method(s) {', '.join(unknown)}; the methods are: {', '.join(METHODS)}; "
                                 f"the ablations (lesson 7): {', '.join(ABLATIONS)}")
    return tuple(methods)


def check_seeds(seeds: Sequence[int]) -> tuple[int, ...]:
    bad = [s for s in seeds if not isinstance(s, numbers.Integral) or isinstance(s, bool) or s < 0]
    if bad:
        raise ValueError(f"seeds are whole numbers >= 0, got {bad}")
    return tuple(int(s) for s in seeds)


# -- one run -----------------------------------------------------------------------

def _fit(world: World, method: Method, batches: HistoryBatches, val_batches: HistoryBatches,
         generator: torch.Generator, iterations: int, checkpoint: Path | None, progress: bool,
         desc: str, snapshot_at: tuple[int, ...] = (), learning_rate: float | None = None) -> TrainResult:
    s = world.settings
    return train(
        method, batches, val_batches, iterations=iterations, batch_size=s.batch_size,
        learning_rate=s.learning_rate if learning_rate is None else learning_rate, weight_decay=s.weight_decay, generator=generator,
        eval_every=s.eval_every, lr_patience=s.lr_patience, early_stop_patience=s.early_stop_patience,
        augment=shift_augmentation(s.shift_pad), checkpoint_path=checkpoint, progress=progress, desc=desc,
        select_on=s.select_on, precision=world.precision, snapshot_at=snapshot_at,
    )


def kept_weights_lr(result: TrainResult, default: float) -> float:
    """The learning rate a run was at when it made the weights it kept (its best validation's); ``default`` if it
    never validated. A DAgger round with ``dagger_round_lr="continue"`` starts there."""
    rows = [row for row in result.val_log if row["iteration"] == result.best_iteration]
    return float(rows[-1]["lr"]) if rows else float(default)


def train_method(world: World, name: str, seed: int, data: tuple[Demonstrations, Demonstrations] | None = None,
                 checkpoint: Path | None = None, progress: bool = True) -> tuple[Method, TrainResult, dict]:
    """Train method ``name`` on ``world`` with ``seed``: (model, its last TrainResult, extra metrics).

    ``data``: the world's (train, validation) demonstrations if already loaded.
    ``checkpoint``: a path that makes the run resumable (DAgger keeps one file per round).
    """
    check_methods([name])
    train_demos, val_demos = world.demonstrations(progress=False, verbose=False) if data is None else data
    generator = seed_everything(seed)
    method = world.build_method(name, action_dim=train_demos.actions.shape[1])
    val_batches = world.batches(val_demos, method)
    desc = f"{name} {world.record_world} seed {seed}"
    if not method.oracle:
        batches = world.batches(train_demos, method)
        method.prepare(batches.demos, batches.rows.cpu().numpy())  # Keyframe's sample weights; a no-op for most
        result = _fit(world, method, batches, val_batches, generator, world.settings.iterations, checkpoint,
                      progress, desc, snapshot_at=curve_budgets(world))
        return method, result, {}
    rounds_fitted: list[TrainResult] = []

    def fit(model, demos):  # round 0: the full budget on the demonstrations; later rounds: a shorter one
        round_index = len(rounds_fitted)
        iterations = world.settings.iterations if round_index == 0 else world.settings.dagger_round_iterations
        path = None if checkpoint is None else checkpoint.with_name(f"{checkpoint.stem}-round{round_index}.ckpt")
        learning_rate = None  # dagger_round_lr "reset": every round starts at the preset's learning rate
        if round_index > 0 and world.settings.dagger_round_lr == "continue":
            learning_rate = kept_weights_lr(rounds_fitted[-1], world.settings.learning_rate)
        result = _fit(world, model, world.batches(demos, model), val_batches, generator, iterations, path, progress,
                      f"{desc} round {round_index}", learning_rate=learning_rate)
        rounds_fitted.append(result)
        return result

    dagger = world.train_oracle(method, train_demos, fit, progress=progress)
    extra = {"expert_queries": dagger.expert_queries, "dagger_rounds": len(dagger.rounds),
             "dagger_train_s": round(sum(r.wall_s for r in dagger.train_results), 2),
             "dagger_rows_added": sum(r["rows"] for r in dagger.rounds)}
    return dagger.method, dagger.train_results[-1], extra


@dataclass
class Run:
    world: str  # the record world (a variant's includes its overrides)
    method: str
    seed: int
    model: Method | None  # None when the sweep was asked not to keep models (keep_models=False)
    training: TrainResult
    evaluation: Evaluation | None  # None for a model trained without its evaluation (trained_model(evaluate=False))
    metrics: dict
    device: str = "cpu"  # where it trained, in words (resolved on the machine that ran it)
    precision: str = "fp32"
    started: str = ""  # when it started (ISO time) and how long it took, training and evaluation
    wall_s: float = 0.0
    machine: dict | None = None  # the machine that ran it (its record says so, wherever the record is written)
    record: Path | None = None  # where its record was written, if it was
    analysis: dict | None = None  # Job.analyse: the analyses of its model (model_analysis.analyse_run)
    analysis_record: Path | None = None
    demonstrations: dict | None = None  # which data it trained and validated on (rows and actions' digest)


@dataclass
class Skipped:
    """A job another sweep has done or is doing: nothing trained here, nothing written."""
    world: str
    method: str
    seed: int
    reason: str


def lock_path(checkpoint: Path) -> Path:
    """The lock a training run holds beside its checkpoint (``seed3.ckpt.lock``, see :mod:`copycat_lite.locks`)."""
    return checkpoint.with_name(checkpoint.name + ".lock")


def curve_budgets(world: World) -> tuple[int, ...]:
    """The world's learning-curve budgets a run of its settings can snapshot.

    Those below its iterations that fall on a validation (multiples of ``eval_every``): a variant
    with another budget or validation interval keeps the budgets that still fit.
    """
    s = world.settings
    return tuple(b for b in s.curve_budgets if b < s.iterations and b % s.eval_every == 0)


def learning_curve(world: World, model: Method, result: TrainResult, final: dict, progress: bool = False) -> list[dict]:
    """The run's result at each curve budget: what a run of that budget keeps, evaluated in closed loop.

    One point per budget of ``world.settings.curve_budgets`` and the run's own budget last.
    A budget the run stopped before has the run's own result (a run of that budget stops at
    the same iteration); ``final`` is the run's headline metrics, so those cost nothing.
    """
    # weights are named by their best iteration: a snapshot whose best is the run's own (or an earlier
    # snapshot's) holds the same weights, so its evaluation (same seeds, deterministic) is not driven again
    driven = {result.best_iteration: final}
    points = []
    for budget in (*curve_budgets(world), world.settings.iterations):
        snapshot = result.snapshots.get(budget)
        if snapshot is None and budget < world.settings.iterations and budget <= result.iterations:
            raise RuntimeError(f"the run passed budget {budget} without keeping its snapshot; train it again "
                               "(delete its checkpoint)")
        if snapshot is None:  # the run's own budget, or one it stopped before
            snapshot = {"best_iteration": result.best_iteration, "best_val_loss": result.best_val_loss}
        if snapshot["best_iteration"] not in driven:
            state = {k: v.clone() for k, v in model.state_dict().items()}
            model.load_state_dict(snapshot["state_dict"])
            evaluation = world.evaluate(model.act, progress=progress, desc=f"evaluating the {budget}-iteration run")
            model.load_state_dict(state)
            driven[snapshot["best_iteration"]] = world.headline_metrics(evaluation)
        points.append({"budget": budget, "best_iteration": snapshot["best_iteration"],
                       "best_val_loss": snapshot["best_val_loss"], **driven[snapshot["best_iteration"]]})
    return points


def training_metrics(result: TrainResult) -> dict:
    best_val = next(r for r in result.val_log if r["iteration"] == result.best_iteration)
    return {
        "val_action_mse": best_val.get("action_mse", best_val["loss"]),
        "best_val_loss": result.best_val_loss,
        "best_iteration": result.best_iteration,
        "iterations_run": result.iterations,
        "train_s": round(result.wall_s, 2),
        "ms_per_iteration": round(result.ms_per_iteration, 3),
        # the validation curve the recipe is chosen on (every validation: iteration, the method's loss, LR)
        "val_curve": [[r["iteration"], round(r["loss"], 6), r["lr"]] for r in result.val_log],
        # every validation term at the kept weights (OURS: its loss, action MSE and residual MSE)
        "val_terms": {k: v for k, v in best_val.items() if k not in ("iteration", "lr")},
    }


def run_one(world: World, name: str, seed: int, data: tuple[Demonstrations, Demonstrations] | None = None,
            checkpoint: Path | None = None, progress: bool = True, evaluate: bool = True) -> Run:
    """Train, evaluate and measure one (world, method, seed). ``evaluate=False``: train only; the run's
    ``evaluation`` is None and its metrics are its training's (:func:`trained_model`'s ``evaluate``)."""
    data = world.demonstrations(progress=False, verbose=False) if data is None else data
    model, result, extra = train_method(world, name, seed, data, checkpoint=checkpoint, progress=progress)
    if not evaluate:
        result.snapshots.clear()
        return Run(world.record_world, name, seed, model, result, None, {**training_metrics(result), **extra},
                   device=describe(world.device), precision=world.precision)
    started = time.perf_counter()
    evaluation = world.evaluate(model.act, progress=progress, desc=f"evaluating {name} on {world.record_world}")
    metrics = {**world.evaluation_metrics(model, evaluation, data), "eval_s": round(time.perf_counter() - started, 2),
               **training_metrics(result), **extra}
    if curve_budgets(world) and not model.oracle:  # an oracle's budget is its rounds, not one run's iterations
        started = time.perf_counter()
        metrics["learning_curve"] = learning_curve(world, model, result, world.headline_metrics(evaluation))
        metrics["curve_eval_s"] = round(time.perf_counter() - started, 2)
    result.snapshots.clear()  # evaluated: their weights need not travel back with the run (GBs over a grid)
    return Run(world.record_world, name, seed, model, result, evaluation, metrics, device=describe(world.device),
               precision=world.precision)


# -- where a run's state and weights live --------------------------------------------

def training_code_hash(name: str) -> str:
    """A hash of the source that shapes a trained model: its method's module, the shared networks and the loop."""
    from .. import train as train_module
    from ..methods import base, networks

    cls = method_class(name)
    # the variant's class and every class it builds on (an ablation's OURS, Keyframe's weighting)
    own = {sys.modules[c.__module__] for c in cls.__mro__ if c.__module__.startswith("copycat_lite.methods")}
    if name in ABLATIONS:  # its options
        own.add(sys.modules[ABLATIONS[name].__module__])
    modules = sorted(own - {base}, key=lambda m: m.__name__) + [base, networks, train_module]
    return config_hash({m.__name__: inspect.getsource(m) for m in modules})


def model_key(world: World, name: str, seed: int) -> str:
    """The key a kept model must match to stand for a run now: world, settings, method, seed and code."""
    return config_hash({**world.fingerprint(), "method": name, "seed": seed, "code": training_code_hash(name)})


def save_trained(world: World, run: Run, evaluated: bool = True) -> Path:
    """Keep a run's trained weights (and its metrics) for the analyses; atomic.

    ``evaluated=False``: the run was trained and not evaluated, its metrics are its training's alone
    (:func:`trained_model` with ``evaluate=False``).
    """
    path = model_path(world.preset, world.record_world, run.method, run.seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save({"method": run.method, "world": run.world, "seed": run.seed, "action_dim": run.model.action_dim,
                "settings": asdict(world.settings), "key": model_key(world, run.method, run.seed),
                "metrics": run.metrics, "evaluated": evaluated, "state_dict": run.model.state_dict()}, tmp)
    tmp.replace(path)
    return path


@dataclass
class TrainedModel:
    method: str
    seed: int
    model: Method
    metrics: dict  # the metrics of the run that trained it (its training's alone where not evaluated)
    cached: bool  # loaded from the cache rather than trained now
    current: bool  # trained by the code and settings of now (its key matches)
    evaluated: bool = True  # False: trained by trained_model(evaluate=False), no evaluation in its metrics


class MissingModelError(FileNotFoundError):
    """No kept weights for a run, and training them here was not asked for."""


def trained_model(world: World, name: str, seed: int, train_if_missing: bool = False,
                  data: tuple[Demonstrations, Demonstrations] | None = None, progress: bool = True,
                  evaluate: bool = True) -> TrainedModel:
    """A run's trained model: the kept weights, or (with ``train_if_missing``) trained now and kept.

    Kept weights whose key differs (other code or settings) count as missing when
    ``train_if_missing`` (the run is deterministic: training again is exact); otherwise
    they are returned with ``current=False``, for the caller to say so.

    ``evaluate=False``, for a caller that only wants the weights (it rolls the model out its own
    way): a model trained here skips the run's evaluation, and is kept with its training metrics
    alone, marked so (``TrainedModel.evaluated``). A later caller that wants the run's metrics
    (``evaluate=True`` with ``train_if_missing``) counts such weights as missing and trains the run
    again, evaluated; without ``train_if_missing`` it gets them as they are, ``evaluated=False``.
    """
    path = model_path(world.preset, world.record_world, name, seed)
    saved = torch.load(path, weights_only=False, map_location=world.device) if path.exists() else None
    current = saved is not None and saved.get("key") == model_key(world, name, seed)
    metrics_wanted = evaluate and train_if_missing and saved is not None and not saved.get("evaluated", True)
    if saved is not None and (current or not train_if_missing) and not metrics_wanted:
        model = world.build_method(name, action_dim=saved["action_dim"])
        model.load_state_dict(saved["state_dict"])
        return TrainedModel(name, seed, model.eval(), saved.get("metrics", {}), cached=True, current=current,
                            evaluated=saved.get("evaluated", True))
    if not train_if_missing:
        raise MissingModelError(
            f"no trained {name} for {world.record_world} seed {seed} ({world.preset}) at {path}: the sweep keeps the "
            f"weights of the runs it trains on this machine. Train it with: "
            f"{world.sweep_command([name], [seed], '--overwrite')}")
    run = run_one(world, name, seed, data, progress=progress, evaluate=evaluate)
    save_trained(world, run, evaluated=evaluate)
    return TrainedModel(name, seed, run.model.eval(), run.metrics, cached=False, current=True, evaluated=evaluate)


# -- the grid -------------------------------------------------------------------------

@dataclass(frozen=True)
class Job:
    """One run of a sweep, as a worker receives it (everything picklable)."""

    world: World
    method: str
    seed: int
    command: str
    commit: str
    results_root: Path | None = None
    write: bool = True
    overwrite: bool = False
    keep_model: bool = True  # send the trained model back (a paper-preset ResNet pair is ~90 MB)
    analyse: bool = False  # run the world's analyses on the model right after training (model_analysis.analyse_run)


def run_job(job: Job) -> Run | Skipped:
    """One run (one torch thread), where the executor puts it: train, evaluate, keep its weights on this disk.

    The run comes back with its model on the CPU; the sweep writes its record. A run that
    another sweep recorded after this one was planned, or that a live sweep is training now
    (it holds the run's lock), comes back as :class:`Skipped`.
    """
    world = job.world
    if not job.write:
        return _run_job(job, None)
    if not job.overwrite and record_path(world.preset, world.record_world, job.method, job.seed,
                                         job.results_root).exists():
        return Skipped(world.record_world, job.method, job.seed, "another sweep recorded it after this one started")
    checkpoint = checkpoint_path(world.preset, world.record_world, job.method, job.seed)
    try:
        lock = hold(lock_path(checkpoint))
    except LockHeld as held:
        return Skipped(world.record_world, job.method, job.seed,
                       f"another sweep is training it ({describe_holder(held.holder)}; lock {held.path})")
    try:
        return _run_job(job, checkpoint)
    finally:
        lock.release()


def _run_job(job: Job, checkpoint: Path | None) -> Run:
    torch.set_num_threads(1)
    world = job.world
    started, t0 = now_iso(), time.perf_counter()
    if checkpoint is not None and job.overwrite:  # a run asked for anew starts anew
        drop_checkpoints(checkpoint)
    data = world.demonstrations(progress=False, verbose=False)
    try:
        run = run_one(world, job.method, job.seed, data, checkpoint=checkpoint, progress=False)
    except CheckpointError as err:  # left by a run of other settings (an earlier recipe): it cannot resume this one
        moved = _set_aside(checkpoint)
        warnings.warn(f"{err} The sweep moved it aside ({', '.join(p.name for p in moved)}, in {checkpoint.parent}) "
                      "and trains this run afresh.", stacklevel=1)
        started, t0 = now_iso(), time.perf_counter()
        run = run_one(world, job.method, job.seed, data, checkpoint=checkpoint, progress=False)
    run.started, run.wall_s, run.machine = started, time.perf_counter() - t0, machine_description()
    run.metrics["process_peak_rss_mb"] = process_peak_rss_mb()  # the worker's peak so far: this run's, or above it
    run.demonstrations = {split: d.digests() for split, d in zip(("train", "val"), data)}
    if job.analyse:  # after the run's wall time is taken: the analysis record keeps its own
        run.analysis = analyse_run(world, run.model, data, job.seed)
    if job.write:
        save_trained(world, run)
        drop_checkpoints(checkpoint)  # on the disk that ran it: the kept weights and the metrics stand for it now
    run.model = run.model.cpu() if job.keep_model else None
    return run


def _checkpoint_files(checkpoint: Path) -> list[Path]:
    """A run's checkpoint, and DAgger's one per round (``seed1-round0.ckpt``; never another seed's), those that exist."""
    return [p for p in [checkpoint, *checkpoint.parent.glob(f"{checkpoint.stem}-round*.ckpt")] if p.exists()]


def drop_checkpoints(checkpoint: Path) -> None:
    for stale in _checkpoint_files(checkpoint):
        stale.unlink(missing_ok=True)


def _set_aside(checkpoint: Path) -> list[Path]:
    """Rename a run's checkpoints out of its way, never deleting them: ``seed4.ckpt.superseded-<time>``."""
    stamp = time.strftime("%Y%m%dT%H%M%S")
    return [path.replace(path.with_name(f"{path.name}.superseded-{stamp}")) for path in _checkpoint_files(checkpoint)]


def keep_record(job: Job, run: Run) -> Path:
    """Write a finished run's record, here where the sweep runs (the run dropped its checkpoint where it ran)."""
    world = job.world
    path = write_record(
        world=world.record_world, method=job.method, preset=world.preset, seed=job.seed, metrics=run.metrics,
        config={**world.record_config(), "device": run.device, "precision": run.precision,
                **({"demonstrations": run.demonstrations} if run.demonstrations else {})}, command=job.command,
        started=run.started, wall_s=run.wall_s, root=job.results_root, overwrite=job.overwrite, commit=job.commit,
        machine=run.machine)
    return path


def sweep(worlds: Sequence[World], methods: Sequence[str] = tuple(METHODS), seeds: Sequence[int] | None = None,
          executor: Executor | None = None, workers: int | None = None, write_records: bool = True,
          overwrite: bool = False, results_root: Path | None = None, progress: bool = True,
          command: str | None = None, keep_models: bool = True, analyses: bool = True) -> list[Run]:
    """Every (world, method, seed) of a grid whose record does not exist yet; returns the runs made.

    With ``analyses`` (and records written), each run of a world that asks for it
    (``World.analyse_after_training``: MuJoCo-Image) has its model analysed where it trained,
    right after training (``World.analysis_metrics``: intervention and probes, Table 4's rows),
    and the analysis record is written beside the training record: the analyses then need
    neither the kept weights nor a second training. Its time is not in the training record's
    wall time; the analysis record has its own.

    ``seeds`` default to each world's preset seeds; ``executor`` to a :class:`LocalExecutor`
    with ``workers`` processes (default: the first world's preset ``workers``). Runs come
    back in (world, seed, method) order; with ``keep_models=False`` without their models
    (the kept weights are on the disk of the machine that ran each; a large grid's models
    would not fit in memory together).
    """
    worlds = list(worlds)
    if not worlds:
        raise ValueError("a sweep needs at least one world")
    named = [w.record_world for w in worlds]
    if len(set(named)) < len(named):
        raise ValueError(f"a world appears twice in the sweep: {', '.join(named)}")
    methods = check_methods(methods)
    dagger_only = [w.record_world for w in worlds if dict(w.overrides).get("dagger_round_lr") is not None]
    if dagger_only and not any(method_class(m).oracle for m in methods):
        raise ValueError(f"{', '.join(dagger_only)}: dagger_round_lr changes only DAgger, which this sweep does not run; "
                         f"add --methods DAgger")
    seeds = None if seeds is None else check_seeds(seeds)
    executor = executor or LocalExecutor(worlds[0].settings.workers if workers is None else workers)
    for world in worlds:  # collect (or find) each world's demonstrations once, before any worker starts
        world.prepare_data(progress=progress)
    command = command or "python -m copycat_lite " + shlex.join(sys.argv[1:])
    commit = git_commit()  # the code the workers run, read before the first run (commits may land meanwhile)
    jobs, skipped = [], 0
    for world in worlds:
        for seed in world.settings.seeds if seeds is None else seeds:
            for method in methods:
                path = record_path(world.preset, world.record_world, method, seed, results_root)
                if write_records and path.exists() and not overwrite:
                    skipped += 1
                    continue
                analyse = (analyses and write_records and world.analyse_after_training
                           and (overwrite or not record_path(world.preset, analysis_world(world.record_world), method,
                                                             seed, results_root).exists()))
                jobs.append(Job(world, method, seed, command, commit, results_root, write_records, overwrite,
                                keep_models, analyse))
    if skipped and progress:
        print(f"{skipped} runs already have records and are skipped (overwrite=True / --overwrite replaces them)")
    names = ", ".join(dict.fromkeys(w.record_world for w in worlds))
    position = {(job.world.record_world, job.seed, job.method): k for k, job in enumerate(jobs)}
    runs: list[Run] = []
    with tqdm(total=len(jobs), desc=f"sweep {names} ({worlds[0].preset})", disable=not progress) as bar:
        for run in executor.map(run_job, jobs):
            if isinstance(run, Skipped):
                tqdm.write(f"{run.method} seed {run.seed} on {run.world}: skipped, {run.reason}", file=sys.stderr)
                bar.update()
                continue
            job = jobs[position[(run.world, run.seed, run.method)]]
            if job.write:  # as soon as the run is back, so an interrupted sweep loses only runs in flight
                try:
                    run.record = keep_record(job, run)
                except FileExistsError:  # write_record never replaces: another sweep recorded this run meanwhile
                    tqdm.write(f"{job.method} seed {job.seed} on {job.world.record_world}: a record appeared while this "
                               f"run trained (another sweep on the same run?); it is kept and this run's (mean return "
                               f"{run.metrics.get('mean_return', float('nan')):.1f}) is not written. Rerun with "
                               f"--overwrite to replace it.", file=sys.stderr)
                    runs.append(run)
                    bar.update()
                    continue
                if run.analysis is not None:
                    run.analysis_record = keep_analysis_record(
                        job.world, job.method, job.seed, run.analysis, run.metrics.get("mean_return"), job.command,
                        job.commit, job.results_root, job.overwrite)
            runs.append(run)
            bar.update()
    return sorted(runs, key=lambda run: position[(run.world, run.seed, run.method)])


__all__ = ["Run", "Job", "Skipped", "TrainedModel", "MissingModelError", "UnknownMethodError", "train_method", "run_one",
           "run_job", "keep_record", "sweep", "trained_model", "save_trained", "checkpoint_path", "model_path", "model_key",
           "training_code_hash", "training_metrics", "learning_curve", "curve_budgets", "check_methods", "check_seeds", "TIMING_KEYS"]
