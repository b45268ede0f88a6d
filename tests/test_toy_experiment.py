"""The toy sweep: records per run, resumable, the same results in parallel and in one process."""

import dataclasses

import pytest

from copycat_lite.experiments import toy
from copycat_lite.presets import get_preset
from copycat_lite.records import load_records

SMOKE = get_preset("smoke")
TINY = dataclasses.replace(SMOKE, toy=dataclasses.replace(SMOKE.toy, iterations=20, eval_every=10, eval_episodes=2))


@pytest.fixture
def results(tmp_path, monkeypatch):
    monkeypatch.setenv("COPYCAT_CACHE", str(tmp_path / "cache"))
    return tmp_path / "results"


def sweep(root, workers, **kw):
    return toy.run_toy_experiment(TINY, methods=("BCSO", "BCOH"), seeds=(0,), write_records=True,
                                  results_root=root, progress=False, workers=workers, command="test", **kw)


def test_sweep_writes_one_record_per_run_and_resumes(results):
    runs = sweep(results, workers=1)
    assert [(r.method, r.seed) for r in runs] == [("BCSO", 0), ("BCOH", 0)]
    records = load_records("smoke", "toy", root=results)
    assert sorted(r["method"] for r in records) == ["BCOH", "BCSO"]
    before = {p: p.read_text() for p in results.rglob("*.json")}
    assert sweep(results, workers=1) == []  # everything recorded: nothing is run again
    assert {p: p.read_text() for p in results.rglob("*.json")} == before  # and nothing saved is lost


def test_parallel_workers_give_the_same_runs(results, tmp_path):
    one = sweep(results, workers=1)
    two = sweep(tmp_path / "parallel", workers=2)
    assert [r.metrics["val_action_mse"] for r in one] == [r.metrics["val_action_mse"] for r in two]


def test_unknown_method_and_bad_workers_are_refused(results):
    with pytest.raises(ValueError, match="Known methods"):
        toy.run_toy_experiment(TINY, methods=("GAIL",), progress=False)
    with pytest.raises(ValueError, match="workers"):
        toy.run_toy_experiment(TINY, methods=("BCSO",), workers=0, progress=False)
