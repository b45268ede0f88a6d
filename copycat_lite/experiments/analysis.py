"""The analyses of the paper's Section 5.4 for a preset's trained models: intervention, probes, attention.

From a shell (one record per (method, seed) under ``data/results/<preset>/<world>-analysis/``)::

    python -m copycat_lite.experiments.analysis --preset lite --world toy         # retrains the toy grid
    python -m copycat_lite.experiments.analysis --preset lite --world Hopper-v5   # the sweep's cached models
    python -m copycat_lite.experiments.analysis --preset lite --world toy --table

Where the models come from:

* **toy**: the toy runs are deterministic (seeded, one thread), so each (method, seed)
  of the training grid is trained again exactly as ``python -m copycat_lite.experiments.toy``
  trained it; the record says whether the retrained model reproduces the training
  record's metrics (``reproduces_training_record``). Trained toy models are kept in
  the git-ignored cache (``.cache/models/<preset>/toy/``), so notebooks 05 and 06
  reuse them;
* **MuJoCo-Image**: the weights the sweep (``python -m copycat_lite.experiments.mujoco_image
  sweep``) keeps in ``.cache/models/<preset>/<task>/``. Runs whose weights are not there
  yet are skipped and listed (exit status 3; run the command again after the sweep);
  with no weights at all the command stops with an error that names the sweep command.

What each record holds (Table 4's two rows, and the attention analysis):

* toy: the paper's intervention metric (:func:`~copycat_lite.analysis.intervention.toy_intervention_change`)
  on the validation demonstrations; probes of ``a_{t-1}`` and ``a_t``; Grad-CAM of the
  braking score and the share of it on the pedestrians, on validation frames where a
  crossing pedestrian is what the expert brakes for;
* MuJoCo-Image: the continuous intervention metric
  (:func:`~copycat_lite.analysis.intervention.continuous_intervention_change`, threshold:
  the expert's median ``||a_t - a_{t-1}||`` on the training split) on the validation
  split; the same probes.

Existing records are never overwritten (pass ``--overwrite`` to replace them).
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from ..analysis.attention import dilate, gradcam_layers, layer_output_size, mass_inside, method_grad_cam, pointing_hits
from ..analysis.intervention import (
    continuous_intervention_change,
    expert_residual_scale,
    reads_history,
    toy_intervention_change,
)
from ..analysis.probe import PROBE_HIDDEN, PROBE_MAX_ITER, probe_model
from ..demos import HistoryBatches, config_hash
from ..methods import METHODS, Method
from ..paths import REPO_ROOT, cache_dir
from ..presets import MAIN_TASKS, ToySettings, get_preset, preset_name
from ..records import git_commit, load_records, markdown_table, now_iso, record_path, summary_table, write_record
from ..worlds.toy import CopycatDrivingEnv, ToyExpert, world_constants
from . import toy as toy_experiment

TOY_WORLD = toy_experiment.WORLD
TOY_METHODS = tuple(METHODS)  # the lite toy grid has all seven
MAX_ATTENTION_FRAMES = 2000  # validation frames Grad-CAM reads per model (evenly spaced if there are more)
TABLE_COLUMNS = ("intervention_change_rate", "probe_prev_action_mse", "probe_prev_action_normalised_mse",
                 "probe_action_normalised_mse")
ATTENTION_COLUMNS = ("pedestrian_attribution_share", "pedestrian_pixel_share", "pedestrian_neighbourhood_share",
                     "pedestrian_neighbourhood_pixel_share", "pedestrian_pointing_rate")
TABLE_LABELS = {"intervention_change_rate": "change %", "probe_prev_action_mse": "probe MSE a_{t-1} x1e-2",
                "probe_prev_action_normalised_mse": "probe MSE a_{t-1} / Var", "probe_action_normalised_mse":
                "probe MSE a_t / Var (control)", "pedestrian_attribution_share": "Grad-CAM on pedestrian %",
                "pedestrian_pixel_share": "pedestrian pixels % (chance)",
                "pedestrian_neighbourhood_share": "Grad-CAM near pedestrian %",
                "pedestrian_neighbourhood_pixel_share": "near-pedestrian pixels % (chance)",
                "pedestrian_pointing_rate": "map peaks near pedestrian %"}


def analysis_world(world: str) -> str:
    """The ``world`` of an analysis record: ``toy-analysis``, ``Hopper-v5-analysis``, ..."""
    return f"{world}-analysis"


# -- toy: models ------------------------------------------------------------------

def training_code_hash(name: str) -> str:
    """A hash of the source that shapes a trained model: its method's module, the shared networks and the loop.

    Part of the toy model cache's key, so that a change to a method's code never
    serves a model trained by the old one.
    """
    import inspect

    from .. import train as train_module
    from ..methods import base, networks

    modules = [sys.modules[METHODS[name].__module__], base, networks, train_module]
    return config_hash({m.__name__: inspect.getsource(m) for m in modules})


def toy_model_path(preset: str, name: str, seed: int, settings: ToySettings) -> Path:
    key = config_hash({"toy": asdict(settings), "world_constants": world_constants(), "method": name, "seed": seed,
                       "code": training_code_hash(name)})
    return cache_dir() / "models" / preset_name(preset) / TOY_WORLD / name / f"seed{seed}-{key}.pt"


@dataclass
class ToyModel:
    method: str
    seed: int
    model: Method
    metrics: dict  # the training run's metrics (as run_one measures them)
    cached: bool  # loaded from the cache rather than trained now


def toy_model(name: str, seed: int, preset: str | None = None, data=None, progress: bool = True) -> ToyModel:
    """A toy model exactly as the toy experiment trains it, from the cache if it was trained before.

    A new one is trained (and evaluated) with :func:`copycat_lite.experiments.toy.run_one`
    and kept in the git-ignored cache with its metrics.
    """
    preset = get_preset(preset)
    settings = preset.toy
    path = toy_model_path(preset.name, name, seed, settings)
    model = toy_experiment.build_toy_method(name, settings)
    if path.exists():
        saved = torch.load(path, weights_only=False)
        model.load_state_dict(saved["state_dict"])
        return ToyModel(name, seed, model.eval(), saved["metrics"], cached=True)
    data = toy_experiment.toy_demonstrations(settings, progress=progress, verbose=progress) if data is None else data
    run = toy_experiment.run_one(name, seed, settings, data, progress=progress)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save({"method": name, "seed": seed, "settings": asdict(settings), "metrics": run.metrics,
                "state_dict": run.model.state_dict()}, tmp)
    tmp.replace(path)
    return ToyModel(name, seed, run.model.eval(), run.metrics, cached=False)


TIMING_KEYS = ("train_s", "ms_per_iteration", "dagger_train_s")  # differ between machines, not between models


def compare_with_record(metrics: dict, record: dict | None) -> list[str]:
    """The metric names where a retrained model differs from its training record (timings aside)."""
    if record is None:
        return ["<no training record>"]
    recorded = record["metrics"]
    return sorted(k for k in set(metrics) | set(recorded) if k not in TIMING_KEYS and metrics.get(k) != recorded.get(k))


# -- toy: frames with pedestrian masks -----------------------------------------------

@dataclass
class PedestrianFrames:
    """Validation frames of the toy world with what attribution is compared against."""

    history: torch.Tensor  # (N, K, C, H, W) float in [0, 1], frame 0 current
    masks: np.ndarray  # (N, H, W) bool: the pedestrians' pixels in frame 0
    blocking: np.ndarray  # (N,) bool: a crossing pedestrian constrains the expert (it brakes or waits for it)
    expert_actions: np.ndarray  # (N,)
    speeds: np.ndarray  # (N,)
    episode_seeds: np.ndarray  # (N,)
    timesteps: np.ndarray  # (N,)


def toy_validation_seeds(settings: ToySettings) -> list[int]:
    """Env seeds of the validation episodes: the last ``val_episodes`` of the demonstrations."""
    first = toy_experiment.DEMO_SEED + settings.train_episodes
    return list(range(first, first + settings.val_episodes))


def pedestrian_frames(settings: ToySettings, seeds: list[int] | None = None,
                      first_timestep: int | None = None) -> PedestrianFrames:
    """Replay the expert on the validation episodes (the same frames as the validation demonstrations).

    Keeps every step ``t >= first_timestep`` (default: the take-over step) where a
    pedestrian is in view, with its history and pixel mask. The demonstrations store
    no masks, so the episodes are run again; the world and the expert are
    deterministic given the seed.
    """
    seeds = toy_validation_seeds(settings) if seeds is None else list(seeds)
    first_timestep = settings.takeover_step if first_timestep is None else first_timestep
    env = CopycatDrivingEnv(image_size=settings.image_size)
    expert = ToyExpert(env)
    keep = {k: [] for k in ("history", "masks", "blocking", "expert", "speed", "seed", "t")}
    k = settings.history_frames
    for seed in seeds:
        obs, info = env.reset(seed=seed)
        history, t = [obs] * k, 0
        while True:
            mask = env.pedestrian_mask()
            action = expert()
            if t >= first_timestep and mask.any():
                keep["history"].append(np.stack(history))
                keep["masks"].append(mask)
                keep["blocking"].append(info["target_speed"] < info["cruise_speed"] - 1e-6)
                keep["expert"].append(float(action[0]))
                keep["speed"].append(info["speed"])
                keep["seed"].append(seed)
                keep["t"].append(t)
            obs, _, terminated, truncated, info = env.step(action)
            history = [obs] + history[:-1]
            t += 1
            if terminated or truncated:
                break
    stacked = np.stack(keep["history"])  # (N, K, H, W, C) uint8
    return PedestrianFrames(
        history=torch.from_numpy(stacked).permute(0, 1, 4, 2, 3).float().div_(255.0),
        masks=np.stack(keep["masks"]), blocking=np.asarray(keep["blocking"], bool),
        expert_actions=np.asarray(keep["expert"], np.float32), speeds=np.asarray(keep["speed"], np.float32),
        episode_seeds=np.asarray(keep["seed"]), timesteps=np.asarray(keep["t"]),
    )


def evenly(indices: np.ndarray, at_most: int) -> np.ndarray:
    """At most ``at_most`` of ``indices``, evenly spaced (all of them if there are fewer)."""
    if len(indices) <= at_most:
        return indices
    return indices[np.linspace(0, len(indices) - 1, at_most).round().astype(int)]


def pedestrian_attribution(model: Method, frames: PedestrianFrames, rows: np.ndarray, score="brake",
                           stream: str | None = None) -> dict[str, float | int | None]:
    """How much of a model's Grad-CAM falls on the pedestrians, over ``rows`` of ``frames``, beside chance.

    * ``attribution_share``: positive mass inside the pedestrians' pixels (mean over
      frames); ``pixel_share``: their share of the frame (chance);
    * ``neighbourhood_share`` / ``neighbourhood_pixel_share``: the same for the mask
      grown by one cell of the Grad-CAM layer (the map's own resolution);
    * ``pointing_rate``: frames whose map peaks inside that neighbourhood (chance:
      ``neighbourhood_pixel_share``).
    """
    stream = next(iter(gradcam_layers(model))) if stream is None else stream
    history, masks = frames.history[rows], frames.masks[rows]
    maps = method_grad_cam(model, history, score=score, stream=stream)
    cell = int(np.ceil(history.shape[-1] / layer_output_size(model, stream, history)[-1]))
    near = dilate(masks, cell)
    share, chance = mass_inside(maps, masks)
    near_share, near_chance = mass_inside(maps, near)
    valid = np.isfinite(share)

    def mean(values):
        return float(np.mean(values[valid])) if valid.any() else None

    return {"attribution_share": mean(share), "pixel_share": float(np.mean(chance)),
            "neighbourhood_share": mean(near_share), "neighbourhood_pixel_share": float(np.mean(near_chance)),
            "pointing_rate": float(np.mean(pointing_hits(maps, near))), "cell_pixels": cell,
            "frames": int(len(rows)), "frames_without_attribution": int((~valid).sum())}


# -- analyses of one model --------------------------------------------------------

def probe_metrics(model: Method, train_b: HistoryBatches, val_b: HistoryBatches, seed: int) -> dict:
    """The probe columns every analysis record shares (both Table 4 worlds), and what the probes read."""
    probes = probe_model(model, train_b, val_b, seed=seed)
    return {
        **{k: v for score in probes.values() for k, v in score.as_metrics(f"probe_{score.target}").items()},
        "probe_train_rows": probes["prev_action"].train_rows,
        "probe_val_rows": probes["prev_action"].val_rows,
        "feature_name": model.feature_name,
    }


def toy_analysis(trained: ToyModel, settings: ToySettings, data, frames: PedestrianFrames) -> dict:
    """Table 4's rows and the pedestrian attribution for one toy model."""
    train_demos, val_demos = data
    train_b = HistoryBatches(train_demos, settings.history_frames, first_timestep=settings.takeover_step)
    val_b = HistoryBatches(val_demos, settings.history_frames, first_timestep=settings.takeover_step)
    model = trained.model
    intervention = toy_intervention_change(model, val_b, val_demos.state["speed"])
    metrics = {
        "reads_history": reads_history(model),
        "intervention_change_rate": intervention["change_rate"],
        "intervention_eligible_states": intervention["eligible_states"],
        "intervention_changed_states": intervention["changed_states"],
        **probe_metrics(model, train_b, val_b, trained.seed),
    }
    blocking = evenly(np.flatnonzero(frames.blocking), MAX_ATTENTION_FRAMES)
    for stream in gradcam_layers(model):
        suffix = "" if stream in ("encoder", "policy") else f"_{stream}"
        found = pedestrian_attribution(model, frames, blocking, score="brake", stream=stream)
        for key in ("attribution_share", "neighbourhood_share", "pointing_rate", "frames_without_attribution"):
            metrics[f"pedestrian_{key}{suffix}"] = found[key]
        metrics.update(pedestrian_pixel_share=found["pixel_share"],
                       pedestrian_neighbourhood_pixel_share=found["neighbourhood_pixel_share"],
                       pedestrian_frames=found["frames"], gradcam_cell_pixels=found["cell_pixels"])
    return metrics


def mujoco_analysis(model: Method, data, settings, seed: int, threshold: float | None = None) -> dict:
    """Table 4's rows for one MuJoCo-Image model: the continuous intervention metric and the probes."""
    train_demos, val_demos = data
    train_b = HistoryBatches(train_demos, settings.history_frames)
    val_b = HistoryBatches(val_demos, settings.history_frames)
    threshold = expert_residual_scale(train_demos) if threshold is None else threshold
    intervention = continuous_intervention_change(model, val_b, threshold)
    return {
        "reads_history": reads_history(model),
        "intervention_change_rate": intervention["change_rate"],
        "intervention_relative_change": intervention["relative_change"],
        "intervention_mean_change": intervention["mean_change"],
        "intervention_threshold": intervention["threshold"],
        "intervention_states": intervention["states"],
        **probe_metrics(model, train_b, val_b, seed),
    }


# -- the command ------------------------------------------------------------------

def _training_record(preset: str, world: str, method: str, seed: int) -> dict | None:
    from ..records import read_record

    path = record_path(preset, world, method, seed)
    return read_record(path) if path.exists() else None


def _provenance_of(record: dict | None, preset: str, world: str, method: str, seed: int) -> dict:
    """Where the model's training record is, and the command and commit that made it."""
    if record is None:
        return {"training_record": None}
    path = record_path(preset, world, method, seed)
    return {"training_record": str(path.relative_to(REPO_ROOT)) if path.is_relative_to(REPO_ROOT) else str(path),
            "training_command": record["provenance"]["command"],
            "training_git_commit": record["provenance"]["git_commit"]}


def priority_order(methods, seeds) -> list[tuple[str, int]]:
    """(method, seed) jobs: the paper's Table 4 methods (and BCSO, the reference) for every seed, then the rest.

    On a busy machine an interrupted run has then finished what Table 4 needs first.
    """
    first = [m for m in methods if m in ("BCSO",) + PAPER_METHODS]
    return [(m, s) for s in seeds for m in first] + [(m, s) for s in seeds for m in methods if m not in first]


def analyse_toy(preset: str | None = None, methods=TOY_METHODS, seeds=None, write: bool = True,
                overwrite: bool = False, command: str | None = None, progress: bool = True) -> list[dict]:
    """The toy analyses for every (method, seed); returns the metrics (and writes records)."""
    preset = get_preset(preset)
    settings = preset.toy
    seeds = settings.seeds if seeds is None else tuple(seeds)
    world = analysis_world(TOY_WORLD)
    command = command or "python -m copycat_lite.experiments.analysis " + shlex.join(sys.argv[1:])
    commit = git_commit()  # the code that runs, read before the first analysis
    data = toy_experiment.toy_demonstrations(settings, progress=progress, verbose=progress)
    frames = pedestrian_frames(settings)
    results = []
    jobs = priority_order(methods, seeds)
    for name, seed in tqdm(jobs, desc=f"toy analyses ({preset.name})", disable=not progress):
        if write and record_path(preset.name, world, name, seed).exists() and not overwrite:
            print(f"skipping {name} seed {seed}: its analysis record exists")
            continue
        started, t0 = now_iso(), time.perf_counter()
        trained = toy_model(name, seed, preset.name, data, progress=False)
        record = _training_record(preset.name, TOY_WORLD, name, seed)
        metrics = toy_analysis(trained, settings, data, frames)
        differs = compare_with_record(trained.metrics, record)
        metrics.update(reproduces_training_record=not differs, differs_from_training_record=differs,
                       mean_return=trained.metrics["mean_return"], success_rate=trained.metrics["success_rate"])
        results.append({"method": name, "seed": seed, "metrics": metrics})
        if write:
            write_record(world=world, method=name, preset=preset.name, seed=seed, metrics=metrics,
                         config={"toy": asdict(settings), "probe": {"hidden": PROBE_HIDDEN, "max_iter": PROBE_MAX_ITER,
                                                                    "seed": seed},
                                 "attention": {"score": "brake", "frames": "validation, pedestrian blocking",
                                               "max_frames": MAX_ATTENTION_FRAMES},
                                 "model": {"from_cache": trained.cached,
                                           **_provenance_of(record, preset.name, TOY_WORLD, name, seed)}},
                         command=command, started=started, wall_s=time.perf_counter() - t0, overwrite=overwrite,
                         commit=commit)
        if progress:
            print(f"{name:8s} seed {seed}: change {_show(metrics['intervention_change_rate'])} "
                  f"probe a_(t-1) {metrics['probe_prev_action_normalised_mse']:.3f} of Var, "
                  f"Grad-CAM on pedestrian {_show(metrics['pedestrian_attribution_share'])} "
                  f"(chance {metrics['pedestrian_pixel_share']:.3f}), near it "
                  f"{_show(metrics['pedestrian_neighbourhood_share'])} "
                  f"(chance {metrics['pedestrian_neighbourhood_pixel_share']:.3f}); reproduces record: {not differs}")
    return results


def _show(value) -> str:
    return "n/a" if value is None else f"{value:.3f}"


def analyse_mujoco(task: str, preset: str | None = None, methods=tuple(METHODS), seeds=None, write: bool = True,
                   overwrite: bool = False, command: str | None = None, progress: bool = True) -> list[dict]:
    """The MuJoCo-Image analyses of the sweep's cached models for one task.

    Runs whose weights are not in the cache yet are skipped and listed (``"missing": True``
    in the result); with no weights at all it raises ``FileNotFoundError`` naming the sweep.
    """
    from .mujoco_runs import load_trained, model_path, mujoco_splits  # MuJoCo loads only when asked for

    preset = get_preset(preset)
    settings = preset.mujoco
    seeds = settings.seeds if seeds is None else tuple(seeds)
    world = analysis_world(task)
    command = command or "python -m copycat_lite.experiments.analysis " + shlex.join(sys.argv[1:])
    commit = git_commit()  # the code that runs, read before the first analysis
    todo = [(m, s) for m, s in priority_order(methods, seeds)
            if overwrite or not write or not record_path(preset.name, world, m, s).exists()]
    missing = [(m, s) for m, s in todo if not model_path(preset.name, task, m, s).exists()]
    hint = (f"They come from the sweep: python -m copycat_lite.experiments.mujoco_image sweep --preset {preset.name} "
            f"--tasks {task}")
    if todo and len(missing) == len(todo):
        raise FileNotFoundError(f"no trained weights for {task} ({preset.name}) in {cache_dir() / 'models'}. {hint}")
    if missing:
        print(f"skipping {len(missing)} runs without trained weights yet "
              f"({', '.join(f'{m} seed {s}' for m, s in missing)}). {hint}; then run this command again.")
        todo = [job for job in todo if job not in missing]
    data = mujoco_splits(task, settings)
    threshold = expert_residual_scale(data[0])
    results = [{"method": m, "seed": s, "missing": True} for m, s in missing]
    for name, seed in tqdm(todo, desc=f"{task} analyses ({preset.name})", disable=not progress):
        started, t0 = now_iso(), time.perf_counter()
        model = load_trained(preset.name, task, name, seed)
        metrics = mujoco_analysis(model, data, settings, seed, threshold)
        record = _training_record(preset.name, task, name, seed)
        if record is not None:
            metrics["mean_return"] = record["metrics"]["mean_return"]
        results.append({"method": name, "seed": seed, "metrics": metrics, "missing": False})
        if write:
            write_record(world=world, method=name, preset=preset.name, seed=seed, metrics=metrics,
                         config={"mujoco": asdict(settings), "task": task,
                                 "probe": {"hidden": PROBE_HIDDEN, "max_iter": PROBE_MAX_ITER, "seed": seed},
                                 "intervention": {"threshold": "median ||a_t - a_(t-1)|| of the expert, training split",
                                                  "value": threshold},
                                 "model": {"weights": str(model_path(preset.name, task, name, seed).name),
                                           **_provenance_of(record, preset.name, task, name, seed)}},
                         command=command, started=started, wall_s=time.perf_counter() - t0, overwrite=overwrite,
                         commit=commit)
        if progress:
            print(f"{name:8s} seed {seed}: change {metrics['intervention_change_rate']:.3f} (relative "
                  f"{metrics['intervention_relative_change']:.3f}), probe a_(t-1) "
                  f"{metrics['probe_prev_action_normalised_mse']:.3f} of Var, a_t "
                  f"{metrics['probe_action_normalised_mse']:.3f}")
    return results


def analysis_table(preset: str, world: str, columns=TABLE_COLUMNS) -> str:
    """Markdown: the recorded analyses of one world, mean ± std over seeds (percentages where labelled so)."""
    records = sorted(load_records(preset, analysis_world(world)), key=lambda r: toy_experiment.method_order(r["method"]))
    if not records:
        return "_no records_"
    scaled = []
    for r in records:  # the paper's units: change in %, probe MSE x 1e-2, normalised MSE as it is
        m = dict(r["metrics"])
        for key in ("intervention_change_rate", "pedestrian_attribution_share", "pedestrian_pixel_share",
                    "pedestrian_neighbourhood_share", "pedestrian_neighbourhood_pixel_share", "pedestrian_pointing_rate"):
            if m.get(key) is not None:
                m[key] = 100 * m[key]
        if m.get("probe_prev_action_mse") is not None:
            m["probe_prev_action_mse"] = 100 * m["probe_prev_action_mse"]
        scaled.append({"method": r["method"], "metrics": m})
    return markdown_table(summary_table(scaled, columns), TABLE_LABELS, digits=2)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default=None, help="smoke, lite or paper (default: $COPYCAT_PRESET or lite)")
    parser.add_argument("--world", default="toy", help=f"toy or a MuJoCo task ({', '.join(MAIN_TASKS)})")
    parser.add_argument("--methods", nargs="+", default=None, help="methods (default: all seven)")
    parser.add_argument("--seeds", nargs="+", type=int, default=None, help="seeds (default: the preset's)")
    parser.add_argument("--overwrite", action="store_true", help="replace existing analysis records")
    parser.add_argument("--no-records", action="store_true", help="compute and print, write nothing")
    parser.add_argument("--table", action="store_true", help="print the recorded analysis table and exit")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    preset = get_preset(args.preset)
    if args.table:
        columns = TABLE_COLUMNS + (ATTENTION_COLUMNS if args.world == TOY_WORLD else ())
        print(f"{preset.name} {args.world}, mean ± std over seeds, from "
              f"data/results/{preset.name}/{analysis_world(args.world)}/")
        print(analysis_table(preset.name, args.world, columns))
        return 0
    methods = tuple(args.methods) if args.methods else tuple(METHODS)
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        parser.error(f"unknown method(s) {unknown}; known: {', '.join(METHODS)}")
    t0 = time.perf_counter()
    try:
        if args.world == TOY_WORLD:
            analyse_toy(preset.name, methods, args.seeds, write=not args.no_records, overwrite=args.overwrite)
        else:
            results = analyse_mujoco(args.world, preset.name, methods, args.seeds, write=not args.no_records,
                                     overwrite=args.overwrite)
            if any(r["missing"] for r in results):
                print(f"total {time.perf_counter() - t0:.1f} s; some runs had no weights yet (see above)")
                return 3
    except FileNotFoundError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"total {time.perf_counter() - t0:.1f} s")
    return 0



