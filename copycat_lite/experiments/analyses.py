"""The analyses of the paper's Section 5.4 for a preset's trained models: intervention, probes, attention.

One record per (method, seed) under ``data/results/<preset>/<world>-analysis/``, from a shell::

    python -m copycat_lite analyse --preset lite --world toy          # toy models: kept, or retrained exactly
    python -m copycat_lite analyse --preset lite --world Hopper-v5    # the sweep's kept MuJoCo models
    python -m copycat_lite analyse --preset lite --world toy --table

Where the models come from (:func:`copycat_lite.experiments.runner.trained_model`; the world
says which, ``World.retrain_for_analysis``):

* **toy**: the runs are deterministic (seeded, one thread), so a model that is not kept
  in the cache (``.cache/models/<preset>/toy/``) is trained again exactly as the sweep
  trained it; the record says whether that model reproduces the training record's
  metrics (``reproduces_training_record``);
* **MuJoCo-Image**: the weights the sweep kept. Runs whose weights are not there yet are
  skipped and listed (the command exits with status 3; run it again after the sweep);
  with no weights at all it stops with an error that names the sweep command.

What each record holds (Table 4's two rows, and the attention analysis), as the world's
:meth:`~copycat_lite.experiments.worlds.World.analysis_metrics` makes it (the sweep's
analyses are the same):

* toy: the paper's intervention metric (:func:`~copycat_lite.analysis.intervention.toy_intervention_change`)
  on the validation demonstrations; probes of ``a_{t-1}`` and ``a_t``; Grad-CAM of the
  braking score and the share of it on the lead car, on validation frames where the
  expert brakes for the lead car (it is in the lane, no red light is ahead, the
  expert brakes);
* MuJoCo-Image: the continuous intervention metric
  (:func:`~copycat_lite.analysis.intervention.continuous_intervention_change`, threshold:
  the expert's median ``||a_t - a_{t-1}||`` on the training split) on the validation
  split; the same probes.

Existing records are never overwritten (``overwrite=True`` / ``--overwrite`` replaces them).
"""

from __future__ import annotations

import shlex
import sys
import time
from dataclasses import dataclass

from tqdm.auto import tqdm

from ..methods import METHODS, Method
from ..paper import PAPER_METHODS
from ..records import analysis_world, git_commit, now_iso, record_path, write_record
from .model_analysis import analysis_config, training_record
from .runner import TIMING_KEYS, MissingModelError, TrainedModel, check_methods, check_seeds, model_path, trained_model
from .worlds import MAX_ATTENTION_FRAMES, World, make_world  # noqa: F401  (MAX_ATTENTION_FRAMES: lesson 6 reads it here)

# analysed first: the paper's Table 4 methods, and BCSO, the reference
FIRST_METHODS = ("BCSO", *PAPER_METHODS)


# metrics runs record since issue 14 (records made before lack them; their other metrics still compare)
LATER_KEYS = ("val_curve", "learning_curve", "curve_eval_s")


def compare_with_record(metrics: dict, record: dict | None) -> list[str]:
    """The metric names where a model's run differs from its training record (timings aside)."""
    if record is None:
        return ["<no training record>"]
    recorded = record["metrics"]
    keys = (set(metrics) - set(LATER_KEYS)) | set(recorded)  # a record older than a key is judged without it
    return sorted(k for k in keys if k not in TIMING_KEYS and metrics.get(k) != recorded.get(k))


def toy_model(name: str, seed: int, preset: str | None = None, data=None, progress: bool = True) -> TrainedModel:
    """A toy model exactly as the sweep trains it: kept in the cache, or trained now (and kept)."""
    return trained_model(make_world("toy", preset), name, seed, train_if_missing=True, data=data, progress=progress)


