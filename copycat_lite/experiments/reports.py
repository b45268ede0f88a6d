"""Reports: tables and verdicts read from records, never from runs.

* Table 3 (MuJoCo-Image returns) beside the paper's, the appendix's Table 10 (Ant, Reacher,
  Humanoid) likewise, and the variants (tuning) table;
* the toy world's outcome table, and NoCrash's grid of success rates (condition x traffic);
* Table 4 (intervention and probes) beside the paper's, its ordering verdicts, and the
  analysis tables (:mod:`copycat_lite.experiments.analyses` writes those records).
"""

from __future__ import annotations

import glob
from pathlib import Path

import numpy as np

from ..methods import ABLATIONS, METHODS
from ..paper import paper_table
from ..paths import RESULTS_DIR
from ..presets import EXTRA_TASKS, MAIN_TASKS, get_preset, preset_name
from ..records import (Summary, format_summary, load_records, markdown_table, record_set, record_set_preset, summarise,
                       summary_table)
from ..worlds.toy import DENSITIES
from .worlds import CONDITIONS, TOY, method_order, world_class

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


def analysis_world(world: str) -> str:
    """The ``world`` of an analysis record: ``toy-analysis``, ``Hopper-v5-analysis``, ..."""
    return f"{world}-analysis"


def toy_table(preset: str | None = None, world: str = TOY) -> str:
    """Markdown: the recorded toy runs of a preset, mean ± std over seeds (percentages)."""
    records = sorted(load_records(preset_name(preset), world), key=lambda r: method_order(r["method"]))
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


# -- Table 3 ----------------------------------------------------------------------------

def _record_tasks(preset: str | None, tasks) -> tuple[str, tuple[str, ...]]:
    """The record set to read (a preset's or an archive's) and the tasks: ``tasks``, else its preset's."""
    name = record_set(preset)
    return name, tuple(get_preset(record_set_preset(name)).mujoco.tasks if tasks is None else tasks)


def _reward_table_of(task: str) -> tuple[str, tuple[str, ...], tuple]:
    """The paper's reward table a task belongs to: its key, our rows, and the ordering claims checked on it."""
    if task in EXTRA_TASKS:
        return "table10_more_mujoco_image_reward", TABLE10_METHODS, TABLE10_CLAIMS
    return "table3_mujoco_image_reward", MUJOCO_METHODS, TABLE3_CLAIMS


def paper_rewards(task: str) -> tuple[dict, dict | None]:
    """The paper's reward table that holds ``task`` (Table 3, or the appendix's Table 10 for Ant, Reacher,
    Humanoid) and that task's ``{"mean": [...], "std": [...]}`` in the table's method order (None if absent)."""
    paper = paper_table(_reward_table_of(task)[0])
    return paper, paper.get(PAPER_TASK_NAMES.get(task, task))


def reward_table(preset: str | None = None, tasks=None, root: Path | None = None, methods=None) -> list[dict]:
    """Table 3 (or 10) rows: per (task, method), our mean ± std over seeds beside the paper's, from the records.

    ``methods``: the rows (default: the seven on Table 3's tasks, :data:`TABLE10_METHODS` on Table 10's).
    """
    name, tasks = _record_tasks(preset, tasks)
    rows = []
    for task in tasks:
        table = summary_table(load_records(name, task, root=root), ["mean_return"])
        paper, paper_task = paper_rewards(task)
        for method in (methods or _reward_table_of(task)[1]):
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
        label = f"{method} (oracle)" if method == "DAgger" else method
        lines.append(f"| {label} | " + " | ".join(parts) + " |")
    return "\n".join(lines)


def _record_digest(record: dict, split: str, key: str = "actions_sha256") -> str | None:
    """A digest of the demonstrations a record trained (``"train"``) or validated (``"val"``) on: of their
    actions (``key="actions_sha256"``) or frames (``"frames_sha256"``); None in records made before they kept it."""
    return record["config"].get("demonstrations", {}).get(split, {}).get(key)


