"""TRPO experts: training writes loadable files with provenance; bad files give one clear error."""

import dataclasses
import json
import shutil

import gymnasium as gym
import numpy as np
import pytest

from copycat_lite.experts import (
    EXPERTS_DIR,
    PITCH_QPOS_INDEX,
    MIN_EVAL_EPISODES,
    ExpertFileError,
    TrainingSettings,
    add_upright_share,
    evaluate_expert,
    exact_mean_action,
    policy_layers,
    is_upright,
    expert_paths,
    load_expert,
    read_expert_info,
    run_dir,
    train_expert,
)
from copycat_lite.presets import MAIN_TASKS

# the experts in data/experts/: Table 3's three, then the appendix's as they are trained (issue 18)
COMMITTED_EXPERTS = (*MAIN_TASKS, "Ant-v5", "Reacher-v5", "Humanoid-v5")


@pytest.fixture(scope="module")
def tiny_expert_dir(tmp_path_factory):
    """A TRPO 'expert' trained for one update: tests the machinery, not the skill."""
    out = tmp_path_factory.mktemp("experts")
    train_expert("Hopper-v5", TrainingSettings(total_timesteps=2048, eval_every=10**9, final_eval_episodes=MIN_EVAL_EPISODES),
                 out_dir=out, work_dir=out / "work", command="pytest", verbose=0)
    return out


def test_training_writes_small_files_with_provenance(tiny_expert_dir):
    paths = expert_paths("Hopper-v5", tiny_expert_dir)
    assert all(p.exists() for p in paths.values())
    assert paths["model"].stat().st_size < 200_000 and paths["vecnormalize"].stat().st_size < 20_000
    info = json.loads(paths["info"].read_text())
    assert info["task"] == "Hopper-v5" and info["evaluation"]["episodes"] == MIN_EVAL_EPISODES
    assert len(info["evaluation"]["returns"]) == MIN_EVAL_EPISODES
    for key in ("command", "git_commit", "train_wall_s", "packages", "machine", "started"):
        assert key in info["provenance"], key
    assert "sb3-contrib" in info["provenance"]["packages"]


def test_loaded_expert_acts_within_bounds(tiny_expert_dir):
    expert = load_expert("Hopper-v5", tiny_expert_dir)
    env = gym.make("Hopper-v5")
    state, _ = env.reset(seed=0)
    action = expert.act(state)
    assert action.shape == (3,) and action.dtype == np.float32 and np.all(np.abs(action) <= 1)
    assert np.array_equal(action, expert.act(state))  # deterministic
    assert expert.act(np.stack([state, state])).shape == (2, 3)
    result = evaluate_expert(expert, episodes=2, progress=False)
    assert len(result["returns"]) == 2


def test_missing_expert_names_the_command(tmp_path):
    with pytest.raises(ExpertFileError, match="python -m copycat_lite experts train Walker2d-v5"):
        load_expert("Walker2d-v5", tmp_path)


def test_mismatched_files_are_refused(tmp_path, tiny_expert_dir):
    # An expert for one task filed under another's name.
    for kind, path in expert_paths("Hopper-v5", tiny_expert_dir).items():
        shutil.copyfile(path, expert_paths("Walker2d-v5", tmp_path)[kind])
    with pytest.raises(ExpertFileError, match="trained on 'Hopper-v5', not 'Walker2d-v5'.*train Walker2d-v5"):
        load_expert("Walker2d-v5", tmp_path)
    # A policy file that is not the one its JSON describes.
    for kind, path in expert_paths("Hopper-v5", tiny_expert_dir).items():
        shutil.copyfile(path, expert_paths("Hopper-v5", tmp_path)[kind])
    model = expert_paths("Hopper-v5", tmp_path)["model"]
    model.write_bytes(model.read_bytes()[:-100])
    with pytest.raises(ExpertFileError, match="Hopper-v5.zip does not match the sha256.*train Hopper-v5"):
        load_expert("Hopper-v5", tmp_path)
    expert_paths("Hopper-v5", tmp_path)["info"].write_text("{")
    with pytest.raises(ExpertFileError, match="not valid JSON"):
        read_expert_info("Hopper-v5", tmp_path)


def test_unknown_task_is_refused():
    with pytest.raises(ValueError, match="unknown MuJoCo task"):
        load_expert("CartPole-v1")


