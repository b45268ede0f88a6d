"""The toy-world experiment: BCSO, BCOH and OURS trained over seeds, evaluated in closed loop.

Run it from a shell (it writes one record per run under ``data/results/<preset>/toy/``)::

    python -m copycat_lite.experiments.toy --preset lite

Notebook 01 calls the same functions live, and shows the committed ``lite`` records beside them.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import multiprocessing
import shlex
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from ..analysis.intervention import toy_intervention_change
from ..demos import (
    DemonstrationFileError,
    Demonstrations,
    HistoryBatches,
    collect_demonstrations,
    config_hash,
    load_demonstrations,
    save_demonstrations,
)
from ..evaluate import Evaluation, rollout_policy
from ..methods import METHODS, Method, make_method, train_dagger
from ..paths import cache_dir
from ..presets import Preset, ToySettings, get_preset
from ..records import git_commit, load_records, markdown_table, now_iso, record_path, summary_table, write_record
from ..seeding import seed_everything
from ..train import TrainResult, train
from ..worlds.toy import CopycatDrivingEnv, ToyExpert, world_constants

WORLD = "toy"
TABLE_COLUMNS = ("success_rate", "collision_rate", "timeout_rate", "intervention_change_rate", "cruise_speed_error")
TABLE_LABELS = {"success_rate": "success %", "collision_rate": "collision %", "timeout_rate": "timeout %",
                "intervention_change_rate": "intervention change %", "cruise_speed_error": "cruise speed error %"}
TOY_METHODS = ("BCSO", "BCOH", "OURS")
DEMO_SEED = 0  # demonstration episodes use env seeds 0, 1, 2, ...
EVAL_SEED = 100_000  # evaluation episodes use env seeds 100000, 100001, ... (never seen in training)
RECORDED_INFO = ("cruise_speed", "target_speed")  # hidden state kept per step for plots and metrics


def method_order(name: str) -> tuple[int, str]:
    """Sort key for tables: the registry's order (BCSO, BCOH, OURS, then the baselines), unknown names last."""
    names = list(METHODS)
    return (names.index(name) if name in names else len(names), name)


def make_toy_env(settings: ToySettings) -> CopycatDrivingEnv:
    return CopycatDrivingEnv(image_size=settings.image_size)


def toy_demonstrations(settings: ToySettings, progress: bool = True, verbose: bool = True) -> tuple[Demonstrations, Demonstrations]:
    """The expert's (train, validation) demonstrations, cached under the config's hash.

    The same demonstrations serve every method and seed of a preset: seeds vary the
    networks' initialisation and the batches, as in the paper.
    """
    n_episodes = settings.train_episodes + settings.val_episodes
    config = {"world": WORLD, "image_size": settings.image_size, "episodes": n_episodes, "seed": DEMO_SEED,
              "world_constants": world_constants()}
    path = cache_dir() / "demos" / f"toy-{config_hash(config)}.npz"
    expect = {"world": WORLD, "config_hash": config_hash(config)}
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
            lambda: make_toy_env(settings),
            ToyExpert,
            n_episodes=n_episodes,
            seed=DEMO_SEED,
            state_keys=("speed",),
            meta={**expect, "config": config},
            progress=progress,
        )
        save_demonstrations(demos, path)
        if verbose:
            print(f"collected {len(demos)} toy demonstrations ({n_episodes} episodes) into {path}")
    return demos.split_episodes(settings.val_episodes)


def build_toy_method(name: str, settings: ToySettings) -> Method:
    return make_method(
        name,
        history_frames=settings.history_frames,
        action_dim=1,
        image_size=settings.image_size,
        feature_dim=settings.feature_dim,
    )


def train_toy_method(
    name: str, settings: ToySettings, seed: int, train_batches: HistoryBatches, val_batches: HistoryBatches,
    progress: bool = True,
) -> tuple[Method, TrainResult]:
    generator = seed_everything(seed)
    method = build_toy_method(name, settings)
    method.prepare(train_batches.demos, train_batches.rows.cpu().numpy())  # e.g. Keyframe's sample weights
    result = train(
        method,
        train_batches,
        val_batches,
        iterations=settings.iterations,
        batch_size=settings.batch_size,
        learning_rate=settings.learning_rate,
        generator=generator,
        eval_every=settings.eval_every,
        progress=progress,
        desc=f"{name} seed {seed}",
    )
    return method, result


def evaluate_toy(method: Method, settings: ToySettings, episodes: int | None = None, keep_frames: bool = False,
                 progress: bool = True) -> Evaluation:
    episodes = settings.eval_episodes if episodes is None else episodes
    return rollout_policy(
        method.act,
        lambda: make_toy_env(settings),
        seeds=[EVAL_SEED + i for i in range(episodes)],
        history_frames=settings.history_frames,
        keep_frames=keep_frames,
        progress=progress,
        desc=f"evaluating {method.name}",
        takeover_step=settings.takeover_step,
        record_info=RECORDED_INFO,
    )


