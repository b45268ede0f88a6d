"""The committed records read, every table renders from them, and each analysis record names the run it analysed.

No number is asserted here: a re-made grid passes as long as its records are whole and linked. What the
tables compute is tested on fabricated records (``tests/test_reports.py`` and the tests beside the runs).
"""

from functools import cache
from pathlib import Path

import pytest

from copycat_lite import reports
from copycat_lite.paths import RESULTS_DIR, repo_relative
from copycat_lite.presets import ALL_TASKS, PRESETS
from copycat_lite.records import (
    ARCHIVES,
    PROVENANCE_KEYS,
    REQUIRED_KEYS,
    analysis_world,
    load_records,
    read_record,
    record_set_preset,
)

ANALYSIS = "-analysis"
RECORD_SETS = sorted(p.name for p in RESULTS_DIR.iterdir() if p.is_dir()) if RESULTS_DIR.is_dir() else []

# Analysis records whose analysed run is no longer kept anywhere, so that their pointer cannot be mended:
# (record set, world, method, seed) -> why. Empty: every analysis record's run is committed.
UNLINKED_ANALYSES: dict[tuple[str, str, str, int], str] = {}


@cache
def _record(path: Path) -> dict:
    return read_record(path)


def _record_paths():
    return sorted(RESULTS_DIR.glob("*/*/*/seed*.json"))


def _worlds(name: str) -> list[str]:
    return sorted(p.name for p in (RESULTS_DIR / name).iterdir() if p.is_dir() and any(p.glob("*/seed*.json")))


def _tasks(name: str) -> list[str]:
    """The MuJoCo-Image tasks (the grid's columns, not their variants) a record set has training records of."""
    return [w for w in _worlds(name) if w in ALL_TASKS]


def test_every_record_set_is_a_preset_or_an_archive():
    assert RECORD_SETS, "no committed records"
    assert set(RECORD_SETS) <= set(PRESETS) | set(ARCHIVES)
    assert set(ARCHIVES) <= set(RECORD_SETS)  # an archive the code names is committed
    assert not set(ARCHIVES) & set(PRESETS) and {preset for preset, _ in ARCHIVES.values()} <= set(PRESETS)
    # every JSON file under data/results is a record at <record set>/<world>/<method>/seed<k>.json
    assert sorted(RESULTS_DIR.rglob("*.json")) == _record_paths()


def test_every_committed_record_reads_and_is_filed_where_it_says():
    paths = _record_paths()
    assert paths
    for path in paths:
        record = _record(path)  # read_record checks the required keys and the provenance's
        assert set(REQUIRED_KEYS) <= set(record) and set(PROVENANCE_KEYS) <= set(record["provenance"]), path
        name, world, method, seed_file = path.relative_to(RESULTS_DIR).parts
        assert (record["world"], record["method"], f"seed{record['seed']}.json") == (world, method, seed_file), path
        assert record["preset"] == record_set_preset(name), path
        assert isinstance(record["metrics"], dict) and isinstance(record["config"], dict), path


def _check_ablation_rows(name, world, metric):
    rows = reports.ablation_rows(name, world, metric)
    settings = PRESETS[record_set_preset(name)]
    seeds = set((settings.toy if world == "toy" else settings.mujoco).seeds)
    shown = {r["method"] for r in rows}
    recorded = {r["method"] for r in load_records(name, world) if r["seed"] in seeds and r["method"] in shown}
    assert {r["method"] for r in rows if r["seeds"]} == recorded, (name, world)


@pytest.mark.parametrize("name", RECORD_SETS)
def test_every_table_renders_for_every_record_set(name):
    worlds, tasks = _worlds(name), _tasks(name)
    if tasks:
        rows = reports.reward_table(name, tasks=tasks)
        assert any(r["seeds"] for r in rows) and reports.format_reward_table(rows).count("\n") >= 2
        verdicts = reports.claim_verdicts(name, tasks=tasks)
        assert verdicts and reports.format_verdicts(verdicts).count("\n") == len(verdicts)
        sets = reports.demonstration_sets(name, tasks=tasks)
        assert {r["task"] for r in sets} == set(tasks)
        assert isinstance(reports.format_demonstration_sets(sets), str)  # empty where each task has one set
        runs = [r for t in tasks for r in load_records(name, t)]
        assert len(reports.cost_rows(name, tasks=tasks)) == sum(r["method"] in reports.MUJOCO_METHODS for r in runs)
        cost = reports.grid_cost(name, tasks=tasks)
        assert [t["task"] for t in cost["tasks"]] == tasks and cost["recorded_core_h"] > 0
        assert reports.convergence_rows(name, tasks=tasks)
        replayable = any(r["method"] != "DAgger" and r["metrics"].get("val_curve") for r in runs)
        assert bool(reports.tolerance_rows(name, tasks=tasks)) == replayable
    for task in tasks:
        variants = reports.variant_rows(name, task)
        assert variants and reports.format_variant_rows(variants).count("\n") == len(variants) + 1
        _check_ablation_rows(name, task, "mean_return")
    for world in worlds:
        if world.endswith(ANALYSIS):
            records = load_records(name, world)
            assert reports.analysis_table(name, world[: -len(ANALYSIS)]) != "_no records_"
            assert reports.table4_markdown(records, world).count("\n") >= 2
    if "toy" in worlds:  # the toy world's tables read a preset's records
        assert reports.toy_table(name) != "_no records_"
        assert reports.toy_conditions_table(name) != "_no records_"
        _check_ablation_rows(name, "toy", "success_rate")
    assert worlds  # a record set holds records


