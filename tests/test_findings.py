"""The README's findings table: verdicts read in three words, one row per claim, one column per world.

On fabricated records (written into a temporary folder) the rows must map each verdict to its word and
say why a cell is "not shown"; on the committed records the README's block must be what the records
give, so that a re-made grid means re-running ``python -m copycat_lite.reports.findings --write
README.md``, never editing a test.
"""

import json
from pathlib import Path

import numpy as np
import pytest

from copycat_lite import reports
from copycat_lite.paths import REPO_ROOT
from copycat_lite.records import write_record
from copycat_lite.reports import findings


def _write(root, world, method, seed, metrics, preset="lite", overwrite=False):
    write_record(world=world, method=method, preset=preset, seed=seed, metrics=metrics, config={}, command="test",
                 started="2026-12-18T00:00:00+00:00", wall_s=1.0, root=root, commit="test",
                 machine={"cpu_model": "a test CPU"}, overwrite=overwrite)


def _seeds(root, world, method, values, key, **extra):
    for seed, value in enumerate(values):
        _write(root, world, method, seed, {key: float(value), **{k: float(v[seed]) for k, v in extra.items()}})


def _by(rows):
    return {(r["world"], r["a"], r["b"]): r for r in rows}


@pytest.fixture
def fabricated(tmp_path):
    """A toy world in ``lite`` and a MuJoCo-Image grid archived as ``lite-grid1`` (written as a preset's
    records and moved, as an archive is made)."""
    ok = [0.9, 0.92, 0.94, 0.96, 0.98]
    _seeds(tmp_path, "toy", "BCSO", [0.1, 0.12, 0.14, 0.16, 0.18], "success_rate")  # far below BCOH: holds
    _seeds(tmp_path, "toy", "BCOH", ok, "success_rate")
    _seeds(tmp_path, "toy", "OURS", [0.2, 0.22, 0.24, 0.26, 0.28], "success_rate",  # far below BCOH: reversed
           memory_zeros_success_rate=[0.2, 0.25, 0.2, 0.25, 0.22])                  # m_t = 0: no change, not shown
    _seeds(tmp_path, "toy", "Keyframe", [0.5, 0.6], "success_rate")                 # two seeds: too few
    _seeds(tmp_path, "toy", "HD", [0.9, 0.1, 0.95, 0.2, 0.8], "success_rate")       # noisy: not shown
    # no FCA and no DAgger in the toy world; no ablation variant either
    staging = tmp_path / "staging"
    _seeds(staging, "Walker2d-v5", "BCSO", [400, 410, 420, 430, 440], "mean_return")
    _seeds(staging, "Walker2d-v5", "BCOH", [600, 610, 620, 630, 640], "mean_return")
    _seeds(staging, "Walker2d-v5", "OURS", [500, 510, 520, 530, 540], "mean_return")
    # on Hopper the paper has Keyframe above OURS: Keyframe ahead there reproduces its ordering
    _seeds(staging, "Hopper-v5", "OURS", [100, 110, 120], "mean_return")
    _seeds(staging, "Hopper-v5", "Keyframe", [300, 310, 320], "mean_return")
    # Ant: OURS above BCOH with all five seeds, so lesson 07's rule takes its ablations there
    _seeds(staging, "Ant-v5", "BCOH", [700, 720, 740, 760, 780], "mean_return")
    _seeds(staging, "Ant-v5", "OURS", [900, 920, 940, 960, 980], "mean_return")
    _seeds(staging, "Ant-v5", "Memory-only-residual", [-900, -880, -860, -840, -820], "mean_return")
    (staging / "lite").rename(tmp_path / "lite-grid1")
    return tmp_path


