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


def test_an_archived_record_set_is_read_like_a_preset_and_names_its_preset():
    from copycat_lite.presets import UnknownPresetError
    from copycat_lite.records import ARCHIVES, load_records, record_set, record_set_preset, write_record

    assert record_set("lite-recipe1") == "lite-recipe1" and record_set_preset("lite-recipe1") == "lite"
    assert record_set_preset("smoke") == "smoke"
    (old,) = [r for r in load_records("lite-recipe1", "Hopper-v5", "BCOH") if r["seed"] == 0]
    assert old["config"]["mujoco"]["iterations"] == 3000  # the first recipe's, not the preset's now
    with pytest.raises(UnknownPresetError, match="lite-recipe1"):
        load_records("lite-recipe9", "toy")
    with pytest.raises(UnknownPresetError):  # nothing writes into an archive
        write_record(world="toy", method="BCSO", preset="lite-recipe1", seed=0, metrics={}, config={},
                     command="test", started="now", wall_s=0.0)
    assert set(ARCHIVES) == {"lite-recipe1", "lite-expert1", "lite-hopper1", "lite-walker1", "lite-humanoid1"}
    first_expert = load_records("lite-expert1", "HalfCheetah-v5")
    assert {(r["method"], r["seed"]) for r in first_expert} == {(m, s) for m in ("BCSO", "BCOH", "OURS") for s in range(5)}
    assert load_records("lite", "HalfCheetah-v5", "BCSO") == [] or all(  # the grid's own are the new expert's
        r["config"]["expert"]["upright_share"] > 0.5 for r in load_records("lite", "HalfCheetah-v5"))


def test_hoppers_first_collection_is_archived_with_its_precision():
    first = load_records("lite-hopper1", "Hopper-v5")
    assert {(r["method"], r["seed"]) for r in first} == (
        {(m, s) for m in ("BCSO", "BCOH", "OURS") for s in range(5)} | {(m, s) for m in ("HD", "Keyframe") for s in (0, 1)})
    assert all(r["config"]["precision"] == "bf16" for r in first)  # what set it apart from the grid's Hopper runs


def test_humanoids_first_run_is_archived_off_the_grid():
    from copycat_lite.reports import record_digest

    (first,) = load_records("lite-humanoid1", "Humanoid-v5")
    assert (first["method"], first["seed"], record_digest(first, "train")[:8]) == ("BCSO", 0, "e70046c6")
    assert "inference" not in first["config"]["expert"]  # made before the exact forward pass
    assert all(r["config"]["expert"]["inference"] == "exact-sum-1" for r in load_records("lite", "Humanoid-v5"))
    assert all(record_digest(r, "train") != record_digest(first, "train") for r in load_records("lite", "Humanoid-v5"))


def test_walker2ds_other_collections_are_archived_and_every_grid_column_is_one_collection():
    first = load_records("lite-walker1", "Walker2d-v5")
    assert {(r["method"], r["seed"]) for r in first} == (
        {("BCSO", s) for s in (0, 1, 2)} | {("BCOH", s) for s in (0, 1)} | {("OURS", s) for s in (0, 1, 2)})
    from copycat_lite.reports import record_digest

    digest = lambda r: record_digest(r, "train")  # noqa: E731
    assert all(digest(r) != "53c88b0c6f184ba3" for r in first)  # none of them on the grid's collection
    # the grid's own MuJoCo-Image columns: each trained on one demonstration set, in one precision
    for task in ("Hopper-v5", "Walker2d-v5", "HalfCheetah-v5", "Ant-v5", "Reacher-v5", "Humanoid-v5"):
        sets = {(digest(r), r["config"]["precision"]) for r in load_records("lite", task)}
        assert len(sets) <= 1 and None not in {d for d, _ in sets}, (task, sets)