@pytest.mark.parametrize("task", COMMITTED_EXPERTS)
def test_committed_experts_load_and_report_a_measured_return(task):
    info = read_expert_info(task)
    assert info["evaluation"]["episodes"] >= MIN_EVAL_EPISODES
    assert np.isclose(np.mean(info["evaluation"]["returns"]), info["evaluation"]["mean_return"], atol=0.1)
    expert = load_expert(task)
    state, _ = gym.make(task).reset(seed=0)
    assert expert.act(state).shape == gym.make(task).action_space.shape
    assert expert_paths(task)["model"].parent == EXPERTS_DIR


def test_is_upright_wraps_whole_turns():
    pitches = np.array([0.0, 1.4, -1.4, np.pi, -3 * np.pi / 4, 2 * np.pi, 2 * np.pi + 3.0, -2 * np.pi + 0.1])
    assert is_upright(pitches).tolist() == [True, True, True, False, False, True, False, True]


def test_pitch_index_is_the_torso_pitch():
    # A HalfCheetah laid on its back stays on its back for a few idle steps; one set level stays level.
    for pitch, upright in ((np.pi, False), (0.0, True)):
        env = gym.make("HalfCheetah-v5")
        env.reset(seed=0)
        data = env.unwrapped.data
        qpos, qvel = data.qpos.copy(), np.zeros_like(data.qvel)
        qpos[PITCH_QPOS_INDEX["HalfCheetah-v5"]] = pitch
        qpos[1] = 0.5  # above the floor
        env.unwrapped.set_state(qpos, qvel)
        for _ in range(10):
            env.step(np.zeros(env.action_space.shape))
        assert bool(is_upright(data.qpos[PITCH_QPOS_INDEX["HalfCheetah-v5"]])) is upright
        env.close()


def test_evaluation_measures_upright_share(tiny_expert_dir):
    result = evaluate_expert(load_expert("Hopper-v5", tiny_expert_dir), episodes=2, progress=False)
    assert len(result["upright_share"]) == 2 and all(0.0 <= s <= 1.0 for s in result["upright_share"])


def test_add_upright_share_checks_the_recorded_return(tmp_path, tiny_expert_dir):
    for kind, path in expert_paths("Hopper-v5", tiny_expert_dir).items():
        shutil.copyfile(path, expert_paths("Hopper-v5", tmp_path)[kind])
    info_path = expert_paths("Hopper-v5", tmp_path)["info"]
    info = json.loads(info_path.read_text())
    info["evaluation"].pop("upright_share", None)
    info["evaluation"]["mean_return"] += 1000.0  # not what these files do
    info_path.write_text(json.dumps(info))
    before = info_path.read_text()
    with pytest.raises(ExpertFileError, match="not the files it describes; nothing was written"):
        add_upright_share("Hopper-v5", tmp_path)
    assert info_path.read_text() == before
    info["evaluation"]["mean_return"] -= 1000.0
    info_path.write_text(json.dumps(info))
    share = add_upright_share("Hopper-v5", tmp_path)
    assert 0.0 <= share <= 1.0 and read_expert_info("Hopper-v5", tmp_path)["evaluation"]["upright_share"] == share
    with pytest.raises(ValueError, match="planar tasks only"):
        add_upright_share("Ant-v5", tmp_path)


def test_the_train_command_remakes_each_committed_expert_with_its_seed():
    from copycat_lite.experts import default_seed, expert_table

    for row in expert_table():
        info = read_expert_info(row["task"])
        assert info["hyperparameters"]["seed"] == default_seed(row["task"]), row["task"]


def test_the_archived_first_halfcheetah_expert_still_loads_and_ran_on_its_back():
    archived = EXPERTS_DIR / "archive" / "HalfCheetah-v5-expert1"
    info = read_expert_info("HalfCheetah-v5", archived)
    assert info["evaluation"]["upright_share"] < 0.5
    assert load_expert("HalfCheetah-v5", archived).act(np.zeros(17)).shape == (6,)


