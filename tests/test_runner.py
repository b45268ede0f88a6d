"""The one runner on the toy world: records per run, resumable, the same results in parallel, variants, DAgger."""

import dataclasses
import shutil

import pytest

from copycat_lite.experiments.executors import LocalExecutor
from copycat_lite.experiments.runner import UnknownMethodError, checkpoint_path, model_path, sweep, trained_model
from copycat_lite.experiments.worlds import ToyWorld, make_world, parse_overrides
from copycat_lite.presets import get_preset
from copycat_lite.records import load_records

TINY = dataclasses.replace(get_preset("smoke").toy, iterations=20, eval_every=10, eval_episodes=2, seeds=(0,),
                           dagger_rounds=2, dagger_queries=30, dagger_round_iterations=10)
WORLD = ToyWorld(name="toy", preset="smoke", settings=TINY)


@pytest.fixture(scope="session")
def world_demos(tmp_path_factory):
    """WORLD's demonstrations, collected once per test process: every test here trains on the same ones."""
    cache = tmp_path_factory.mktemp("world-demos")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("COPYCAT_CACHE", str(cache))
        WORLD.demonstrations(progress=False, verbose=False)
    return cache / "demos"


@pytest.fixture
def results(tmp_path, monkeypatch, world_demos):
    """A cache of the test's own (holding WORLD's demonstrations, as a sweep's first run leaves them) and a
    results folder."""
    monkeypatch.setenv("COPYCAT_CACHE", str(tmp_path / "cache"))
    shutil.copytree(world_demos, tmp_path / "cache" / "demos")
    return tmp_path / "results"


def run(root, workers=1, world=WORLD, methods=("BCSO", "BCOH"), **kw):
    return sweep([world], methods, workers=workers, results_root=root, progress=False, command="test", **kw)


def test_sweep_writes_one_record_per_run_keeps_weights_and_resumes(results):
    runs = run(results)
    assert [(r.method, r.seed) for r in runs] == [("BCSO", 0), ("BCOH", 0)]
    records = load_records("smoke", "toy", root=results)
    assert sorted(r["method"] for r in records) == ["BCOH", "BCSO"]
    assert all(r["config"]["toy"]["iterations"] == 20 for r in records)
    # the records name the data: both methods trained on the same demonstrations
    train_demos, val_demos = WORLD.demonstrations(progress=False, verbose=False)
    for record in records:
        data = record["config"]["demonstrations"]
        assert data["train"] == {"rows": len(train_demos), "actions_sha256": train_demos.actions_digest(),
                                 "frames_sha256": train_demos.frames_digest()}
        assert data["val"]["actions_sha256"] == val_demos.actions_digest() != data["train"]["actions_sha256"]
        assert data["val"]["frames_sha256"] == val_demos.frames_digest() != data["train"]["frames_sha256"]
    assert all(model_path("smoke", "toy", m, 0).exists() for m in ("BCSO", "BCOH"))
    assert not checkpoint_path("smoke", "toy", "BCSO", 0).exists()  # dropped once the record was safe
    before = {p: p.read_text() for p in results.rglob("*.json")}
    assert run(results) == []  # everything recorded: nothing is run again
    assert {p: p.read_text() for p in results.rglob("*.json")} == before  # and nothing saved is lost
    # the kept weights stand for the run: same key, same metrics
    kept = trained_model(WORLD, "BCSO", 0)
    assert kept.cached and kept.current and kept.metrics == runs[0].metrics


def test_a_record_written_meanwhile_by_another_sweep_is_kept_and_the_sweep_goes_on(results, capsys):
    from copycat_lite.experiments.runner import run_job
    from copycat_lite.records import record_path, write_record

    class OtherSweepMeanwhile:  # writes BCSO's record while BCSO trains here (after the run checked for it)
        def map(self, fn, jobs):
            for job in jobs:
                run = run_job(job)
                if job.method == "BCSO":
                    write_record(world="toy", method="BCSO", preset="smoke", seed=0, root=results, command="other",
                                 started="now", wall_s=1.0, config={}, metrics={"mean_return": -1.0})
                yield run

    runs = sweep([WORLD], ("BCSO", "BCOH"), executor=OtherSweepMeanwhile(), results_root=results, progress=False,
                 command="test")
    assert [r.method for r in runs] == ["BCSO", "BCOH"]
    by_method = {r["method"]: r for r in load_records("smoke", "toy", root=results)}
    assert by_method["BCSO"]["provenance"]["command"] == "other" and by_method["BCSO"]["metrics"]["mean_return"] == -1.0
    assert by_method["BCOH"]["provenance"]["command"] == "test"  # the runs after it are still recorded
    assert runs[0].record is None and runs[1].record == record_path("smoke", "toy", "BCOH", 0, results)
    assert "a record appeared while this run trained" in capsys.readouterr().err