# -- for the notebooks: Table 4 beside the paper, orderings, live MuJoCo models ----------

PAPER_METHODS = ("BCOH", "Keyframe", "OURS")  # the methods of the paper's Table 4


def paper_table4() -> dict[str, dict[str, float]]:
    """The paper's Table 4 (CARLA, validation set) by method: change % and probe MSE of a_{t-1} x 1e-2."""
    from ..paper import paper_table

    table = paper_table("table4_analysis")
    return {m: {"change_percent": c, "probe_mse_x1e-2": p}
            for m, c, p in zip(table["methods"], table["intervention_change_percent"], table["probe_mse_prev_action_x1e-2"])}


def _cell(values: list[float], scale: float = 1.0, digits: int = 2) -> str:
    values = [v for v in values if v is not None]
    if not values:
        return "n/a"
    mean = float(np.mean(values)) * scale
    std = float(np.std(values, ddof=1)) * scale if len(values) > 1 else 0.0
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def table4_markdown(records: list[dict], label: str) -> str:
    """Markdown: the analysis records of one world (mean ± std over seeds) with the paper's Table 4 beside them.

    Columns: behaviour change under the intervention (%), probe MSE of ``a_{t-1}``
    (x 1e-2, the paper's unit), the same divided by Var(a_{t-1}), and the ``a_t``
    probe's normalised MSE (the control); then the paper's two numbers (CARLA).
    """
    paper = paper_table4()
    grouped: dict[str, list[dict]] = {}
    for r in records:
        grouped.setdefault(r["method"], []).append(r["metrics"])
    head = (f"| method ({label}) | change % ↓ | probe MSE a_{{t-1}} ×1e-2 ↑ | probe MSE a_{{t-1}} / Var ↑ | "
            "probe MSE a_t / Var (control) | seeds | paper change % | paper probe MSE ×1e-2 |")
    lines = [head, "|---|---|---|---|---|---|---|---|"]
    for method in sorted(grouped, key=toy_experiment.method_order):
        rows = grouped[method]
        change = _cell([m["intervention_change_rate"] for m in rows], 100, 1)
        if not rows[0].get("reads_history", True):
            change += " (reads o_t only: 0 by construction)"
        p = paper.get(method)
        lines.append(
            f"| {method} | {change} | {_cell([m['probe_prev_action_mse'] for m in rows], 100)} | "
            f"{_cell([m['probe_prev_action_normalised_mse'] for m in rows])} | "
            f"{_cell([m['probe_action_normalised_mse'] for m in rows])} | {len(rows)} | "
            f"{'' if p is None else p['change_percent']} | {'' if p is None else p['probe_mse_x1e-2']} |")
    return "\n".join(lines)


