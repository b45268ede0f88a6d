"""What the records show, one claim and one world at a time: the README's findings table.

:func:`findings_rows` gathers every claim this project checks, on every world it checks it on, from
the records alone: the toy world's outcomes (lesson 01: the paper's Table 3 claims on success rate,
and whether OURS's policy uses its memory), Table 3's and Table 10's claims per MuJoCo-Image task
(:func:`~.verdicts.claim_verdicts`, lesson 04), and the paper's ablation claims on the toy world and
on the MuJoCo-Image task lesson 07 takes them apart on (:func:`~.verdicts.ablation_task`). Each
verdict is the one :func:`~.verdicts.two_sample_verdict` gives, at two standard errors of the
difference of means with at least :data:`~.verdicts.MIN_VERDICT_SEEDS` seeds of each method, and is
read in one of three words (:data:`FINDINGS`). :func:`format_findings_table` lays them out as one row
per claim and one column per world.

The README's block between ``<!-- findings:begin -->`` and ``<!-- findings:end -->`` is this table of
the committed records, written by ``python -m copycat_lite.reports.findings --write README.md``
(``--check README.md`` exits 1 where the block is not what the records give, as after a re-made grid).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from .costs import CI_TIMES_BEGIN, CI_TIMES_END, LESSON_TIMES_BEGIN, LESSON_TIMES_END, TOY_GRID_BEGIN, TOY_GRID_END
from .reproductions import REPRODUCTIONS_BEGIN, REPRODUCTIONS_END
from ..experiments.worlds import TOY
from ..methods import ABLATIONS, METHODS
from ..presets import EXTRA_TASKS, MAIN_TASKS, UnknownPresetError, get_preset
from ..records import load_records, record_set_preset
from .tables import ablation_rows
from .verdicts import (
    ABLATION_CLAIMS,
    MIN_VERDICT_SEEDS,
    TABLE3_CLAIMS,
    ablation_task,
    ablation_verdicts,
    claim_verdicts,
    two_sample_verdict,
)

# the record sets the README reads: the toy world's in the preset, MuJoCo-Image's in the archived grid
# while the preset's grid is re-made on exact-pass collections (issue 41)
TOY_RECORDS = "lite"
MUJOCO_RECORDS = "lite-grid1"
# the preset's grid as it is re-made with the recipe issue 41's rule chose: a column of its own for each task
# whose column is complete (every method of Table 3 or 10 at the preset's seeds), beside the archived one
GRID_RECORDS = "lite"
GRID_LABEL = "re-made grid"

# a verdict of :func:`two_sample_verdict` in the words of the findings table
FINDINGS = {"yes": "reproduced", "no": "reversed", "unclear": "not shown", "n/a": "not shown"}

# where a claim comes from, in the order the table lists them
SOURCES = ("table3", "table10", "lesson01", "ablations")

# the toy world's own check of lesson 01 (section 5): OURS's policy with its memory feature set to 0
MEMORY_CLAIM = ("OURS", "OURS with m_t = 0", "the policy uses its memory: OURS > OURS with m_t = 0",
                "success_rate", "memory_zeros_success_rate")

# world L of lesson 01's crossing (``toy-copycat-design.md``), judged on all four seed sets (REQUIRED_SEED_SETS)
L_WORLD = ("toy+crossing=True,iterations=1800,pedestrian_size=1.12,pedestrian_speed=0.21,train_episodes=45,"
           "velocity_targets=closing,velocity_weight=0.05")

# lesson 01's crossing (issue 40, ``toy-copycat-design.md``): the recipe its rule chose, then the preset's
# recipe, which the knob and the route figure use too; a column each where it has records. Only the claims
# whose two methods both have records there are checked (the preset's recipe has BCSO, BCOH and OURS)
CROSSING_WORLDS = {"toy+crossing=True,velocity_weight=0.05": "toy crossing, the rule's recipe",
                   "toy+crossing=True": "toy crossing, the preset's recipe",
                   "toy+crossing=True,crossing_share=0.5": "toy, half the routes crossed",
                   "toy+crossing=True,pedestrian_speed=0.21,traffic=dense": "toy crossing, Dense traffic alone",
                   "toy+crossing=True,pedestrian_size=2.0,pedestrian_speed=0.21": "toy crossing, a 2 m pedestrian",
                   "toy+crossing=True,pedestrian_size=2.0,pedestrian_speed=0.075": "toy crossing, a 2 m pedestrian, slow",
                   "toy+crossing=True,pedestrian_size=1.12,pedestrian_speed=0.21": "toy crossing, a 1.12 m pedestrian",
                   "toy+crossing=True,iterations=2400,pedestrian_size=1.12,pedestrian_speed=0.21,train_episodes=60":
                       "toy crossing, a 1.12 m pedestrian, twice the data",
                   "toy+crossing=True,iterations=4800,pedestrian_size=1.12,pedestrian_speed=0.21,train_episodes=120":
                       "toy crossing, a 1.12 m pedestrian, four times the data",
                   "toy+crossing=True,iterations=2400,pedestrian_size=1.12,pedestrian_speed=0.21,train_episodes=60,"
                   "velocity_targets=closing,velocity_weight=0.05":
                       "toy crossing, a 1.12 m pedestrian, twice the data, the closing speed regularised",
                   "toy+crossing=True,pedestrian_size=1.12,pedestrian_speed=0.21,velocity_targets=closing,"
                   "velocity_weight=0.05": "toy crossing, a 1.12 m pedestrian, the closing speed regularised",
                   L_WORLD: "toy crossing, a 1.12 m pedestrian, 1.5 times the data, the closing speed regularised"}

BEGIN, END = "<!-- findings:begin -->", "<!-- findings:end -->"


def world_label(world: str) -> str:
    """A column's head: ``toy world``, a crossing's (:data:`CROSSING_WORLDS`), or the MuJoCo task
    without its version (``Walker2d``; ``HalfCheetah, re-made grid`` for a column of :data:`GRID_RECORDS`,
    whose column key is ``<task>@<record set>``)."""
    if world == TOY:
        return "toy world"
    task, _, grid = world.partition("@")
    return CROSSING_WORLDS.get(world) or task.split("-v")[0] + (f", {GRID_LABEL}" if grid else "")


def _reason(verdict: str, a: str, b: str, n_a: int, n_b: int, standard_errors: float) -> str:
    if verdict == "n/a":
        missing = [m for m, n in ((a, n_a), (b, n_b)) if n == 0]
        if missing:
            return "no records of " + " and ".join(missing)
        few = [m for m, n in ((a, n_a), (b, n_b)) if n < MIN_VERDICT_SEEDS]
        return f"fewer than {MIN_VERDICT_SEEDS} seeds of " + " and ".join(few)
    if verdict == "unclear":
        return f"within {standard_errors:g} standard errors"
    return f"beyond {standard_errors:g} standard errors, " + ("the paper's way" if verdict == "yes" else "against it")


def _row(source, world, record_set, metric, a, b, claim, verdict: dict, n_a, n_b, paper_diff,
         standard_errors, column: str | None = None) -> dict:
    return {"source": source, "world": world, "column": column or world, "record_set": record_set, "metric": metric, "claim": claim,
            "key": (a, b), "a": a, "b": b, "n_a": n_a, "n_b": n_b, "diff": verdict["diff"], "se": verdict["se"],
            "paper_diff": paper_diff, "verdict": verdict["verdict"], "finding": FINDINGS[verdict["verdict"]],
            "standard_errors": standard_errors, "reason": _reason(verdict["verdict"], a, b, n_a, n_b, standard_errors)}


# lesson 01's crossing worlds are pre-registered with two seed sets, judged apart (``toy-copycat-design.md``);
# world L with a third, seeds no world had used before it, and a fourth of ten (L10); a set without records is
# not judged
SEED_SETS = ((0, 1, 2, 3, 4), (5, 6, 7, 8, 9), (10, 11, 12, 13, 14), tuple(range(15, 25)))
# the worlds whose claims stand only once every one of these seed sets has the seeds and says so (their design
# file's rule); elsewhere the sets with records are judged
REQUIRED_SEED_SETS = {L_WORLD: SEED_SETS}
# the methods those rules are on: a claim of another method there (HD, FCA, Keyframe, DAgger on seeds 0-9) is
# judged on the sets it has records of, as in every other world
REQUIRED_FOR = ("BCSO", "BCOH", "OURS")


def _set_label(seeds) -> str:
    """A seed set as the findings name it: ``0-4``."""
    return f"{min(seeds)}-{max(seeds)}"


def _seed_set_verdict(verdicts: list[tuple[str, dict]], pooled: dict,
                      required: tuple[str, ...] = ()) -> tuple[dict, str | None]:
    """One verdict from each seed set's (``(label, verdict)``, the sets with enough seeds): ``yes`` or ``no``
    where every set says so, else ``unclear``; ``n/a`` (the pooled verdict) where no set has the seeds, or
    where a set of ``required`` (labels) lacks them: such a claim is not shown until that set is run.
    Returns the verdict (the pooled difference and standard error beside it) and the reason in words."""
    judged = [(label, v) for label, v in verdicts if v["verdict"] != "n/a"]
    lacking = [label for label, v in verdicts if label in required and v["verdict"] == "n/a"]
    if not judged:
        return pooled, None
    said = {"yes": "holds", "no": "reversed", "unclear": "within the standard errors"}
    reason = "seeds " + "; seeds ".join(f"{label}: {said[v['verdict']]}" for label, v in judged)
    if lacking:
        return ({**pooled, "verdict": "n/a"},
                reason + "; seeds " + "; seeds ".join(f"{label}: too few seeds yet" for label in lacking))
    words = {v["verdict"] for _, v in judged}
    combined = words.pop() if len(words) == 1 else "unclear"
    return {**pooled, "verdict": combined}, reason


def _toy_rows(record_set: str, root, standard_errors: float, world: str = TOY,
              only_recorded: bool = False, seed_sets: tuple | None = None) -> list[dict]:
    """The Table 3 claims on a toy world's success rate (every recorded seed of the seven methods), and
    lesson 01's memory check; the paper has no toy numbers, so each claim is checked as ``a > b``.
    ``only_recorded``: leave out the claims a method of which has no record in ``world``. ``seed_sets``:
    judge each set of seeds apart, and call a claim reproduced (reversed) only where every set with
    enough seeds says so (:func:`_seed_set_verdict`); the difference shown stays the pooled one."""
    values: dict[tuple[str, str], list[float]] = {}
    by_set: dict[tuple, dict[tuple[str, str], list[float]]] = {seeds: {} for seeds in seed_sets or ()}
    for record in load_records(record_set, world, root=root):
        if record["method"] in METHODS:
            for key, value in record["metrics"].items():
                if isinstance(value, (int, float)) and not isinstance(value, bool):
                    values.setdefault((record["method"], key), []).append(float(value))
                    for seeds in by_set:
                        if record["seed"] in seeds:
                            by_set[seeds].setdefault((record["method"], key), []).append(float(value))
    if not values:
        return []
    # (source, claim, a's label, b's label, a's values, b's values): a method's metric, or OURS's with m_t = 0
    checks = [("table3", claim, a, b, (a, "success_rate"), (b, "success_rate")) for a, b, claim in TABLE3_CLAIMS]
    ours, ablated, claim, intact_key, ablated_key = MEMORY_CLAIM
    checks.append(("lesson01", claim, ours, ablated, (ours, intact_key), (ours, ablated_key)))
    rows = []
    for source, claim, a, b, values_a, values_b in checks:
        va, vb = np.array(values.get(values_a, [])), np.array(values.get(values_b, []))
        if only_recorded and not (len(va) and len(vb)):
            continue
        verdict = two_sample_verdict(va, vb, None, standard_errors)
        reason = None
        if by_set:
            verdict, reason = _seed_set_verdict(
                [(_set_label(seeds), two_sample_verdict(np.array(found.get(values_a, [])),
                                                        np.array(found.get(values_b, [])), None, standard_errors))
                 for seeds, found in by_set.items()], verdict,
                required=tuple(_set_label(seeds) for seeds in REQUIRED_SEED_SETS.get(world, ())
                               if values_a[0] in REQUIRED_FOR and values_b[0] in REQUIRED_FOR))
        row = _row(source, world, record_set, "success_rate", a, b, claim, verdict, len(va), len(vb), None,
                   standard_errors)
        rows.append(row if reason is None else {**row, "reason": reason})
    return rows


def _mujoco_rows(record_set: str, tasks, root, standard_errors: float, complete_only: bool = False) -> list[dict]:
    """Table 3's and 10's claims on each task with records; ``complete_only``: only the tasks whose every
    claim has the preset's seeds of both methods, each in a column ``<task>@<record set>`` of its own, read
    on the preset's seeds alone (a confirmation on later seeds is reported apart, never pooled in)."""
    rows = []
    recorded = [task for task in tasks if load_records(record_set, task, root=root)]
    grid_seeds = get_preset(record_set_preset(record_set)).mujoco.seeds if complete_only else None
    verdicts = claim_verdicts(record_set, tasks=recorded, standard_errors=standard_errors, root=root,
                              seeds=grid_seeds)
    if complete_only:
        seeds = len(grid_seeds)
        short = {r["task"] for r in verdicts if min(r["n_a"], r["n_b"]) < seeds}
        verdicts = [r for r in verdicts if r["task"] not in short]
    for r in verdicts:
        source = "table10" if r["task"] in EXTRA_TASKS else "table3"
        rows.append(_row(source, r["task"], record_set, "mean_return", r["a"], r["b"], r["claim"], r, r["n_a"],
                         r["n_b"], r["paper_diff"], standard_errors,
                         column=f"{r['task']}@{record_set}" if complete_only else None))
    return rows