def test_a_run_another_sweep_recorded_after_this_one_was_planned_is_skipped_not_trained(results, capsys):
    from copycat_lite.experiments.runner import run_job
    from copycat_lite.records import write_record

    class OtherSweepFirst:  # records BCSO after this sweep planned it, before its turn comes
        def map(self, fn, jobs):
            for job in jobs:
                if job.method == "BCSO":
                    write_record(world="toy", method="BCSO", preset="smoke", seed=0, root=results, command="other",
                                 started="now", wall_s=1.0, config={}, metrics={"mean_return": -1.0})
                yield run_job(job)

    runs = sweep([WORLD], ("BCSO", "BCOH"), executor=OtherSweepFirst(), results_root=results, progress=False,
                 command="test")
    assert [r.method for r in runs] == ["BCOH"]  # BCSO was not trained a second time
    assert not model_path("smoke", "toy", "BCSO", 0).exists()
    by_method = {r["method"]: r for r in load_records("smoke", "toy", root=results)}
    assert by_method["BCSO"]["provenance"]["command"] == "other"
    assert "BCSO seed 0 on toy: skipped, another sweep recorded it" in capsys.readouterr().err


def _lock_file(results):
    from copycat_lite.experiments.runner import lock_path

    return lock_path(checkpoint_path("smoke", "toy", "BCSO", 0))


def test_a_run_a_live_sweep_is_training_is_left_to_it(results, capsys):
    import os

    from copycat_lite.locks import hold

    other = hold(_lock_file(results))  # another sweep's claim (a second lock on the same file, as another process)
    try:
        runs = run(results)
        assert [r.method for r in runs] == ["BCOH"]
        assert [r["method"] for r in load_records("smoke", "toy", root=results)] == ["BCOH"]
        assert other.is_locked  # the other sweep's lock is left alone
        err = capsys.readouterr().err
        assert "BCSO seed 0 on toy: skipped, another sweep is training it" in err
        assert f"process {os.getpid()} on " in err and str(_lock_file(results)) in err
    finally:
        other.release()
    assert [r.method for r in run(results)] == ["BCSO"]  # once it is released, the next sweep trains it


@pytest.mark.parametrize("leftover", ["killed", "garbage"])
def test_a_lock_file_no_process_holds_does_not_stop_the_run(results, leftover):
    import signal
    import subprocess
    import sys

    from copycat_lite.locks import LockHeld, hold, read_holder

    lock = _lock_file(results)
    if leftover == "killed":  # a sweep killed mid-run: the kernel released its lock, its file stays
        holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from copycat_lite.locks import hold; "
                                   "lock = hold(sys.argv[1]); print('held', flush=True); time.sleep(60)", str(lock)],
                                  stdout=subprocess.PIPE, text=True)
        assert holder.stdout.readline() == "held\n"
        with pytest.raises(LockHeld, match=f"process {holder.pid} "):
            hold(lock)
        holder.send_signal(signal.SIGKILL)
        holder.wait()
        assert read_holder(lock)["pid"] == holder.pid
    else:
        lock.parent.mkdir(parents=True, exist_ok=True)
        lock.write_text("{not json")
    runs = run(results)
    assert [r.method for r in runs] == ["BCSO", "BCOH"]
    hold(lock).release()  # released when the run ended


def test_parallel_workers_give_the_same_runs(results, tmp_path):
    one = run(results, workers=1)
    two = sweep([WORLD], ("BCSO", "BCOH"), executor=LocalExecutor(2), results_root=tmp_path / "parallel",
                progress=False, command="test")
    assert [r.metrics["val_action_mse"] for r in one] == [r.metrics["val_action_mse"] for r in two]
    assert [r.metrics["success_rate"] for r in one] == [r.metrics["success_rate"] for r in two]


