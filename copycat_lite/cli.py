"""Every command of copycat-lite: ``python -m copycat_lite <command>`` (or ``copycat <command>``).

::

    python -m copycat_lite sweep --worlds toy --preset lite                  # every method x seed, one record each
    python -m copycat_lite sweep --worlds Hopper-v5 Walker2d-v5 --methods OURS --seeds 0 1
    python -m copycat_lite sweep --worlds Hopper-v5 --set iterations=12000   # a variant, recorded beside the grid
    python -m copycat_lite sweep --worlds Hopper-v5 --preset paper --executor ray --address auto   # a Ray cluster
    python -m copycat_lite table --preset lite                               # the toy table and Table 3
    python -m copycat_lite variants --world Hopper-v5                        # what tuning measured
    python -m copycat_lite recipe --worlds HalfCheetah-v5 Hopper-v5          # the recipe rule on the variants
    python -m copycat_lite refile RECORD ... --into lite --why "..."         # a chosen variant's runs, as the preset's
    python -m copycat_lite collect Hopper-v5                                 # demonstrations into the cache
    python -m copycat_lite analyse --world toy [--table]                     # intervention, probes, attention
    python -m copycat_lite experts show | train TASK | finalize TASK         # the TRPO experts

Bad input (an unknown preset, world, method or setting, a bad seed, a missing expert
or cache) is answered with one line and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .data import DemonstrationFileError
from .devices import PRECISIONS
from .presets import ALL_TASKS, EXTRA_TASKS, UnknownPresetError, get_preset
from .records import ARCHIVES, load_records, record_set, record_set_preset

WORLD_HELP = f"toy or a MuJoCo-Image task ({', '.join(ALL_TASKS)})"
PRESET_HELP = "smoke, lite or paper (default: $COPYCAT_PRESET, else lite)"
RECORDS_HELP = PRESET_HELP[:-1] + f"; or an archived record set: {', '.join(ARCHIVES)})"
DESIGN_RECORDS = "lite-design1"  # the records `recipe` reads unless told: the MuJoCo-Image diagnosis
READS_RECORDS = ("table", "variants", "recipe")  # commands that only read records: an archived set is a valid --preset


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a seed is a whole number >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"a seed is a whole number >= 0, got {text!r}")
    return value


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m copycat_lite", description=__doc__.replace("``", "`").replace("\n::\n", ""),
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="cmd", required=True)

    sweep = sub.add_parser("sweep", help="train and evaluate a grid of worlds x methods x seeds; one record per run "
                                         "(runs with a record are skipped, an interrupted run resumes)")
    sweep.add_argument("--worlds", nargs="+", required=True, help=WORLD_HELP)
    sweep.add_argument("--preset", default=None, help=PRESET_HELP)
    sweep.add_argument("--methods", nargs="+", default=None, help="methods (default: all seven)")
    sweep.add_argument("--seeds", nargs="+", type=_seed, default=None, help="seeds (default: the preset's)")
    sweep.add_argument("--workers", type=_positive, default=None, help="runs at once, one core each (default: the "
                                                                       "preset's)")
    sweep.add_argument("--set", nargs="+", default=None, metavar="KEY=VALUE", dest="overrides",
                       help="a variant of the preset (e.g. iterations=12000 shift_pad=4): its records go to "
                            "data/results/<preset>/<world>+KEY=VALUE/, never into the preset's grid")
    sweep.add_argument("--overwrite", action="store_true", help="replace existing records (and start those runs anew)")
    sweep.add_argument("--no-records", action="store_true", help="train and evaluate, write nothing")
    sweep.add_argument("--no-analyses", action="store_true",
                       help="MuJoCo-Image: do not analyse each model right after training (intervention, probes; "
                            "`analyse` can do it later from the kept weights)")
    sweep.add_argument("--device", default=None, help="auto (CUDA if present, else CPU), cpu, cuda or cuda:N "
                                                      "(default: the preset's, auto)")
    sweep.add_argument("--precision", choices=PRECISIONS, default=None,
                       help="fp32 or bf16 in place of the preset's auto (bf16 where the CPU or GPU has it): the "
                            "machine's choice, not a variant, e.g. fp32 to finish a grid begun in fp32; every record "
                            "names its precision")
    sweep.add_argument("--executor", choices=("local", "ray"), default="local",
                       help="local: --workers processes on this machine; ray: one Ray task per run (one CPU, or one "
                            "GPU where runs train on CUDA)")
    sweep.add_argument("--address", default=None, help="with --executor ray: a running cluster (auto or HOST:PORT); "
                                                       "default: a local Ray instance")

    table = sub.add_parser("table", help="print the recorded tables (mean ± std over seeds) beside the paper's")
    table.add_argument("--preset", default=None, help=RECORDS_HELP)
    table.add_argument("--worlds", nargs="+", default=None, help="worlds (default: toy and the preset's tasks)")

    variants = sub.add_parser("variants", help="print every recorded variant of a world (sweep --set) beside the "
                                               "preset's runs on the same seeds")
    variants.add_argument("--preset", default=None, help=RECORDS_HELP)
    variants.add_argument("--world", default="Hopper-v5", help="the world (default: Hopper-v5)")

    recipe = sub.add_parser("recipe", help="the pre-registered recipe rule (data/results/lite/mujoco-design.md) on "
                                           "the recorded variants: OURS - BCOH offline gap, residual MSE against "
                                           "E[r²], the choice")
    recipe.add_argument("--preset", default=DESIGN_RECORDS,
                        help=RECORDS_HELP[:RECORDS_HELP.index("(")] + f"(default: {DESIGN_RECORDS}, the diagnosis of "
                             "issue 41; lite for the toy world's variants)")
    recipe.add_argument("--worlds", nargs="+", default=["HalfCheetah-v5", "Hopper-v5"],
                        help="the tasks the rule reads (default: HalfCheetah-v5 Hopper-v5)")
    recipe.add_argument("--seeds", type=_seed, nargs="+", default=[0, 1], help="the design seeds (default: 0 1)")
    recipe.add_argument("--measure", action="store_true",
                        help="first record E[r²] of each task's validation set (collects it if the cache lacks it)")

    refile = sub.add_parser("refile", help="file a variant's recorded runs as a preset's own, after the preset took "
                                           "the variant's settings (each copy says so; the source stays)")
    refile.add_argument("records", nargs="+", help="run or analysis records of the variant (training records and "
                                                   "their analyses together)")
    refile.add_argument("--into", required=True, help="the preset whose grid the runs join (its settings must be the "
                                                      "runs' today)")
    refile.add_argument("--why", required=True, help="why the runs are the preset's (kept in each copy's provenance)")

    collect = sub.add_parser("collect", help="collect the preset's demonstrations into the cache")
    collect.add_argument("worlds", nargs="*", help=f"{WORLD_HELP} (default: the preset's MuJoCo tasks)")
    collect.add_argument("--preset", default=None, help=PRESET_HELP)
    collect.add_argument("--no-check", action="store_true",
                         help="skip comparing the sets' digests with the committed records' (it reads every frame once)")

    analyse = sub.add_parser("analyse", help="intervention, probes and attention of a preset's trained models; one "
                                             "record per (method, seed) under <world>-analysis/")
    analyse.add_argument("--world", required=True, help=WORLD_HELP)
    analyse.add_argument("--preset", default=None, help=PRESET_HELP)
    analyse.add_argument("--methods", nargs="+", default=None, help="methods (default: all seven)")
    analyse.add_argument("--seeds", nargs="+", type=_seed, default=None, help="seeds (default: the preset's)")
    analyse.add_argument("--overwrite", action="store_true", help="replace existing analysis records")
    analyse.add_argument("--no-records", action="store_true", help="compute and print, write nothing")
    analyse.add_argument("--retrain", action="store_true",
                         help="MuJoCo-Image: train again the recorded runs whose weights are not in the cache (each "
                              "costs its run's training time; the record says whether the retrained model reproduces "
                              "its training record)")
    analyse.add_argument("--table", action="store_true", help="print the recorded analysis table and exit")

    reproduce = sub.add_parser("reproduce", help="re-make one recorded run from its own record and print every "
                                                 "metric beside the recorded one")
    reproduce.add_argument("record", help="a run record, e.g. data/results/lite/Hopper-v5/OURS/seed0.json")
    reproduce.add_argument("--no-check", action="store_true",
                           help="go on when this machine's demonstrations differ from the record's (another set)")
    reproduce.add_argument("--precision", choices=("fp32", "bf16"), default=None,
                           help="train in this precision in place of the record's (read against the column's spread)")
    reproduce.add_argument("--save", action="store_true",
                           help="keep the comparison as a reproduction record under "
                                "data/reproductions/<set>/ (never replaces one)")

    experts = sub.add_parser("experts", help="the TRPO experts on state that drive MuJoCo-Image")
    esub = experts.add_subparsers(dest="experts_cmd", required=True)
    train = esub.add_parser("train", help="train TRPO experts on state and write them to data/experts/")
    train.add_argument("tasks", nargs="+", choices=ALL_TASKS)
    train.add_argument("--steps", type=_positive, default=None, help="training budget (default: per task, e.g. 1M "
                                                                     "for Hopper)")
    train.add_argument("--seed", type=_seed, default=None, help="TRPO's seed (default: the committed expert's, "
                                                               "0 except HalfCheetah's 2)")
    train.add_argument("--eval-every", type=_positive, default=50_000)
    train.add_argument("--patience", type=_positive, default=8, help="evaluations without improvement before stopping")
    train.add_argument("--final-episodes", type=_positive, default=30)
    train.add_argument("--out", type=Path, default=None, help="folder for the expert files (default data/experts)")
    train.add_argument("--resume", action="store_true", help="continue the run stopped before (its state after its "
                                                             "last evaluation, in the cache or --work-dir) up to its "
                                                             "budget or --steps")
    train.add_argument("--work-dir", type=Path, default=None,
                       help="keep each run's resumable state in DIR/<task>-seed<seed>/ instead of the cache: a run "
                            "longer than one machine's life (Humanoid) is committed from there and resumed later")
    finalize = esub.add_parser("finalize", help="evaluate and publish the best checkpoint of a training run that was "
                                                "stopped before it could (its work folder is in the cache)")
    finalize.add_argument("task", choices=ALL_TASKS)
    finalize.add_argument("--seed", type=_seed, default=None, help="the run's seed (default: as for train)")
    finalize.add_argument("--steps", type=_positive, default=None, help="the budget the run was started with")
    finalize.add_argument("--started", default=None, help="ISO time the run started (default: from its started.json)")
    finalize.add_argument("--train-wall-s", type=float, default=None,
                          help="training wall time (default: last evaluation file's time minus the start)")
    finalize.add_argument("--eval-every", type=_positive, default=50_000)
    finalize.add_argument("--patience", type=_positive, default=8)
    finalize.add_argument("--final-episodes", type=_positive, default=30)
    finalize.add_argument("--out", type=Path, default=None)
    finalize.add_argument("--command", default=None, help="the command that trained it (for the provenance)")
    finalize.add_argument("--work-dir", type=Path, default=None, help="the folder given to train --work-dir")
    show = esub.add_parser("show", help="print the committed experts' measured returns")
    show.add_argument("tasks", nargs="*", default=list(ALL_TASKS))
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from .experiments.runner import MissingModelError, UnknownMethodError
    from .experiments.worlds import UnknownWorldError
    from .experts import ExpertFileError

    try:
        if args.cmd in READS_RECORDS:  # a preset's records or an archived set's (read-only)
            record_set(getattr(args, "preset", None))
        else:
            get_preset(getattr(args, "preset", None))  # an unknown preset: one line before anything starts
                                                      # (reproduce has none: its record names its preset)
        return COMMANDS[args.cmd](args, parser)
    except (UnknownPresetError, UnknownWorldError, UnknownMethodError, MissingModelError, ExpertFileError,
            DemonstrationFileError, ImportError) as err:
        parser.error(str(err))
    except ValueError as err:  # a bad grid or setting value, found by the runner
        parser.error(str(err))
    except KeyboardInterrupt as err:  # Ctrl-C, or SIGTERM (`kill <pid>`: interrupt_on_sigterm)
        if args.cmd != "sweep":
            raise
        from .paths import cache_dir

        why = str(err) or "Ctrl-C"
        print(f"\nsweep stopped ({why}). Every run recorded so far is kept; a run that was training kept its "
              f"checkpoint under {cache_dir() / 'checkpoints'} and continues from it when the same command runs "
              "again.", file=sys.stderr)
        return 130


def _sweep(args, parser) -> int:
    import torch

    from .experiments.executors import LocalExecutor, RayExecutor, interrupt_on_sigterm
    from .experiments.runner import check_methods, sweep
    from .experiments.worlds import make_world, parse_overrides
    from .methods import METHODS

    torch.set_num_threads(1)
    methods = check_methods(args.methods or tuple(METHODS))
    worlds = [make_world(name, args.preset, parse_overrides(name, args.overrides, args.preset), device=args.device,
                         precision=args.precision)
              for name in args.worlds]
    if args.executor == "ray":
        if args.workers is not None:
            parser.error("--workers is for the local executor; Ray runs as many runs at once as the cluster has CPUs")
        on_cpu = all(w.settings.device == "cpu" for w in worlds)
        executor = RayExecutor(args.address, gpus_per_run=0 if on_cpu else "auto")
    else:
        if args.address is not None:
            parser.error("--address is for --executor ray")
        executor = LocalExecutor(worlds[0].settings.workers if args.workers is None else args.workers)
    interrupt_on_sigterm()  # `kill <pid>` stops the workers too, each saving its checkpoint
    t0 = time.perf_counter()
    runs = sweep(worlds, methods, args.seeds, executor=executor, write_records=not args.no_records,
                 overwrite=args.overwrite, keep_models=False, analyses=not args.no_analyses)
    for run in runs:
        m = run.metrics
        outcome = (f"success {m['success_rate']:.2f} collision {m['collision_rate']:.2f} timeout {m['timeout_rate']:.2f}"
                   if "success_rate" in m else f"return {m['mean_return']:.1f}")
        print(f"{run.world:16s} {run.method:8s} seed {run.seed}: {outcome}, val mse {m['val_action_mse']:.4f} "
              f"(best at {m['best_iteration']}, {m['ms_per_iteration']:.1f} ms/it)"
              + (f" -> {run.record}" if run.record else "") + (f" (and {run.analysis_record.name} of its analyses)"
                                                                 if run.analysis_record else ""))
    print(f"{len(runs)} runs in {time.perf_counter() - t0:.0f} s")
    return 0


def _table(args, parser) -> int:
    from . import reports
    from .experiments.worlds import TOY, world_class

    name = record_set(args.preset)
    worlds = args.worlds or [TOY, *get_preset(record_set_preset(name)).mujoco.tasks]
    for world in worlds:
        world_class(world)  # an unknown world: one line
    found = False
    if TOY in worlds:
        table = reports.toy_table(name)
        found = found or table != "_no records_"
        print(f"{name} toy world, mean ± std over seeds (percentages), from data/results/{name}/toy/")
        print(table, end="\n\n")
    tasks = [w for w in worlds if w != TOY]
    if tasks:
        grid_seeds = get_preset(record_set_preset(name)).mujoco.seeds  # a confirmation on later seeds is apart
        rows = reports.reward_table(name, tasks=tasks, seeds=grid_seeds)
        found = found or any(r["seeds"] for r in rows)
        later = sorted({r["seed"] for t in tasks for r in load_records(name, t)} - set(grid_seeds))
        sources = []
        if any(t not in EXTRA_TASKS for t in tasks):
            sources.append("Table 3, 5 seeds; DAgger is an oracle")
        if any(t in EXTRA_TASKS for t in tasks):
            sources.append("the appendix's Table 10, seeds not given")
        print(f"MuJoCo-Image average return, mean ± std over seeds {grid_seeds[0]}-{grid_seeds[-1]} (ours: "
              f"data/results; paper: {'; '.join(sources)})")
        print(reports.format_reward_table(rows))
        if later:
            print(f"\nlater seeds ({', '.join(map(str, later))}), apart:")
            print(reports.format_reward_table([r for r in reports.reward_table(name, tasks=tasks, seeds=later)
                                               if r["seeds"]]))
        mixed = reports.format_demonstration_sets(reports.demonstration_sets(name, tasks=tasks))
        if mixed:  # the same settings collect other demonstrations on another CPU: say where a column mixes them
            print("\nColumns whose seeds trained on different demonstration sets (same settings, other CPUs; "
                  "the digest of the training actions):\n" + mixed)
    if not found:
        print(f"no {name} records under data/results/{name}/: run the sweep first "
              f"(python -m copycat_lite sweep --preset {record_set_preset(name)} --worlds {' '.join(worlds)})")
        return 1
    return 0


def _variants(args, parser) -> int:
    from . import reports
    from .experiments.worlds import world_class

    world_class(args.world)
    rows = reports.variant_rows(args.preset, args.world)
    if not any(r["is_variant"] for r in rows):
        print(f"no recorded variants of {args.world}: run e.g. python -m copycat_lite sweep --worlds {args.world} "
              f"--methods BCSO --seeds 0 --set iterations=12000")
        return 1
    print(reports.format_variant_rows(rows))
    return 0


def _recipe(args, parser) -> int:
    from . import reports
    from .experiments.worlds import world_class

    for world in args.worlds:
        world_class(world)
    if args.measure:
        if args.preset in ARCHIVES:
            parser.error(f"--measure collects a preset's demonstrations; {args.preset} is an archived record set "
                         f"(measure with --preset {record_set_preset(args.preset)}: the same collections)")
        baselines = reports.measure_residual_baselines(args.preset, args.worlds)
    else:
        baselines = reports.read_residual_baselines()
    rows = [row for world in args.worlds for row in reports.recipe_gaps(args.preset, world, seeds=args.seeds)]
    if not rows:
        print(f"no OURS records of {', '.join(args.worlds)} at seeds {' '.join(map(str, args.seeds))}: run the "
              f"design's sweeps first (data/results/lite/mujoco-design.md)")
        return 1
    print(reports.format_diagnosis(reports.diagnosis_rows(rows, baselines)))
    print()
    print(reports.format_choice(reports.choose_recipe(rows)))
    return 0


def collection_match_line(task: str, name: str, match: dict) -> str:
    """``collect``'s line on :func:`copycat_lite.reports.collection_match`: is this collection the set ``name``'s
    records of ``task`` trained on?"""
    def runs(pairs):
        return ", ".join(f"{m} {s}" for m, s in pairs)

    if not match["records"]:
        return f"{task}: no {name} records of this task to compare with yet."
    parts = []
    if match["same"]:
        parts.append(f"the same demonstrations as {len(match['same'])} of the {match['records']} {name} records")
    if match["other"]:
        what = sorted({d for differ in match["differs"] for d in differ})
        parts.append(f"{len(match['other'])} records trained on ANOTHER set ({runs(match['other'])}; "
                     f"{', '.join(what)} differ): runs made on this one would mix two sets in a column, "
                     "which `table` names. Collect on a CPU whose digests "
                     "data/reference/collection_digests.json lists (benchmarks/collection_digests.py checks one)")
    if match["unrecorded"]:
        parts.append(f"{len(match['unrecorded'])} records keep no full digests to compare "
                     f"({runs(match['unrecorded'])})")
    return f"{task}: " + "; ".join(parts) + "."


def _collect(args, parser) -> int:
    import numpy as np

    from . import reports
    from .experiments.worlds import make_world

    preset = get_preset(args.preset)
    for name in args.worlds or preset.mujoco.tasks:
        world = make_world(name, preset.name)
        world.prepare_data(progress=True)
        train_demos, val_demos = world.demonstrations(progress=False, verbose=False)
        rewards = train_demos.rewards
        per_step = "" if rewards is None else f", mean reward per step {float(np.mean(rewards)):.2f}"
        print(f"  {name}: {len(train_demos)} + {len(val_demos)} transitions (train + validation), frames "
              f"{train_demos.frames.shape[1:]}{per_step}", flush=True)
        if args.no_check:
            continue
        # the digests every run records: is this the set the committed records trained on? (a new machine, a new cache)
        digests = {"train": train_demos.digests(), "val": val_demos.digests()}
        print("    digests: " + "; ".join(f"{split} actions {d['actions_sha256']}, frames {d['frames_sha256']}"
                                          for split, d in digests.items()))
        print("    " + collection_match_line(name, preset.name,
                                              reports.collection_match(preset.name, name, digests)), flush=True)
    return 0


def _analyse(args, parser) -> int:
    import torch

    from . import reports
    from .experiments.analyses import analyse
    from .experiments.worlds import TOY, make_world
    from .methods import METHODS

    torch.set_num_threads(1)
    world = make_world(args.world, args.preset)
    if args.table:
        columns = reports.ANALYSIS_COLUMNS + (reports.ATTENTION_COLUMNS if args.world == TOY else ())
        print(f"{world.preset} {args.world}, mean ± std over seeds, from "
              f"data/results/{world.preset}/{reports.analysis_world(args.world)}/")
        print(reports.analysis_table(world.preset, args.world, columns))
        return 0
    t0 = time.perf_counter()
    results = analyse(world, tuple(args.methods or METHODS), args.seeds, write=not args.no_records,
                      overwrite=args.overwrite, retrain=args.retrain)
    if any(r["missing"] for r in results):
        print(f"total {time.perf_counter() - t0:.1f} s; some runs had no weights yet (see above)")
        return 3
    print(f"total {time.perf_counter() - t0:.1f} s")
    return 0


def _experts(args, parser) -> int:
    from . import experts

    argv_text = " ".join(sys.argv[1:])
    if args.experts_cmd in ("train", "finalize"):
        settings = experts.TrainingSettings(total_timesteps=args.steps, seed=args.seed, eval_every=args.eval_every,
                                            patience_evals=args.patience, final_eval_episodes=args.final_episodes)
    if args.experts_cmd == "train":
        for task in args.tasks:
            command = f"python -m copycat_lite {argv_text}".strip()
            info = experts.train_expert(task, settings, out_dir=args.out, command=command, resume=args.resume,
                                        work_dir=None if args.work_dir is None else
                                        experts.run_dir(task, args.seed, args.work_dir))
            ev = info["evaluation"]
            print(f"{task}: return {ev['mean_return']:.0f} ± {ev['std_return']:.0f} over {ev['episodes']} episodes "
                  f"(best at {info['selection']['best_step']} of {info['selection']['steps_trained']} steps, "
                  f"{info['provenance']['train_wall_s']:.0f} s)", flush=True)
    elif args.experts_cmd == "finalize":
        info = experts.finalize_expert(args.task, settings, work_root=args.work_dir, out_dir=args.out,
                                       started=args.started, train_wall_s=args.train_wall_s, command=args.command,
                                       finalized_by=f"python -m copycat_lite {argv_text}")
        ev = info["evaluation"]
        print(f"{args.task}: return {ev['mean_return']:.0f} ± {ev['std_return']:.0f} over {ev['episodes']} episodes "
              f"(best at {info['selection']['best_step']} of {info['selection']['steps_trained']} steps)", flush=True)
    else:
        rows = experts.expert_table(args.tasks)
        for row in rows:
            upright = "" if row["upright_share"] is None else f", upright {row['upright_share']:.0%} of its steps"
            print(f"{row['task']:16s} {row['return_mean']:8.1f} ± {row['return_std']:6.1f} ({row['episodes']} "
                  f"episodes, best at {row['best_step']} steps, {row['train_wall_s']:.0f} s{upright})")
        for task in sorted(set(args.tasks) - {r["task"] for r in rows}):
            print(f"{task:16s} no expert: {experts.train_command(task)}")
    return 0


def _refile(args, parser) -> int:
    from .paths import repo_relative
    from .records import RecordError
    from .refile import refile_all

    try:
        written = refile_all(args.records, args.into, args.why)
    except (RecordError, FileExistsError) as err:
        parser.error(str(err))
    for path in written:
        print(repo_relative(path))
    print(f"{len(written)} records filed in the {args.into} grid")
    return 0


def _reproduce(args, parser) -> int:
    import torch

    from .records import RecordError
    from .reproduce import format_reproduction, reproduce, save_reproduction

    torch.set_num_threads(1)  # as the sweep's workers train: one thread a run
    try:
        result = reproduce(args.record, check=not args.no_check, precision=args.precision)
    except RecordError as err:
        parser.error(str(err))
    print(format_reproduction(result))
    if args.save:
        try:
            command = " ".join(["python -m copycat_lite reproduce", args.record, *(["--no-check"] if args.no_check else []),
                                *([f"--precision {args.precision}"] if args.precision else []), "--save"])
            print(f"kept: {save_reproduction(result, command=command)}")
        except FileExistsError as err:
            parser.error(str(err))
    return 0


COMMANDS = {"sweep": _sweep, "table": _table, "variants": _variants, "recipe": _recipe, "collect": _collect,
            "analyse": _analyse, "experts": _experts, "reproduce": _reproduce, "refile": _refile}


if __name__ == "__main__":
    raise SystemExit(main())