def _training_set(record: dict) -> str | None:
    """The name tables give a record's training set: its actions' digest, 12 hex digits (None if not kept)."""
    digest = _record_digest(record, "train")
    return digest and digest[:12]


def demonstration_sets(preset: str | None = None, tasks=None, root: Path | None = None) -> list[dict]:
    """Per task, the demonstration sets its records trained on, told apart by their actions' digest.

    The same collection settings gave other demonstrations on another CPU where the expert's
    trajectory is chaotic (float rounding differed in sb3's forward pass; on Ant it changed where
    the expert falls; the exact forward pass, ``expert_inference`` ``exact-sum-1``, is meant to
    end that), and every record keeps the digest of its training set's actions (records made
    before that have ``digest`` None). One row per (task, set): ``digest`` (12 hex digits), ``cpus`` (the
    CPU models of its records) and ``runs`` (method -> seeds).
    """
    name, tasks = _record_tasks(preset, tasks)
    rows = []
    for task in tasks:
        sets: dict = {}
        for record in load_records(name, task, root=root):
            digest = _training_set(record)
            row = sets.setdefault(digest, {"task": task, "digest": digest,
                                                           "cpus": [], "runs": {}})
            cpu = record["provenance"].get("machine", {}).get("cpu_model", "CPU not recorded")
            if cpu not in row["cpus"]:
                row["cpus"].append(cpu)
            row["runs"].setdefault(record["method"], []).append(record["seed"])
        rows += sorted(sets.values(), key=lambda r: (r["digest"] is None, r["digest"] or ""))
    return rows


def format_demonstration_sets(rows: list[dict]) -> str:
    """One line per task whose records trained on more than one demonstration set (empty if none does)."""
    lines = []
    for task in dict.fromkeys(r["task"] for r in rows):
        sets = [r for r in rows if r["task"] == task]
        if len(sets) < 2:
            continue
        parts = []
        for r in sets:
            runs = ", ".join(f"{m} {'/'.join(map(str, sorted(seeds)))}" for m, seeds in r["runs"].items())
            parts.append(f"{r['digest'] or 'digest not recorded'} ({'; '.join(r['cpus'])}): {runs}")
        lines.append(f"{task}: {len(sets)} demonstration sets. " + " | ".join(parts))
    return "\n".join(lines)


DIGEST_KEYS = tuple((split, key) for split in ("train", "val") for key in ("actions_sha256", "frames_sha256"))


def collection_match(preset: str | None, task: str, digests: dict, root: Path | None = None) -> dict:
    """How a collection compares with the demonstrations a record set's runs of ``task`` trained on.

    ``digests`` is what records keep, ``{split: {"actions_sha256": ..., "frames_sha256": ...}}``
    for ``train`` and ``val``. A re-collection (a new machine, an emptied cache) is the same set
    when all four digests equal a record's. Returns ``same`` and ``other`` (method, seed) pairs,
    ``differs`` (for each ``other`` run, the digests that differ, as ``"train frames"``) and
    ``unrecorded`` (runs made before records kept all four digests; they cannot say).
    """
    records = load_records(record_set(preset), task, root=root)
    out = {"records": len(records), "same": [], "other": [], "differs": [], "unrecorded": []}
    for record in records:
        run = (record["method"], record["seed"])
        recorded = {(s, k): _record_digest(record, s, k) for s, k in DIGEST_KEYS}
        if None in recorded.values():
            out["unrecorded"].append(run)
            continue
        differ = [f"{s} {k.split('_')[0]}" for (s, k), d in recorded.items() if d != digests[s][k]]
        if differ:
            out["other"].append(run)
            out["differs"].append(differ)
        else:
            out["same"].append(run)
    return out


def format_collection_match(task: str, name: str, match: dict) -> str:
    """One line: is this collection the set ``name``'s records of ``task`` trained on?"""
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


