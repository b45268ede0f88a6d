"""MuJoCo-Image: the wrapper, the fast renderer, and the demonstration folders it produces."""

import json
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from copycat_lite.analysis.action_change import action_change_fractions
from copycat_lite.data import (
    DemonstrationFileError,
    Demonstrations,
    config_hash,
    load_demonstrations,
    save_demonstrations,
)
from copycat_lite.data import collect as experiment
from copycat_lite.presets import ALL_TASKS, EXTRA_TASKS, MAIN_TASKS, PRESETS, UnknownPresetError, mujoco_settings
from copycat_lite.worlds import MUJOCO_IMAGE_ENV_IDS, MujocoImageEnv, RenderBackendError
from copycat_lite.worlds import mujoco_image as world

SIZE = 32


class LinearExpert:
    """A stand-in for the TRPO expert: a fixed linear map of the state (fast, deterministic)."""

    def __init__(self, task):
        env = gym.make(task)
        rng = np.random.default_rng(0)
        self.weights = rng.normal(0, 0.3, (env.action_space.shape[0], env.observation_space.shape[0]))
        self.info = {"files": {"model": {"sha256": f"linear-{task}"}}}
        self.calls = 0

    def act(self, state, deterministic=True):
        self.calls += 1
        return np.clip(self.weights @ state, -1, 1).astype(np.float32)


@pytest.fixture(scope="module")
def hopper():
    env = MujocoImageEnv("Hopper-v5", image_size=SIZE)
    yield env
    env.close()


def small_settings(n=60):
    return replace(PRESETS["smoke"].mujoco, image_size=SIZE, demo_transitions={t: n for t in MAIN_TASKS})


def test_env_checker_passes_for_every_registered_task():
    assert len(MUJOCO_IMAGE_ENV_IDS) == len(ALL_TASKS) == 6
    for env_id in MUJOCO_IMAGE_ENV_IDS:
        env = gym.make(env_id, image_size=SIZE)
        check_env(env.unwrapped, skip_render_check=True)
        assert env.observation_space == gym.spaces.Box(0, 255, (SIZE, SIZE, 3), np.uint8)
        env.close()


def test_frames_are_deterministic_under_a_seed(hopper):
    other = MujocoImageEnv("Hopper-v5", image_size=SIZE)
    actions = np.random.default_rng(1).uniform(-1, 1, (20, 3)).astype(np.float32)
    for env in (hopper, other):
        frames = [env.reset(seed=7)[0]]
        frames += [env.step(a)[0] for a in actions]
        env.frames = np.stack(frames)
    assert np.array_equal(hopper.frames, other.frames)
    assert len({f.tobytes() for f in hopper.frames}) > 10  # the picture moves
    other.close()


def test_an_env_without_frames_steps_the_same_states_and_renders_nothing():
    with_frames, without = MujocoImageEnv("Hopper-v5", image_size=SIZE), MujocoImageEnv("Hopper-v5", frames=False)
    (frame, info), (nothing, bare_info) = with_frames.reset(seed=4), without.reset(seed=4)
    assert frame.shape == (SIZE, SIZE, 3) and nothing is None and without.renderer is None
    for _ in range(5):
        action = np.full(3, 0.3, np.float32)
        (_, r1, *_, info), (obs, r2, *_, bare_info) = with_frames.step(action), without.step(action)
        assert obs is None and r1 == r2 and np.array_equal(info["state"], bare_info["state"])
    with_frames.close()
    without.close()


def test_observation_is_the_image_alone(hopper):
    obs, info = hopper.reset(seed=0)
    assert isinstance(obs, np.ndarray) and obs.dtype == np.uint8 and obs.shape == (SIZE, SIZE, 3)
    assert hopper.observation_space.contains(obs)
    assert info["state"].shape == hopper.state_space.shape  # the expert's input lives in info only
    # Velocities are hidden: the same pose with other velocities renders the same frame.
    data = hopper.mj_data
    data.qvel[:] = np.random.default_rng(0).normal(0, 3, data.qvel.shape)
    import mujoco

    mujoco.mj_forward(hopper.mj_model, data)
    assert np.array_equal(hopper.renderer.render(data), obs)
    data.qpos[2] += 0.5  # a different pose does show
    mujoco.mj_forward(hopper.mj_model, data)
    assert not np.array_equal(hopper.renderer.render(data), obs)


def test_render_flags_are_off_and_background_is_black(hopper):
    frame, _ = hopper.reset(seed=0)
    import mujoco

    for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION, mujoco.mjtRndFlag.mjRND_SKYBOX):
        assert hopper.renderer._renderer.scene.flags[flag] == 0
    assert frame[0].max() == 0  # the sky is black without the skybox