def test_a_variant_is_recorded_beside_the_grid_never_in_it(results):
    variant = dataclasses.replace(WORLD, settings=dataclasses.replace(TINY, iterations=30),
                                  overrides=(("iterations", 30),))
    assert variant.record_world == "toy+iterations=30"
    run(results, world=variant, methods=("BCSO",))
    assert load_records("smoke", "toy", root=results) == []
    (record,) = load_records("smoke", "toy+iterations=30", root=results)
    assert record["config"]["overrides"] == {"iterations": 30} and record["metrics"]["iterations_run"] <= 30


def test_toy_dagger_spends_its_budget_with_the_round_budget_of_every_world(results):
    (dagger,) = run(results, methods=("DAgger",))
    assert dagger.metrics["expert_queries"] == 30 and dagger.metrics["dagger_rounds"] == 2
    # the last round trained dagger_round_iterations more, not the full budget again
    assert dagger.training.iterations <= TINY.dagger_round_iterations


@pytest.mark.parametrize("round_lr", ["reset", "continue"])
def test_daggers_later_rounds_start_where_dagger_round_lr_says(results, monkeypatch, round_lr):
    from copycat_lite.experiments import runner

    fits = []  # (the learning rate each round was given, what it returned)
    real_fit = runner._fit

    def recording_fit(*args, learning_rate=None, **kwargs):
        result = real_fit(*args, learning_rate=learning_rate, **kwargs)
        fits.append((learning_rate, result))
        return result

    monkeypatch.setattr(runner, "_fit", recording_fit)
    # the LR decays at every stale validation, and round 0 runs long enough to keep weights made after a decay
    settings = dataclasses.replace(TINY, dagger_round_lr=round_lr, lr_patience=0, iterations=40, eval_every=5,
                                   early_stop_patience=50)
    runner.train_method(dataclasses.replace(WORLD, settings=settings), "DAgger", 0, progress=False)
    assert len(fits) == 1 + TINY.dagger_rounds and fits[0][0] is None  # round 0 is BCOH's run, at the preset's LR
    for (given, result), (_, before) in zip(fits[1:], fits[:-1]):
        kept = [row["lr"] for row in before.val_log if row["iteration"] == before.best_iteration][-1]
        assert given == (None if round_lr == "reset" else kept)
        assert result.val_log[0]["lr"] == (TINY.learning_rate if round_lr == "reset" else kept)
    if round_lr == "continue":  # the case that tells the two apart: a round starting below the preset's LR
        assert min(given for given, _ in fits[1:]) < TINY.learning_rate


def test_settings_added_later_key_kept_models_only_when_they_change_something():
    default = make_world("toy", "smoke")
    assert not {"dagger_round_lr", "velocity_targets"} & set(default.fingerprint()["settings"])  # old keys stand
    changed = make_world("toy", "smoke", {"dagger_round_lr": "continue"})
    assert changed.fingerprint()["settings"]["dagger_round_lr"] == "continue"
    assert changed.fingerprint() != default.fingerprint()


def test_the_kept_weights_lr_is_the_best_validations_and_the_default_without_one():
    from copycat_lite.experiments.runner import kept_weights_lr
    from copycat_lite.train import TrainResult

    log = [{"iteration": 10, "lr": 1e-3}, {"iteration": 20, "lr": 1e-4}, {"iteration": 30, "lr": 1e-5}]
    assert kept_weights_lr(TrainResult(30, 1.0, 0.1, 20, val_log=log), 1e-3) == 1e-4
    assert kept_weights_lr(TrainResult(0, 0.0, float("inf"), 0), 5e-4) == 5e-4


def test_bad_grids_and_settings_are_refused_with_one_clear_error(results):
    with pytest.raises(UnknownMethodError, match="the methods are: BCSO"):
        run(results, methods=("GAIL",))
    with pytest.raises(ValueError, match="workers"):
        run(results, workers=0)
    with pytest.raises(ValueError, match="seeds are whole numbers"):
        sweep([WORLD], ("BCSO",), seeds=(-1,), progress=False)
    with pytest.raises(ValueError, match="unknown world 'moon'"):
        make_world("moon", "smoke")
    with pytest.raises(ValueError, match="iterations must be a whole number"):
        parse_overrides("toy", ["iterations=many"])
    with pytest.raises(ValueError, match="KEY one of"):
        parse_overrides("toy", ["seeds=3"])  # a grid axis, not a setting
    with pytest.raises(ValueError, match="dagger_round_lr must be one of reset, continue"):
        make_world("toy", "smoke", parse_overrides("toy", ["dagger_round_lr=warm"]))
    with pytest.raises(ValueError, match="dagger_round_lr changes only DAgger.*add --methods DAgger"):
        sweep([make_world("toy", "smoke", {"dagger_round_lr": "continue"})], ("BCOH",), progress=False)
    with pytest.raises(ValueError, match="already the smoke preset's value"):
        make_world("toy", "smoke", {"iterations": get_preset("smoke").toy.iterations})
    assert make_world("toy", "smoke", parse_overrides("toy", ["iterations=99"])).record_world == "toy+iterations=99"