def test_the_lessons_mujoco_readings_follow_the_committed_records():
    # notebook 04 ("Reading the verdicts") and the README read these verdicts in words; if a re-made run
    # changes one, this fails and the words must change with it
    from copycat_lite.reports import claim_verdicts, paired_seeds, reward_table
    from copycat_lite.presets import MAIN_TASKS

    def verdicts(task, seeds=None):
        return {(r["a"], r["b"]): r["verdict"] for r in claim_verdicts("lite", tasks=[task], seeds=seeds)}

    hopper = verdicts("Hopper-v5")
    assert set(hopper.values()) == {"unclear"} and len(hopper) == 7  # no claim decided, all seven methods recorded
    assert set(verdicts("Hopper-v5", seeds=[2, 3, 4]).values()) == {"unclear"}
    walker, confirmation = verdicts("Walker2d-v5"), verdicts("Walker2d-v5", seeds=[2, 3, 4])
    for claims in (walker, confirmation):  # a history helps, and residual prediction keeps it
        assert claims[("BCOH", "BCSO")] == "yes" and claims[("OURS", "BCSO")] == "yes"
    # OURS is not above BCOH: below it within 2 SE on all seeds, by more on the confirmation seeds
    assert walker[("OURS", "BCOH")] == "unclear" and confirmation[("OURS", "BCOH")] == "no"
    rows = {r["method"]: r for r in reward_table("lite", tasks=["Walker2d-v5"])}
    assert all(rows[m]["mean"] > rows[m]["paper_mean"] / 2 for m in ("BCSO", "BCOH", "OURS"))  # issue 14's bar
    # the four baselines all land below BCOH; HD below it by 2 SE, FCA and Keyframe undecided, DAgger reversed
    baselines = ("HD", "FCA", "Keyframe", "DAgger")
    assert all(rows[m]["seeds"] == 5 and rows[m]["mean"] < rows["BCOH"]["mean"] for m in baselines)
    assert walker[("BCOH", "HD")] == "yes" and walker[("DAgger", "BCOH")] == "no"
    assert walker[("BCOH", "FCA")] == "unclear" and walker[("OURS", "Keyframe")] == "unclear"
    # DAgger's later rounds end above the validation loss of its round 0 (BCOH's run) on every seed of every task
    for task in MAIN_TASKS:
        pairs = paired_seeds("lite", task, "DAgger", "BCOH")
        assert len(pairs) == 5 and all(r["val_mse_a"] > r["val_mse_b"] for r in pairs), task