def test_each_verdict_is_read_in_its_word_with_the_reason_for_a_cell_not_shown(fabricated):
    rows = _by(reports.findings_rows("lite", "lite-grid1", root=fabricated))
    history = rows["toy", "BCOH", "BCSO"]
    assert (history["verdict"], history["finding"], history["n_a"], history["n_b"]) == ("yes", "reproduced", 5, 5)
    assert history["diff"] == pytest.approx(0.8) and history["se"] > 0 and history["source"] == "table3"
    assert history["record_set"] == "lite" and history["metric"] == "success_rate"
    copycat = rows["toy", "OURS", "BCOH"]
    assert (copycat["verdict"], copycat["finding"]) == ("no", "reversed") and copycat["diff"] < 0
    assert "against" in copycat["reason"]
    noisy = rows["toy", "HD", "BCOH"] if ("toy", "HD", "BCOH") in rows else rows["toy", "BCOH", "HD"]
    assert (noisy["verdict"], noisy["finding"]) == ("unclear", "not shown") and "within 2" in noisy["reason"]
    few = rows["toy", "OURS", "Keyframe"]
    assert (few["verdict"], few["finding"], few["n_b"]) == ("n/a", "not shown", 2)
    assert few["diff"] is not None and few["reason"] == "fewer than 3 seeds of Keyframe"
    missing = rows["toy", "BCOH", "FCA"]
    assert (missing["finding"], missing["n_b"], missing["reason"]) == ("not shown", 0, "no records of FCA")
    memory = rows["toy", "OURS", "OURS with m_t = 0"]
    assert memory["source"] == "lesson01" and memory["finding"] == "not shown" and memory["n_b"] == 5


def test_mujoco_claims_follow_the_paper_per_task_and_the_ablations_go_where_lesson_07_takes_them(fabricated):
    rows = reports.findings_rows("lite", "lite-grid1", root=fabricated)
    by = _by(rows)
    assert by["Walker2d-v5", "BCOH", "BCSO"]["finding"] == "reproduced"
    assert by["Walker2d-v5", "OURS", "BCSO"]["finding"] == "reproduced"
    assert by["Walker2d-v5", "OURS", "BCOH"]["finding"] == "reversed"
    keyframe = by["Hopper-v5", "OURS", "Keyframe"]  # Keyframe ahead: the paper's own ordering on Hopper
    assert keyframe["diff"] < 0 and keyframe["paper_diff"] < 0 and keyframe["finding"] == "reproduced"
    assert by["Ant-v5", "OURS", "BCOH"]["source"] == "table10"
    assert {r["world"] for r in rows} == {"toy", "Hopper-v5", "Walker2d-v5", "Ant-v5"}  # tasks without records: none
    # no toy ablation variant has a record: no toy ablation rows; Ant's are there, each variant without records
    # not shown for want of them
    assert not [r for r in rows if r["source"] == "ablations" and r["world"] == "toy"]
    ant = {(r["a"], r["b"]): r for r in rows if r["source"] == "ablations"}
    assert {r["world"] for r in ant.values()} == {"Ant-v5"} and len(ant) == len(reports.ABLATION_CLAIMS)
    assert ant["OURS", "Memory-only-residual"]["finding"] == "reproduced"
    assert ant["OURS", "Memory-only-residual"]["metric"] == "mean_return"
    assert ant["OURS", "OURS-no-stop-gradient"]["reason"] == "no records of OURS-no-stop-gradient"


def test_no_task_with_ours_above_bcoh_leaves_the_mujoco_ablations_out(fabricated):
    grid = fabricated / "lite-grid1" / "Ant-v5"
    for seed in range(5):  # OURS now below BCOH on every task
        path = grid / "OURS" / f"seed{seed}.json"
        path.write_text(path.read_text().replace('"mean_return": 9', '"mean_return": 5'))
    rows = reports.findings_rows("lite", "lite-grid1", root=fabricated)
    assert not [r for r in rows if r["source"] == "ablations"]


def test_the_table_has_a_row_per_claim_a_column_per_world_and_a_dash_where_a_claim_is_not_checked(fabricated):
    rows = reports.findings_rows("lite", "lite-grid1", root=fabricated)
    table = reports.format_findings_table(rows)
    lines = table.split("\n")
    head = [c.strip() for c in lines[0].strip("|").split("|")]
    assert head == ["claim", "toy world", "Hopper", "Walker2d", "Ant"]
    assert set(lines[1]) <= {"|", "-"} and lines[1].count("|") == len(head) + 1
    body = [line for line in lines[2:] if line.startswith("|")]
    claims = list(dict.fromkeys(r["key"] for r in rows))
    assert len(body) == len(claims)
    cells = {line.split("|")[1].strip(): [c.strip() for c in line.strip("|").split("|")[1:]] for line in body}
    assert all(len(c) == len(head) - 1 for c in cells.values())
    assert all(set(c) <= {"reproduced", "reversed", "not shown", "–"} for c in cells.values())
    # Table 3's claims first, then Table 10's own, lesson 01's, the ablations
    order = [next(r["source"] for r in rows if r["claim"] == claim) for claim in cells]
    assert order == sorted(order, key=findings.SOURCES.index)
    history = cells["a history helps: BCOH > BCSO"]
    # Hopper has records, but none of these two methods: not shown; Ant's table (10) does not make this claim: –
    assert history == ["reproduced", "not shown", "reproduced", "–"]
    assert cells["keyframe weighting helps: Keyframe > BCOH"][:3] == ["–", "–", "–"]
    # the legend counts every check and names each world's records
    legend = lines[-1]
    assert f"Of the {len(rows)} checks" in legend and "`lite-grid1`" in legend and "toy world in `lite`" in legend
    assert reports.format_findings_table(rows, legend=False) == "\n".join(lines[:2 + len(body)])
    assert reports.format_findings_table([]) == "_no records_"