def rerun_pairs(archive: str, task: str, preset: str | None = None, root: Path | None = None) -> list[dict]:
    """Each run of an archived record set that ``preset``'s grid has made again: the same method and seed.

    An archive such as ``lite-hopper1`` holds a column's first runs, made on another collection (and
    precision); the grid re-makes them on one. A pair says how far a re-collection alone moves one
    run, to be read against a column's seed-to-seed spread. One row per pair, in method order:
    ``method``, ``seed``, ``return_first``, ``return_now``, ``val_mse_first``, ``val_mse_now``, and
    the training sets' digests ``digest_first`` and ``digest_now`` (None where not recorded).
    """
    first = {(r["method"], r["seed"]): r for r in load_records(record_set(archive), task, root=root)}
    now = {(r["method"], r["seed"]): r for r in load_records(record_set(preset), task, root=root)}
    rows = []
    for method, seed in sorted(set(first) & set(now), key=lambda k: (method_order(k[0]), k[1])):
        a, b = first[method, seed], now[method, seed]
        rows.append({"method": method, "seed": seed,
                     "return_first": a["metrics"]["mean_return"], "return_now": b["metrics"]["mean_return"],
                     "val_mse_first": a["metrics"]["val_action_mse"], "val_mse_now": b["metrics"]["val_action_mse"],
                     "digest_first": _training_set(a), "digest_now": _training_set(b)})
    return rows


def paired_seeds(preset: str | None, task: str, a: str, b: str, root: Path | None = None) -> list[dict]:
    """Methods ``a`` and ``b`` seed by seed, on the seeds both have recorded on ``task``.

    For a reading that pairs two methods' runs rather than their means: DAgger's round 0 trains as
    BCOH does, with the same seed, so DAgger against BCOH on one seed shows what its later rounds
    did. One row per common seed: ``seed``, ``return_a``, ``return_b``, ``val_mse_a``, ``val_mse_b``.
    """
    runs = {m: {r["seed"]: r["metrics"] for r in load_records(record_set(preset), task, m, root=root)} for m in (a, b)}
    return [{"seed": seed, "return_a": runs[a][seed]["mean_return"], "return_b": runs[b][seed]["mean_return"],
             "val_mse_a": runs[a][seed]["val_action_mse"], "val_mse_b": runs[b][seed]["val_action_mse"]}
            for seed in sorted(set(runs[a]) & set(runs[b]))]


# the paper's ordering claims of Table 3 (Sec. 5.2): (a, b, what it says) with a scoring higher than b
TABLE3_CLAIMS = (
    ("BCOH", "BCSO", "a history helps: BCOH > BCSO"),
    ("OURS", "BCSO", "residual prediction keeps history's benefit: OURS > BCSO"),
    ("OURS", "BCOH", "residual prediction fixes the copycat: OURS > BCOH"),
    ("OURS", "Keyframe", "OURS > Keyframe (on Hopper the paper: Keyframe > OURS)"),
    ("BCOH", "FCA", "adversarial removal struggles with images: FCA < BCOH"),
    ("BCOH", "HD", "historical dropout does not help: HD < BCOH"),
    ("DAgger", "BCOH", "the oracle DAgger > BCOH"),
)
# the appendix's Table 10 (Ant, Reacher, Humanoid): "our method outperforms the baselines in all these new
# MuJoCo environments"; its table also has Keyframe above BCOH everywhere; OURS > BCSO has no paper number
# (BCSO is not in that table) and is checked as on Table 3, with the sign "a > b"
TABLE10_CLAIMS = (
    ("OURS", "BCOH", "residual prediction fixes the copycat: OURS > BCOH"),
    ("OURS", "Keyframe", "OURS > Keyframe"),
    ("Keyframe", "BCOH", "keyframe weighting helps: Keyframe > BCOH"),
    ("OURS", "BCSO", "residual prediction keeps history's benefit: OURS > BCSO"),
)