def _ablation_rows(record_set: str, world: str, metric: str, root, standard_errors: float) -> list[dict]:
    """The ablation claims on one world; none where no ablation variant has a record there."""
    measured = ablation_rows(record_set, world, metric, root=root)
    if not any(r["values"] for r in measured if r["method"] in ABLATIONS):
        return []
    return [_row("ablations", world, record_set, metric, v["a"], v["b"], v["claim"], v, v["n_a"], v["n_b"],
                 v["paper_diff"], standard_errors)
            for v in ablation_verdicts(measured, ABLATION_CLAIMS, standard_errors)]


def findings_rows(toy_records: str = TOY_RECORDS, mujoco_records: str = MUJOCO_RECORDS, tasks=None,
                  standard_errors: float = 2.0, root: Path | None = None,
                  grid_records: str | None = GRID_RECORDS) -> list[dict]:
    """One row per (claim, world) this project checks, from the records.

    * the toy world (``toy_records``, every recorded seed of the seven methods, success rate): the
      paper's Table 3 claims (``a > b``: the paper has no number here), and lesson 01's check that
      OURS's policy uses its memory (its success against its success with ``m_t = 0``, the same records);
      the same on each of lesson 01's crossing worlds (:data:`CROSSING_WORLDS`) with records, where
      both methods of a claim have records;
    * each MuJoCo-Image task with records in ``mujoco_records`` (``tasks``, default Table 3's and Table
      10's): that table's claims on the return, :func:`claim_verdicts` (on Hopper the paper's own
      ordering Keyframe > OURS);
    * the same for each task whose column in ``grid_records`` (the preset's grid re-made with today's
      recipe; None: none) is complete, in a column of its own (``column`` ``<task>@<record set>``);
    * the paper's ablation claims on the toy world (the preset's seeds, success rate) and on the task
      :func:`ablation_task` picks in ``mujoco_records`` (the return), as lesson 07 reads them; none on
      a world where no ablation variant has a record.

    Each row: ``source`` (``table3``, ``table10``, ``lesson01``, ``ablations``), ``world``, ``column``
    (the table's column: the world, or ``<task>@<record set>``), ``record_set``, ``metric``, ``claim`` (its words), ``key`` (``(a, b)``, the same claim on every
    world), ``a``, ``b``, ``n_a``, ``n_b`` (seeds of each), ``diff`` (mean a - mean b) and ``se`` (its
    standard error; both None below 2 seeds of either), ``paper_diff``, ``verdict`` (``yes``, ``no``,
    ``unclear``, ``n/a``), ``finding`` (:data:`FINDINGS`: ``reproduced``, ``reversed``, ``not shown``)
    and ``reason`` (why: beyond or within the standard errors, or which method lacks the seeds).
    """
    tasks = (*MAIN_TASKS, *EXTRA_TASKS) if tasks is None else tuple(tasks)
    rows = _toy_rows(toy_records, root, standard_errors)
    for world in CROSSING_WORLDS:
        rows += _toy_rows(toy_records, root, standard_errors, world, only_recorded=True, seed_sets=SEED_SETS)
    rows += _mujoco_rows(mujoco_records, tasks, root, standard_errors)
    if grid_records is not None and grid_records != mujoco_records:
        rows += _mujoco_rows(grid_records, tasks, root, standard_errors, complete_only=True)
    rows += _ablation_rows(toy_records, TOY, "success_rate", root, standard_errors)
    recorded = [task for task in tasks if load_records(mujoco_records, task, root=root)]
    chosen = ablation_task(mujoco_records, tasks=recorded, root=root) if recorded else None
    if chosen is not None:
        rows += _ablation_rows(mujoco_records, chosen["task"], "mean_return", root, standard_errors)
    return rows