def test_write_fills_the_block_and_check_fails_until_it_is_filled(tmp_path, capsys):
    readme = tmp_path / "README.md"
    readme.write_text(f"# title\n\n{findings.BEGIN}\nan old table\n{findings.END}\n\nthe rest\n")
    assert findings.main(["--check", str(readme)]) == 1
    assert "--write" in capsys.readouterr().err  # the message names the command that fixes it
    assert findings.main(["--write", str(readme)]) == 0
    text = readme.read_text()
    assert text.startswith("# title\n\n") and text.endswith(f"{findings.END}\n\nthe rest\n")
    assert findings.main(["--check", str(readme)]) == 0
    readme.write_text("# no block\n")
    assert findings.main(["--check", str(readme)]) == 2


def test_the_readme_block_is_the_table_of_the_committed_records():
    text = (Path(REPO_ROOT) / "README.md").read_text()
    expected = reports.format_findings_table(reports.findings_rows())
    assert findings.readme_block(text) == expected, (
        "README.md's findings table is not what the committed records give: run "
        "`python -m copycat_lite.reports.findings --write README.md`")
    for name, markers, make, source in findings.GENERATED_BLOCKS:  # the README's other generated blocks
        assert findings.readme_block(text, *markers) == make(), (
            f"README.md's {name} table is not what {source} gives: run "
            "`python -m copycat_lite.reports.findings --write README.md`")


def test_reproduce_cost_reads_each_task_from_the_first_record_set_that_has_it(tmp_path):
    def run(name, task, method, seed, wall, cpu):
        write_record(world=task, method=method, preset="lite", seed=seed, root=tmp_path, command="test",
                     started="2026-12-22T00:00:00+00:00", wall_s=wall, commit="test", machine={"cpu_model": cpu},
                     metrics={"train_s": wall - 10, "eval_s": 5.0, "ms_per_iteration": 1.0, "iterations_run": 10},
                     config={"mujoco": {"workers": 2}})
        if name != "lite":
            (tmp_path / name / task / method).mkdir(parents=True, exist_ok=True)
            (tmp_path / "lite" / task / method / f"seed{seed}.json").rename(
                tmp_path / name / task / method / f"seed{seed}.json")

    for seed, wall in enumerate((60.0, 120.0, 600.0)):
        run("lite", "Hopper-v5", "BCSO", seed, wall, "CPU A")
    run("lite-grid1", "Hopper-v5", "BCSO", 3, 9999.0, "CPU B")  # the preset's grid has Hopper: never read
    run("lite-grid1", "Ant-v5", "OURS", 0, 300.0, "CPU B")
    rows = {r["task"]: r for r in reports.reproduce_cost(root=tmp_path)}
    assert set(rows) == {"Hopper-v5", "Ant-v5"}  # tasks without records are left out
    assert rows["Hopper-v5"]["record_set"] == "lite" and rows["Hopper-v5"]["runs"] == 3
    assert rows["Hopper-v5"]["median_s"] == 120.0 and rows["Hopper-v5"]["max_s"] == 600.0
    assert rows["Ant-v5"]["record_set"] == "lite-grid1" and rows["Ant-v5"]["cpu_model"] == "CPU B"
    table = reports.format_reproduce_cost(list(rows.values()))
    assert "| Hopper-v5 | `lite` | 3 | 2.0 | 1.0-10.0 | CPU A | 2 |" in table
    assert reports.format_reproduce_cost([]) == "_no records_"