# The fewest seeds per method a verdict is given on. With two seeds a method's std has one degree of
# freedom: its standard error is itself a guess (a Welch t-test's 5% critical value there is 4.3 to
# 12.7, not 2), so two standard errors would say "yes" on noise. Three seeds is the paper's own count.
MIN_VERDICT_SEEDS = 3


def claim_verdicts(preset: str | None = None, tasks=None, claims=None, standard_errors: float = 2.0,
                   seeds=None, root: Path | None = None) -> list[dict]:
    """Each of the paper's ordering claims, per task, checked on the records.

    For claim "a > b": the difference of the mean returns over seeds and its standard error
    ``sqrt(s_a^2/n_a + s_b^2/n_b)`` (sample stds). ``verdict``: ``"yes"`` where the difference
    has the paper's sign on that task (its Table 3's a - b; "a > b" where the paper has no
    number, e.g. OURS > BCSO is the sign of its table too) and exceeds ``standard_errors``
    standard errors, ``"no"`` where it has the opposite sign by as much, ``"unclear"`` in between,
    ``"n/a"`` with fewer than :data:`MIN_VERDICT_SEEDS` seeds of either (``diff`` and ``se`` are
    still given from 2 seeds on, to read, not to judge). (On Hopper the paper has Keyframe above OURS,
    951 vs 894: there the claim checked is the paper's ordering, Keyframe > OURS.)
    ``seeds``: only records of these seeds (the design or the confirmation seeds). ``claims``:
    default :data:`TABLE3_CLAIMS` on Table 3's tasks, :data:`TABLE10_CLAIMS` on Table 10's.
    """
    name, tasks = _record_tasks(preset, tasks)
    rows = []
    for task in tasks:
        returns: dict[str, np.ndarray] = {}
        for record in load_records(name, task, root=root):
            if seeds is None or record["seed"] in set(seeds):
                returns.setdefault(record["method"], []).append(record["metrics"]["mean_return"])
        paper, paper_task = paper_rewards(task)
        for a, b, claim in claims or _reward_table_of(task)[2]:
            va, vb = np.array(returns.get(a, [])), np.array(returns.get(b, []))
            row = {"claim": claim, "a": a, "b": b, "task": task, "n_a": len(va), "n_b": len(vb), "diff": None,
                   "se": None, "verdict": "n/a", "paper_diff": None}
            if paper_task is not None and a in paper["methods"] and b in paper["methods"]:
                row["paper_diff"] = paper_task["mean"][paper["methods"].index(a)] - paper_task["mean"][paper["methods"].index(b)]
            row.update(_two_sample_verdict(va, vb, row["paper_diff"], standard_errors))
            rows.append(row)
    return rows


def _two_sample_verdict(va: np.ndarray, vb: np.ndarray, paper_diff: float | None, standard_errors: float) -> dict:
    """``diff`` (mean a - mean b), its standard error and the verdict on the paper's sign (see :func:`claim_verdicts`)."""
    if len(va) < 2 or len(vb) < 2:
        return {"diff": None, "se": None, "verdict": "n/a"}
    diff = float(va.mean() - vb.mean())
    se = float(np.sqrt(va.var(ddof=1) / len(va) + vb.var(ddof=1) / len(vb)))
    if min(len(va), len(vb)) < MIN_VERDICT_SEEDS:
        return {"diff": diff, "se": se, "verdict": "n/a"}
    agree = (-1.0 if paper_diff is not None and paper_diff < 0 else 1.0) * diff
    verdict = "yes" if agree > standard_errors * se else "no" if agree < -standard_errors * se else "unclear"
    return {"diff": diff, "se": se, "verdict": verdict}