def _seed_counts(rows: list[dict]) -> str:
    counts = sorted({n for r in rows for n in (r["n_a"], r["n_b"]) if n})
    if not counts:
        return "no seeds"
    return f"{counts[0]} seeds" if len(counts) == 1 else f"{counts[0]}-{counts[-1]} seeds"


def _read_from(rows: list[dict]) -> str:
    """What one world's cells are read from: ``in `lite` (success rate, 10 seeds per method; the ablations
    5 seeds)``, the ablations' part only where it differs from the rest's."""
    main = [r for r in rows if r["source"] != "ablations"] or rows
    ablations = [r for r in rows if r["source"] == "ablations"]
    detail = f"{main[0]['metric'].replace('_', ' ')}, {_seed_counts(main)} per method"
    if ablations and (_seed_counts(ablations), ablations[0]["metric"]) != (_seed_counts(main), main[0]["metric"]):
        detail += f"; the ablations {_seed_counts(ablations)}"
    if ablations and ablations[0]["record_set"] != main[0]["record_set"]:
        detail += f" in `{ablations[0]['record_set']}`"
    return f"in `{main[0]['record_set']}` ({detail})"


def format_findings_table(rows: list[dict], legend: bool = True) -> str:
    """Markdown: one row per claim (in :data:`SOURCES`' order), one column per world, its finding in each
    cell; "–" where a claim is not checked on a world. ``legend``: below the table, how a cell is judged,
    what each world's cells are read from (record set, metric, seeds per method) and how many say each word."""
    if not rows:
        return "_no records_"
    worlds = list(dict.fromkeys(r["column"] for r in rows))  # the columns: a world, or a task of a grid
    claims: dict[tuple, str] = {}
    for r in sorted(rows, key=lambda r: SOURCES.index(r["source"])):  # stable: first appearance within a source
        claims.setdefault(r["key"], r["claim"])
    cell = {(r["key"], r["column"]): r["finding"] for r in rows}
    lines = ["| claim | " + " | ".join(world_label(w) for w in worlds) + " |",
             "|---|" + "---|" * len(worlds)]
    for key, claim in claims.items():
        lines.append(f"| {claim} | " + " | ".join(cell.get((key, w), "–") for w in worlds) + " |")
    if not legend:
        return "\n".join(lines)
    counts = {word: sum(r["finding"] == word for r in rows) for word in dict.fromkeys(FINDINGS.values())}
    without = sum(r["verdict"] == "n/a" for r in rows)
    described: dict[str, list[str]] = {}  # worlds read alike share one description
    for w in worlds:
        described.setdefault(_read_from([r for r in rows if r["column"] == w]), []).append(world_label(w))
    read_from = "; ".join(f"{', '.join(labels)} {text}" for text, labels in described.items())
    ablated = [world_label(w) for w in worlds
               if w != TOY and w not in CROSSING_WORLDS and any(r["source"] == "ablations" and r["column"] == w for r in rows)]
    where_ablated = (f"; the MuJoCo-Image ablations on {', '.join(ablated)}, the task where OURS comes closest to "
                     "a gain over BCOH (lesson 07)") if ablated else ""
    lines += ["", f"*Reproduced* or *reversed*: the difference of the two means lies beyond "
                  f"{rows[0]['standard_errors']:g} standard errors of it, the paper's way or against it; *not shown*: "
                  f"within them, or a method has fewer than {MIN_VERDICT_SEEDS} seeds; –: not checked there. "
                  f"The records: {read_from}{where_ablated}. Of the {len(rows)} checks, {counts['reproduced']} "
                  f"reproduce the claim, {counts['reversed']} reverse it and {counts['not shown']} do not show it"
                  + (f" ({without} of them for want of records or seeds)" if without else "") + "."
                  + (" A toy crossing column judges its design seeds (0-4) and its confirmation seeds (5-9) apart, as "
                     "each world's pre-registration (`toy-copycat-design.md`) asks: a claim is reproduced (or "
                     "reversed) there only where every seed set with records says so, and not shown where they differ."
                     + "".join(f" The column {world_label(w)} asks, of the claims among {', '.join(REQUIRED_FOR)}, "
                               f"every one of its {len(sets)} seed sets ({', '.join(map(_set_label, sets))}), and is "
                               "not shown while one lacks the seeds."
                               for w, sets in REQUIRED_SEED_SETS.items() if w in worlds)
                     if any(w in CROSSING_WORLDS for w in worlds) else "")]
    return "\n".join(lines)