def test_the_crossing_worlds_get_a_column_each_with_only_the_claims_they_have_records_for(fabricated):
    chosen, preset, share, *later = list(findings.CROSSING_WORLDS)  # later: the worlds added since (D to K)
    _seeds(fabricated, preset, "BCSO", [0.1, 0.12, 0.14, 0.16, 0.18], "success_rate")
    _seeds(fabricated, preset, "BCOH", [0.1, 0.15, 0.12, 0.2, 0.11], "success_rate")
    _seeds(fabricated, preset, "OURS", [0.8, 0.82, 0.84, 0.86, 0.88], "success_rate",
           memory_zeros_success_rate=[0.0, 0.02, 0.0, 0.01, 0.0])
    rows = reports.findings_rows("lite", "lite-grid1", root=fabricated)
    crossing = {(r["a"], r["b"]): r for r in rows if r["world"] == preset}
    assert set(crossing) == {("BCOH", "BCSO"), ("OURS", "BCSO"), ("OURS", "BCOH"), ("OURS", "OURS with m_t = 0")}
    assert crossing["OURS", "BCOH"]["finding"] == "reproduced" and crossing["BCOH", "BCSO"]["finding"] == "not shown"
    assert not [r for r in rows if r["world"] in (chosen, share, *later)]  # no records there: no column
    head = reports.format_findings_table(rows).split("\n")[0]
    assert "toy crossing, the preset's recipe" in head and "the rule's recipe" not in head
    assert "half the routes" not in head and findings.world_label(share) == "toy, half the routes crossed"
    assert findings.world_label(chosen) == "toy crossing, the rule's recipe"
    assert [findings.world_label(w) for w in later] == ["toy crossing, Dense traffic alone",
                                                        "toy crossing, a 2 m pedestrian",
                                                        "toy crossing, a 2 m pedestrian, slow",
                                                        "toy crossing, a 1.12 m pedestrian",
                                                        "toy crossing, a 1.12 m pedestrian, twice the data",
                                                        "toy crossing, a 1.12 m pedestrian, four times the data",
                                                        "toy crossing, a 1.12 m pedestrian, twice the data, the closing speed regularised",
                                                        "toy crossing, a 1.12 m pedestrian, the closing speed regularised",
                                                        "toy crossing, a 1.12 m pedestrian, 1.5 times the data, the closing speed regularised"]


def test_the_presets_re_made_grid_gets_a_column_per_complete_task_beside_the_archive(fabricated):
    # lite's own grid: Walker2d complete for Table 3's first claims (5 seeds of BCSO, BCOH, OURS), Hopper short
    _seeds(fabricated, "Walker2d-v5", "BCSO", [100, 110, 120, 130, 140], "mean_return")
    _seeds(fabricated, "Walker2d-v5", "BCOH", [300, 310, 320, 330, 340], "mean_return")
    _seeds(fabricated, "Walker2d-v5", "OURS", [600, 610, 620, 630, 640], "mean_return")
    for method in ("BCSO", "BCOH", "OURS"):
        _seeds(fabricated, "Hopper-v5", method, [100, 200], "mean_return")
    rows = reports.findings_rows("lite", "lite-grid1", root=fabricated, tasks=("Walker2d-v5", "Hopper-v5"))
    # Walker2d's other methods are missing, Hopper has two seeds: no column is complete yet
    assert not [r for r in rows if r["column"].endswith("@lite")]
    # complete it: every Table 3 method at 5 seeds
    for method, base in (("HD", 200), ("FCA", 0), ("Keyframe", 400), ("DAgger", 900)):
        _seeds(fabricated, "Walker2d-v5", method, [base + 10 * k for k in range(5)], "mean_return")
    rows = reports.findings_rows("lite", "lite-grid1", root=fabricated, tasks=("Walker2d-v5", "Hopper-v5"))
    grid = {(r["a"], r["b"]): r for r in rows if r["column"] == "Walker2d-v5@lite"}
    assert grid[("OURS", "BCOH")]["finding"] == "reproduced" and grid[("BCOH", "BCSO")]["finding"] == "reproduced"
    assert not [r for r in rows if r["column"] == "Hopper-v5@lite"]  # two seeds each: not a complete column
    archived = {(r["a"], r["b"]): r for r in rows if r["column"] == "Walker2d-v5"}
    assert archived[("OURS", "BCOH")]["finding"] == "reversed"  # the archive's own column is kept, apart
    head = reports.format_findings_table(rows).split("\n")[0]
    assert head.rstrip(" |").endswith("Walker2d, re-made grid") and "| Walker2d |" in head
    without = reports.findings_rows("lite", "lite-grid1", root=fabricated, grid_records=None, tasks=("Walker2d-v5", "Hopper-v5"))
    assert [r for r in rows if not r["column"].endswith("@lite")] == without
    # a confirmation of OURS and BCOH on seeds 5-9 is never pooled into the grid's column (the preset's seeds)
    for seed in range(5, 10):
        _write(fabricated, "Walker2d-v5", "OURS", seed, {"mean_return": 0.0})
    again = {(r["a"], r["b"]): r for r in reports.findings_rows("lite", "lite-grid1", root=fabricated,
                                                                 tasks=("Walker2d-v5",))
             if r["column"] == "Walker2d-v5@lite"}
    assert again[("OURS", "BCOH")] == grid[("OURS", "BCOH")] and again[("OURS", "BCOH")]["n_a"] == 5
    table = {r["method"]: r for r in reports.reward_table("lite", tasks=["Walker2d-v5"], root=fabricated,
                                                          seeds=range(5))}
    assert table["OURS"]["seeds"] == 5 and table["OURS"]["mean"] == 620
    assert {r["method"]: r for r in reports.reward_table("lite", tasks=["Walker2d-v5"], root=fabricated)}["OURS"]["seeds"] == 10


