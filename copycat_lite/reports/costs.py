"""What the recorded runs cost, from their records: where each run's time went, and a grid's core-hours."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..methods import ABLATIONS
from ..paths import DATA_DIR
from ..presets import ALL_TASKS, get_preset
from ..records import load_records, record_set, record_set_preset, record_tasks
from .tables import MUJOCO_METHODS

# the recorded method whose network each ablation matches in size (its cost estimate); OURS's two streams otherwise
ABLATION_COST_LIKE = {"Memory-only-residual": "BCOH", "Memory-only-learned": "BCOH"}


def ablation_cost(preset: str | None, task: str, seeds=None, root: Path | None = None) -> list[dict]:
    """Per ablation on a MuJoCo-Image task: its recorded runs, and the core-hours its missing seeds would take.

    Estimated from the task's recorded runs of the method whose network the variant matches in
    size (:data:`ABLATION_COST_LIKE`: BCOH's one stream, else OURS's two), median wall time per run.
    """
    name = record_set(preset)
    seeds = tuple(get_preset(record_set_preset(name)).mujoco.seeds if seeds is None else seeds)
    walls: dict[str, list[float]] = {}
    recorded: dict[str, set[int]] = {}
    for record in load_records(name, task, root=root):
        walls.setdefault(record["method"], []).append(float(record["provenance"]["wall_s"]))
        recorded.setdefault(record["method"], set()).add(record["seed"])
    rows = []
    for method in ABLATIONS:
        missing = [s for s in seeds if s not in recorded.get(method, set())]
        twin = ABLATION_COST_LIKE.get(method, "OURS")
        like = walls.get(twin, [])
        rows.append({"method": method, "task": task, "recorded": len(recorded.get(method, set()) & set(seeds)),
                     "missing": len(missing), "like": twin, "like_runs": len(like),
                     "estimated_core_h": len(missing) * float(np.median(like)) / 3600 if like else None})
    return rows


COST_PARTS = ("train_s", "eval_s", "curve_eval_s")  # training (with its validations), evaluation, learning curve


def cost_rows(preset: str | None = None, tasks=None, methods=MUJOCO_METHODS, root: Path | None = None) -> list[dict]:
    """Where each recorded run's time went, from its record: one row per run.

    ``train_s`` is the training loop with its validations (DAgger: all its rounds, with the
    expert's labelling between them), ``eval_s`` the closed-loop evaluation, ``curve_eval_s``
    the learning curve's evaluations, ``other_s`` the rest of the run's wall time (loading the
    demonstrations, building the model, saving). A run resumed from a checkpoint records the wall
    time of its last process only, while its ``train_s`` counts all of its training: there
    ``resumed`` is True and ``wall_s`` is the sum of the parts (its other time before the resume
    is not known). ``overlapped`` is how many runs the sweep ran
    at once: timings of runs that shared the CPU with others are not a quiet machine's.
    ``precision`` is what the run trained in (``auto`` resolves to bf16 only on CPUs with native
    bf16) and ``cpu_model`` the CPU's name where the record has it (records since 2026-12-17).
    """
    name, tasks = record_tasks(preset, tasks)
    rows = []
    for task in tasks:
        for record in load_records(name, task, root=root):
            if record["method"] not in methods:
                continue
            m, wall = record["metrics"], record["provenance"]["wall_s"]
            parts = {"train_s": m.get("dagger_train_s", m["train_s"]), "eval_s": m["eval_s"],
                     "curve_eval_s": m.get("curve_eval_s", 0.0)}
            # a run resumed from a checkpoint: its wall_s is the last process's, its train_s all of training's
            resumed = sum(parts.values()) > wall
            wall = max(wall, sum(parts.values()))
            rows.append({"task": task, "method": record["method"], "seed": record["seed"], "wall_s": wall, **parts,
                         "resumed": resumed,
                         "other_s": max(wall - sum(parts.values()), 0.0), "ms_per_iteration": m["ms_per_iteration"],
                         "iterations_run": m["iterations_run"], "workers": record["config"]["mujoco"]["workers"],
                         "precision": record["config"].get("precision"),
                         "cpu_model": (record["provenance"].get("machine") or {}).get("cpu_model")})
    return rows


def grid_cost(preset: str | None = None, tasks=None, methods=MUJOCO_METHODS, seeds=None, workers: int | None = None,
              root: Path | None = None) -> dict:
    """What the recorded part of a grid cost and an estimate of what its missing runs will.

    The estimate for a missing (task, method, seed) is the median wall time of that task and
    method's recorded runs, else of the task's recorded runs of any method (labelled so: the
    methods' steps differ by up to 2.4x, benchmarks/train_speed.py), else nothing (``unknown``).
    Core-hours are summed wall times (each run holds one core); ``wall_h`` divides by ``workers``
    (the preset's), as a sweep that keeps every worker busy would take.
    """
    name, tasks = record_tasks(preset, tasks)
    settings = get_preset(record_set_preset(name)).mujoco
    seeds = tuple(settings.seeds if seeds is None else seeds)
    workers = settings.workers if workers is None else workers
    rows = cost_rows(preset, tasks, methods, root)
    done = {(r["task"], r["method"], r["seed"]): r for r in rows}
    per_task = []
    for task in tasks:
        task_rows = [r for r in rows if r["task"] == task]
        estimated, by_task_median, unknown = 0.0, 0, 0
        for method in methods:
            recorded = [r["wall_s"] for r in task_rows if r["method"] == method]
            missing = [s for s in seeds if (task, method, s) not in done]
            if not missing:
                continue
            if recorded:
                estimated += len(missing) * float(np.median(recorded))
            elif task_rows:
                estimated += len(missing) * float(np.median([r["wall_s"] for r in task_rows]))
                by_task_median += len(missing)
            else:
                unknown += len(missing)
        recorded_s = {part: sum(r[part] for r in task_rows) for part in (*COST_PARTS, "other_s", "wall_s")}
        per_task.append({"task": task, "runs_recorded": len(task_rows),
                         "runs_missing": len(methods) * len(seeds) - sum(r["seed"] in seeds for r in task_rows),
                         "recorded_core_h": recorded_s["wall_s"] / 3600,
                         "share": {part: recorded_s[part] / max(recorded_s["wall_s"], 1e-9)
                                   for part in (*COST_PARTS, "other_s")},
                         "estimated_missing_core_h": estimated / 3600, "estimated_by_task_median": by_task_median,
                         "unknown": unknown})
    total_recorded = sum(t["recorded_core_h"] for t in per_task)
    total_missing = sum(t["estimated_missing_core_h"] for t in per_task)
    return {"tasks": per_task, "workers": workers, "recorded_core_h": total_recorded,
            "estimated_missing_core_h": total_missing, "estimated_total_wall_h": (total_recorded + total_missing) / workers,
            "unknown": sum(t["unknown"] for t in per_task)}


def reproduce_cost(record_sets=("lite", "lite-grid1"), tasks=None, methods=MUJOCO_METHODS,
                   root: Path | None = None) -> list[dict]:
    """What ``python -m copycat_lite reproduce RECORD`` costs per MuJoCo-Image task: one run's wall time.

    Read, for each task, from the first of ``record_sets`` with runs of it (the preset's grid as it is
    re-made, else the archived one): ``runs``, the median and range of their wall time (training,
    validations and evaluation; a resumed run's parts summed, :func:`cost_rows`), the CPU model of
    most of them and how many the sweep ran at once (``workers``; runs that shared a 2-core CPU
    with another took longer than one alone). The first reproduction on a machine also collects
    the task's demonstrations, which no run record times.
    """
    rows = []
    for task in (ALL_TASKS if tasks is None else tasks):
        for name in record_sets:
            runs = cost_rows(name, [task], methods, root)
            if runs:
                break
        else:
            continue
        walls = np.array([r["wall_s"] for r in runs])
        cpus = [r["cpu_model"] for r in runs if r["cpu_model"]]
        rows.append({"task": task, "record_set": name, "runs": len(runs), "median_s": float(np.median(walls)),
                     "min_s": float(walls.min()), "max_s": float(walls.max()),
                     "cpu_model": max(set(cpus), key=cpus.count) if cpus else None,
                     "workers": sorted({r["workers"] for r in runs})})
    return rows


def format_reproduce_cost(rows: list[dict]) -> str:
    """Markdown: one row per task of :func:`reproduce_cost`, minutes per re-made run."""
    if not rows:
        return "_no records_"
    lines = ["| task | read from | runs | minutes per run, median | range | CPU (most runs) | runs at once |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['task']} | `{r['record_set']}` | {r['runs']} | {r['median_s'] / 60:.1f} "
                     f"| {r['min_s'] / 60:.1f}-{r['max_s'] / 60:.1f} | {r['cpu_model'] or 'not recorded'} "
                     f"| {', '.join(map(str, r['workers']))} |")
    return "\n".join(lines)


# the README's lesson-times block: what benchmarks/lesson_times.py measured, per preset
LESSON_TIMES_PATH = DATA_DIR / "reference" / "lesson_times.json"
LESSON_TIMES_BEGIN, LESSON_TIMES_END = "<!-- lesson-times:begin -->", "<!-- lesson-times:end -->"


def _read_kept(path: Path) -> dict:
    """A benchmark's kept JSON (``data/reference/``), ``{}`` where it has not been kept yet."""
    return json.loads(Path(path).read_text()) if Path(path).exists() else {}


def read_lesson_times(path: Path | None = None) -> dict:
    """The kept lesson timings, ``{preset: entry}`` (``benchmarks/lesson_times.py``); ``{}`` if none are kept."""
    return _read_kept(LESSON_TIMES_PATH if path is None else path)


def _measured_on(entry: dict) -> str:
    """When and where a kept benchmark ran: ``2026-12-24, AMD EPYC (avx512_bf16), 2 cores``."""
    from ..devices import cpu_kind

    return f"{entry['started'][:10]}, {cpu_kind(entry['machine'])}, {entry['machine'].get('cpu_count')} cores"


def _minutes(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 90 else f"{seconds / 60:.1f} min"


def format_lesson_times(kept: dict, work: dict[str, int] | None = None) -> str:
    """Markdown: one row per lesson, a column per preset and pass, then where and when each was measured.

    ``work``: ``{lesson: minutes}``, the student's work each lesson states for its exercises and
    questionnaire (:func:`copycat_lite.classroom.work_minutes`), a last column where given. It is the
    lesson's own estimate, not a measurement; the column's head says so.
    """
    if not kept:
        return "_not measured yet: python benchmarks/lesson_times.py_"
    columns, lessons = [], []
    for preset, entry in sorted(kept.items(), key=lambda item: item[0] != "lite"):  # lite first
        for number, rows in enumerate(entry["passes"]):
            head = f"`{preset}`, " + ("first run" if number == 0 else "again" if number == 1 else f"run {number + 1}")
            columns.append((head, {r["lesson"]: r for r in rows}))
            lessons += [r["lesson"] for r in rows if r["lesson"] not in lessons]
    heads = [head for head, _ in columns] + (["student's work, as the lesson states it"] if work else [])
    lines = ["| lesson | " + " | ".join(heads) + " |", "|---" * (len(heads) + 1) + "|"]
    for lesson in sorted(lessons):
        cells = [_minutes(rows[lesson]["seconds"]) if lesson in rows else "–" for _, rows in columns]
        if work:
            cells.append(f"about {work[lesson]} min" if work.get(lesson) else "–")
        lines.append(f"| `{lesson}` | " + " | ".join(cells) + " |")
    totals = [_minutes(sum(r["seconds"] for r in rows.values())) for _, rows in columns]
    if work:
        totals.append(f"about {sum(work.get(lesson, 0) for lesson in lessons) / 60:.1f} h")
    lines.append("| all | " + " | ".join(totals) + " |")
    notes = []
    for preset, entry in kept.items():
        cache = ("an empty model cache" if entry["cache_models_at_start"] == 0
                 else f"{entry['cache_models_at_start']} models cached")
        notes.append(f"`{preset}`: {_measured_on(entry)}, commit {entry['git_commit'][:7]}, starting from {cache}")
    return "\n".join(lines) + "\n\nMeasured by `python benchmarks/lesson_times.py` (" + "; ".join(notes) + ")."


# the README's ci-times block: what benchmarks/ci_time.py measured, per CPU kind
CI_TIMES_PATH = DATA_DIR / "reference" / "ci_times.json"
CI_TIMES_BEGIN, CI_TIMES_END = "<!-- ci-times:begin -->", "<!-- ci-times:end -->"


def read_ci_times(path: Path | None = None) -> dict:
    """The kept CI timings, ``{cpu kind: entry}`` (``benchmarks/ci_time.py``); ``{}`` if none are kept."""
    return _read_kept(CI_TIMES_PATH if path is None else path)


def format_ci_times(kept: dict) -> str:
    """Markdown: one row per CPU kind on which ``benchmarks/ci_time.py`` ran ``.ci/run`` on a clean clone."""
    if not kept:
        return "_not measured yet: python benchmarks/ci_time.py_"
    lines = ["| CPU | measured | commit | tests | install | tests phase | in all | other busy processes at start |",
             "|---|---|---|---|---|---|---|---|"]
    for kind, entry in sorted(kept.items(), key=lambda item: item[1]["started"], reverse=True):
        phases, counts = entry["phases"], entry["counts"]
        tests = ", ".join(f"{n} {word}" for word, n in counts.items()) or "not read"
        lines.append(f"| {kind}, {entry['machine'].get('cpu_count')} cores | {entry['started'][:10]} "
                     f"| {entry['git_commit'][:7]} | {tests} | {_minutes(phases.get('install', float('nan')))} "
                     f"| {_minutes(phases.get('tests', float('nan')))} | {_minutes(sum(phases.values()))} "
                     f"| {entry['busy_processes_at_start']} |")
    return "\n".join(lines)


# one training step per method and precision, per CPU kind: what benchmarks/train_speed.py --save kept
TRAIN_SPEED_PATH = DATA_DIR / "reference" / "train_speed.json"


def read_train_speed(path: Path | None = None) -> dict:
    """The kept step timings, ``{preset: {cpu kind: entry}}`` (``benchmarks/train_speed.py --save``)."""
    return _read_kept(TRAIN_SPEED_PATH if path is None else path)


# the README's toy-grid block: what benchmarks/toy_grid_time.py measured
TOY_GRID_TIMES_PATH = DATA_DIR / "reference" / "toy_grid_times.json"
TOY_GRID_BEGIN, TOY_GRID_END = "<!-- toy-grid-times:begin -->", "<!-- toy-grid-times:end -->"


def read_toy_grid_times(path: Path | None = None) -> dict:
    """The kept toy-grid timings, ``{preset: {world: entry}}`` (``benchmarks/toy_grid_time.py``)."""
    return _read_kept(TOY_GRID_TIMES_PATH if path is None else path)


def format_toy_grid_times(kept: dict) -> str:
    """Markdown: one row per (preset, toy world) grid that ``benchmarks/toy_grid_time.py`` timed."""
    if not kept:
        return "_not measured yet: python benchmarks/toy_grid_time.py_"
    lines = ["| preset | world | runs | workers | wall time | measured on |", "|---|---|---|---|---|---|"]
    for preset, grids in sorted(kept.items()):
        for world, g in sorted(grids.items()):
            lines.append(f"| `{preset}` | `{world}` | {g['runs']} ({len(g['methods'])} methods × {len(g['seeds'])} "
                         f"seeds) | {g['workers']} | {_minutes(g['wall_s'])} | {_measured_on(g)}, "
                         f"commit {g['git_commit'][:7]} |")
    return "\n".join(lines)


def format_lesson_time(lesson: str, kept: dict | None = None) -> str:
    """One line a lesson prints about itself: what ``benchmarks/lesson_times.py`` measured for ``lesson``
    (its file name) per preset and pass, and on which machine."""
    kept = read_lesson_times() if kept is None else kept
    parts, where = [], None
    for preset, entry in sorted(kept.items(), key=lambda item: item[0] != "lite"):  # lite first
        times = [next((r["seconds"] for r in rows if r["lesson"] == lesson), None) for rows in entry["passes"]]
        if times[0] is None:
            continue
        start = ("on a fresh clone (an empty model cache)" if entry["cache_models_at_start"] == 0
                 else "with the cache as it was")
        text = f"`{preset}` {_minutes(times[0])}" + (f" {start}" if preset == "lite" else "")
        if len(times) > 1 and times[1] is not None:
            text += f", {_minutes(times[1])} again"
        parts.append(text)
        if where is None:
            where = _measured_on(entry)
    if not parts:
        return f"{lesson}: run time not measured yet (python benchmarks/lesson_times.py)"
    return f"Measured run time of {lesson}: " + "; ".join(parts) + f" (benchmarks/lesson_times.py, {where})."
