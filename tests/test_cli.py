"""Every command answers bad input with one line and exit status 2, never a traceback."""

import pytest

from copycat_lite.cli import main

BAD = [
    (["sweep", "--worlds", "moon"], "unknown world 'moon'; the worlds are: toy, Hopper-v5"),
    (["sweep", "--worlds", "toy", "--preset", "huge"], "Valid presets are: smoke, lite, paper"),
    (["sweep", "--worlds", "toy", "--methods", "GAIL"], "unknown method(s) GAIL; the methods are: BCSO"),
    (["sweep", "--worlds", "toy", "--seeds", "-1"], "a seed is a whole number >= 0"),
    (["sweep", "--worlds", "toy", "--precision", "fp16"], "argument --precision: invalid choice: 'fp16'"),
    (["sweep", "--worlds", "toy", "--workers", "0"], "expected a whole number >= 1"),
    (["sweep", "--worlds", "toy", "--set", "iterations=abc"], "iterations must be a whole number"),
    (["sweep", "--worlds", "toy", "--set", "seeds=3"], "KEY one of"),
    (["sweep", "--worlds", "toy", "--preset", "smoke", "--set", "iterations=60"], "already the smoke preset's value"),
    (["analyse", "--world", "Hopper-v5", "--preset", "smoke"], "python -m copycat_lite sweep --preset smoke"),
    (["variants", "--world", "moon"], "unknown world 'moon'"),
    (["recipe", "--worlds", "moon"], "unknown world 'moon'"),
    (["recipe", "--preset", "lite-recipe1", "--measure"], "lite-recipe1 is an archived record set"),
    (["table", "--worlds", "moon"], "unknown world 'moon'"),
    (["table", "--preset", "lite-recipe9"], "Archived record sets (read-only): lite-recipe1"),
    (["sweep", "--worlds", "toy", "--preset", "lite-recipe1"], "Valid presets are"),  # nothing trains into an archive
]


@pytest.mark.parametrize("argv, message", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_input_is_one_line_and_exit_status_2(argv, message, tmp_cache, capsys):
    with pytest.raises(SystemExit) as stopped:
        main(argv)
    assert stopped.value.code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert len([line for line in err.splitlines() if "error:" in line]) == 1



def test_a_missing_expert_is_one_line_that_names_the_command_to_train_it(tmp_cache, tmp_path, monkeypatch, capsys):
    # an empty experts folder, so the test holds whichever experts are committed
    monkeypatch.setattr("copycat_lite.experts.policy.EXPERTS_DIR", tmp_path / "no-experts")
    with pytest.raises(SystemExit) as stopped:
        main(["sweep", "--worlds", "Ant-v5", "--preset", "smoke"])
    assert stopped.value.code == 2
    err = capsys.readouterr().err
    assert "python -m copycat_lite experts train Ant-v5" in err and "Traceback" not in err
    assert len([line for line in err.splitlines() if "error:" in line]) == 1

def test_the_toy_table_reads_the_committed_records(capsys):
    assert main(["table", "--preset", "lite", "--worlds", "toy"]) == 0
    out = capsys.readouterr().out
    assert "| OURS |" in out and "success %" in out


def test_an_archived_record_set_is_a_table_and_variants_preset(capsys):
    assert main(["table", "--preset", "lite-recipe1", "--worlds", "Hopper-v5"]) == 0
    assert "| BCSO | 194 ± 50 (n=3) |" in capsys.readouterr().out  # the first recipe's Hopper grid
    assert main(["variants", "--preset", "lite-recipe1", "--world", "Hopper-v5"]) == 0
    assert "iterations=12000" in capsys.readouterr().out


def test_recipe_prints_the_diagnosis_and_the_choice_from_the_committed_records(capsys):
    assert main(["recipe", "--preset", "lite", "--worlds", "Hopper-v5"]) == 0
    out = capsys.readouterr().out
    assert "| Hopper-v5 | (the preset) | 0,1 |" in out and "residual / E[r²]" in out and "chosen on Hopper-v5:" in out
    assert main(["recipe", "--preset", "lite-recipe1", "--worlds", "Hopper-v5", "--seeds", "7"]) == 1
    assert "no OURS records of Hopper-v5 at seeds 7" in capsys.readouterr().out


def test_a_stopped_sweep_says_what_it_kept_in_one_message_and_exit_status_130(tmp_cache, monkeypatch, capsys):
    def stopped(*args, **kwargs):
        raise KeyboardInterrupt("signal 15")  # what interrupt_on_sigterm raises on `kill <pid>`

    monkeypatch.setattr("copycat_lite.experiments.runner.sweep", stopped)
    monkeypatch.setattr("copycat_lite.experiments.executors.interrupt_on_sigterm", lambda: None)  # pytest keeps its own
    assert main(["sweep", "--worlds", "toy", "--preset", "smoke"]) == 130
    err = capsys.readouterr().err
    assert "sweep stopped (signal 15)" in err and "continues from it when the same command runs again" in err
    assert str(tmp_cache) in err and "Traceback" not in err


def test_sweep_precision_is_the_machines_choice_for_the_grids_own_runs(tmp_cache, monkeypatch):
    seen = []
    monkeypatch.setattr("copycat_lite.experiments.runner.sweep", lambda worlds, *a, **k: seen.extend(worlds) or [])
    assert main(["sweep", "--worlds", "toy", "Hopper-v5", "--preset", "smoke", "--precision", "bf16"]) == 0
    assert [(w.record_world, w.precision) for w in seen] == [("toy", "bf16"), ("Hopper-v5", "bf16")]


def test_the_table_reads_the_grids_seeds_and_prints_later_seeds_apart(tmp_path, monkeypatch, capsys):
    from copycat_lite.records import write_record

    monkeypatch.setattr("copycat_lite.records.RESULTS_DIR", tmp_path)
    for seed in range(6):  # the grid's seeds 0-4, and seed 5 of a later confirmation
        write_record(world="Walker2d-v5", method="BCSO", preset="lite", seed=seed, config={}, command="test",
                     metrics={"mean_return": 100.0 if seed < 5 else 900.0}, started="2026-12-25T00:00:00+00:00",
                     wall_s=1.0, root=tmp_path, commit="test", machine={"cpu_model": "a test CPU"})
    assert main(["table", "--preset", "lite", "--worlds", "Walker2d-v5"]) == 0
    grid, _, later = capsys.readouterr().out.partition("later seeds (5), apart:")
    assert "| BCSO | 100 ± 0 (n=5) |" in grid and "| BCSO | 900 (n=1) |" in later