def format_verdicts(rows: list[dict], digits: dict[str, int] | None = None) -> str:
    """:func:`claim_verdicts` as aligned text: claim, task, our a - b ± SE, the paper's a - b, verdict.

    ``digits``: decimals per task (:func:`task_digits`), 0 where not given. A row without a
    verdict says why: no records of one method, or fewer than :data:`MIN_VERDICT_SEEDS` seeds.
    """
    lines = [f"{'claim':58s} {'task':15s} {'ours: a - b':>16s} {'paper: a - b':>13s}  verdict"]
    for r in rows:
        k = (digits or {}).get(r["task"], 0)
        ours = "(no records)" if not min(r["n_a"], r["n_b"]) else "" if r["diff"] is None \
            else f"{r['diff']:7.{k}f} ± {r['se']:<6.{k}f}"
        paper_diff = "" if r["paper_diff"] is None else f"{r['paper_diff']:.{k}f}"
        verdict = r["verdict"]
        if verdict == "n/a" and min(r["n_a"], r["n_b"]):
            verdict = f"n/a (seeds {r['n_a']} and {r['n_b']}; a verdict needs {MIN_VERDICT_SEEDS} of each)"
        lines.append(f"{r['claim']:58s} {r['task']:15s} {ours:>16s} {paper_diff:>13s}  {verdict}")
    return "\n".join(lines)


def verdict_summary(rows: list[dict]) -> str:
    """One line: how many of the checked claims hold, are reversed or unclear, and how many lack seeds."""
    judged = [r for r in rows if r["verdict"] != "n/a"]
    counts = {v: sum(r["verdict"] == v for r in judged) for v in ("yes", "no", "unclear")}
    return (f"{counts['yes']} of {len(judged)} checked claims hold, {counts['no']} are reversed, "
            f"{counts['unclear']} unclear ({len(rows) - len(judged)} without enough seeds)")


# -- the ablations (lesson 7) ---------------------------------------------------------

# the paper's claims about its ablations (Table 5, the appendix): (a, b, what it says), a above b in the paper
ABLATION_CLAIMS = (
    ("OURS", "Memory-only-residual", "the policy stream is needed: OURS > memory only, residual controller"),
    ("OURS", "Memory-only-learned", "the policy stream is needed: OURS > memory only, learned controller"),
    ("OURS", "OURS-target-action", "the residual objective: OURS > a memory predicting a_t"),
    ("OURS", "OURS-target-previous-action", "the residual objective: OURS > a memory predicting a_(t-1)"),
    ("OURS", "OURS-no-stop-gradient", "the stop-gradient helps: OURS > OURS without it"),
    ("OURS-2-branches", "OURS", "two residual branches help a little: 2 branches > 1 (52.6 vs 52.0)"),
    ("OURS-2-branches", "OURS-4-branches", "too many branches do not: 2 branches > 4 (52.6 vs 50.7)"),
    ("BCOH", "BCOH-two-stream", "capacity alone makes it worse: BCOH > two-stream BCOH"),
    ("Keyframe", "Keyframe-two-stream", "capacity alone makes it worse: Keyframe > two-stream Keyframe"),
    ("OURS", "BCOH-two-stream", "OURS's gain is not its capacity: OURS > two-stream BCOH"),
    ("OURS", "Keyframe-two-stream", "OURS's gain is not its capacity: OURS > two-stream Keyframe"),
)
ABLATION_REFERENCES = ("OURS", "BCOH", "Keyframe")  # the recorded methods the ablations are read against
# the recorded method whose network each ablation matches in size (its cost estimate); OURS's two streams otherwise
ABLATION_COST_LIKE = {"Memory-only-residual": "BCOH", "Memory-only-learned": "BCOH"}


def ablation_rows(preset: str | None, world: str, metric: str = "success_rate", seeds=None,
                  root: Path | None = None) -> list[dict]:
    """Per variant (and the references OURS, BCOH, Keyframe): the metric's seed values, mean ± std, and the paper's.

    ``seeds``: the records of these seeds only (default: the preset's seeds of the world, the
    seeds the ablations ran on, so every row compares the same seeds). The paper's numbers are
    CARLA NoCrash Dense successes (%): another world, compare orderings, not heights.
    """
    name = record_set(preset)
    if seeds is None:
        settings = get_preset(record_set_preset(name))
        seeds = (settings.toy if world == TOY else settings.mujoco).seeds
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