def evaluate_expert(settings: ToySettings, episodes: int | None = None, keep_frames: bool = False) -> Evaluation:
    """The scripted expert on the evaluation seeds (the ceiling every method is measured against)."""
    episodes = settings.eval_episodes if episodes is None else episodes
    return rollout_policy(
        None,
        lambda: make_toy_env(settings),
        seeds=[EVAL_SEED + i for i in range(episodes)],
        history_frames=settings.history_frames,
        keep_frames=keep_frames,
        progress=False,
        record_info=RECORDED_INFO,
    )


def free_road_speeds(evaluation: Evaluation, takeover_step: int) -> tuple[np.ndarray, np.ndarray]:
    """Per episode: the hidden cruise speed, and the median speed actually driven on a free road.

    "Free road" means the steps after takeover where no pedestrian constrains the
    expert (its target speed is the cruise speed). Episodes with fewer than 10
    such steps are left out.
    """
    cruise_speeds, driven = [], []
    for roll in evaluation.rollouts:
        cruise = roll.info_traces["cruise_speed"]
        free = np.abs(roll.info_traces["target_speed"] - cruise) < 1e-6
        free[: takeover_step + 1] = False
        if free.sum() >= 10:
            cruise_speeds.append(float(cruise[0]))
            driven.append(float(np.median(roll.speeds[free])))
    return np.asarray(cruise_speeds), np.asarray(driven)


def cruise_speed_error(evaluation: Evaluation, takeover_step: int) -> float | None:
    """Mean relative gap between the free-road speed driven and the episode's cruise speed.

    A driver that cannot see speed cannot hold it: this is BCSO's own failure.
    ``None`` when no episode has enough free-road steps after takeover.
    """
    cruise, driven = free_road_speeds(evaluation, takeover_step)
    return float(np.mean(np.abs(driven - cruise) / cruise)) if len(cruise) else None


@dataclass
class ToyRun:
    method: str
    seed: int
    model: Method
    training: TrainResult
    evaluation: Evaluation
    metrics: dict


def run_one(name: str, seed: int, settings: ToySettings, data, progress: bool = True) -> ToyRun:
    """Train one method with one seed, evaluate it, and measure the intervention."""
    train_demos, val_demos = data
    train_b = HistoryBatches(train_demos, settings.history_frames, first_timestep=settings.takeover_step)
    val_b = HistoryBatches(val_demos, settings.history_frames, first_timestep=settings.takeover_step)
    extra = {}
    if name == "DAgger":  # the oracle also drives and asks the expert (copycat_lite/methods/dagger.py)
        generator = seed_everything(seed)

        def fit(method, demos):
            batches = HistoryBatches(demos, settings.history_frames, first_timestep=settings.takeover_step)
            return train(method, batches, val_b, iterations=settings.iterations, batch_size=settings.batch_size,
                         learning_rate=settings.learning_rate, generator=generator, eval_every=settings.eval_every,
                         progress=progress, desc=f"{name} seed {seed}")

        # env seeds 50000, 50001, ...: neither the demonstrations' (0, 1, ...) nor the evaluation's (100000, ...)
        dagger = train_dagger(build_toy_method(name, settings), train_demos, fit, lambda: make_toy_env(settings),
                              takeover_step=settings.takeover_step, env_seed=50_000, progress=progress)
        model, result = dagger.method, dagger.train_results[-1]
        extra = {"expert_queries": dagger.expert_queries, "dagger_rounds": len(dagger.rounds),
                 "dagger_train_s": round(sum(r.wall_s for r in dagger.train_results), 2)}
    else:
        model, result = train_toy_method(name, settings, seed, train_b, val_b, progress=progress)
    evaluation = evaluate_toy(model, settings, progress=progress)
    intervention = toy_intervention_change(model, val_b, val_demos.state["speed"])
    rates = evaluation.rates()
    metrics = {
        **{f"{k}_rate": v for k, v in rates.items()},
        "mean_return": evaluation.mean_return(),
        "cruise_speed_error": cruise_speed_error(evaluation, settings.takeover_step),
        "eval_episodes": len(evaluation.rollouts),
        "val_action_mse": next(r["action_mse"] for r in result.val_log if r["iteration"] == result.best_iteration),
        "best_val_loss": result.best_val_loss,
        "best_iteration": result.best_iteration,
        "iterations_run": result.iterations,
        "train_s": round(result.wall_s, 2),
        "ms_per_iteration": round(result.ms_per_iteration, 3),
        "intervention_change_rate": intervention["change_rate"],
        "intervention_eligible_states": intervention["eligible_states"],
        **extra,
    }
    return ToyRun(name, seed, model, result, evaluation, metrics)


def _run_job(job: tuple[str, int, ToySettings]) -> tuple[ToyRun, str, float]:
    """One (method, seed) run in a worker process: one torch thread, cached demonstrations."""
    name, seed, settings = job
    torch.set_num_threads(1)
    started, t0 = now_iso(), time.perf_counter()
    run = run_one(name, seed, settings, toy_demonstrations(settings, progress=False, verbose=False), progress=False)
    return run, started, time.perf_counter() - t0


