"""Tables read from records, never from runs: they return rows (dicts) or markdown.

* Table 3 (MuJoCo-Image returns) beside the paper's, the appendix's Table 10 (Ant, Reacher,
  Humanoid) likewise, and the variants (tuning) table;
* the toy world's outcome table, and NoCrash's grid of success rates (condition x traffic);
* Table 4 (intervention and probes) beside the paper's, and the analysis tables
  (:mod:`copycat_lite.experiments.analyses` writes those records);
* the learning curves and the ablations' rows (lesson 7).
"""

from __future__ import annotations

import glob
from pathlib import Path

from ..experiments.worlds import CONDITIONS, TOY, method_order, world_class
from ..methods import ABLATIONS, METHODS, is_oracle
from ..paper import paper_table
from ..paths import RESULTS_DIR
from ..presets import EXTRA_TASKS, preset_name
from ..records import (
    Summary,
    analysis_world,
    format_summary,
    load_records,
    markdown_table,
    record_set,
    record_set_preset,
    record_tasks,
    summarise,
    summary_table,
)
from ..worlds.toy import DENSITIES
from .training_sets import record_digest

MUJOCO_METHODS = tuple(METHODS)  # all seven: BCSO, BCOH, OURS, HD, FCA, Keyframe, DAgger


PAPER_TASK_NAMES = {"Hopper-v5": "Hopper", "Walker2d-v5": "Walker2D", "HalfCheetah-v5": "HalfCheetah",
                    "Ant-v5": "Ant", "Reacher-v5": "Reacher", "Humanoid-v5": "Humanoid"}


# the appendix's Table 10 compares BCOH, Keyframe and OURS; BCSO runs beside them as the floor (no paper number)
TABLE10_METHODS = ("BCSO", "BCOH", "Keyframe", "OURS")


TOY_COLUMNS = ("success_rate", "collision_rate", "timeout_rate", "red_light_rate", "stalled_share",
               "red_light_compliance", "intervention_change_rate")


TOY_LABELS = {"success_rate": "success %", "collision_rate": "collision %", "timeout_rate": "timeout %",
              "red_light_rate": "ran a red light %", "stalled_share": "stalled while the expert drives %",
              "red_light_compliance": "red lights obeyed %", "intervention_change_rate": "intervention change %"}


TOY_TRAFFICS = DENSITIES  # the traffic columns of NoCrash's grid (``mixed`` draws one per episode)


CONDITION_LABELS = {"training": "training", "new_weather": "new weather", "new_town": "new town",
                    "new_town_weather": "new town & weather"}


ANALYSIS_COLUMNS = ("intervention_change_rate", "probe_prev_action_mse", "probe_prev_action_normalised_mse",
                    "probe_action_normalised_mse")


ATTENTION_COLUMNS = ("lead_attribution_share", "lead_pixel_share", "lead_neighbourhood_share",
                     "lead_neighbourhood_pixel_share", "lead_pointing_rate")


ANALYSIS_LABELS = {"intervention_change_rate": "change %", "probe_prev_action_mse": "probe MSE a_{t-1} x1e-2",
                   "probe_prev_action_normalised_mse": "probe MSE a_{t-1} / Var", "probe_action_normalised_mse":
                   "probe MSE a_t / Var (control)", "lead_attribution_share": "Grad-CAM on the lead car %",
                   "lead_pixel_share": "lead car pixels % (chance)",
                   "lead_neighbourhood_share": "Grad-CAM near the lead car %",
                   "lead_neighbourhood_pixel_share": "near-lead-car pixels % (chance)",
                   "lead_pointing_rate": "map peaks near the lead car %"}


ABLATION_REFERENCES = ("OURS", "BCOH", "Keyframe")  # the recorded methods the ablations are read against


def toy_table(preset: str | None = None, world: str = TOY, root: Path | None = None) -> str:
    """Markdown: the recorded toy runs of a preset (or an archived set), mean ± std over seeds (percentages)."""
    records = sorted(load_records(record_set(preset), world, root=root), key=lambda r: method_order(r["method"]))
    return markdown_table(summary_table(records, TOY_COLUMNS), TOY_LABELS, scale=100) if records else "_no records_"


def condition_key(condition: str, traffic: str, outcome: str = "success") -> str:
    """The record key of one cell of NoCrash's grid: ``regular_success_rate``, ``new_town_dense_success_rate``, ..."""
    return f"{traffic}_{outcome}_rate" if condition == "training" else f"{condition}_{traffic}_{outcome}_rate"