def test_lesson_05s_mujoco_readings_follow_the_committed_analyses():
    # notebook 05 ("Where the paper's ordering holds", the correlation and the summary) and the README read these
    # analysis records in words; if a re-made run changes one of them, this fails and the words must change too
    from scipy.stats import spearmanr

    from copycat_lite.reports import analysis_world, ordering_verdicts

    def analyses(task):
        records = load_records("lite", analysis_world(task))
        assert {r["method"] for r in records} >= {"BCSO", "BCOH", "OURS", "Keyframe", "HD", "FCA", "DAgger"}
        return records, {(r["method"], r["seed"]): r["metrics"] for r in records}

    def per_seed(by, method, key):
        return [by[(method, s)][key] for s in range(5)]

    def failed(metrics):  # the notebook's failed_probes: validation MSE over ten times the training MSE
        return metrics["probe_prev_action_mse"] > 10 * metrics["probe_prev_action_train_mse"]

    def verdicts(records):  # the paper's four neighbouring pairs: change KF<BCOH, OURS<KF; probe KF>BCOH, OURS>KF
        return [next(w for w in ("too close to call", "holds", "REVERSED") if w in line) for line in ordering_verdicts(records)]

    for task in ("Hopper-v5", "Walker2d-v5"):
        records, by = analyses(task)
        change = {m: per_seed(by, m, "intervention_change_rate") for m in ("BCOH", "Keyframe", "OURS")}
        probe = {m: per_seed(by, m, "probe_prev_action_mse") for m in ("BCOH", "Keyframe", "OURS")}
        # OURS's action moves least on every seed, under half as often as BCOH's; its memory is harder to probe
        assert all(o < min(b, k) / 2 for o, b, k in zip(change["OURS"], change["BCOH"], change["Keyframe"])), task
        assert all(o > b for o, b in zip(probe["OURS"], probe["BCOH"])), task
        # Keyframe sits with BCOH on both measures; OURS below Keyframe on the intervention; OURS above Keyframe on
        # the probe holds on Walker2d, and on Hopper the one failed probe (seed 3) makes the spread too wide
        assert verdicts(records) == ["too close to call", "holds", "too close to call",
                                     "holds" if task == "Walker2d-v5" else "too close to call"], task
        mean = {m: sum(v) / 5 for m, v in change.items()}
        ours, copycats = {"Hopper-v5": ((0.1, 0.2), (0.4, 0.6)), "Walker2d-v5": ((0.09, 0.13), (0.25, 0.33))}[task]
        assert ours[0] < mean["OURS"] < ours[1] and all(copycats[0] < mean[m] < copycats[1] for m in ("BCOH", "Keyframe"))
    _, hopper = analyses("Hopper-v5")
    assert [s for s in range(5) if failed(hopper[("OURS", s)])] == [3]  # one failed OURS probe, none of BCOH's
    assert not any(failed(hopper[("BCOH", s)]) for s in range(5))
    ratios = [hopper[("OURS", s)]["probe_prev_action_mse"] / hopper[("BCOH", s)]["probe_prev_action_mse"] for s in (0, 1, 2, 4)]
    assert 1.2 < min(ratios) and max(ratios) < 1.5  # "by about a third in MSE"
    normalised = [hopper[("OURS", s)]["probe_prev_action_normalised_mse"] / hopper[("BCOH", s)]["probe_prev_action_normalised_mse"]
                  for s in (0, 1, 2, 4)]
    assert 1 < min(normalised) and max(normalised) < 1.25  # "by a fifth or less once divided by its variance"
    means = {m: sum(per_seed(hopper, m, "intervention_change_rate")) / 5 for m in ("BCOH", "FCA", "HD", "DAgger")}
    assert max(means, key=means.get) == "FCA" and means["HD"] < 0.05  # FCA reacts most, HD hardly
    walker_records, walker = analyses("Walker2d-v5")
    assert verdicts(walker_records)[3] == "holds"
    ratios = [walker[("OURS", s)]["probe_prev_action_mse"] / walker[("BCOH", s)]["probe_prev_action_mse"] for s in range(5)]
    assert 2 < min(ratios) and max(ratios) < 3  # "between two and three times as hard to probe"
    walker_returns = {m: sum(r["metrics"]["mean_return"] for r in load_records("lite", "Walker2d-v5", m)) / 5
                      for m in ("BCOH", "OURS")}
    walker_probe = {m: sum(per_seed(walker, m, "probe_prev_action_mse")) / 5 for m in {k[0] for k in walker}}
    assert max(walker_probe, key=walker_probe.get) == "OURS" and walker_returns["OURS"] < walker_returns["BCOH"]
    cheetah_records, cheetah = analyses("HalfCheetah-v5")
    assert 2.3 < cheetah[("BCOH", 0)]["intervention_threshold"] < 2.5  # tau, about 2.4 action units
    assert all(m["intervention_change_rate"] <= 0.05 for m in cheetah.values())  # the threshold sees nothing
    assert verdicts(cheetah_records) == ["too close to call", "too close to call", "holds", "REVERSED"]
    relative = {m: per_seed(cheetah, m, "intervention_relative_change") for m in ("BCOH", "Keyframe", "OURS", "DAgger", "HD")}
    assert all(o < min(b, k) for o, b, k in zip(relative["OURS"], relative["BCOH"], relative["Keyframe"]))
    assert all(v > 2 / 3 for m in ("BCOH", "Keyframe", "DAgger") for v in relative[m])  # "more than two thirds"
    assert all(0.55 < v < 0.65 for v in relative["OURS"]) and all(v < 0.25 for v in relative["HD"])  # 3/5; 1/5
    gaps = [o - b for o, b in zip(per_seed(cheetah, "OURS", "probe_prev_action_mse"), per_seed(cheetah, "BCOH", "probe_prev_action_mse"))]
    assert any(g > 0 for g in gaps) and any(g < 0 for g in gaps)  # OURS against BCOH: either way, seed by seed
    cheetah_probe = {m: sum(per_seed(cheetah, m, "probe_prev_action_mse")) / 5 for m in {k[0] for k in cheetah}}
    cheetah_returns = {m: sum(r["metrics"]["mean_return"] for r in load_records("lite", "HalfCheetah-v5", m)) / 5
                       for m in cheetah_probe}
    assert max(cheetah_probe, key=cheetah_probe.get) == "FCA" == min(cheetah_returns, key=cheetah_returns.get)
    # probe error against return, over all 35 runs of a task (section 5): none on Hopper and Walker2d, negative on HalfCheetah
    for task, negative in (("Hopper-v5", False), ("Walker2d-v5", False), ("HalfCheetah-v5", True)):
        _, by = analyses(task)
        returns = {(r["method"], r["seed"]): r["metrics"]["mean_return"] for r in load_records("lite", task)}
        keys = sorted(set(by) & set(returns))
        assert len(keys) == 35
        rho, p = spearmanr([by[k]["probe_prev_action_normalised_mse"] for k in keys], [returns[k] for k in keys])
        assert (rho < 0 and p < 0.05) if negative else p > 0.05, (task, rho, p)