def test_a_kept_reproduction_is_one_row_of_the_readmes_table(tmp_path):
    rep = {"world": "toy", "method": "BCOH", "seed": 3, "record_precision": "fp32", "precision": "bf16",
           "record_machine": {"cpu_model": "AMD EPYC", "cpu_flags": ["avx2", "fma"]},
           "verdict": "within the spread",
           "metrics": [{"key": "val_action_mse", "recorded": 0.01, "now": 0.012, "column_std": 0.002,
                        "verdict": "within the spread"},
                       {"key": "success_rate", "recorded": 0.4, "now": 0.5, "column_std": 0.1,
                        "verdict": "within the spread"}],
           "provenance": {"wall_s": 60.0, "machine": {"cpu_model": "AMD EPYC",
                                                       "cpu_flags": ["avx2", "avx512f", "avx512_bf16"]}}}
    folder = tmp_path / "lite" / "toy" / "BCOH"
    folder.mkdir(parents=True)
    (folder / "seed3+AMD-EPYC+avx512_bf16+bf16.json").write_text(json.dumps(rep))
    [row] = reports.reproduction_rows(("lite",), root=tmp_path)
    assert row["made_on"] == "AMD EPYC (avx2)" and row["remade_on"] == "AMD EPYC (avx512_bf16)"
    table = reports.format_reproductions([row])
    assert "| `toy` BCOH seed 3 | AMD EPYC (avx2), fp32 | AMD EPYC (avx512_bf16), bf16 |" in table
    assert "0.01 → 0.012 (seeds' std 0.002)" in table and "40 → 50 (seeds' std 10) %" in table
    assert table.endswith("| within the spread |")
    assert reports.format_reproductions([]) == "_no reproductions kept yet_"