def priority_order(methods, seeds) -> list[tuple[str, int]]:
    """(method, seed) jobs: the paper's Table 4 methods (and BCSO, the reference) for every seed, then the rest.

    On a busy machine an interrupted run has then finished what Table 4 needs first.
    """
    first = [m for m in methods if m in FIRST_METHODS]
    return [(m, s) for s in seeds for m in first] + [(m, s) for s in seeds for m in methods if m not in first]


def _show(value) -> str:
    return "n/a" if value is None else f"{value:.3f}"


def analyse(world: World, methods=tuple(METHODS), seeds=None, write: bool = True, overwrite: bool = False,
            command: str | None = None, progress: bool = True, retrain: bool = False) -> list[dict]:
    """The analyses of every (method, seed) of one world; returns their metrics (and writes records).

    A MuJoCo run whose weights are not kept yet is skipped and listed (``"missing": True``);
    with none kept at all it raises :class:`~copycat_lite.experiments.runner.MissingModelError`.
    With ``retrain`` such a run is trained again instead (as the toy world's always are: the
    runs are seeded and deterministic on one machine) and its record says whether the new
    model reproduces the training record's metrics.
    """
    methods = check_methods(methods)
    seeds = world.settings.seeds if seeds is None else check_seeds(seeds)
    target = analysis_world(world.record_world)
    command = command or "python -m copycat_lite " + shlex.join(sys.argv[1:])
    commit = git_commit()  # the code that runs, read before the first analysis
    todo = [(m, s) for m, s in priority_order(methods, seeds)
            if overwrite or not write or not record_path(world.preset, target, m, s).exists()]
    if write and progress and len(todo) < len(methods) * len(seeds):
        print(f"{len(methods) * len(seeds) - len(todo)} analyses already have records and are skipped")
    retrain = world.retrain_for_analysis or retrain
    missing = [] if retrain else [(m, s) for m, s in todo
                                  if not model_path(world.preset, world.record_world, m, s).exists()]
    hint = f"They come from the sweep: {world.sweep_command()}"
    if todo and len(missing) == len(todo):
        raise MissingModelError(f"no trained weights for {world.record_world} ({world.preset}) in the cache. {hint}")
    if missing:
        print(f"skipping {len(missing)} runs without trained weights yet "
              f"({', '.join(f'{m} seed {s}' for m, s in missing)}). {hint}; then run this command again.")
        todo = [job for job in todo if job not in missing]
    data = world.demonstrations(progress=progress, verbose=progress)
    context = world.analysis_context(data)  # what every model's analysis shares (the toy's lead frames, ...)
    results = [{"method": m, "seed": s, "missing": True} for m, s in missing]
    for name, seed in tqdm(todo, desc=f"{world.record_world} analyses ({world.preset})", disable=not progress):
        started, t0 = now_iso(), time.perf_counter()
        trained = trained_model(world, name, seed, train_if_missing=retrain, data=data, progress=False)
        record = training_record(world, name, seed)
        metrics = world.analysis_metrics(trained.model, data, seed, context)
        # a model trained here (for a world that retrains, any model): does it reproduce the run that was recorded?
        compared = world.retrain_for_analysis or not trained.cached
        differs = compare_with_record(trained.metrics, record) if compared else None
        metrics.update(world.analysis_run_metrics(trained.metrics, record, differs))
        config = analysis_config(world, name, seed, metrics, trained.current, record)
        config["model"]["from_cache"] = trained.cached
        results.append({"method": name, "seed": seed, "metrics": metrics, "missing": False})
        if write:
            write_record(world=target, method=name, preset=world.preset, seed=seed, metrics=metrics, config=config,
                         command=command, started=started, wall_s=time.perf_counter() - t0, overwrite=overwrite,
                         commit=commit)
        if progress:
            line = (f"{name:8s} seed {seed}: change {_show(metrics['intervention_change_rate'])}, probe a_(t-1) "
                    f"{metrics['probe_prev_action_normalised_mse']:.3f} of Var, a_t "
                    f"{metrics['probe_action_normalised_mse']:.3f}")
            if "lead_attribution_share" in metrics:  # a world whose analyses read attention (the toy)
                line += (f", Grad-CAM on the lead car {_show(metrics['lead_attribution_share'])} (chance "
                         f"{metrics['lead_pixel_share']:.3f}); reproduces record: {metrics['reproduces_training_record']}")
            print(line)
    return results