def ordering_verdicts(records: list[dict], methods=PAPER_METHODS) -> list[str]:
    """Sentences: for each neighbouring pair of the paper's ordering, whether these records agree.

    The paper: change BCOH > Keyframe > OURS (lower is better) and probe MSE of
    ``a_{t-1}`` BCOH < Keyframe < OURS (higher is better). A pair whose means differ by
    less than the larger of their two standard deviations over seeds is "too close
    to call" rather than held or reversed.
    """
    grouped: dict[str, list[dict]] = {}
    for r in records:
        grouped.setdefault(r["method"], []).append(r["metrics"])
    out = []
    for key, label, better in (("intervention_change_rate", "behaviour change under the intervention", "lower"),
                               ("probe_prev_action_mse", "probe MSE of a_(t-1)", "higher")):
        for worse_m, better_m in zip(methods, methods[1:]):
            if worse_m not in grouped or better_m not in grouped:
                out.append(f"{label}: {worse_m} vs {better_m}: no records for one of them")
                continue
            a = np.array([m[key] for m in grouped[worse_m] if m.get(key) is not None], float)
            b = np.array([m[key] for m in grouped[better_m] if m.get(key) is not None], float)
            if not len(a) or not len(b):
                out.append(f"{label}: {worse_m} vs {better_m}: undefined for one of them")
                continue
            spread = max(a.std(ddof=1) if len(a) > 1 else 0.0, b.std(ddof=1) if len(b) > 1 else 0.0)
            gap = (b.mean() - a.mean()) * (1 if better == "higher" else -1)  # > 0: the paper's order
            if abs(gap) < spread:
                verdict = "too close to call (the gap is smaller than the seeds' spread)"
            else:
                verdict = "holds" if gap > 0 else "is REVERSED"
            out.append(f"{label}: paper says {better_m} {better} than {worse_m}; here {verdict} "
                       f"({better_m} {b.mean():.4g} vs {worse_m} {a.mean():.4g}, over {len(b)} and {len(a)} seeds)")
    return out