def _analysis_paths():
    return [p for p in _record_paths() if p.parts[-3].endswith(ANALYSIS)]


def test_every_analysis_record_names_the_training_record_it_analysed():
    """The pointer names a committed record of the same record set, world, method and seed, and that record is
    the run analysed: made by the command and commit the analysis record names (``training_command``,
    ``training_git_commit``), before the analysis, with the settings the analysis ran with, and with the return
    the analysis copied from it (a retrained toy model that did not reproduce its record says so instead)."""
    broken, unused = [], set(UNLINKED_ANALYSES)
    for path in _analysis_paths():
        analysis = _record(path)
        name, world = path.relative_to(RESULTS_DIR).parts[:2]
        key = (name, world, analysis["method"], analysis["seed"])
        model = analysis["config"].get("model", {})
        pointer = model.get("training_record")
        target = RESULTS_DIR / name / world[: -len(ANALYSIS)] / analysis["method"] / f"seed{analysis['seed']}.json"
        problems = []
        if pointer != repo_relative(target):
            problems.append(f"points at {pointer}, not {repo_relative(target)}")
        if not target.exists():
            problems.append("no training record of this method and seed")
        else:
            trained = _record(target)
            if trained["provenance"]["git_commit"] != model.get("training_git_commit"):
                problems.append("another commit made it")
            if trained["provenance"]["command"] != model.get("training_command"):
                problems.append("another command made it")
            if trained["provenance"]["started"] > analysis["provenance"]["started"]:
                problems.append("it started after the analysis")
            for section in ("mujoco", "toy"):  # the settings, on the keys both keep (older records kept fewer)
                ours, theirs = analysis["config"].get(section), trained["config"].get(section)
                if ours is not None and (theirs is None or any(ours[k] != theirs[k] for k in set(ours) & set(theirs))):
                    problems.append(f"other {section} settings")
            if analysis["metrics"].get("reproduces_training_record") is not False and \
                    analysis["metrics"].get("mean_return") != trained["metrics"].get("mean_return"):
                problems.append("another return")
        if key in UNLINKED_ANALYSES:
            unused.discard(key)
            assert problems, f"{path}: listed in UNLINKED_ANALYSES but its link holds; take it off the list"
        elif problems:
            broken.append(f"{path.relative_to(RESULTS_DIR)}: {'; '.join(problems)}")
    assert not broken, f"{len(broken)} analysis records do not name the run they analysed:\n" + "\n".join(broken)
    assert not unused, f"UNLINKED_ANALYSES lists records that are not committed: {sorted(unused)}"


# lite-grid1 is a whole converged grid, archived (issue 41): its columns keep the rule they were made under
@pytest.mark.parametrize("name", [n for n in RECORD_SETS if n in PRESETS or n == "lite-grid1"])
def test_each_column_of_a_presets_grid_trained_on_one_demonstration_set_in_one_precision(name):
    # the other archives keep the runs made on other collections; a variant may say so itself (its table marks other rows)
    for task in _tasks(name):
        sets = {(reports.training_set(r), r["config"].get("precision")) for r in load_records(name, task)}
        assert len(sets) == 1 and None not in {digest for digest, _ in sets}, (name, task, sets)


def test_analysis_worlds_are_named_after_a_world_with_records():
    for name in RECORD_SETS:
        worlds = set(_worlds(name))
        for world in worlds:
            if world.endswith(ANALYSIS):
                assert analysis_world(world[: -len(ANALYSIS)]) == world and world[: -len(ANALYSIS)] in worlds, \
                    (name, world)