def ablation_verdicts(rows: list[dict], claims=ABLATION_CLAIMS, standard_errors: float = 2.0) -> list[dict]:
    """Each of the paper's ablation claims checked on :func:`ablation_rows` (2 standard errors and
    :data:`MIN_VERDICT_SEEDS` seeds, as Table 3's)."""
    by_method = {r["method"]: r for r in rows}
    out = []
    for a, b, claim in claims:
        ra, rb = by_method.get(a), by_method.get(b)
        paper_diff = None
        if ra and rb and ra["paper_mean"] is not None and rb["paper_mean"] is not None:
            paper_diff = ra["paper_mean"] - rb["paper_mean"]
        va = np.array(ra["values"] if ra else [], float)
        vb = np.array(rb["values"] if rb else [], float)
        out.append({"claim": claim, "a": a, "b": b, "n_a": len(va), "n_b": len(vb), "paper_diff": paper_diff,
                    **_two_sample_verdict(va, vb, paper_diff, standard_errors)})
    return out


def ablation_task(preset: str | None = None, tasks=None, root: Path | None = None) -> dict | None:
    """The MuJoCo-Image task the ablations run on: the one where the recorded grid shows OURS's gain most clearly.

    The rule, written down on 2026-12-17 when Ant had 3 of its 5 seeds and before the last two
    came in: among the tasks (default: Table 3's and Table 10's) where "OURS > BCOH" holds
    (:func:`claim_verdicts`, two standard errors) with the preset's full count of seeds of
    both, the task with the largest difference in standard errors (``holds`` true).

    Its fallback, added the same day when the finer validation interval (``eval_epochs``) took
    Ant's gain below two standard errors and no task passed: the task whose OURS - BCOH is
    largest in standard errors among those with every seed and a positive difference, with
    ``holds`` false, so the ablations still say what each part does to the return where OURS
    comes closest to a gain. ``None`` where OURS is nowhere above BCOH. Returns that claim's
    row, with ``z`` (diff / se) and ``holds``.
    """
    name = record_set(preset)
    full = len(get_preset(record_set_preset(name)).mujoco.seeds)
    tasks = (*MAIN_TASKS, *EXTRA_TASKS) if tasks is None else tuple(tasks)
    rows = [{**r, "z": r["diff"] / r["se"]} for r in claim_verdicts(name, tasks=tasks, root=root)
            if (r["a"], r["b"]) == ("OURS", "BCOH") and min(r["n_a"], r["n_b"]) >= full and r["se"] > 0]
    held = [r for r in rows if r["verdict"] == "yes"]
    if held:
        return {**max(held, key=lambda r: r["z"]), "holds": True}
    ahead = [r for r in rows if r["diff"] > 0]
    return {**max(ahead, key=lambda r: r["z"]), "holds": False} if ahead else None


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


def _early_stopped_records(preset, tasks, methods, root):
    """(task, record) of every recorded run of ``methods`` that early stopping ended, DAgger's aside.

    DAgger's metrics are its last round's, a fixed ``dagger_round_iterations`` continuation
    that early stopping cannot end; its round 0 is BCOH's run on the same demonstrations.
    """
    name, tasks = _record_tasks(preset, tasks)
    for task in tasks:
        for record in load_records(name, task, root=root):
            if record["method"] in methods and record["method"] != "DAgger":
                yield task, record