def test_the_lesson_times_table_reads_each_preset_and_pass(tmp_path):
    entry = {"preset": "lite", "started": "2026-12-24T04:00:00+00:00", "git_commit": "abcdef1234",
             "machine": {"cpu_model": "AMD EPYC", "cpu_flags": ["avx2", "fma"], "cpu_count": 2},
             "cache_models_at_start": 0,
             "passes": [[{"lesson": "01_toy.ipynb", "seconds": 300.0, "models_cached_before": 0},
                         {"lesson": "02_mi.ipynb", "seconds": 40.0, "models_cached_before": 2}],
                        [{"lesson": "01_toy.ipynb", "seconds": 200.0, "models_cached_before": 2},
                         {"lesson": "02_mi.ipynb", "seconds": 41.0, "models_cached_before": 2}]]}
    smoke = {**entry, "preset": "smoke", "cache_models_at_start": 3,
             "passes": [[{"lesson": "01_toy.ipynb", "seconds": 30.0, "models_cached_before": 3}]]}
    path = tmp_path / "times.json"
    path.write_text(json.dumps({"smoke": smoke, "lite": entry}))
    table = reports.format_lesson_times(reports.read_lesson_times(path))
    lines = table.splitlines()
    assert lines[0] == "| lesson | `lite`, first run | `lite`, again | `smoke`, first run |"  # lite first
    assert lines[2] == "| `01_toy.ipynb` | 5.0 min | 3.3 min | 30 s |"
    assert lines[3] == "| `02_mi.ipynb` | 40 s | 41 s | – |"
    assert lines[4] == "| all | 5.7 min | 4.0 min | 30 s |"
    assert "AMD EPYC (avx2), 2 cores, commit abcdef1, starting from an empty model cache" in table
    assert "starting from 3 models cached" in table
    assert reports.read_lesson_times(tmp_path / "none.json") == {}
    kept = reports.read_lesson_times(path)
    assert reports.format_lesson_time("01_toy.ipynb", kept) == (
        "Measured run time of 01_toy.ipynb: `lite` 5.0 min on a fresh clone (an empty model cache), 3.3 min again; "
        "`smoke` 30 s (benchmarks/lesson_times.py, 2026-12-24, AMD EPYC (avx2), 2 cores).")
    assert reports.format_lesson_time("09_none.ipynb", kept).endswith("not measured yet (python benchmarks/lesson_times.py)")
    assert reports.format_lesson_times({}).startswith("_not measured yet")
    with_work = reports.format_lesson_times(kept, {"01_toy.ipynb": 60, "02_mi.ipynb": 30}).splitlines()
    assert with_work[0].endswith("| `smoke`, first run | student's work, as the lesson states it |")
    assert with_work[2] == "| `01_toy.ipynb` | 5.0 min | 3.3 min | 30 s | about 60 min |"
    assert with_work[4] == "| all | 5.7 min | 4.0 min | 30 s | about 1.5 h |"
    assert reports.format_lesson_times(kept, {"01_toy.ipynb": 60}).splitlines()[3].endswith("| – | – |")


def test_the_toy_grid_table_reads_each_timed_grid(tmp_path):
    entry = {"wall_s": 284.2, "runs": 35, "methods": ["BCSO"] * 7, "seeds": [0, 1, 2, 3, 4], "workers": 2,
             "started": "2026-12-24T03:25:00+00:00", "git_commit": "abcdef1234",
             "machine": {"cpu_model": "AMD EPYC", "cpu_flags": ["avx2", "fma", "avx512f", "avx512_bf16"],
                         "cpu_count": 2}}
    path = tmp_path / "grids.json"
    path.write_text(json.dumps({"lite": {"toy": entry, "toy+crossing=True": {**entry, "wall_s": 600.0}}}))
    table = reports.format_toy_grid_times(reports.read_toy_grid_times(path)).splitlines()
    assert table[2] == ("| `lite` | `toy` | 35 (7 methods × 5 seeds) | 2 | 4.7 min | 2026-12-24, AMD EPYC "
                        "(avx512_bf16), 2 cores, commit abcdef1 |")
    assert "| 10.0 min |" in table[3]
    assert reports.format_toy_grid_times({}).startswith("_not measured yet")