def test_an_expert_rollout_holds_the_demonstrations_actions_row_for_row(tmp_cache):
    from copycat_lite.analysis.action_change import action_change_fractions
    from copycat_lite.data.collect import mujoco_demonstrations
    from copycat_lite.presets import get_preset
    from copycat_lite.data.collect import expert_rollout

    smoke = get_preset("smoke").mujoco
    # the plain drive, and one with DART-style driver noise and a cap on episode length (both share one loop)
    for settings in (smoke, dataclasses.replace(smoke, driver_noise=0.2, demo_episode_steps=7)):
        demos = mujoco_demonstrations("Hopper-v5", settings, progress=False, verbose=False)
        rollout = expert_rollout(load_expert("Hopper-v5"), len(demos), settings)
        assert np.array_equal(rollout.actions, demos.actions)  # no frame rendered, the same actions
        assert np.array_equal(rollout.episode_starts, demos.episode_starts)
        assert np.array_equal(rollout.prev_actions, demos.prev_actions)
        assert rollout.episode_lengths == demos.meta["collection"]["episode_lengths"]
        assert rollout.episode_returns == demos.meta["collection"]["episode_returns"]
        assert action_change_fractions(rollout) == action_change_fractions(demos)
    assert max(rollout.episode_lengths) == 7 and demos.meta["collection"]["outcomes"]["cut_by_episode_steps"] > 0
    with pytest.raises(ValueError, match="at least 1"):
        expert_rollout(load_expert("Hopper-v5"), 0)


def test_a_stopped_expert_run_resumes_where_its_last_evaluation_left_it(tmp_path, monkeypatch):
    work, out = tmp_path / "work", tmp_path / "out"  # Reacher: 50-step episodes keep the evaluations short
    settings = TrainingSettings(eval_every=1024, final_eval_episodes=MIN_EVAL_EPISODES)
    kw = dict(out_dir=out, work_dir=work, verbose=0)
    first = train_expert("Reacher-v5", dataclasses.replace(settings, total_timesteps=2048), **kw)
    assert first["selection"]["curve_steps"] == [1024, 2048]
    progress = json.loads((work / "progress.json").read_text())
    assert (progress["num_timesteps"], progress["evaluations"], progress["resumed"]) == (2048, 2, 0)
    with pytest.raises(ValueError, match="larger budget"):
        train_expert("Reacher-v5", dataclasses.replace(settings, total_timesteps=2048), resume=True, **kw)
    monkeypatch.setattr("copycat_lite.records.git_commit", lambda: "a-later-commit")
    resumed = train_expert("Reacher-v5", dataclasses.replace(settings, total_timesteps=4096), resume=True, **kw)
    assert resumed["selection"]["curve_steps"] == [1024, 2048, 3072, 4096]  # the curve carries on
    assert resumed["selection"]["curve_mean_return"][:2] == first["selection"]["curve_mean_return"]
    assert resumed["selection"]["steps_trained"] == 4096 and "resumed 1 time" in resumed["selection"]["stopped"]
    assert resumed["provenance"]["started"] == first["provenance"]["started"]
    assert resumed["provenance"]["train_wall_s"] > first["provenance"]["train_wall_s"]  # wall time adds up
    progress = json.loads((work / "progress.json").read_text())
    assert progress["evaluations"] == 4
    # the provenance names the code the run started from, not the checkout at its end
    assert resumed["provenance"]["git_commit"] == progress["git_commit"] == first["provenance"]["git_commit"] != "a-later-commit"
    load_expert("Reacher-v5", out)
    with pytest.raises(ExpertFileError, match="nothing to resume"):
        train_expert("Reacher-v5", dataclasses.replace(settings, total_timesteps=8192), resume=True,
                     **{**kw, "work_dir": tmp_path / "none"})


def test_a_named_work_folder_is_never_wiped_by_a_fresh_start(tmp_path):
    work = tmp_path / "unfinished" / "Reacher-v5-seed0"
    work.mkdir(parents=True)
    (work / "progress.json").write_text("{}")  # a run kept on purpose (e.g. committed between sessions)
    with pytest.raises(ExpertFileError, match="is not empty: continue the run it holds with --resume"):
        train_expert("Reacher-v5", TrainingSettings(total_timesteps=1024), work_dir=work, out_dir=tmp_path / "out",
                     verbose=0)
    assert (work / "progress.json").read_text() == "{}"