def test_lesson_04s_table10_readings_follow_the_committed_records():
    # notebook 04 ("Reading Table 10") and the README read these verdicts and numbers in words; if a re-made run
    # changes one, this fails and the words must change with it
    from pathlib import Path

    from copycat_lite.reports import claim_verdicts, history_blind_runs, reward_table, tolerance_rows
    from copycat_lite.presets import ALL_TASKS

    def claims(task, seeds=None):
        return {(r["a"], r["b"]): r for r in claim_verdicts("lite", tasks=[task], seeds=seeds)}

    def verdicts(task, seeds=None):
        return {pair: r["verdict"] for pair, r in claims(task, seeds).items()}

    reacher, reacher_confirmation = verdicts("Reacher-v5"), verdicts("Reacher-v5", seeds=[2, 3, 4])
    assert reacher[("OURS", "Keyframe")] == "no" and reacher_confirmation[("OURS", "Keyframe")] == "unclear"
    assert all(v == "unclear" for k, v in reacher.items() if k != ("OURS", "Keyframe"))
    ant, ant_confirmation = verdicts("Ant-v5"), verdicts("Ant-v5", seeds=[2, 3, 4])
    assert set(ant.values()) == {"unclear"} and ant_confirmation[("Keyframe", "BCOH")] == "yes"

    rows = {r["method"]: r for r in reward_table("lite", tasks=["Humanoid-v5"])}
    assert all(r["seeds"] == 5 for r in rows.values())
    assert rows["BCOH"]["mean"] > 2 * rows["BCSO"]["mean"]  # "BCOH more than doubles BCSO's return"
    humanoid = verdicts("Humanoid-v5")
    assert humanoid == {("OURS", "BCOH"): "no", ("OURS", "Keyframe"): "unclear", ("Keyframe", "BCOH"): "no",
                        ("OURS", "BCSO"): "yes"}
    # the confirmation seeds alone: the same, except OURS > BCSO undecided, with a difference of the same size
    assert verdicts("Humanoid-v5", seeds=[2, 3, 4]) == {**humanoid, ("OURS", "BCSO"): "unclear"}
    diffs = {seeds: claims("Humanoid-v5", seeds)[("OURS", "BCSO")]["diff"] for seeds in (None, (0, 1), (2, 3, 4))}
    assert max(diffs.values()) < 1.2 * min(diffs.values())
    # one run ignores its history, OURS seed 3 of Humanoid, of every MuJoCo-Image task; without seed 3 no verdict moves
    assert [(r["task"], r["method"], r["seed"]) for r in history_blind_runs("lite", tasks=ALL_TASKS)] == \
        [("Humanoid-v5", "OURS", 3)]
    without_3 = claims("Humanoid-v5", seeds=[0, 1, 2, 4])
    assert {pair: r["verdict"] for pair, r in without_3.items()} == humanoid
    (blind,) = history_blind_runs("lite", tasks=["Humanoid-v5"])
    assert blind["states"] == 20000 and blind["probe_prev_action_normalised_mse"] > 0.99  # no better than the mean
    without = without_3[("OURS", "BCSO")]
    assert 2.0 < without["diff"] / without["se"] < 2.2  # "holds by a hair"
    ours = {r["seed"]: r["metrics"] for r in load_records("lite", "Humanoid-v5", "OURS")}
    bcso = [r["metrics"]["val_action_mse"] for r in load_records("lite", "Humanoid-v5", "BCSO")]
    assert min(bcso) - 1e-3 < ours[3]["val_action_mse"] < max(bcso) + 1e-3  # an action error as high as BCSO's
    # and yet it returns about as much as the other OURS seeds, and more than any BCSO seed
    others = [m["mean_return"] for s, m in ours.items() if s != 3]
    assert min(others) < ours[3]["mean_return"] < max(others)
    assert ours[3]["mean_return"] > max(r["metrics"]["mean_return"] for r in load_records("lite", "Humanoid-v5", "BCSO"))
    at_4500 = {s: next(loss for it, loss, _ in m["val_curve"] if it == 4500) for s, m in ours.items()}
    assert at_4500[3] > 1.05 * max(v for s, v in at_4500.items() if s != 3)  # well above its siblings' by 4,500
    readme = (Path(__file__).parents[1] / "README.md").read_text()
    for method in ("BCSO", "BCOH", "Keyframe", "OURS"):
        assert f"{rows[method]['mean']:,.0f} ± {rows[method]['std']:.0f}" in readme, method
    # section 7's budget: τ = 1e-4 would keep other weights only in Humanoid's own grid, τ = 1e-3 in other tasks' too
    moved = {tol: {r["task"] for r in tolerance_rows("lite", tasks=ALL_TASKS, tolerances=(tol,)) if not r["same_best"]}
             for tol in (0.0, 1e-4, 1e-3)}
    assert moved[0.0] == set() and moved[1e-4] == {"Humanoid-v5"} and moved[1e-3] - {"Humanoid-v5"}