def test_a_crossing_world_stands_only_where_each_seed_set_says_so(fabricated):
    # world G's shape: pooled over ten seeds BCOH > BCSO would hold, but the design seeds alone are unclear
    world = "toy+crossing=True,pedestrian_size=1.12,pedestrian_speed=0.21"
    _seeds(fabricated, world, "BCSO", [0.1, 0.2, 0.1, 0.2, 0.1] * 2, "success_rate")
    _seeds(fabricated, world, "BCOH", [0.1, 0.5, 0.1, 0.3, 0.5] + [0.7, 0.75, 0.7, 0.72, 0.74], "success_rate")
    _seeds(fabricated, world, "OURS", [0.9, 0.92, 0.94, 0.9, 0.95] * 2, "success_rate")
    rows = {(r["a"], r["b"]): r for r in reports.findings_rows("lite", "lite-grid1", root=fabricated)
            if r["world"] == world}
    pooled = reports.two_sample_verdict(np.array([0.7, 0.75, 0.7, 0.72, 0.74, 0.1, 0.5, 0.1, 0.3, 0.5]),
                                        np.array([0.1, 0.2] * 5), None, 2.0)
    assert pooled["verdict"] == "yes"  # the pooled seeds alone would call it reproduced
    assert rows["BCOH", "BCSO"]["finding"] == "not shown"
    assert rows["BCOH", "BCSO"]["reason"] == "seeds 0-4: within the standard errors; seeds 5-9: holds"
    assert rows["OURS", "BCOH"]["finding"] == "reproduced"  # both sets: OURS far above BCOH
    assert rows["OURS", "BCOH"]["reason"] == "seeds 0-4: holds; seeds 5-9: holds"
    # a world with the design seeds only is judged on them
    share = "toy+crossing=True,crossing_share=0.5"
    _seeds(fabricated, share, "BCSO", [0.1, 0.12, 0.14, 0.16, 0.18], "success_rate")
    _seeds(fabricated, share, "BCOH", [0.9, 0.92, 0.94, 0.96, 0.98], "success_rate")
    row = next(r for r in reports.findings_rows("lite", "lite-grid1", root=fabricated)
               if r["world"] == share and r["a"] == "BCOH" and r["b"] == "BCSO")
    assert row["finding"] == "reproduced" and row["reason"] == "seeds 0-4: holds"
    assert "not shown where they differ" in reports.format_findings_table(list(rows.values()))
    # world L's three sets: the claim stands only once all three have the seeds and hold
    fresh = findings.L_WORLD

    def l_row():
        return next(r for r in reports.findings_rows("lite", "lite-grid1", root=fabricated)
                    if r["world"] == fresh and r["a"] == "OURS" and r["b"] == "BCOH")
    _seeds(fabricated, fresh, "BCOH", [0.5, 0.52, 0.54, 0.5, 0.51] * 2, "success_rate")
    _seeds(fabricated, fresh, "OURS", [0.9, 0.92, 0.94, 0.9, 0.95] * 2, "success_rate")
    row = l_row()  # two sets hold, the fresh seeds are not run yet: not shown
    assert row["finding"] == "not shown"
    assert row["reason"] == ("seeds 0-4: holds; seeds 5-9: holds; seeds 10-14: too few seeds yet; "
                             "seeds 15-24: too few seeds yet")
    for seed, (bcoh, ours) in enumerate(zip([0.5, 0.52, 0.54], [0.3, 0.9, 0.2]), start=10):
        _write(fabricated, fresh, "BCOH", seed, {"success_rate": bcoh})
        _write(fabricated, fresh, "OURS", seed, {"success_rate": ours})
    row = l_row()  # three of the fresh seeds: judged, and one set that does not hold is enough
    assert row["finding"] == "not shown"
    assert row["reason"] == ("seeds 0-4: holds; seeds 5-9: holds; seeds 10-14: within the standard errors; "
                             "seeds 15-24: too few seeds yet")
    for seed, (bcoh, ours) in enumerate(zip([0.5, 0.51], [0.95, 0.9]), start=13):
        _write(fabricated, fresh, "BCOH", seed, {"success_rate": bcoh})
        _write(fabricated, fresh, "OURS", seed, {"success_rate": ours})
    for seed, ours in zip(range(10, 13), [0.9, 0.92, 0.94]):  # and the fresh seeds' OURS as the others'
        _write(fabricated, fresh, "OURS", seed, {"success_rate": ours}, overwrite=True)
    row = l_row()  # three sets hold, the ten seeds of L10 are not run yet: not shown
    assert row["finding"] == "not shown" and row["reason"].endswith("seeds 10-14: holds; seeds 15-24: too few seeds yet")
    for seed in range(15, 25):
        _write(fabricated, fresh, "BCOH", seed, {"success_rate": 0.5 + 0.01 * (seed % 3)})
        _write(fabricated, fresh, "OURS", seed, {"success_rate": 0.9 + 0.01 * (seed % 4)})
    row = l_row()  # every set holds: reproduced
    assert row["finding"] == "reproduced" and row["reason"].endswith("seeds 10-14: holds; seeds 15-24: holds")
    # another method's claim there (HD on seeds 0-9 only) is judged on the sets it has, as in any world
    _seeds(fabricated, fresh, "HD", [0.2, 0.22, 0.24, 0.2, 0.21] * 2, "success_rate")
    hd = next(r for r in reports.findings_rows("lite", "lite-grid1", root=fabricated)
              if r["world"] == fresh and r["a"] == "BCOH" and r["b"] == "HD")
    assert hd["finding"] == "reproduced" and hd["reason"] == "seeds 0-4: holds; seeds 5-9: holds"