def run_toy_experiment(
    preset: Preset | str | None = None,
    methods: tuple[str, ...] = TOY_METHODS,
    seeds: tuple[int, ...] | None = None,
    write_records: bool = False,
    results_root: Path | None = None,
    overwrite: bool = False,
    progress: bool = True,
    command: str | None = None,
    workers: int | None = None,
) -> list[ToyRun]:
    """Every method x seed of the toy experiment; optionally one record per run.

    With ``write_records=True`` a run whose record already exists is skipped (it
    is never overwritten unless ``overwrite=True``), so an interrupted sweep
    resumes; each record is written as soon as its run ends. ``workers > 1`` runs
    that many (method, seed) jobs at once in separate processes, one torch thread
    each (default: the preset's ``workers``). Runs come back in (seed, method) order.
    """
    preset = preset if isinstance(preset, Preset) else get_preset(preset)
    settings = preset.toy
    workers = settings.workers if workers is None else workers
    seeds = settings.seeds if seeds is None else tuple(seeds)
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise ValueError(f"Unknown method(s) {unknown}. Known methods: {', '.join(METHODS)}")
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    toy_demonstrations(settings, progress=progress)  # collect (or find) them once, before any worker starts
    command = command or "python -m copycat_lite.experiments.toy " + shlex.join(sys.argv[1:])
    commit = git_commit()  # the code that runs, read before the first run
    jobs = []
    for seed in seeds:
        for name in methods:
            path = record_path(preset.name, WORLD, name, seed, results_root)
            if write_records and path.exists() and not overwrite:
                print(f"skipping {name} seed {seed}: {path} exists")
            else:
                jobs.append((name, seed, settings))

    def keep(result: tuple[ToyRun, str, float]) -> None:
        run, started, wall_s = result
        if write_records:  # as soon as the run ends, so an interrupted sweep loses only runs in flight
            write_record(
                world=WORLD, method=run.method, preset=preset.name, seed=run.seed, metrics=run.metrics,
                config={"toy": asdict(settings), "demo_seed": DEMO_SEED, "eval_seed": EVAL_SEED},
                command=command, started=started, wall_s=wall_s, root=results_root, overwrite=overwrite,
                commit=commit,
            )
        runs.append(run)
        bar.update()

    bar = tqdm(total=len(jobs), desc=f"toy experiment ({preset.name})", disable=not progress)
    runs: list[ToyRun] = []
    if workers == 1 or len(jobs) <= 1:
        for job in jobs:
            keep(_run_job(job))
    else:
        context = multiprocessing.get_context("spawn")  # no forked torch or Jupyter state in workers
        with concurrent.futures.ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
            for future in concurrent.futures.as_completed([pool.submit(_run_job, job) for job in jobs]):
                keep(future.result())
    bar.close()
    order = {name: k for k, name in enumerate(methods)}
    return sorted(runs, key=lambda run: (run.seed, order[run.method]))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default=None, help="smoke, lite or paper (default: $COPYCAT_PRESET or lite)")
    parser.add_argument("--methods", nargs="+", default=list(TOY_METHODS), help="methods to run")
    parser.add_argument("--seeds", nargs="+", type=int, default=None, help="seeds (default: the preset's)")
    parser.add_argument("--overwrite", action="store_true", help="replace existing records")
    parser.add_argument("--no-records", action="store_true", help="do not write records")
    parser.add_argument("--workers", type=int, default=None, help="runs at once, one core each (default: the preset's)")
    parser.add_argument("--table", action="store_true", help="print the recorded table of the preset and exit")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    preset = get_preset(args.preset)
    if args.table:
        records = sorted(load_records(preset.name, WORLD), key=lambda r: method_order(r["method"]))
        if not records:
            print(f"no {preset.name} records under data/results/{preset.name}/{WORLD}/: run without --table first")
            return 1
        print(f"{preset.name} toy world, mean ± std over seeds (percentages), from data/results/{preset.name}/{WORLD}/")
        print(markdown_table(summary_table(records, TABLE_COLUMNS), TABLE_LABELS, scale=100))
        return 0
    t0 = time.perf_counter()
    runs = run_toy_experiment(
        preset, tuple(args.methods), args.seeds, write_records=not args.no_records, overwrite=args.overwrite,
        workers=args.workers,
    )
    for run in runs:
        m = run.metrics
        change = m["intervention_change_rate"]
        print(f"{run.method:8s} seed {run.seed}: success {m['success_rate']:.2f} collision {m['collision_rate']:.2f} "
              f"timeout {m['timeout_rate']:.2f} intervention {'n/a' if change is None else f'{change:.3f}'} "
              f"val mse {m['val_action_mse']:.4f} ({m['ms_per_iteration']:.1f} ms/it)")
    print(f"total {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