# the README's other generated block: what `reproduce` costs per task, from the run records
COST_BEGIN, COST_END = "<!-- reproduce-cost:begin -->", "<!-- reproduce-cost:end -->"


def replace_block(text: str, block: str, begin: str = BEGIN, end: str = END) -> str:
    """``text`` with what lies between ``begin`` and ``end`` (the findings markers) replaced by ``block``."""
    start, stop = text.find(begin), text.find(end)
    if start < 0 or stop < start:
        raise ValueError(f"no {begin} ... {end} block to fill")
    return text[:start + len(begin)] + "\n" + block + "\n" + text[stop:]


def readme_block(text: str, begin: str = BEGIN, end: str = END) -> str:
    """What lies between the markers, without the newlines next to them."""
    start, stop = text.find(begin), text.find(end)
    if start < 0 or stop < start:
        raise ValueError(f"no {begin} ... {end} block")
    return text[start + len(begin):stop].strip("\n")


def _cost_block() -> str:
    from .costs import format_reproduce_cost, reproduce_cost

    return format_reproduce_cost(reproduce_cost((GRID_RECORDS, MUJOCO_RECORDS)))


def _lesson_times_block() -> str:
    import nbformat

    from ..classroom import NOTEBOOK_GLOB, work_minutes
    from ..paths import REPO_ROOT
    from .costs import format_lesson_times, read_lesson_times

    work = {path.name: work_minutes(nbformat.read(path, as_version=4))
            for path in sorted((REPO_ROOT / "notebooks").glob(NOTEBOOK_GLOB))}
    return format_lesson_times(read_lesson_times(), work)