def toy_conditions_rows(preset: str | None = None, world: str = TOY, methods=None,
                        root: Path | None = None, seeds=None) -> list[dict]:
    """NoCrash's grid from the toy records: one row per (method, condition, traffic), for plots.

    Each row holds ``method``, ``condition`` (``training`` and the held-out ones of
    :data:`~copycat_lite.experiments.worlds.CONDITIONS`), ``traffic`` (``regular``,
    ``dense``), and the success rate's ``mean`` and ``std`` over the recorded seeds
    (fractions, not percentages) with ``n``, the seeds that recorded it (``mean`` and
    ``std`` are None where no record has the key). ``methods``: default, every
    method with records, in the tables' order. ``seeds``: only the records of these seeds
    (default: every recorded seed; e.g. the design seeds apart from the confirmation ones).
    """
    records = load_records(preset_name(preset), world, root=root)
    if seeds is not None:
        records = [r for r in records if r["seed"] in set(seeds)]
    if methods is None:
        methods = sorted({r["method"] for r in records}, key=method_order)
    cells = [(c, t) for c in CONDITIONS for t in TOY_TRAFFICS]
    table = summary_table(records, [condition_key(c, t) for c, t in cells])
    rows = []
    for method in methods:
        for condition, traffic in cells:
            found = table.get(method, {}).get(condition_key(condition, traffic))
            n = found.n if found is not None else 0
            rows.append({"method": method, "condition": condition, "traffic": traffic,
                         "mean": found.mean if n else None, "std": found.std if n else None, "n": n})
    return rows


def toy_conditions_table(preset: str | None = None, world: str = TOY, methods=None, root: Path | None = None,
                         seeds=None) -> str:
    """Markdown: NoCrash's grid, success % (mean ± std over seeds) per method and (condition, traffic) cell.

    Conditions: training (town A, clear), new weather, new town, new town & weather;
    traffic: regular and dense (each episode of a ``mixed`` evaluation is one of them).
    A cell no record holds shows "–"; a cell recorded by fewer seeds than the row's
    fullest cell says ``(n=k)``; ``seeds`` is that fullest cell's count.
    """
    rows = toy_conditions_rows(preset, world, methods, root, seeds)
    if not rows:
        return "_no records_"
    cells = list(dict.fromkeys((r["condition"], r["traffic"]) for r in rows))
    by_method: dict[str, dict] = {}
    for r in rows:
        by_method.setdefault(r["method"], {})[(r["condition"], r["traffic"])] = r

    def show(r, seeds):
        if not r["n"]:
            return "–"
        cell = format_summary(Summary(r["mean"], r["std"], r["n"]), 1, scale=100)
        return cell + ("" if r["n"] == seeds else f" (n={r['n']})")

    head = "| method | " + " | ".join(f"{CONDITION_LABELS.get(c, c)}, {t}" for c, t in cells) + " | seeds |"
    lines = [head, "|---|" + "---|" * (len(cells) + 1)]
    for method, found in by_method.items():
        seeds = max(r["n"] for r in found.values())
        lines.append(f"| {method} | " + " | ".join(show(found[cell], seeds) for cell in cells) + f" | {seeds} |")
    return "\n".join(lines)


def reward_table_of(task: str) -> tuple[str, tuple[str, ...]]:
    """The paper's reward table a task belongs to: its key in ``data/paper/tables.json``, and our rows."""
    if task in EXTRA_TASKS:
        return "table10_more_mujoco_image_reward", TABLE10_METHODS
    return "table3_mujoco_image_reward", MUJOCO_METHODS


def paper_rewards(task: str) -> tuple[dict, dict | None]:
    """The paper's reward table that holds ``task`` (Table 3, or the appendix's Table 10 for Ant, Reacher,
    Humanoid) and that task's ``{"mean": [...], "std": [...]}`` in the table's method order (None if absent)."""
    paper = paper_table(reward_table_of(task)[0])
    return paper, paper.get(PAPER_TASK_NAMES.get(task, task))


def reward_table(preset: str | None = None, tasks=None, root: Path | None = None, methods=None,
                 seeds=None) -> list[dict]:
    """Table 3 (or 10) rows: per (task, method), our mean ± std over seeds beside the paper's, from the records.

    ``methods``: the rows (default: the seven on Table 3's tasks, :data:`TABLE10_METHODS` on Table 10's).
    ``seeds``: only these seeds' records (None: every recorded seed; the grid's seeds keep a later
    confirmation on seeds 5-9 out of its table).
    """
    name, tasks = record_tasks(preset, tasks)
    seeds = None if seeds is None else set(seeds)
    rows = []
    for task in tasks:
        records = [r for r in load_records(name, task, root=root) if seeds is None or r["seed"] in seeds]
        table = summary_table(records, ["mean_return"])
        paper, paper_task = paper_rewards(task)
        for method in (methods or reward_table_of(task)[1]):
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