def test_dropping_a_runs_checkpoints_never_touches_another_seeds(tmp_path, monkeypatch):
    from copycat_lite.experiments.runner import drop_checkpoints

    monkeypatch.setenv("COPYCAT_CACHE", str(tmp_path / "cache"))
    folder = checkpoint_path("smoke", "toy", "DAgger", 1).parent
    folder.mkdir(parents=True)
    names = ["seed1.ckpt", "seed1-round0.ckpt", "seed1-round2.ckpt", "seed10.ckpt", "seed12-round0.ckpt"]
    for name in names:
        (folder / name).write_text("x")
    drop_checkpoints(checkpoint_path("smoke", "toy", "DAgger", 1))
    assert sorted(p.name for p in folder.iterdir()) == ["seed10.ckpt", "seed12-round0.ckpt"]


def test_the_device_is_the_machines_choice_never_a_variant_and_seeds_and_worlds_are_checked(results):
    import numpy as np

    with pytest.raises(ValueError, match="KEY one of"):
        parse_overrides("Hopper-v5", ["device=cpu"])
    with pytest.raises(ValueError, match="KEY one of"):
        parse_overrides("toy", ["device=cpu"])
    assert make_world("toy", "smoke", device="cpu").record_world == "toy"
    machine = make_world("Hopper-v5", "smoke", precision="bf16")  # sweep --precision: not a variant either
    assert machine.record_world == "Hopper-v5" and machine.precision == "bf16"
    assert machine.fingerprint() == make_world("Hopper-v5", "smoke").fingerprint()
    assert machine.sweep_command().endswith("--precision bf16")
    from copycat_lite.devices import DeviceError

    with pytest.raises(DeviceError, match="unknown precision"):
        make_world("Hopper-v5", "smoke", precision="fp16")
    variant = make_world("Hopper-v5", "smoke", {"demo_seed": 7})
    assert variant.record_config()["demo_seed"] == 7 == variant.record_config()["mujoco"]["demo_seed"]
    assert "--set demo_seed=7" in variant.sweep_command()
    from copycat_lite.experiments.runner import check_seeds

    assert check_seeds([np.int64(3), 4]) == (3, 4)
    with pytest.raises(ValueError, match="appears twice"):
        sweep([WORLD, WORLD], ("BCSO",), progress=False)


def test_a_sweep_can_leave_the_models_on_disk(results):
    (bcso,) = run(results, methods=("BCSO",), keep_models=False)
    assert bcso.model is None and bcso.record is not None
    assert trained_model(WORLD, "BCSO", 0).metrics == bcso.metrics  # the kept weights stand for it


def test_the_learning_curve_point_at_a_budget_is_the_run_of_that_budget(results, tmp_path):
    curve_world = ToyWorld(name="toy", preset="smoke", settings=dataclasses.replace(TINY, curve_budgets=(10,)))
    (bcso,) = run(results, world=curve_world, methods=("BCSO",), write_records=False)
    short_world = ToyWorld(name="toy", preset="smoke", settings=dataclasses.replace(TINY, iterations=10))
    (short,) = run(tmp_path / "short", world=short_world, methods=("BCSO",), write_records=False)
    first, last = bcso.metrics["learning_curve"]
    assert [first["budget"], last["budget"]] == [10, 20]
    assert first["best_iteration"] == short.metrics["best_iteration"]
    assert first["mean_return"] == short.metrics["mean_return"]
    assert first["success_rate"] == short.metrics["success_rate"]
    assert (last["mean_return"], last["best_iteration"]) == (bcso.metrics["mean_return"], bcso.metrics["best_iteration"])
    assert bcso.metrics["val_curve"][0][0] == 10  # every validation: the curve the recipe is chosen on
    assert "learning_curve" not in short.metrics  # no budgets, no curve


