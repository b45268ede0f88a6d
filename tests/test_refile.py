"""``refile``: a chosen variant's recorded runs filed as the preset's own, and nothing else."""

import pytest

import copycat_lite.refile as refile_module
from copycat_lite.cli import main
from copycat_lite.experiments.worlds import make_world
from copycat_lite.paths import model_path
from copycat_lite.records import RecordError, read_record, record_path, write_record
from copycat_lite.refile import refile, refile_all, setting_differences
from copycat_lite.reproduce import world_of_record

VARIANT = {"learning_rate": 3e-4}


@pytest.fixture
def variant_runs(tmp_path):
    """A smoke Hopper-v5 variant's training record and its analysis record."""
    root = tmp_path / "results"
    world = make_world("Hopper-v5", "smoke", VARIANT)
    trained = write_record(world=world.record_world, method="OURS", preset="smoke", seed=0, root=root,
                           config=world.record_config(), metrics={"val_action_mse": 0.05},
                           command="sweep --set learning_rate=0.0003", started="2026-12-22T00:00:00+00:00",
                           wall_s=1.0, commit="abc123")
    config = {**world.record_config(), "model": {"training_record": str(trained), "weights": "seed0.pt"}}
    analysis = write_record(world=f"{world.record_world}-analysis", method="OURS", preset="smoke", seed=0,
                            root=root, config=config, metrics={"probe_r2": 0.5}, command="sweep",
                            started="2026-12-22T00:00:01+00:00", wall_s=1.0, commit="abc123")
    return root, trained, analysis


def _the_preset_took_the_variant(monkeypatch):
    monkeypatch.setattr(refile_module, "make_world", lambda task, preset: make_world(task, preset, VARIANT))


def test_a_run_of_another_recipe_is_never_filed_as_the_presets(variant_runs):
    root, trained, _ = variant_runs
    assert [d.split(" ")[0] for d in setting_differences(read_record(trained), "smoke")] == ["learning_rate"]
    with pytest.raises(RecordError, match=r"learning_rate \(0.0003 in the record, 0.001 in smoke\)"):
        refile(trained, "smoke", "the rule chose it", root=root)
    assert not (root / "smoke" / "Hopper-v5").exists()


def test_a_variants_runs_become_the_presets_and_say_where_they_came_from(variant_runs, monkeypatch, tmp_cache):
    root, trained, analysis = variant_runs
    _the_preset_took_the_variant(monkeypatch)
    weights = model_path("smoke", read_record(trained)["world"], "OURS", 0)
    weights.parent.mkdir(parents=True)
    weights.write_bytes(b"the run's weights")
    written = refile_all([analysis, trained], "smoke", "the rule chose it", root=root)
    assert [p.parent.parent.name for p in written] == ["Hopper-v5", "Hopper-v5-analysis"]  # training record first
    new, old = read_record(written[0]), read_record(trained)
    assert new["world"] == "Hopper-v5" and new["config"]["overrides"] == {}
    assert new["metrics"] == old["metrics"] and new["provenance"]["command"] == old["provenance"]["command"]
    assert new["provenance"]["git_commit"] == "abc123"  # the code that made the run, not the code that filed it
    assert new["provenance"]["refiled"]["why"] == "the rule chose it"
    assert new["provenance"]["refiled"]["from"].endswith("OURS/seed0.json")
    pointer = read_record(written[1])["config"]["model"]["training_record"]
    assert pointer.endswith(str(record_path("smoke", "Hopper-v5", "OURS", 0, root).relative_to(root.parent)))
    rebuilt = world_of_record(new)  # reproduce rebuilds the run from the copy: the preset's world, the run's settings
    assert rebuilt.record_world == "Hopper-v5" and rebuilt.settings.learning_rate == VARIANT["learning_rate"]
    assert trained.exists() and analysis.exists()  # the source stays
    assert model_path("smoke", "Hopper-v5", "OURS", 0).read_bytes() == b"the run's weights"  # the cache follows
    with pytest.raises(FileExistsError, match="never replaced"):
        refile(trained, "smoke", "again", root=root)
    written[0].unlink()  # one of the two is free again: refile_all still files neither
    with pytest.raises(FileExistsError, match="nothing was filed"):
        refile_all([trained, analysis], "smoke", "again", root=root)
    assert not written[0].exists()


def test_bad_requests_get_one_clear_error(variant_runs, monkeypatch, capsys):
    root, trained, _ = variant_runs
    _the_preset_took_the_variant(monkeypatch)
    with pytest.raises(RecordError, match="not a preset"):
        refile(trained, "lite-grid1", "why", root=root)
    with pytest.raises(RecordError, match="say why"):
        refile(trained, "smoke", "  ", root=root)
    with pytest.raises(RecordError, match="a run of the smoke preset, not of lite"):
        refile(trained, "lite", "why", root=root)
    with pytest.raises(SystemExit):
        main(["refile", str(trained), "--into", "paper", "--why", "x"])
    assert "not of paper" in capsys.readouterr().err
