"""MuJoCo-Image training runs at smoke size: evaluation sees what training saw; the sweep records and resumes."""

import json

import numpy as np
import pytest
import torch

from copycat_lite.data import HistoryBatches
from copycat_lite.data.collect import mujoco_demonstrations
from copycat_lite import reports
from copycat_lite.experiments import runner
from copycat_lite.experiments.runner import MissingModelError, UnknownMethodError, checkpoint_path, model_path, sweep
from copycat_lite.experiments.worlds import make_world, parse_overrides
from copycat_lite.methods import METHODS
from copycat_lite.paths import cache_dir
from copycat_lite.presets import UnknownPresetError, get_preset
from copycat_lite.records import record_path

TASK = "Hopper-v5"


def hopper(overrides=None):
    return make_world(TASK, "smoke", overrides)


def run(tmp_path, methods, overrides=None, **kw):
    return sweep([hopper(overrides)], methods, seeds=[0], workers=1, results_root=tmp_path, progress=False, **kw)


@pytest.fixture
def smoke(tmp_cache):
    return get_preset("smoke").mujoco


def test_evaluation_renders_exactly_the_demonstration_frames(smoke):
    demos = mujoco_demonstrations(TASK, smoke, progress=False, verbose=False)
    env = hopper().make_env()
    frame, _ = env.reset(seed=smoke.demo_seed)
    assert np.array_equal(frame, demos.frames[0])
    for t in range(10):  # the expert's recorded actions replayed give the recorded frames, byte for byte
        frame, *_ = env.step(demos.actions[t])
        assert np.array_equal(frame, demos.frames[t + 1]), f"frame {t + 1} differs"
    env.close()


def test_reference_returns_are_the_returns_evaluate_gives_policies_that_see_nothing(smoke):
    world = hopper()
    references = world.reference_returns(episodes=3)
    zero = world.evaluate(lambda history: np.zeros((len(history), 3), np.float32), episodes=3, progress=False)
    assert references["zero"]["returns"] == pytest.approx([r.total_reward for r in zero.rollouts])
    assert references["zero"]["lengths"] == [r.steps for r in zero.rollouts]
    assert references["zero"]["mean"] == pytest.approx(world.headline_metrics(zero)["mean_return"])
    uniform = references["uniform"]
    assert uniform["returns"] != references["zero"]["returns"] and max(uniform["lengths"]) <= smoke.eval_max_steps
    assert world.reference_returns(episodes=3)["uniform"] == uniform  # seeded: the same draws every time


def test_the_first_history_in_evaluation_is_the_first_history_in_training(smoke):
    demos = mujoco_demonstrations(TASK, smoke, progress=False, verbose=False)
    seen = []

    def policy(history):
        seen.append(history.clone())
        return np.zeros((len(history), 3), np.float32)

    env = hopper().make_env()
    # evaluate on the demonstrations' first seed so the two first frames are the same state
    from copycat_lite.evaluate import rollout_policy
    rollout_policy(policy, lambda: env, seeds=[smoke.demo_seed], history_frames=smoke.history_frames, progress=False)
    first = HistoryBatches(demos, smoke.history_frames).batch(torch.tensor([0])).history
    assert seen[0].shape == first.shape
    assert torch.equal(seen[0], first)  # o_{-1} = o_0, same frame order, same scaling to [0, 1]


def test_sweep_records_every_run_and_skips_recorded_ones(smoke, tmp_path, monkeypatch):
    methods = ("BCSO", "OURS", "DAgger")
    # the records name the commit the sweep started from, not whatever is checked out when each run ends
    monkeypatch.setattr(runner, "git_commit", lambda: "commit-at-start")
    monkeypatch.setattr("copycat_lite.records.git_commit", lambda: "commit-later")
    written = run(tmp_path, methods, command="test")
    assert len(written) == 3
    for method in methods:
        record = json.loads(record_path("smoke", TASK, method, 0, tmp_path).read_text())
        m = record["metrics"]
        assert m["eval_episodes"] == smoke.eval_episodes == len(m["episode_returns"])
        assert np.isclose(m["mean_return"], np.mean(m["episode_returns"]), atol=0.01)
        assert record["provenance"]["command"] == "test"
        assert record["provenance"]["git_commit"] == "commit-at-start"
    dagger = json.loads(record_path("smoke", TASK, "DAgger", 0, tmp_path).read_text())["metrics"]
    assert dagger["expert_queries"] == smoke.dagger_queries and dagger["dagger_rounds"] == smoke.dagger_rounds
    # checkpoints are dropped once the records are safe
    assert not list((cache_dir() / "checkpoints").rglob("*.ckpt"))
    before = {m: record_path("smoke", TASK, m, 0, tmp_path).read_bytes() for m in methods}
    assert run(tmp_path, methods) == []
    assert before == {m: record_path("smoke", TASK, m, 0, tmp_path).read_bytes() for m in methods}
    rows = reports.reward_table("smoke", tasks=[TASK], root=tmp_path)
    by_method = {r["method"]: r for r in rows}
    assert by_method["BCSO"]["seeds"] == 1 and by_method["HD"]["seeds"] == 0
    assert by_method["OURS"]["paper_mean"] == 894  # read from data/paper/tables.json
    text = reports.format_reward_table(rows)
    assert "DAgger (oracle)" in text and "n/a" in text