def return_digits(values) -> int:
    """Decimals a task's returns are shown with: none where they run in the hundreds, one below 100
    (Reacher's returns are a few units apart: -9.0 ± 0.3 would read as -9 ± 0)."""
    scale = max((abs(v) for v in values if v is not None), default=0.0)
    return 0 if scale >= 100 else 1


def task_digits(rows: list[dict]) -> dict[str, int]:
    """Per task of :func:`reward_table` rows, the decimals its returns (ours and the paper's) are shown with."""
    tasks = dict.fromkeys(r["task"] for r in rows)
    return {t: return_digits([v for r in rows if r["task"] == t for v in (r["mean"], r["paper_mean"])]) for t in tasks}


def format_reward_table(rows: list[dict]) -> str:
    """Markdown: one row per method, one column per task, ``ours | paper`` in each cell; "–" where the
    method is not in that task's table (HD, FCA and DAgger on Table 10's tasks)."""
    tasks = list(dict.fromkeys(r["task"] for r in rows))
    methods = list(dict.fromkeys(r["method"] for r in rows))
    cell = {(r["task"], r["method"]): r for r in rows}

    digits = task_digits(rows)

    def show(mean, std, n=None, k=0):
        if mean is None:
            return "n/a"
        if n is None:  # the paper's cell: its std is the paper's own
            return f"{mean:.{k}f} ± {std:.{k}f}"
        return format_summary(Summary(mean, std, n), k) + f" (n={n})"

    head = "| method | " + " | ".join(f"{t} (ours) | {t} (paper)" for t in tasks) + " |"
    rule = "|---|" + "---|---|" * len(tasks)
    lines = [head, rule]
    for method in methods:
        parts = []
        for task in tasks:
            r = cell.get((task, method))
            if r is None:
                parts += ["–", "–"]
                continue
            parts += [show(r["mean"], r["std"], r["seeds"] or None, digits[task]),
                      show(r["paper_mean"], r["paper_std"], k=digits[task])]
        label = f"{method} (oracle)" if is_oracle(method) else method
        lines.append(f"| {label} | " + " | ".join(parts) + " |")
    return "\n".join(lines)


def learning_curve_rows(preset: str | None = None, task: str = "Hopper-v5", methods=("BCSO", "BCOH", "OURS"),
                        key: str = "mean_return", root: Path | None = None) -> list[dict]:
    """Return against training budget: per (method, budget), mean and sample std over the seeds that recorded it.

    From each record's ``learning_curve`` (runner.learning_curve: what a run of each budget
    keeps, evaluated in closed loop). Rows: ``method``, ``budget``, ``mean``, ``std``, ``n``, ``values``.
    """
    name = record_set(preset)
    points: dict[tuple[str, int], list[float]] = {}
    for record in load_records(name, task, root=root):
        if record["method"] in methods:
            for point in record["metrics"].get("learning_curve", ()):
                points.setdefault((record["method"], point["budget"]), []).append(point[key])
    rows = []
    for (method, budget), values in sorted(points.items(), key=lambda kv: (method_order(kv[0][0]), kv[0][1])):
        stats = summarise(values)
        rows.append({"method": method, "budget": budget, "mean": stats.mean, "std": stats.std, "n": stats.n,
                     "values": values})
    return rows


def variant_worlds(name: str, task: str, root: Path | None = None) -> list[str]:
    """``task`` and every recorded variant world of it (``task+KEY=VALUE``) in record set ``name``."""
    base = (RESULTS_DIR if root is None else Path(root)) / name
    return [task] + sorted(p.name for p in base.glob(glob.escape(task) + "+*")
                           if p.is_dir() and not p.name.endswith("-analysis"))