def test_missing_gl_context_gives_one_clear_error(monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("Cannot initialize a EGL device display")

    monkeypatch.setattr(world.mujoco, "Renderer", broken)
    with pytest.raises(RenderBackendError, match=r"(?s)MUJOCO_GL=.*egl.*libegl1.*osmesa.*libosmesa6.*glfw"):
        MujocoImageEnv("Hopper-v5", image_size=SIZE)


def test_unknown_backend_gives_the_same_help():
    import os
    import subprocess
    import sys

    env = {**os.environ, "MUJOCO_GL": "no-such-backend"}
    # the toy world needs no GL; MuJoCo-Image fails at its import with the help
    toy = subprocess.run([sys.executable, "-c", "import copycat_lite.worlds.toy, sys; assert 'mujoco' not in sys.modules"],
                         env=env, capture_output=True, text=True, timeout=120)
    assert toy.returncode == 0, toy.stderr
    run = subprocess.run([sys.executable, "-c", "import copycat_lite.worlds.mujoco_image"], env=env, capture_output=True, text=True,
                         timeout=120)
    assert run.returncode != 0
    assert "RenderBackendError" in run.stderr and "MUJOCO_GL=osmesa" in run.stderr and "libegl1" in run.stderr


def test_settings_per_preset():
    assert mujoco_settings("paper").image_size == 128
    assert mujoco_settings("paper").transitions("Hopper-v5") == 20_000
    assert mujoco_settings("paper").transitions("HalfCheetah-v5") == 1_000
    assert mujoco_settings("smoke").image_size < mujoco_settings("lite").image_size
    with pytest.raises(UnknownPresetError):
        mujoco_settings("huge")


@pytest.fixture(scope="module")
def collected(tmp_path_factory):
    path = tmp_path_factory.mktemp("demos") / "hopper.demos"
    demos = experiment.collect_mujoco_demonstrations("Hopper-v5", small_settings(), LinearExpert("Hopper-v5"), path,
                                                     progress=False)
    return path, demos


def test_collected_fields(collected):
    path, demos = collected
    assert len(demos) == 60 and demos.frames.shape == (60, SIZE, SIZE, 3) and demos.frames.dtype == np.uint8
    assert isinstance(demos.frames, np.memmap)  # large sets are read lazily
    starts = np.flatnonzero(demos.episode_starts)
    assert starts[0] == 0 and np.all(demos.prev_actions[starts] == 0)
    inside = np.setdiff1d(np.arange(1, len(demos)), starts)
    assert np.array_equal(demos.prev_actions[inside], demos.actions[inside - 1])
    assert set(demos.state) == {"state", "qpos", "qvel", "reward", "executed_action"}
    assert np.array_equal(demos.state["executed_action"], demos.actions)  # a deterministic driver executes its labels
    assert demos.rewards.shape == (60,) and demos.state["state"].shape == (60, 11)
    assert demos.meta["task"] == "Hopper-v5" and sum(demos.meta["collection"]["episode_lengths"]) == 60
    assert demos.meta["collection"]["process_peak_rss_mb"] > 50  # the collecting process's peak memory, MB
    # The frame in each row is the rendering of that row's state.
    env = MujocoImageEnv("Hopper-v5", image_size=SIZE)
    frame, info = env.reset(seed=0)
    assert np.array_equal(frame, demos.frames[0]) and np.allclose(info["state"], demos.state["state"][0])
    assert np.allclose(sum(action_change_fractions(demos).values()), 1.0)


def test_folder_roundtrip_and_npz_still_work(tmp_path, collected):
    _, demos = collected
    for name in ("copy.demos", "copy.npz"):
        loaded = load_demonstrations(save_demonstrations(demos, tmp_path / name), expect={"task": "Hopper-v5"})
        for key in ("frames", "actions", "prev_actions", "episode_starts", "timesteps", "episode_index"):
            assert np.array_equal(getattr(loaded, key), getattr(demos, key)), key
        assert np.array_equal(loaded.state["qvel"], demos.state["qvel"])
    assert not list(tmp_path.glob("*.partial"))


def _copy(tmp_path, collected, name="bad.demos"):
    _, demos = collected
    return save_demonstrations(demos, tmp_path / name)


def test_truncated_frames_are_refused(tmp_path, collected):
    path = _copy(tmp_path, collected)
    frames = path / "frames.npy"
    frames.write_bytes(frames.read_bytes()[:-1000])
    with pytest.raises(DemonstrationFileError, match="frames.npy is corrupt or truncated.*Delete"):
        load_demonstrations(path)
    assert path.exists()


def test_flipped_byte_is_refused(tmp_path, collected):
    path = _copy(tmp_path, collected)
    actions = path / "actions.npy"
    raw = bytearray(actions.read_bytes())
    raw[-3] ^= 0xFF
    actions.write_bytes(bytes(raw))
    with pytest.raises(DemonstrationFileError, match="actions.npy is corrupt: its sha256"):
        load_demonstrations(path)


def test_wrong_dtype_is_refused(tmp_path, collected):
    path = _copy(tmp_path, collected)
    np.save(path / "frames.npy", np.load(path / "frames.npy").astype(np.float32))
    with pytest.raises(DemonstrationFileError, match="frames.npy holds .*float32.*uint8"):
        load_demonstrations(path, verify=False)


def test_wrong_shape_is_refused(tmp_path, collected):
    path = _copy(tmp_path, collected)
    np.save(path / "actions.npy", np.load(path / "actions.npy")[:, :2])
    with pytest.raises(DemonstrationFileError, match="actions.npy holds"):
        load_demonstrations(path, verify=False)


def test_mismatched_task_and_version_are_refused(tmp_path, collected):
    path = _copy(tmp_path, collected)
    with pytest.raises(DemonstrationFileError, match="task='Hopper-v5', but 'Walker2d-v5' was asked for"):
        load_demonstrations(path, expect={"task": "Walker2d-v5"})
    meta = json.loads((path / "meta.json").read_text())
    (path / "meta.json").write_text(json.dumps({**meta, "format_version": 99}))
    with pytest.raises(DemonstrationFileError, match="format version 99"):
        load_demonstrations(path)
    (path / "meta.json").write_text("{not json")
    with pytest.raises(DemonstrationFileError, match="meta.json is corrupt"):
        load_demonstrations(path)


def test_interrupted_collection_leaves_nothing_that_looks_complete(tmp_path):
    from copycat_lite.locks import hold

    class FailingExpert(LinearExpert):
        def act(self, state, deterministic=True):
            if self.calls == 25:
                raise KeyboardInterrupt("user pressed stop")
            return super().act(state)

    path = tmp_path / "hopper.demos"
    with pytest.raises(KeyboardInterrupt):
        experiment.collect_mujoco_demonstrations("Hopper-v5", small_settings(), FailingExpert("Hopper-v5"), path,
                                                 progress=False)
    # nothing but the writer's lock file, released (filelock keeps the file; copycat_lite.locks)
    assert not path.exists() and [p.name for p in tmp_path.iterdir()] == ["hopper.demos.lock"]
    hold(tmp_path / "hopper.demos.lock").release()
    # A partial folder left by a killed process is refused too.
    partial = tmp_path / "killed.demos"
    partial.mkdir()
    np.save(partial / "frames.npy", np.zeros((3, 4, 4, 3), np.uint8))
    with pytest.raises(DemonstrationFileError, match="no meta.json: it is incomplete"):
        load_demonstrations(partial)


def test_second_run_reuses_the_cache_and_says_so(tmp_cache, monkeypatch, capsys):
    monkeypatch.setattr("copycat_lite.experts.policy.load_expert", LinearExpert)
    settings = small_settings(40)
    first = experiment.mujoco_demonstrations("Hopper-v5", settings, progress=False)
    assert "collected 40 Hopper-v5 demonstrations" in capsys.readouterr().out
    second = experiment.mujoco_demonstrations("Hopper-v5", settings, progress=False)
    assert "reusing 40 cached Hopper-v5 demonstrations" in capsys.readouterr().out
    assert np.array_equal(first.frames, second.frames)
    # A damaged cache entry is noticed, reported, and collected again.
    path = experiment.demo_path(experiment.demo_config("Hopper-v5", settings, LinearExpert("Hopper-v5")))
    (path / "timesteps.npy").write_bytes(b"garbage")
    third = experiment.mujoco_demonstrations("Hopper-v5", settings, progress=False)
    assert "cached demonstrations unusable" in capsys.readouterr().out
    assert np.array_equal(third.actions, first.actions)


def test_demonstrations_validate_memmaps_like_arrays(collected):
    _, demos = collected
    start = int(np.flatnonzero(demos.episode_starts)[-1])  # the last episode: rows of the memory-mapped set
    part = demos.subset(slice(start, len(demos)))  # validated like in-memory ones
    assert len(part) == len(demos) - start and np.array_equal(part.frames, demos.frames[start:])
    assert np.array_equal(part.state["qpos"], demos.state["qpos"][start:]) and part.episode_index[0] == 0
    broken = np.array(demos.prev_actions)
    broken[5] += 1.0  # a previous action that is not the previous row's action
    with pytest.raises(DemonstrationFileError, match="prev_actions is not the previous row's action"):
        Demonstrations(demos.frames, demos.actions, broken, demos.episode_starts, demos.timesteps,
                       demos.episode_index)


class NoisyExpert(LinearExpert):
    """Its sampled actions are its mean action plus noise, as a Gaussian policy's are."""

    def act(self, state, deterministic=True):
        mean = super().act(state)
        if deterministic:
            return mean
        return np.clip(mean + np.random.default_rng(self.calls).normal(0, 0.3, mean.shape), -1, 1).astype(np.float32)


def test_a_stochastic_driver_labels_every_row_with_the_mean_action(tmp_path):
    settings = replace(small_settings(60), stochastic_driver=True)
    expert = NoisyExpert("Hopper-v5")
    demos = experiment.collect_mujoco_demonstrations("Hopper-v5", settings, expert, tmp_path / "noisy.demos",
                                                     progress=False)
    labels = np.stack([LinearExpert("Hopper-v5").act(s) for s in demos.state["state"]])
    assert np.allclose(demos.actions, labels)  # labels: the expert's mean action in the state visited
    executed = demos.state["executed_action"]
    assert executed.shape == demos.actions.shape and not np.allclose(executed, demos.actions)
    # the frames follow the executed actions: replaying them gives the recorded frames
    env = MujocoImageEnv("Hopper-v5", image_size=settings.image_size)
    frame, _ = env.reset(seed=settings.demo_seed)
    for t in range(5):
        frame, *_ = env.step(executed[t])
        assert np.array_equal(frame, demos.frames[t + 1])
    env.close()
    plain = experiment.demo_config("Hopper-v5", small_settings(60), expert)
    assert config_hash(experiment.demo_config("Hopper-v5", settings, expert)) != config_hash(plain)


def test_driver_noise_perturbs_the_driving_not_the_labels(tmp_path):
    settings = replace(small_settings(60), driver_noise=0.2)
    expert = LinearExpert("Hopper-v5")
    demos = experiment.collect_mujoco_demonstrations("Hopper-v5", settings, expert, tmp_path / "dart.demos",
                                                     progress=False)
    labels = np.stack([expert.act(s) for s in demos.state["state"]])
    assert np.allclose(demos.actions, labels)  # clean labels in the states the noisy driver visited
    executed = demos.state["executed_action"]
    assert np.all(np.abs(executed) <= 1) and 0.1 < np.std(executed - demos.actions) < 0.3
    plain = experiment.demo_config("Hopper-v5", small_settings(60), expert)
    assert "driver_noise" not in plain  # sets made without noise keep the cache key they always had
    assert config_hash(experiment.demo_config("Hopper-v5", settings, expert)) != config_hash(plain)
    with pytest.raises(ValueError, match="driver_noise"):
        experiment.collect_mujoco_demonstrations("Hopper-v5", replace(settings, driver_noise=-1), expert,
                                                 tmp_path / "bad.demos", progress=False)


@pytest.mark.parametrize("task", EXTRA_TASKS)
def test_the_appendix_tasks_show_their_moving_robot(task):
    env = MujocoImageEnv(task, image_size=SIZE)
    first, info = env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (15, *env.action_space.shape)).astype(np.float32)
    frames = [first] + [env.step(a)[0] for a in actions]
    env.close()
    assert info["state"].shape == env.state_space.shape and first.shape == (SIZE, SIZE, 3)
    assert len({f.tobytes() for f in frames}) > 10  # the robot moves in the picture
    assert first.std() > 10  # not a blank frame: the camera sees the scene (Reacher: from above, the table)


def test_mujocos_warnings_go_through_pythons_and_leave_no_log_file(tmp_path, monkeypatch):
    import gymnasium as gym
    import mujoco

    from copycat_lite.worlds.mujoco_log import MujocoWarning, route_mujoco_warnings

    monkeypatch.chdir(tmp_path)  # MuJoCo's own handler appends MUJOCO_LOG.TXT to the working directory
    route_mujoco_warnings()
    route_mujoco_warnings()  # idempotent
    assert mujoco.get_mju_user_warning() is not None
    with pytest.warns(MujocoWarning, match="settotalmass"):  # gymnasium's HalfCheetah XML uses a deprecated attribute
        gym.make("HalfCheetah-v5").close()
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