def test_a_variant_is_recorded_beside_the_grid_never_in_it(smoke, tmp_path):
    grid = run(tmp_path, ("BCSO",))
    grid_bytes = grid[0].record.read_bytes()
    written = run(tmp_path, ("BCSO",), overrides={"iterations": 10, "learning_rate": 3e-4})
    world = f"{TASK}+iterations=10,learning_rate=0.0003"
    assert [r.record for r in written] == [record_path("smoke", world, "BCSO", 0, tmp_path)]
    record = json.loads(written[0].record.read_text())
    assert record["config"]["mujoco"]["iterations"] == 10 and record["config"]["overrides"] == {
        "iterations": 10, "learning_rate": 3e-4}
    assert record["metrics"]["iterations_run"] == 10
    assert grid[0].record.read_bytes() == grid_bytes  # the preset's own record is untouched
    assert model_path("smoke", world, "BCSO", 0).exists()
    rows = reports.variant_rows("smoke", TASK, root=tmp_path)
    variant = next(r for r in rows if r["is_variant"])
    preset_run = json.loads(grid_bytes)["metrics"]
    assert variant["preset_returns"] == [preset_run["mean_return"]]  # paired with the preset's run of the same seed
    assert variant["returns"] == [record["metrics"]["mean_return"]]
    assert variant["same_validation_rows"]  # iterations and learning rate leave the demonstrations alone
    assert "iterations=10,learning_rate=0.0003" in reports.format_variant_rows(rows)


def test_bad_variant_settings_give_one_clear_error(smoke, tmp_path):
    assert parse_overrides(TASK, ["shift_pad=4", "stochastic_driver=true", "demo_episode_steps=none",
                                        "select_on=action_mse", "driver_noise=0.1"]) == {
        "shift_pad": 4, "stochastic_driver": True, "demo_episode_steps": None, "select_on": "action_mse",
        "driver_noise": 0.1}
    with pytest.raises(ValueError, match="KEY one of .*iterations"):
        parse_overrides(TASK, ["seeds=5"])  # the grid's own axes are not settings of a variant
    with pytest.raises(ValueError, match="KEY=VALUE"):
        parse_overrides(TASK, ["iterations"])
    with pytest.raises(ValueError, match="whole number"):
        parse_overrides(TASK, ["iterations=1e4"])
    with pytest.raises(ValueError, match="true or false"):
        parse_overrides(TASK, ["stochastic_driver=yes"])
    with pytest.raises(ValueError, match="already the smoke preset's value"):
        hopper({"iterations": smoke.iterations})


def test_bad_grid_names_give_one_clear_error(smoke, tmp_path):
    with pytest.raises(UnknownMethodError, match="the methods are"):
        run(tmp_path, ("BCXX",))
    with pytest.raises(UnknownPresetError, match="Valid presets"):
        make_world(TASK, "huge")


def test_the_sweep_keeps_trained_weights_for_the_analyses(smoke, tmp_path):
    run(tmp_path, ("OURS",))
    kept = runner.trained_model(hopper(), "OURS", 0)
    model = kept.model
    assert kept.current and model.name == "OURS" and not model.training
    history = torch.rand(2, smoke.history_frames, 3, smoke.image_size, smoke.image_size)
    assert model(history).shape == (2, 3)
    with pytest.raises(MissingModelError, match="sweep"):
        runner.trained_model(hopper(), "BCOH", 0)


def test_every_method_trains_and_evaluates_on_every_task_in_parallel_workers(smoke, tmp_path):
    written = sweep([make_world(task, "smoke") for task in smoke.tasks], tuple(METHODS), seeds=[0], workers=2,
                    results_root=tmp_path, progress=False)
    assert len(written) == len(METHODS) * len(smoke.tasks)
    for task in smoke.tasks:
        for method in METHODS:
            m = json.loads(record_path("smoke", task, method, 0, tmp_path).read_text())["metrics"]
            assert 1 <= max(m["episode_lengths"]) <= smoke.eval_max_steps
            assert m["iterations_run"] >= 1 and m["ms_per_iteration"] > 0
            assert m["process_peak_rss_mb"] > 100  # the worker's peak memory, in MB (torch alone takes more)


SWEEP_SCRIPT = """
import sys
from dataclasses import replace
from copycat_lite import presets
from copycat_lite.experiments.executors import interrupt_on_sigterm
from copycat_lite.experiments.runner import sweep
from copycat_lite.experiments.worlds import make_world
smoke = presets.PRESETS["smoke"]
presets.PRESETS["smoke"] = replace(smoke, mujoco=replace(smoke.mujoco, iterations=100000, eval_every=5,
                                                         early_stop_patience=10**6))
interrupt_on_sigterm()
sweep([make_world("Hopper-v5", "smoke")], ("BCSO", "BCOH", "HD", "OURS"), seeds=[0], workers=2,
      results_root=sys.argv[1], progress=False)
"""