def _ci_times_block() -> str:
    from .costs import format_ci_times, read_ci_times

    return format_ci_times(read_ci_times())


def _toy_grid_block() -> str:
    from .costs import format_toy_grid_times, read_toy_grid_times

    return format_toy_grid_times(read_toy_grid_times())


def _reproductions_block() -> str:
    from .reproductions import format_reproductions, reproduction_rows

    return format_reproductions(reproduction_rows((GRID_RECORDS, MUJOCO_RECORDS)))


# the README's other generated blocks: name, markers, what makes the block, where its numbers come from
GENERATED_BLOCKS = (("reproduce-cost", (COST_BEGIN, COST_END), _cost_block, "the committed records"),
                    ("reproductions", (REPRODUCTIONS_BEGIN, REPRODUCTIONS_END), _reproductions_block,
                     "data/reproductions/"),
                    ("lesson-times", (LESSON_TIMES_BEGIN, LESSON_TIMES_END), _lesson_times_block,
                     "data/reference/lesson_times.json and the lessons' stated work times"),
                    ("toy-grid", (TOY_GRID_BEGIN, TOY_GRID_END), _toy_grid_block, "data/reference/toy_grid_times.json"),
                    ("ci-times", (CI_TIMES_BEGIN, CI_TIMES_END), _ci_times_block, "data/reference/ci_times.json"))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m copycat_lite.reports.findings",
                                     description="The findings table (claim x world) from the records.")
    parser.add_argument("--toy-records", default=TOY_RECORDS, help=f"the toy world's record set (default {TOY_RECORDS})")
    parser.add_argument("--mujoco-records", default=MUJOCO_RECORDS,
                        help=f"MuJoCo-Image's record set (default {MUJOCO_RECORDS})")
    what = parser.add_mutually_exclusive_group()
    what.add_argument("--write", metavar="FILE", help="write the table into FILE's findings block")
    what.add_argument("--check", metavar="FILE", help="exit 1 where FILE's findings block differs from the records'")
    args = parser.parse_args(argv)
    try:
        table = format_findings_table(findings_rows(args.toy_records, args.mujoco_records))
    except UnknownPresetError as err:
        print(err, file=sys.stderr)
        return 2
    path = Path(args.write or args.check) if (args.write or args.check) else None
    if path is None:
        print(table)
        return 0
    try:
        text = path.read_text()
        current = readme_block(text)
    except (OSError, ValueError) as err:
        print(f"{path}: {err}", file=sys.stderr)
        return 2
    # the reproduce-cost and reproductions blocks, where the file has them (the README does)
    blocks = {markers: make() for _, markers, make, _ in GENERATED_BLOCKS if markers[0] in text}
    if args.check:
        if current == table and all(readme_block(text, *markers) == block for markers, block in blocks.items()):
            return 0
        stale = ["findings"] * (current != table) + [name for name, markers, make, _ in GENERATED_BLOCKS
                                                     if markers[0] in text and readme_block(text, *markers) != blocks[markers]]
        print(f"{path}'s {', '.join(stale)} block{'s' * (len(stale) > 1)} {'are' if len(stale) > 1 else 'is'} not what "
              f"the records give: python -m copycat_lite.reports.findings --write {path}", file=sys.stderr)
        return 1
    text = replace_block(text, table)
    for markers, block in blocks.items():
        text = replace_block(text, block, *markers)
    path.write_text(text)
    print(f"wrote the findings table ({table.count(chr(10)) + 1} lines)"
          + "".join(f" and the {markers[0][5:].split(':')[0]} table" for markers in blocks) + f" into {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
