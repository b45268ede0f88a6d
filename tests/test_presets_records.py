import json

import pytest

from copycat_lite import PRESETS, UnknownPresetError, get_preset, seed_everything
from copycat_lite.records import RecordError, load_records, read_record, record_path, summarise, write_record


def test_default_preset_is_lite(monkeypatch):
    monkeypatch.delenv("COPYCAT_PRESET", raising=False)
    assert get_preset().name == "lite"


def test_preset_from_environment(monkeypatch):
    monkeypatch.setenv("COPYCAT_PRESET", "smoke")
    assert get_preset().name == "smoke"


def test_unknown_preset_lists_valid_names(monkeypatch):
    monkeypatch.setenv("COPYCAT_PRESET", "fast")
    with pytest.raises(UnknownPresetError) as err:
        get_preset()
    message = str(err.value)
    assert "'fast'" in message and all(name in message for name in PRESETS)


def test_presets_change_sizes_not_fields():
    fields = {name: set(vars(p.toy)) for name, p in PRESETS.items()}
    assert len({frozenset(f) for f in fields.values()}) == 1
    assert PRESETS["smoke"].toy.iterations < PRESETS["lite"].toy.iterations < PRESETS["paper"].toy.iterations


def test_seed_everything_repeats_and_rejects_bad_seeds():
    import torch

    a = torch.randint(100, (5,), generator=seed_everything(3))
    b = torch.randint(100, (5,), generator=seed_everything(3))
    assert torch.equal(a, b)
    with pytest.raises(ValueError):
        seed_everything(-1)


def _write(tmp_path, seed=0, **kw):
    return write_record(world="toy", method="BCOH", preset="smoke", seed=seed, metrics={"success_rate": 0.5},
                        config={"a": 1}, command="test", started="now", wall_s=1.0, root=tmp_path, **kw)


def test_record_roundtrip_and_layout(tmp_path):
    path = _write(tmp_path)
    assert path == tmp_path / "smoke" / "toy" / "BCOH" / "seed0.json"
    record = read_record(path)
    assert record["metrics"] == {"success_rate": 0.5}
    assert set(record["provenance"]) >= {"command", "git_commit", "package_version", "started", "wall_s", "machine"}
    assert [r["seed"] for r in load_records("smoke", "toy", root=tmp_path)] == [0]


def test_a_record_names_the_commit_its_run_started_from(tmp_path, monkeypatch):
    monkeypatch.setattr("copycat_lite.records.git_commit", lambda: "checked-out-now")
    assert read_record(_write(tmp_path, seed=0))["provenance"]["git_commit"] == "checked-out-now"
    assert read_record(_write(tmp_path, seed=1, commit="abc123"))["provenance"]["git_commit"] == "abc123"


def test_existing_record_is_never_overwritten_silently(tmp_path):
    path = _write(tmp_path)
    before = path.read_text()
    with pytest.raises(FileExistsError):
        _write(tmp_path)
    assert path.read_text() == before
    _write(tmp_path, overwrite=True)


def test_bad_records_give_clear_errors(tmp_path):
    with pytest.raises(RecordError, match="finite"):
        write_record(world="toy", method="BCOH", preset="smoke", seed=0, metrics={"x": float("nan")},
                     config={}, command="c", started="s", wall_s=0, root=tmp_path)
    with pytest.raises(RecordError, match="slashes"):
        record_path("smoke", "../toy", "BCOH", 0, tmp_path)
    with pytest.raises(UnknownPresetError):
        record_path("huge", "toy", "BCOH", 0, tmp_path)
    broken = tmp_path / "smoke" / "toy" / "BCOH" / "seed1.json"
    broken.parent.mkdir(parents=True)
    broken.write_text("{not json")
    with pytest.raises(RecordError, match="not valid JSON"):
        read_record(broken)
    broken.write_text(json.dumps({"world": "toy"}))
    with pytest.raises(RecordError, match="lacks"):
        read_record(broken)