# -- for the notebooks: live MuJoCo models ------------------------------------------------

@dataclass
class LiveModels:
    models: dict[str, Method]
    world: World  # the world (and settings) the models were trained in
    data: tuple  # (train, validation) demonstrations of those settings
    source: str  # where the models came from, in words

    @property
    def settings(self):
        """The settings the models were trained with."""
        return self.world.settings


def mujoco_live_models(task: str, methods=PAPER_METHODS, seed: int = 0, preset: str | None = None,
                       progress: bool = True, train_missing: bool = False) -> LiveModels:
    """Models for a notebook's live MuJoCo-Image part, the cheapest honest way.

    * the preset's sweep weights if all of them are in the cache (``lite`` after the sweep);
    * with ``train_missing``, the preset's runs whose weights the cache lacks trained now, exactly as the
      sweep trains them, and kept (the first time only: minutes on HalfCheetah-v5, whose lite runs stop
      within about a thousand iterations); ``source`` says how many were trained, how long it took and
      whether each re-made run gave its committed record's metrics (on a CPU of the record's kind it does);
    * else ``smoke``-sized models trained now: in ``smoke`` those *are* the preset's
      models; in another preset they only show the mechanics (tiny data, tiny budgets),
      and ``source`` says so.
    """
    from .runner import train_method

    world = make_world(task, preset)
    kept = all(model_path(world.preset, task, m, seed).exists() for m in methods)
    if kept or train_missing:
        data = world.demonstrations(progress=False, verbose=False)
        models, trained_now, differing, unrecorded, t0 = {}, [], [], [], time.perf_counter()
        for m in tqdm(methods, desc=f"{task} models, seed {seed} ({world.preset})", disable=not progress or kept):
            trained = trained_model(world, m, seed, train_if_missing=train_missing, data=data, progress=False)
            models[m] = trained.model
            if not trained.cached:
                trained_now.append(m)
                record = training_record(world, m, seed)
                if record is None:
                    unrecorded.append(m)
                elif differs := compare_with_record(trained.metrics, record):
                    differing.append(f"{m} ({', '.join(differs)})")
        source = f"the {world.preset} sweep's trained weights (seed {seed})"
        if not trained_now:
            source += ", from the cache"
        else:
            minutes = (time.perf_counter() - t0) / 60
            source += (f": {', '.join(trained_now)} trained now, as the sweep trains them, in {minutes:.1f} minutes "
                       f"(kept in the cache for the next run); "
                       + (f"re-made runs that differ from their records: {'; '.join(differing)} (another CPU "
                          "kind rounds differently: `python -m copycat_lite reproduce` says by how much)" if differing
                          else "each recorded one gave its committed record's metrics exactly")
                       + (f"; no committed record of {', '.join(unrecorded)} to compare with" if unrecorded else ""))
        return LiveModels(models, world, data, source)
    smoke = make_world(task, "smoke")
    data = smoke.demonstrations(progress=False, verbose=False)
    models = {}
    for m in tqdm(methods, desc=f"training smoke-size models on {task}", disable=not progress):
        models[m] = train_method(smoke, m, seed, data=data, progress=False)[0].eval()
    if world.preset == "smoke":
        source = f"smoke models trained now (seed {seed}; tiny data and budgets: numbers mean little)"
    else:
        source = (f"NOT the {world.preset} models: their weights are not in this machine's cache (the sweep "
                  f"`python -m copycat_lite sweep --preset {world.preset} --worlds {task}` leaves them there). "
                  f"Smoke-size models were trained now instead, to show the mechanics; their numbers mean little. "
                  f"The recorded {world.preset} analyses below are the real ones.")
    return LiveModels(models, smoke, data, source)