def convergence_rows(preset: str | None = None, tasks=None, methods=MUJOCO_METHODS, share: float = 0.8,
                     root: Path | None = None) -> list[dict]:
    """Did each run stop by its own early stopping? One row per record, DAgger's aside
    (:func:`_early_stopped_records`).

    ``budget`` is the iterations the run was allowed, ``best_share`` its best validation
    iteration over that budget, ``converged`` whether that share is at most ``share`` (the
    issue's 80%) and the run stopped before its budget.
    """
    rows = []
    for task, record in _early_stopped_records(preset, tasks, methods, root):
        m, budget = record["metrics"], record["config"]["mujoco"]["iterations"]
        rows.append({"task": task, "method": record["method"], "seed": record["seed"], "budget": budget,
                     "best_iteration": m["best_iteration"], "iterations_run": m["iterations_run"],
                     "best_share": m["best_iteration"] / budget,
                     "converged": m["best_iteration"] <= share * budget and m["iterations_run"] < budget})
    return rows


def replay_early_stop(val_curve, patience: int, tolerance: float = 0.0) -> dict:
    """Where a run would have stopped had early stopping asked for a relative gain of ``tolerance``.

    ``val_curve`` is a record's ``[[iteration, validation loss, lr], ...]``. Training counts a
    validation as stale unless it is below the best so far (:func:`copycat_lite.train.train`); here
    it is stale unless it is below ``best * (1 - tolerance)``, and the run stops at the
    ``patience``-th stale validation in a row. The kept weights stay those of the lowest loss so
    far (``best``), as in training. Until the earlier stop the run is the same run (the LR schedule
    has its own threshold), so a replay needs no training. ``tolerance=0`` replays the recipe.
    Returns ``{"stop": iteration or None (ran to the curve's end), "best": iteration}``.
    """
    if not 0.0 <= tolerance < 1.0:
        raise ValueError(f"tolerance is a relative gain in [0, 1), not {tolerance}")
    best, best_at, floor, stale = float("inf"), None, float("inf"), 0
    for iteration, loss, *_ in val_curve:
        if loss < best:
            best, best_at = loss, int(iteration)
        if loss < floor * (1.0 - tolerance):
            floor, stale = loss, 0
        else:
            stale += 1
        if stale >= patience:
            return {"stop": int(iteration), "best": best_at}
    return {"stop": None, "best": best_at}