def test_summarise_mean_and_sample_std():
    s = summarise([1.0, 2.0, 3.0])
    assert s.mean == 2.0 and s.std == pytest.approx(1.0) and s.n == 3
    assert summarise([4.0]).std == 0.0


def test_undefined_metrics_are_none_and_tables_say_so(tmp_path):
    from copycat_lite.records import markdown_table, summary_table

    for seed, change in enumerate([0.5, None]):
        write_record(world="toy", method="HD", preset="smoke", seed=seed, metrics={"change": change, "ok": 1.0},
                     config={}, command="c", started="s", wall_s=0, root=tmp_path)
    table = summary_table(load_records("smoke", "toy", root=tmp_path), ["change", "ok"])
    assert table["HD"]["change"].n == 1 and table["HD"]["ok"].n == 2
    assert "(n=1)" in markdown_table(table)
    write_record(world="toy", method="FCA", preset="smoke", seed=0, metrics={"change": None, "ok": 1.0},
                 config={}, command="c", started="s", wall_s=0, root=tmp_path)
    assert "n/a" in markdown_table(summary_table(load_records("smoke", "toy", root=tmp_path), ["change", "ok"]))


def test_paper_tables_load_with_their_source():
    from copycat_lite.paper import paper_source, paper_table

    table1 = paper_table("table1_carla100_action_change")
    assert len(table1["bins"]) == len(table1["fraction"]) == 4 and abs(sum(table1["fraction"]) - 0.999) < 0.01
    table3 = paper_table("table3_mujoco_image_reward")
    assert all(len(table3[task]["mean"]) == len(table3["methods"]) for task in ("Hopper", "Walker2D", "HalfCheetah"))
    assert "ECCV 2022" in paper_source()
    with pytest.raises(KeyError, match="known"):
        paper_table("table99")


def test_an_archived_record_set_is_read_like_a_preset_and_names_its_preset(tmp_path):
    from copycat_lite.presets import UnknownPresetError
    from copycat_lite.records import ARCHIVES, load_records, record_set, record_set_preset, write_record

    assert record_set("lite-recipe1") == "lite-recipe1" and record_set_preset("lite-recipe1") == "lite"
    assert record_set_preset("smoke") == "smoke"
    assert all(record_set_preset(name) == preset and preset in PRESETS for name, (preset, _) in ARCHIVES.items())
    staging = tmp_path / "staging"  # nothing writes into an archive: its records are made as a preset's and moved
    for seed in (0, 1):
        write_record(world="Hopper-v5", method="BCOH", preset="lite", seed=seed, metrics={"mean_return": 1.0},
                     config={"mujoco": {"iterations": 3000}}, command="test", started="now", wall_s=0.0,
                     root=staging, commit="test", machine={})
    (staging / "lite").rename(tmp_path / "lite-recipe1")
    write_record(world="Hopper-v5", method="BCOH", preset="lite", seed=0, metrics={"mean_return": 2.0},
                 config={"mujoco": {"iterations": 40000}}, command="test", started="now", wall_s=0.0, root=tmp_path,
                 commit="test", machine={})
    old = load_records("lite-recipe1", "Hopper-v5", "BCOH", root=tmp_path)  # the first recipe's, not the preset's now
    assert [(r["seed"], r["preset"], r["config"]["mujoco"]["iterations"]) for r in old] == [(0, "lite", 3000),
                                                                                          (1, "lite", 3000)]
    grid = load_records("lite", "Hopper-v5", root=tmp_path)
    assert [r["metrics"]["mean_return"] for r in grid] == [2.0]  # the grid's own
    assert load_records("lite-recipe1", "Walker2d-v5", root=tmp_path) == []
    with pytest.raises(UnknownPresetError, match="lite-recipe1"):
        load_records("lite-recipe9", "toy", root=tmp_path)
    with pytest.raises(UnknownPresetError):  # nothing writes into an archive
        write_record(world="toy", method="BCSO", preset="lite-recipe1", seed=0, metrics={}, config={},
                     command="test", started="now", wall_s=0.0, root=tmp_path)