def test_curve_budgets_keep_only_those_a_variant_can_snapshot():
    from copycat_lite.experiments.runner import curve_budgets

    world = ToyWorld(name="toy", preset="smoke", settings=dataclasses.replace(TINY, curve_budgets=(5, 10, 15, 20, 30)))
    assert curve_budgets(world) == (10,)  # below 20 iterations, on a validation every 10


def test_small_demonstration_sets_validate_every_two_epochs_and_the_rest_keep_the_recipe():
    lite = get_preset("lite").mujoco
    # 900 training rows at batch 64 (Ant, HalfCheetah): 2 epochs = 28 iterations -> 25
    assert lite.train_rows("Ant-v5") == 900 and lite.validation_interval("Ant-v5") == 25
    assert lite.validation_interval("HalfCheetah-v5") == 25
    assert lite.validation_interval("Reacher-v5") == 125  # 4500 rows: 140 iterations -> 125
    for task in ("Hopper-v5", "Walker2d-v5", "Humanoid-v5"):  # 2 epochs are more than eval_every's 500
        assert lite.validation_interval(task) == lite.eval_every == 500
    ant = make_world("Ant-v5", "lite")
    assert ant.settings.eval_every == 25 and ant.record_world == "Ant-v5"
    assert ant.settings.lr_patience == lite.lr_patience  # patience counts validations: the same epochs stale
    # the earlier recipe is a variant of the task's settings, recorded beside the grid
    old = make_world("Ant-v5", "lite", parse_overrides("Ant-v5", ["eval_every=500"], "lite"))
    assert old.record_world == "Ant-v5+eval_every=500" and old.settings.eval_every == 500
    with pytest.raises(ValueError, match="already the lite preset's value"):
        make_world("Ant-v5", "lite", {"eval_every": 25})
    with pytest.raises(ValueError, match="KEY one of"):
        parse_overrides("Ant-v5", ["eval_epochs=4"], "lite")
    # a task the rule leaves alone keeps its model-cache key: eval_epochs is not part of a fingerprint
    hopper = make_world("Hopper-v5", "lite")
    assert "eval_epochs" not in hopper.fingerprint()["settings"]
    assert hopper.fingerprint() == dataclasses.replace(hopper, settings=dataclasses.replace(
        hopper.settings, eval_epochs=None)).fingerprint()


def test_a_checkpoint_left_by_other_settings_is_set_aside_and_the_run_trains_afresh(results):
    import torch

    stale = checkpoint_path("smoke", "toy", "BCSO", 0)
    stale.parent.mkdir(parents=True)
    torch.save({"version": -1, "settings": {"eval_every": 500}}, stale)  # an earlier recipe's unfinished run
    with pytest.warns(UserWarning, match="moved it aside"):
        (bcso,) = run(results, methods=("BCSO",))
    assert bcso.record is not None and load_records("smoke", "toy", root=results)[0]["method"] == "BCSO"
    (kept,) = stale.parent.glob("seed0.ckpt.superseded-*")  # renamed, not deleted
    assert torch.load(kept, weights_only=False)["settings"] == {"eval_every": 500}
    assert not stale.exists()  # the finished run dropped its own checkpoint


def test_weights_trained_without_their_evaluation_stand_only_where_no_metrics_are_wanted(results):
    import torch

    first = trained_model(WORLD, "BCSO", 0, train_if_missing=True, progress=False, evaluate=False)
    assert not first.cached and "success_rate" not in first.metrics and first.metrics["iterations_run"] > 0
    assert torch.load(model_path("smoke", "toy", "BCSO", 0), weights_only=False)["evaluated"] is False
    again = trained_model(WORLD, "BCSO", 0, train_if_missing=True, progress=False, evaluate=False)
    assert again.cached and again.metrics == first.metrics  # the weights are all this caller wants
    assert not first.evaluated and not again.evaluated and not trained_model(WORLD, "BCSO", 0).evaluated
    # a caller that wants the run's metrics trains it again, evaluated; the same weights (deterministic)
    evaluated = trained_model(WORLD, "BCSO", 0, train_if_missing=True, progress=False)
    assert not evaluated.cached and evaluated.evaluated and "success_rate" in evaluated.metrics
    for a, b in zip(first.model.state_dict().values(), evaluated.model.state_dict().values()):
        assert torch.equal(a, b)
    assert trained_model(WORLD, "BCSO", 0, train_if_missing=True, progress=False).cached