def tolerance_rows(preset: str | None = None, tasks=None, tolerances=(0.0, 1e-4, 3e-4, 1e-3),
                   methods=MUJOCO_METHODS, root: Path | None = None) -> list[dict]:
    """Each recorded run replayed (:func:`replay_early_stop`) at each tolerance: one row per run and tolerance.

    ``same_stop`` / ``same_best``: whether the replay stops where the run stopped (or, if it ran
    its budget, runs it too) and keeps the weights it kept, so that its record would stand
    unchanged. DAgger is left aside, as in :func:`convergence_rows`, and so is a run that selected
    on another term than its loss (its record's curve is the loss).

    A record's curve keeps each loss to 6 decimals, and on a plateau two validations can tie there
    although training, in full precision, found the later one lower (Humanoid OURS seed 3: 37,000 and
    39,000 both read 0.216197). The replay then names the earlier; ``best`` stays the replay's, and
    ``same_best`` holds when the recorded best lies within the replayed part and ties with it on the
    curve, since training's choice among values the curve cannot tell apart is the record's own.
    The same rounding could make the replay count as stale a validation that training counted as
    progress, and so stop earlier than the run did; ``same_stop`` would then say so (no recorded
    run does, at τ = 0).
    """
    rows = []
    for task, record in _early_stopped_records(preset, tasks, methods, root):
        m = record["metrics"]
        if not m.get("val_curve") or record["config"]["mujoco"].get("select_on", "loss") != "loss":
            continue  # the record's curve is the loss
        budget = record["config"]["mujoco"]["iterations"]
        loss_at = {int(it): loss for it, loss, *_ in m["val_curve"]}
        for tolerance in tolerances:
            replay = replay_early_stop(m["val_curve"], record["config"]["mujoco"]["early_stop_patience"],
                                       tolerance)
            stop = replay["stop"] if replay["stop"] is not None else m["val_curve"][-1][0]
            recorded = m["best_iteration"]  # the replay's best itself, or a later validation tied with it on the curve
            same_best = recorded is not None and recorded <= stop and loss_at.get(recorded) == loss_at[replay["best"]]
            rows.append({"task": task, "method": record["method"], "seed": record["seed"],
                         "tolerance": tolerance, "budget": budget, "stop": stop, "best": replay["best"],
                         "same_stop": stop == m["iterations_run"], "same_best": same_best,
                         "best_share": replay["best"] / budget})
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
    name, tasks = _record_tasks(preset, tasks)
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
    name, tasks = _record_tasks(preset, tasks)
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
    base = (RESULTS_DIR if root is None else Path(root)) / name
    worlds = [task] + sorted(p.name for p in base.glob(glob.escape(task) + "+*")
                             if p.is_dir() and not p.name.endswith("-analysis"))
    demonstration_settings = world_class(task).demonstration_settings
    records = {world: load_records(name, world, root=root) for world in worlds}
    by_world = {world: {(r["method"], r["seed"]): r["metrics"] for r in recs} for world, recs in records.items()}
    val_digest = {world: {(r["method"], r["seed"]): _record_digest(r, "val") for r in recs}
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


# -- Table 4 and the analysis tables ---------------------------------------------------

PAPER_METHODS = ("BCOH", "Keyframe", "OURS")  # the methods of the paper's Table 4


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


def analysis_table(preset: str, world: str, columns=ANALYSIS_COLUMNS) -> str:
    """Markdown: the recorded analyses of one world, mean ± std over seeds (percentages where labelled so)."""
    records = sorted(load_records(preset, analysis_world(world)), key=lambda r: method_order(r["method"]))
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


def history_blind_runs(preset: str | None = None, tasks=None, root: Path | None = None) -> list[dict]:
    """The MuJoCo-Image runs of a method with a history whose action ignores that history entirely.

    Read from the analysis records: the intervention (lesson 5) replaces each validation state's past
    frames and measures how far the (clipped) action moves; a run whose action moved by exactly 0 on every
    one of those states does not read its past frames at all (a network that reads them, however little,
    moves by some float on states whose actions are not all clipped). Its probe of a_{t-1} then sits at
    chance (normalised MSE near 1). BCSO reads ``o_t`` alone and is never listed, and neither is a record
    that does not say whether its method reads a history (``reads_history``, which every MuJoCo-Image
    analysis record has). The usual cause is a stream whose ReLUs all died in training (OURS's memory
    encoder is trained by the residual loss alone, so nothing revives it); such a run is a run of its
    method all the same, and the tables keep it.
    """
    name, tasks = _record_tasks(preset, tasks)
    rows = []
    for task in tasks:
        for record in sorted(load_records(name, analysis_world(task), root=root),
                             key=lambda r: (method_order(r["method"]), r["seed"])):
            m = record["metrics"]
            if m.get("reads_history") and m.get("intervention_mean_change") == 0.0:
                rows.append({"task": task, "method": record["method"], "seed": record["seed"],
                             "states": m.get("intervention_states"), "mean_return": m.get("mean_return"),
                             "feature_name": m.get("feature_name"),
                             "probe_prev_action_normalised_mse": m.get("probe_prev_action_normalised_mse")})
    return rows


def format_history_blind_runs(rows: list[dict]) -> str:
    """:func:`history_blind_runs` as one line per run, or a line saying there are none."""
    if not rows:
        return "every run of a method with a history moves its action when its history is replaced"
    lines = []
    for r in rows:
        probe, ret = r["probe_prev_action_normalised_mse"], r["mean_return"]
        probe_text = "" if probe is None else f"; probe of a_(t-1): {probe:.3f} of its variance"
        return_text = "" if ret is None else f"; return {ret:.0f}"
        lines.append(f"{r['task']} {r['method']} seed {r['seed']}: its action does not move at all on any of the "
                     f"{r['states']} states when its past frames are replaced (it reads nothing from its "
                     f"{r['feature_name']}{probe_text}){return_text}")
    return "\n".join(lines)