@dataclass
class LiveMujocoModels:
    models: dict[str, Method]
    settings: object  # the MujocoSettings the models were trained with
    data: tuple  # (train, validation) demonstrations of those settings
    source: str  # where the models came from, in words


def mujoco_live_models(task: str, methods=PAPER_METHODS, seed: int = 0, preset: str | None = None,
                       progress: bool = True) -> LiveMujocoModels:
    """Models for a notebook's live MuJoCo-Image part, the cheapest honest way.

    * the preset's sweep weights if all of them are in the cache (``lite`` after the sweep);
    * else ``smoke``-sized models trained now: in ``smoke`` those *are* the preset's
      models; in another preset they only show the mechanics (tiny data, tiny budgets),
      and ``source`` says so.
    """
    from .mujoco_runs import load_trained, model_path, mujoco_splits, train_mujoco_method

    preset = get_preset(preset)
    if all(model_path(preset.name, task, m, seed).exists() for m in methods):
        settings = preset.mujoco
        models = {m: load_trained(preset.name, task, m, seed) for m in methods}
        source = f"the {preset.name} sweep's trained weights (seed {seed}), from the cache"
        return LiveMujocoModels(models, settings, mujoco_splits(task, settings), source)
    settings = get_preset("smoke").mujoco
    data = mujoco_splits(task, settings)
    models = {}
    for m in tqdm(methods, desc=f"training smoke-size models on {task}", disable=not progress):
        models[m] = train_mujoco_method(m, task, seed, settings, data=data, progress=False)[0].eval()
    if preset.name == "smoke":
        source = f"smoke models trained now (seed {seed}; tiny data and budgets: numbers mean little)"
    else:
        source = (f"NOT the {preset.name} models: their weights are not in this machine's cache (the sweep "
                  f"`python -m copycat_lite.experiments.mujoco_image sweep --preset {preset.name} --tasks {task}` "
                  f"leaves them there). Smoke-size models were trained now instead, to show the mechanics; "
                  f"their numbers mean little. The recorded {preset.name} analyses below are the real ones.")
    return LiveMujocoModels(models, settings, data, source)


if __name__ == "__main__":
    raise SystemExit(main())