def test_a_fresh_start_in_the_cache_moves_the_earlier_run_aside(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("COPYCAT_CACHE", str(tmp_path / "cache"))
    work = run_dir("Reacher-v5")
    work.mkdir(parents=True)
    (work / "progress.json").write_text('{"num_timesteps": 123}')  # a run stopped part-way, not resumed
    train_expert("Reacher-v5", TrainingSettings(total_timesteps=1024, eval_every=10**9, final_eval_episodes=MIN_EVAL_EPISODES),
                 out_dir=tmp_path / "out", verbose=0)
    previous = work.with_name(work.name + "-previous")
    assert (previous / "progress.json").read_text() == '{"num_timesteps": 123}'
    assert json.loads((work / "started.json").read_text())["total_timesteps"] == 1024  # the new run's own state
    assert not (work / "progress.json").exists()
    assert f"moved to {previous}" in capsys.readouterr().out


def test_the_cli_keeps_a_run_in_the_work_dir_it_is_given(tmp_path, capsys):
    from copycat_lite.cli import main

    with pytest.raises(SystemExit) as stopped:
        main(["experts", "train", "Reacher-v5", "--resume", "--work-dir", str(tmp_path / "keep")])
    assert stopped.value.code == 2
    err = capsys.readouterr().err
    assert "nothing to resume" in err and str(tmp_path / "keep" / "Reacher-v5-seed0" / "last_model.zip") in err


def test_a_committed_unfinished_run_is_what_the_missing_expert_message_resumes(tmp_path, monkeypatch):
    from copycat_lite.experts import policy as experts

    monkeypatch.setattr(experts, "UNFINISHED_DIR", tmp_path / "unfinished")
    assert experts.train_command("Humanoid-v5") == "python -m copycat_lite experts train Humanoid-v5"
    work = tmp_path / "unfinished" / "Humanoid-v5-seed0"
    work.mkdir(parents=True)
    (work / "progress.json").write_text(json.dumps({"num_timesteps": 1_200_000, "total_timesteps": 5_000_000}))
    command = experts.train_command("Humanoid-v5")
    assert command.startswith(f"python -m copycat_lite experts train Humanoid-v5 --work-dir {tmp_path / 'unfinished'} "
                              "--resume")
    assert "1,200,000 of 5,000,000 steps" in command
    (work / "progress.json").write_text("{not json")
    with pytest.raises(ExpertFileError, match="is not a training run's progress.*remove that folder"):
        experts.train_command("Humanoid-v5")


def test_every_committed_unfinished_run_can_be_resumed():
    from copycat_lite import experts

    runs = sorted(experts.UNFINISHED_DIR.glob("*-seed*")) if experts.UNFINISHED_DIR.exists() else []
    for work in runs:
        task = work.name.rsplit("-seed", 1)[0]
        assert task in experts.DEFAULT_STEPS, f"{work.name}: not a task's run folder"
        run = experts.unfinished_run(task, int(work.name.rsplit("-seed", 1)[1]))
        assert 0 < run["num_timesteps"] < run["total_timesteps"]
        for name in ("last_model.zip", "last_vecnormalize.pkl", "evaluations.npz", "best_model.zip",
                     "best_vecnormalize.pkl", "started.json"):
            assert (work / name).stat().st_size > 0, f"{work.name}: {name} is missing or empty"
        # the curve is saved just before the progress file, so a stop between the two leaves one evaluation more
        assert len(np.load(work / "evaluations.npz")["timesteps"]) in (run["evaluations"], run["evaluations"] + 1)
        assert "--resume" in experts.train_command(task)


@pytest.mark.parametrize("task", COMMITTED_EXPERTS)
def test_the_exact_forward_pass_is_sb3s_policy_mean_to_float32_rounding(task):
    expert = load_expert(task)
    states = np.random.default_rng(0).normal(size=(64, expert.model.observation_space.shape[0])).astype(np.float32)
    sb3, _ = expert.model.predict(expert.normalizer.normalize_obs(states), deterministic=True)
    space = expert.model.action_space
    exact = expert.act(states)
    assert exact.dtype == np.float32 and exact.shape == (64, space.shape[0])
    np.testing.assert_allclose(exact, np.clip(sb3, space.low, space.high), atol=1e-5)
    assert np.array_equal(expert.act(states[3]), exact[3])  # one state or a batch: the same bits
    assert expert.act(states[:0]).shape == (0, space.shape[0])


def test_the_exact_forward_pass_does_not_depend_on_the_order_of_its_sums():
    # what differs between CPUs is how a dot product is split into partial sums (vector width, blocking);
    # summing exactly makes every order give the same bits: here, the inputs taken in other orders
    expert = load_expert("Humanoid-v5")
    layers = expert.layers
    rng = np.random.default_rng(1)
    obs = expert.normalizer.normalize_obs(rng.normal(size=(8, layers[0][0].shape[1])).astype(np.float32)).astype(np.float32)
    for _ in range(3):
        perm = rng.permutation(layers[0][0].shape[1])
        shuffled = [(layers[0][0][:, perm], layers[0][1]), *layers[1:]]
        for row in obs:
            assert np.array_equal(exact_mean_action(shuffled, row[perm]), exact_mean_action(layers, row))
    # a float32 dot product summed in another order can differ in its last bits, which is why sb3's did
    products = (layers[0][0].astype(np.float32) * obs[0]).astype(np.float32)
    sums = {float(np.sum(products[0][p], dtype=np.float32)) for p in (rng.permutation(products.shape[1]) for _ in range(20))}
    assert len(sums) > 1


def test_a_policy_the_exact_pass_cannot_read_is_refused_with_the_command(tiny_expert_dir):
    import torch

    expert = load_expert("Hopper-v5", root=tiny_expert_dir)
    assert len(policy_layers(expert.model.policy, "Hopper-v5")) == 3  # 64 x 64 tanh, then the action layer
    expert.model.policy.mlp_extractor.policy_net[1] = torch.nn.ReLU()
    with pytest.raises(ExpertFileError, match="Linear > ReLU > Linear > Tanh > Linear.*experts train Hopper-v5"):
        policy_layers(expert.model.policy, "Hopper-v5")


def test_every_demonstration_set_names_how_its_expert_actions_were_computed(monkeypatch):
    from copycat_lite.data import collect
    from copycat_lite.presets import get_preset
    from copycat_lite.experts import policy as experts

    settings, expert = get_preset("lite").mujoco, load_expert("Hopper-v5")
    config = collect.demo_config("Hopper-v5", settings, expert)
    assert config["expert_inference"] == experts.EXPERT_INFERENCE
    monkeypatch.setattr(experts, "EXPERT_INFERENCE", "another")
    assert collect.demo_path(collect.demo_config("Hopper-v5", settings, expert)) != collect.demo_path(config)


def test_finalize_publishes_a_stopped_runs_best_checkpoint_as_its_settings_describe(tmp_path, tiny_expert_dir, capsys):
    from copycat_lite.cli import main

    root, out = tmp_path / "runs", tmp_path / "out"
    shutil.copytree(tiny_expert_dir / "work", root / "Hopper-v5-seed0")  # a run stopped before it published
    main(["experts", "finalize", "Hopper-v5", "--work-dir", str(root), "--out", str(out), "--steps", "4096",
          "--eval-every", "1000", "--patience", "3", "--final-episodes", str(MIN_EVAL_EPISODES), "--train-wall-s", "2.5",
          "--command", "python -m copycat_lite experts train Hopper-v5 --steps 4096"])
    info = read_expert_info("Hopper-v5", out)
    assert info["selection"]["rule"] == TrainingSettings(eval_every=1000, patience_evals=3).selection_rule
    assert info["selection"]["rule"].startswith("best mean return of 5 deterministic episodes, evaluated every 1000 steps")
    assert info["selection"]["stopped"].startswith("stopped by hand (process ended) before the budget; finalized from "
                                                   "the best checkpoint by python -m copycat_lite ")
    assert info["hyperparameters"]["seed"] == 0 and info["hyperparameters"]["total_timesteps_budget"] == 4096
    assert info["provenance"]["train_wall_s"] == 2.5 and info["provenance"]["command"].endswith("--steps 4096")
    assert info["evaluation"]["episodes"] == MIN_EVAL_EPISODES
    assert f"Hopper-v5: return {info['evaluation']['mean_return']:.0f}" in capsys.readouterr().out
    (root / "Hopper-v5-seed0" / "started.json").unlink()
    with pytest.raises(SystemExit) as stopped:  # no start time: one line, exit status 2
        main(["experts", "finalize", "Hopper-v5", "--work-dir", str(root), "--out", str(out)])
    assert stopped.value.code == 2 and "no started.json in the work folder: pass --started" in capsys.readouterr().err