def test_a_stopped_sweep_stops_its_workers_and_they_keep_their_checkpoints(smoke, tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    mujoco_demonstrations(TASK, smoke, progress=False, verbose=False)  # collected before the clock
    sweep = subprocess.Popen([sys.executable, "-c", SWEEP_SCRIPT, str(tmp_path)], env=os.environ.copy())
    checkpoints = [checkpoint_path("smoke", TASK, m, 0) for m in ("BCSO", "BCOH")]
    deadline = time.time() + 120
    while not all(p.exists() for p in checkpoints) and time.time() < deadline:
        time.sleep(0.5)
    assert all(p.exists() for p in checkpoints), "the workers never saved a checkpoint"
    workers = [pid for pid in _children(sweep.pid) if "spawn_main" in _cmdline(pid)]
    assert len(workers) == 2
    sweep.send_signal(signal.SIGTERM)
    assert sweep.wait(timeout=90) != 0  # more jobs than workers are queued: none of them may start
    time.sleep(1)
    alive = [pid for pid in workers if _cmdline(pid)]  # a finished process has no command line left
    assert not alive, f"workers {alive} outlived the sweep"
    assert not record_path("smoke", TASK, "BCSO", 0, tmp_path).exists()
    assert not checkpoint_path("smoke", TASK, "HD", 0).exists()  # the queued runs never started
    saved = torch.load(checkpoints[0], weights_only=False)
    assert saved["result"]["iterations"] > 0 and not saved["finished"]


def _children(pid):
    from pathlib import Path

    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            if int(stat.read_text().rsplit(")", 1)[1].split()[1]) == pid:
                found.append(int(stat.parent.name))
        except (OSError, ValueError, IndexError):
            pass
    return found


def _cmdline(pid):
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as cmd:
            return cmd.read().decode(errors="replace")
    except OSError:
        return ""


def _fake_record(root, method, seed, mean_return, best=1000, run=4000, budget=8000, curve=(), task=TASK, **metrics):
    from copycat_lite.records import write_record

    write_record(world=task, method=method, preset="smoke", seed=seed, root=root, command="test", started="now",
                 wall_s=0.0, config={"mujoco": {"iterations": budget, "dagger_round_iterations": 100}},
                 metrics={"mean_return": mean_return, "best_iteration": best, "iterations_run": run,
                          "learning_curve": [{"budget": b, "mean_return": r} for b, r in curve], **metrics})


def test_claim_verdicts_need_two_standard_errors_and_say_when_seeds_are_missing(tmp_path):
    for seed, (bcso, bcoh, ours) in enumerate([(100, 200, 300), (110, 240, 310), (90, 160, 290)]):
        _fake_record(tmp_path, "BCSO", seed, bcso)
        _fake_record(tmp_path, "BCOH", seed, bcoh)
        _fake_record(tmp_path, "OURS", seed, ours)
    rows = {(r["a"], r["b"]): r for r in reports.claim_verdicts("smoke", tasks=[TASK], root=tmp_path)}
    assert rows[("OURS", "BCSO")]["verdict"] == "yes" and rows[("OURS", "BCSO")]["diff"] == pytest.approx(200)
    assert rows[("BCOH", "BCSO")]["verdict"] == "yes"
    # OURS - BCOH = 100, se = sqrt(40^2/3 + 10^2/3) = 23.8: yes at 2 SE, unclear at 5
    assert rows[("OURS", "BCOH")]["se"] == pytest.approx(np.sqrt((40 ** 2 + 10 ** 2) / 3))
    assert rows[("OURS", "BCOH")]["verdict"] == "yes"
    strict = {(r["a"], r["b"]): r for r in reports.claim_verdicts("smoke", tasks=[TASK], root=tmp_path,
                                                                   standard_errors=5)}
    assert strict[("OURS", "BCOH")]["verdict"] == "unclear"
    assert rows[("OURS", "Keyframe")]["verdict"] == "n/a" and rows[("OURS", "Keyframe")]["n_b"] == 0
    for seed, keyframe in enumerate([400, 410, 390]):  # above OURS, as the paper has Keyframe on Hopper (951 vs 894)
        _fake_record(tmp_path, "Keyframe", seed, keyframe)
    keyframe_row = next(r for r in reports.claim_verdicts("smoke", tasks=[TASK], root=tmp_path) if r["b"] == "Keyframe")
    assert keyframe_row["paper_diff"] == 894 - 951 and keyframe_row["diff"] == pytest.approx(-100)
    assert keyframe_row["verdict"] == "yes"  # the paper's ordering on this task holds
    assert rows[("OURS", "BCSO")]["paper_diff"] == 894 - 601
    design = {(r["a"], r["b"]): r for r in reports.claim_verdicts("smoke", tasks=[TASK], root=tmp_path, seeds=[0])}
    assert design[("OURS", "BCSO")]["verdict"] == "n/a"  # one seed is not enough


def test_two_seeds_give_a_difference_to_read_but_no_verdict(tmp_path):
    # OURS - BCSO = 200 with se = 7.1: 28 standard errors, and still no verdict on two seeds
    for seed, (bcso, ours) in enumerate([(100, 300), (110, 310)]):
        _fake_record(tmp_path, "BCSO", seed, bcso)
        _fake_record(tmp_path, "OURS", seed, ours)
    rows = reports.claim_verdicts("smoke", tasks=[TASK], root=tmp_path)
    row = next(r for r in rows if (r["a"], r["b"]) == ("OURS", "BCSO"))
    assert row["verdict"] == "n/a" and row["diff"] == pytest.approx(200) and row["se"] == pytest.approx(np.sqrt(50 / 2 * 2))
    text = reports.format_verdicts(rows).splitlines()
    line = next(t for t in text if "OURS > BCSO" in t)
    assert "200 ± 7" in line and "a verdict needs 3 of each" in line
    assert any("(no records)" in t for t in text if "Keyframe" in t)
    assert reports.verdict_counts(rows) == {"yes": 0, "no": 0, "unclear": 0, "judged": 0, "without_seeds": len(rows)}
    _fake_record(tmp_path, "BCSO", 2, 105)
    _fake_record(tmp_path, "OURS", 2, 305)
    rows = reports.claim_verdicts("smoke", tasks=[TASK], root=tmp_path)
    assert next(r for r in rows if (r["a"], r["b"]) == ("OURS", "BCSO"))["verdict"] == "yes"
    assert (reports.verdict_counts(rows)["yes"], reports.verdict_counts(rows)["judged"]) == (1, 1)


def test_table10_tasks_read_the_appendix_table_with_its_four_methods_and_claims(tmp_path):
    # Reacher's returns are negative: the paper's ordering there is still OURS (-62) > Keyframe (-71) > BCOH (-81)
    for seed, (bcso, bcoh, keyframe, ours) in enumerate([(-90, -80, -70, -60), (-92, -82, -72, -61), (-88, -81, -69, -59)]):
        for method, value in zip(reports.TABLE10_METHODS, (bcso, bcoh, keyframe, ours)):
            _fake_record(tmp_path, method, seed, value, task="Reacher-v5")
    rows = reports.reward_table("smoke", tasks=["Reacher-v5"], root=tmp_path)
    assert [r["method"] for r in rows] == list(reports.TABLE10_METHODS)  # no HD, FCA or DAgger rows
    by_method = {r["method"]: r for r in rows}
    assert (by_method["OURS"]["paper_mean"], by_method["OURS"]["paper_std"]) == (-62, 7)
    assert by_method["BCSO"]["paper_mean"] is None and by_method["BCSO"]["seeds"] == 3  # not in the paper's table
    verdicts = {(r["a"], r["b"]): r for r in reports.claim_verdicts("smoke", tasks=["Reacher-v5"], root=tmp_path)}
    assert set(verdicts) == {(a, b) for a, b, _ in reports.TABLE10_CLAIMS}
    assert verdicts[("OURS", "BCOH")]["paper_diff"] == -62 - (-81) and verdicts[("OURS", "BCOH")]["verdict"] == "yes"
    assert verdicts[("Keyframe", "BCOH")]["verdict"] == "yes"
    assert verdicts[("OURS", "BCSO")]["paper_diff"] is None and verdicts[("OURS", "BCSO")]["verdict"] == "yes"
    # a task of Table 3 keeps Table 3's paper numbers and claims
    assert reports.paper_rewards("Hopper-v5")[1]["mean"][0] == 601
    assert reports.paper_rewards("Humanoid-v5")[1] == {"mean": [258, 294, 372], "std": [3, 53, 20]}


def test_a_column_whose_seeds_trained_on_other_demonstrations_is_named(tmp_path):
    from copycat_lite.records import write_record

    def record(method, seed, digest, cpu):
        config = {} if digest is None else {"demonstrations": {"train": {"rows": 10, "actions_sha256": digest * 64}}}
        write_record(world=TASK, method=method, preset="smoke", seed=seed, root=tmp_path, command="test", started="now",
                     wall_s=0.0, config=config, metrics={"mean_return": 1.0},
                     machine=None if cpu is None else {"cpu_model": cpu})

    record("BCSO", 0, "a", "Xeon")
    record("OURS", 0, "a", "Xeon")
    assert reports.format_demonstration_sets(reports.demonstration_sets("smoke", tasks=[TASK], root=tmp_path)) == ""
    record("OURS", 1, "b", "EPYC")
    record("BCOH", 2, None, "Xeon")  # a record from before digests were kept
    rows = reports.demonstration_sets("smoke", tasks=[TASK], root=tmp_path)
    assert [(r["digest"], r["cpus"], r["runs"]) for r in rows] == [
        ("a" * 12, ["Xeon"], {"BCSO": [0], "OURS": [0]}), ("b" * 12, ["EPYC"], {"OURS": [1]}),
        (None, ["Xeon"], {"BCOH": [2]})]
    text = reports.format_demonstration_sets(rows)
    assert text.startswith(f"{TASK}: 3 demonstration sets.") and "digest not recorded (Xeon): BCOH 2" in text


def test_rerun_pairs_match_an_archived_run_with_the_grids_run_of_the_same_method_and_seed(tmp_path):
    from copycat_lite.records import write_record

    def record(root, method, seed, mean_return, mse, digest):
        write_record(world=TASK, method=method, preset="smoke", seed=seed, root=root, command="test", started="now",
                     wall_s=0.0, config={"demonstrations": {"train": {"rows": 10, "actions_sha256": digest * 64}}},
                     metrics={"mean_return": mean_return, "val_action_mse": mse})

    staging = tmp_path / "staging"  # nothing writes into an archive: its records are made as a preset's and moved
    record(staging, "OURS", 0, 70.0, 0.050, "a")
    record(staging, "BCSO", 2, 370.0, 0.052, "a")
    record(staging, "BCSO", 3, 210.0, 0.051, "a")  # not re-made yet: no pair
    (staging / "smoke").rename(tmp_path / "lite-hopper1")
    record(tmp_path, "BCSO", 2, 117.0, 0.051, "b")
    record(tmp_path, "OURS", 0, 160.0, 0.051, "b")
    record(tmp_path, "BCOH", 0, 120.0, 0.048, "b")  # only in the grid: no pair
    rows = reports.rerun_pairs("lite-hopper1", TASK, "smoke", root=tmp_path)
    assert [(r["method"], r["seed"]) for r in rows] == [("BCSO", 2), ("OURS", 0)]  # the methods' order, then seeds
    assert (rows[0]["return_first"], rows[0]["return_now"]) == (370.0, 117.0)
    assert (rows[1]["val_mse_first"], rows[1]["val_mse_now"]) == (0.050, 0.051)
    assert (rows[0]["digest_first"], rows[0]["digest_now"]) == ("a" * 12, "b" * 12)


def test_a_reward_table_of_both_papers_tables_marks_the_methods_a_table_lacks(tmp_path):
    for seed in range(2):
        _fake_record(tmp_path, "HD", seed, 100.0)
        _fake_record(tmp_path, "OURS", seed, -10.0, task="Reacher-v5")
    text = reports.format_reward_table(reports.reward_table("smoke", tasks=[TASK, "Reacher-v5"], root=tmp_path))
    hd = next(line for line in text.splitlines() if line.startswith("| HD |"))
    assert hd.split(" | ")[1].startswith("100 ± 0") and hd.rstrip(" |").endswith("– | –")  # not in Table 10


def test_convergence_rows_and_learning_curves_come_from_the_records(tmp_path):
    _fake_record(tmp_path, "BCSO", 0, 100, best=6000, run=8000, curve=[(1000, 50), (3000, 80), (8000, 100)])
    _fake_record(tmp_path, "BCSO", 1, 120, best=7000, run=7500, curve=[(1000, 70), (3000, 90), (8000, 120)])
    _fake_record(tmp_path, "OURS", 0, 300, best=500, run=3500, curve=[(1000, 200), (3000, 300), (8000, 300)])
    _fake_record(tmp_path, "DAgger", 0, 400, best=100, run=100)
    conv = {(r["method"], r["seed"]): r for r in reports.convergence_rows("smoke", tasks=[TASK], root=tmp_path)}
    assert ("DAgger", 0) not in conv  # its metrics are a fixed-length round's
    assert not conv[("BCSO", 0)]["converged"]  # ran its whole budget
    assert not conv[("BCSO", 1)]["converged"]  # stopped, but its best is at 87.5% of the budget
    assert conv[("OURS", 0)]["converged"] and conv[("OURS", 0)]["best_share"] == pytest.approx(500 / 8000)
    curve = {(r["method"], r["budget"]): r for r in reports.learning_curve_rows("smoke", TASK, root=tmp_path)}
    assert curve[("BCSO", 1000)]["mean"] == 60 and curve[("BCSO", 1000)]["n"] == 2
    assert curve[("BCSO", 1000)]["std"] == pytest.approx(np.std([50, 70], ddof=1))
    assert curve[("OURS", 8000)]["values"] == [300]


def test_grid_cost_sums_the_records_and_estimates_missing_runs(tmp_path):
    from copycat_lite.records import write_record

    def run(method, seed, wall, train, evaluation, curve):
        write_record(world=TASK, method=method, preset="smoke", seed=seed, root=tmp_path, command="test",
                     started="now", wall_s=wall, config={"mujoco": {"iterations": 8000, "workers": 2}},
                     metrics={"train_s": train, "eval_s": evaluation, "curve_eval_s": curve, "ms_per_iteration": 1.0,
                              "iterations_run": 100})

    run("BCSO", 0, 100.0, 80.0, 10.0, 5.0)
    run("BCSO", 1, 300.0, 270.0, 20.0, 5.0)
    run("OURS", 0, 600.0, 500.0, 50.0, 40.0)
    rows = {(r["method"], r["seed"]): r for r in reports.cost_rows("smoke", tasks=[TASK], root=tmp_path)}
    assert rows[("BCSO", 0)]["other_s"] == pytest.approx(5.0) and rows[("OURS", 0)]["workers"] == 2
    cost = reports.grid_cost("smoke", tasks=[TASK], methods=("BCSO", "OURS", "HD"), seeds=(0, 1, 2), workers=2,
                             root=tmp_path)
    task = cost["tasks"][0]
    assert task["runs_recorded"] == 3 and task["runs_missing"] == 6
    assert task["share"]["train_s"] == pytest.approx(850 / 1000)
    # BCSO seed 2: BCSO's median (200 s); OURS 1, 2: OURS's (600 s each); HD 0-2: the task's median of any method (300 s)
    assert task["estimated_missing_core_h"] == pytest.approx((200 + 2 * 600 + 3 * 300) / 3600)
    assert task["estimated_by_task_median"] == 3
    assert cost["estimated_total_wall_h"] == pytest.approx((1000 + 2300) / 3600 / 2)
    # resumed from a checkpoint: the last process ran 200 s, its training 900 s in all
    run("HD", 0, 200.0, 900.0, 30.0, 0.0)
    resumed = next(r for r in reports.cost_rows("smoke", tasks=[TASK], root=tmp_path) if r["method"] == "HD")
    assert resumed["resumed"] and resumed["wall_s"] == pytest.approx(930.0) and resumed["other_s"] == 0.0
    assert not rows[("BCSO", 0)]["resumed"]
    shares = reports.grid_cost("smoke", tasks=[TASK], root=tmp_path)["tasks"][0]["share"]
    assert sum(shares.values()) == pytest.approx(1.0)  # never more than the whole


def test_the_sweep_analyses_each_model_as_analyse_would_from_its_kept_weights(smoke, tmp_path):
    from copycat_lite.experiments.analyses import analyse
    from copycat_lite.reports import analysis_world
    from copycat_lite.records import read_record
    from copycat_lite.experts import read_expert_info

    runs = run(tmp_path, ("BCOH", "OURS"))
    for made in runs:
        path = record_path("smoke", analysis_world(TASK), made.method, 0, tmp_path)
        assert made.analysis_record == path
        record = read_record(path)
        assert record["config"]["model"]["training_record"].endswith(f"{TASK}/{made.method}/seed0.json")
        assert record["metrics"]["mean_return"] == made.metrics["mean_return"]
        training = read_record(record_path("smoke", TASK, made.method, 0, tmp_path))
        assert training["config"]["expert"]["model_sha256"] == read_expert_info(TASK)["files"]["model"]["sha256"]
        later = analyse(hopper(), methods=(made.method,), seeds=(0,), write=False, progress=False)[0]["metrics"]
        later.pop("mean_return", None)  # analyse reads it from the default records folder, not tmp_path
        assert {k: record["metrics"][k] for k in later} == later
    # a second sweep finds both records: nothing is trained or analysed again
    assert run(tmp_path, ("BCOH", "OURS")) == []
    # without analyses, none is written
    other = tmp_path / "other"
    sweep([hopper()], ("BCSO",), seeds=[0], workers=1, results_root=other, progress=False, analyses=False)
    assert not record_path("smoke", analysis_world(TASK), "BCSO", 0, other).exists()


def test_analyse_retrain_trains_a_lost_model_again_and_says_it_reproduces_its_record(smoke, tmp_path, monkeypatch):
    import copycat_lite.records as records_module
    from copycat_lite.experiments.analyses import analyse

    monkeypatch.setattr(records_module, "RESULTS_DIR", tmp_path)  # the records folder analyse reads
    sweep([hopper()], ("BCOH",), seeds=[0], workers=1, progress=False, analyses=False)
    model_path("smoke", TASK, "BCOH", 0).unlink()  # a fresh checkout's cache: the weights are gone
    with pytest.raises(MissingModelError, match="sweep"):
        analyse(hopper(), methods=("BCOH",), seeds=(0,), write=False, progress=False)
    result = analyse(hopper(), methods=("BCOH",), seeds=(0,), write=False, progress=False, retrain=True)[0]
    assert result["metrics"]["reproduces_training_record"], result["metrics"]["differs_from_training_record"]
    assert model_path("smoke", TASK, "BCOH", 0).exists()  # kept for the next analysis


def test_a_model_trained_on_another_experts_demonstrations_is_another_model(monkeypatch):
    world = hopper()
    key = runner.model_key(world, "BCSO", 0)
    identity = world.expert_identity()
    assert runner.model_key(world, "BCSO", 0) == key
    monkeypatch.setattr(type(world), "expert_identity", lambda self: {**identity, "model_sha256": "0" * 64})
    assert runner.model_key(world, "BCSO", 0) != key
    monkeypatch.setattr(type(world), "expert_identity", lambda self: {**identity, "inference": "sb3-torch"})
    assert runner.model_key(world, "BCSO", 0) != key  # the same expert's actions computed another way


@pytest.mark.parametrize("task", ["Ant-v5", "Reacher-v5", "Humanoid-v5"])  # the appendix's tasks
def test_an_appendix_task_trains_and_records_like_table3s(smoke, tmp_path, task):
    runs = sweep([make_world(task, "smoke")], ("BCSO", "OURS"), seeds=[0], workers=1, results_root=tmp_path,
                 progress=False, analyses=False)
    assert len(runs) == 2
    rows = {r["method"]: r for r in reports.reward_table("smoke", tasks=[task], root=tmp_path)}
    table10_ours = {"Ant-v5": 860, "Reacher-v5": -62, "Humanoid-v5": 372}[task]  # Table 10's number, as the paper prints it
    assert rows["OURS"]["seeds"] == 1 and rows["OURS"]["paper_mean"] == table10_ours
    record = json.loads(record_path("smoke", task, "OURS", 0, tmp_path).read_text())
    assert record["metrics"]["eval_episodes"] == smoke.eval_episodes
    used = record["config"]["demonstrations"]
    assert used["train"]["rows"] + used["val"]["rows"] == smoke.transitions(task)


def test_variant_rows_show_small_returns_with_a_decimal():
    from copycat_lite import reports

    row = {"variant": "eval_every=500", "method": "OURS", "seeds": [0, 1], "is_variant": True,
           "same_validation_rows": True, "returns": [-8.7, -9.1], "preset_returns": [-9.3, -8.5],
           "val_action_mse": [0.002, 0.0018], "preset_val_action_mse": [0.0021, 0.0019], "best_iteration": [500, 1000]}
    text = reports.format_variant_rows([row])
    assert "-8.9 ± 0.3" in text and "-8.9 ± 0.6" in text  # not "-9 ± 0"
    big = {**row, "returns": [700.0, 800.0], "preset_returns": [600.0, 650.0]}
    assert "750 ± 71" in reports.format_variant_rows([big])


def test_variant_rows_tell_when_the_validation_rows_differ(tmp_path):
    """A pair of records on another machine's collection (other validation digests), or of which
    only one keeps a digest, is marked as measured on other rows; the same digests are not."""
    from copycat_lite import reports
    from copycat_lite.records import write_record

    def record(world, seed, digest, overrides=None):
        demonstrations = {} if digest is None else {"train": {"actions_sha256": "t" + digest, "rows": 900},
                                                    "val": {"actions_sha256": digest, "rows": 100}}
        write_record(world=world, method="BCSO", preset="lite", seed=seed,
                     metrics={"mean_return": 10.0 + seed, "val_action_mse": 0.1, "best_iteration": 500},
                     config={"overrides": overrides or {}, "demonstrations": demonstrations},
                     command="test", started="2026-12-18T00:00:00+00:00", wall_s=1.0, root=tmp_path)

    task = "HalfCheetah-v5"
    for seed in (0, 1, 2):
        record(task, seed, "aaaa")
    record(f"{task}+eval_every=100", 0, "aaaa", {"eval_every": 100})  # same rows
    record(f"{task}+eval_every=200", 0, "bbbb", {"eval_every": 200})  # another machine's collection
    record(f"{task}+eval_every=300", 1, None, {"eval_every": 300})  # made before records kept digests
    rows = {r["variant"]: r for r in reports.variant_rows("lite", task, methods=("BCSO",), root=tmp_path)}
    assert rows["eval_every=100"]["same_validation_rows"]
    assert not rows["eval_every=200"]["same_validation_rows"]
    assert not rows["eval_every=300"]["same_validation_rows"]
    assert rows["eval_every=300"]["preset_returns"] == [11.0]
    assert "(other rows)" in reports.format_variant_rows([rows["eval_every=200"]])


def test_daggers_round_0_is_bcohs_run_of_the_same_seed(smoke, monkeypatch):
    # notebook 04b reads DAgger against BCOH seed by seed as "what its later rounds did": that holds only if
    # round 0 trains exactly as BCOH does (the same initial weights, batches and validations)
    from types import SimpleNamespace

    def round_0_only(world, method, demos, fit, *args, **kwargs):  # World.train_oracle, stopped after round 0
        method.prepare(demos, np.flatnonzero(demos.timesteps >= 0))  # as train_dagger prepares round 0's set
        result = fit(method, demos)
        return SimpleNamespace(method=method, train_results=[result], expert_queries=0, rounds=[])

    world = hopper().with_settings(curve_budgets=(10,))  # BCOH also keeps a learning-curve snapshot; round 0 does not
    assert runner.curve_budgets(world) == (10,)
    bcoh, bcoh_result, _ = runner.train_method(world, "BCOH", 0, progress=False)
    assert bcoh_result.val_log and list(bcoh_result.snapshots) == [10]
    monkeypatch.setattr(type(world), "train_oracle", round_0_only)
    dagger, dagger_result, _ = runner.train_method(world, "DAgger", 0, progress=False)
    assert dagger_result.val_log == bcoh_result.val_log and dagger_result.best_iteration == bcoh_result.best_iteration
    for (name, a), (_, b) in zip(bcoh.state_dict().items(), dagger.state_dict().items(), strict=True):
        assert torch.equal(a, b), name


def test_paired_seeds_put_two_methods_side_by_side_on_the_seeds_both_have(tmp_path):
    for method, seed, mean_return, mse in [("BCOH", 0, 500.0, 0.010), ("BCOH", 1, 540.0, 0.012),
                                           ("DAgger", 1, 470.0, 0.013), ("DAgger", 2, 520.0, 0.011)]:
        _fake_record(tmp_path, method, seed, mean_return, val_action_mse=mse)
    rows = reports.paired_seeds("smoke", TASK, "DAgger", "BCOH", root=tmp_path)  # seed 1 only: the one both have
    assert rows == [{"seed": 1, "return_a": 470.0, "return_b": 540.0, "val_mse_a": 0.013, "val_mse_b": 0.012}]


def test_a_collection_is_checked_against_the_four_digests_its_records_trained_on(tmp_path):
    from copycat_lite.cli import collection_match_line
    from copycat_lite.records import write_record

    def digests(train_frames="f"):
        return {"train": {"actions_sha256": "a" * 16, "frames_sha256": train_frames * 16},
                "val": {"actions_sha256": "b" * 16, "frames_sha256": "c" * 16}}

    def record(method, seed, kept):
        config = {"demonstrations": {s: {"rows": 10, **d} for s, d in kept.items()}}
        write_record(world=TASK, method=method, preset="smoke", seed=seed, root=tmp_path, command="test", started="now",
                     wall_s=0.0, config=config, metrics={"mean_return": 1.0})

    assert collection_match_line(TASK, "smoke", reports.collection_match("smoke", TASK, digests(),
                                                                         root=tmp_path)).endswith("yet.")
    record("BCSO", 0, digests())
    record("OURS", 1, digests(train_frames="e"))  # the same actions, other pixels: another renderer
    record("BCOH", 2, {"train": {"actions_sha256": "a" * 16}})  # a record from before frames' digests were kept
    match = reports.collection_match("smoke", TASK, digests(), root=tmp_path)
    assert match["records"] == 3 and match["same"] == [("BCSO", 0)] and match["unrecorded"] == [("BCOH", 2)]
    assert match["other"] == [("OURS", 1)] and match["differs"] == [["train frames"]]
    text = collection_match_line(TASK, "smoke", match)
    assert "the same demonstrations as 1 of the 3 smoke records" in text
    assert "1 records trained on ANOTHER set (OURS 1; train frames differ)" in text and "BCOH 2" in text


def test_collect_prints_the_digests_and_whether_the_committed_records_trained_on_them(tmp_cache, capsys):
    from copycat_lite.cli import main

    assert main(["collect", "--preset", "smoke", TASK]) == 0
    out = capsys.readouterr().out
    train, val = make_world(TASK, "smoke").demonstrations(progress=False, verbose=False)
    assert f"train actions {train.actions_digest()}, frames {train.frames_digest()}" in out
    assert f"val actions {val.actions_digest()}, frames {val.frames_digest()}" in out
    assert f"{TASK}: " in out.splitlines()[-1]  # the comparison's line, whatever the committed smoke records hold
    assert main(["collect", "--preset", "smoke", "--no-check", TASK]) == 0
    assert "digests:" not in capsys.readouterr().out


def test_a_run_whose_memory_stream_died_is_named_as_ignoring_its_history(smoke, tmp_path):
    # Humanoid OURS seed 3's memory encoder ended with every ReLU of m_t dead: the analyses see an action that the
    # intervention cannot move, and reports.history_blind_runs names the run (BCSO, which reads o_t alone, never)
    from copycat_lite.reports import analysis_world
    from copycat_lite.records import write_record

    world = hopper()
    data = world.demonstrations(progress=False, verbose=False)
    for method, seed, dead in (("OURS", 0, False), ("OURS", 1, True), ("BCSO", 0, False)):
        torch.manual_seed(seed)
        model = world.build_method(method).eval()
        if dead:
            with torch.no_grad():  # the memory encoder's last layer: every unit's ReLU input below 0 on every frame
                layer = model.memory_encoder.fc[1]
                layer.weight.zero_()
                layer.bias.fill_(-1.0)
        metrics = world.analysis_metrics(model, data, seed=0)
        write_record(world=analysis_world(TASK), method=method, preset="smoke", seed=seed, root=tmp_path,
                     command="test", started="now", wall_s=0.0, config={}, metrics={**metrics, "mean_return": 1.0})
    rows = reports.history_blind_runs("smoke", tasks=[TASK], root=tmp_path)
    assert [(r["method"], r["seed"]) for r in rows] == [("OURS", 1)]
    assert rows[0]["states"] > 0 and rows[0]["probe_prev_action_normalised_mse"] > 0.9  # a constant feature: chance