def variant_rows(preset: str | None, task: str, methods=MUJOCO_METHODS, root: Path | None = None) -> list[dict]:
    """The preset's grid on ``task`` and every recorded variant of it (a tuning study), from the records.

    One row per (variant, method) with records: the returns and validation action MSE
    per seed, and, for a variant, the preset's own runs *on the same seeds* beside it
    (seeds differ in data order and initialisation: only a paired comparison says
    what the setting changed). ``same_validation_rows`` is false where the validation MSE is
    measured on other rows than the preset's and so does not compare with it: a variant of the
    demonstrations (its world's ``demonstration_settings``), or a pair of records whose
    validation actions' digests differ (made on another machine's collection), or of which
    only one keeps a digest (one made before records kept it, the other after: not the
    same set, or not known to be).
    """
    name = record_set(preset)
    worlds = variant_worlds(name, task, root)
    demonstration_settings = world_class(task).demonstration_settings
    records = {world: load_records(name, world, root=root) for world in worlds}
    by_world = {world: {(r["method"], r["seed"]): r["metrics"] for r in recs} for world, recs in records.items()}
    val_digest = {world: {(r["method"], r["seed"]): record_digest(r, "val") for r in recs}
                  for world, recs in records.items()}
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
                "same_validation_rows": not changed[world] & set(demonstration_settings) and all(
                    val_digest[world][method, seed] == val_digest[task].get((method, seed),
                                                                            val_digest[world][method, seed])
                    for seed in seeds),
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
        return format_summary(summarise(values), digits)

    # returns with the decimals the reward tables give the task (one below 100: Reacher's -9.3)
    k = return_digits([v for r in rows for v in (*r["returns"], *(r["preset_returns"] or ()))])
    lines = ["| variant | method | seeds | return | the preset, same seeds | val. action MSE | the preset, same seeds "
             "| best iteration |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['variant']} | {r['method']} | {','.join(map(str, r['seeds']))} | {show(r['returns'], k)} | "
                     f"{show(r['preset_returns'], k) if r['is_variant'] else ''} | "
                     f"{show(r['val_action_mse'], 4)}{'' if r['same_validation_rows'] else ' (other rows)'} | "
                     f"{show(r['preset_val_action_mse'], 4) if r['is_variant'] else ''} | "
                     f"{', '.join(map(str, r['best_iteration']))} |")
    return "\n".join(lines)


def ablation_rows(preset: str | None, world: str, metric: str = "success_rate", seeds=None,
                  root: Path | None = None) -> list[dict]:
    """Per variant (and the references OURS, BCOH, Keyframe): the metric's seed values, mean ± std, and the paper's.

    ``seeds``: the records of these seeds only (default: the preset's seeds of the world, the
    seeds the ablations ran on, so every row compares the same seeds). The paper's numbers are
    CARLA NoCrash Dense successes (%): another world, compare orderings, not heights.
    """
    name = record_set(preset)
    if seeds is None:
        seeds = world_class(world).preset_settings(record_set_preset(name), world).seeds
    paper = paper_table("table5_ablations")
    values: dict[str, list[tuple[int, float]]] = {}
    for record in load_records(name, world, root=root):
        if record["seed"] in set(seeds) and record["metrics"].get(metric) is not None:
            values.setdefault(record["method"], []).append((record["seed"], float(record["metrics"][metric])))
    rows = []
    for method in (*ABLATION_REFERENCES, *ABLATIONS):
        seed_values = sorted(values.get(method, []))
        row = {"method": method, "seeds": [s for s, _ in seed_values], "values": [v for _, v in seed_values],
               "mean": None, "std": None, "paper_mean": None, "paper_std": None,
               "paper_row": ABLATIONS[method].paper_row if method in ABLATIONS else method}
        if seed_values:
            summary = summarise(row["values"])
            row.update(mean=summary.mean, std=summary.std)
        if method in paper["methods"]:
            k = paper["methods"].index(method)
            row.update(paper_mean=paper["success_mean"][k], paper_std=paper["success_std"][k])
        rows.append(row)
    return rows


def paper_table4() -> dict[str, dict[str, float]]:
    """The paper's Table 4 (CARLA, validation set) by method: change % and probe MSE of a_{t-1} x 1e-2."""
    table = paper_table("table4_analysis")
    return {m: {"change_percent": c, "probe_mse_x1e-2": p}
            for m, c, p in zip(table["methods"], table["intervention_change_percent"], table["probe_mse_prev_action_x1e-2"])}


def _cell(values: list[float], scale: float = 1.0, digits: int = 2) -> str:
    values = [v for v in values if v is not None]
    if not values:
        return "n/a"
    return format_summary(summarise(values), digits, scale)  # mean and sample std, as every other table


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
    for method in sorted(grouped, key=method_order):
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


def analysis_table(preset: str, world: str, columns=ANALYSIS_COLUMNS, root: Path | None = None) -> str:
    """Markdown: the recorded analyses of one world, mean ± std over seeds (percentages where labelled so)."""
    records = sorted(load_records(record_set(preset), analysis_world(world), root=root),
                     key=lambda r: method_order(r["method"]))
    if not records:
        return "_no records_"
    scaled = []
    for r in records:  # the paper's units: change in %, probe MSE x 1e-2, normalised MSE as it is
        m = dict(r["metrics"])
        for key in ("intervention_change_rate", *ATTENTION_COLUMNS):
            if m.get(key) is not None:
                m[key] = 100 * m[key]
        if m.get("probe_prev_action_mse") is not None:
            m["probe_prev_action_mse"] = 100 * m["probe_prev_action_mse"]
        scaled.append({"method": r["method"], "metrics": m})
    return markdown_table(summary_table(scaled, columns), ANALYSIS_LABELS, digits=2)
