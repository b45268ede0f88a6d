import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from copycat_lite.worlds import TOY_ENV_ID, CopycatDrivingEnv, ToyExpert
from copycat_lite.worlds import toy


def run_expert(env, seed):
    obs, info = env.reset(seed=seed)
    expert = ToyExpert(env)
    frames, actions = [obs], []
    while True:
        action = expert()
        obs, _, terminated, truncated, info = env.step(action)
        frames.append(obs)
        actions.append(action[0])
        if terminated or truncated:
            return info["outcome"], np.stack(frames), np.array(actions)


def test_passes_gymnasium_env_checker():
    check_env(gym.make(TOY_ENV_ID).unwrapped, skip_render_check=True)


def test_registered_and_observation_is_an_image():
    env = gym.make(TOY_ENV_ID)
    obs, info = env.reset(seed=0)
    assert obs.shape == (32, 32, 3) and obs.dtype == np.uint8
    assert env.action_space.shape == (1,)


def test_deterministic_under_seed():
    a = run_expert(CopycatDrivingEnv(), seed=7)
    b = run_expert(CopycatDrivingEnv(), seed=7)
    assert a[0] == b[0] and np.array_equal(a[1], b[1]) and np.array_equal(a[2], b[2])
    c = run_expert(CopycatDrivingEnv(), seed=8)
    assert not np.array_equal(a[1][:50], c[1][:50])


def test_expert_succeeds_in_at_least_95_percent_of_episodes():
    env = CopycatDrivingEnv()
    outcomes = [run_expert(env, seed)[0] for seed in range(100)]
    assert outcomes.count("success") >= 95, outcomes


def test_speed_is_not_in_a_single_frame():
    """Two states that differ only in speed render the same image: one frame is not Markov."""
    env = CopycatDrivingEnv()
    env.reset(seed=1)
    frame = env.render_frame()
    env.state.speed = 0.0 if env.state.speed > 0.5 else 1.5
    assert np.array_equal(frame, env.render_frame())


def test_motion_shows_between_frames():
    env = CopycatDrivingEnv()
    env.reset(seed=1)
    first = env.render_frame()
    env.state.car_y += 0.4  # less than a pixel row: the anti-aliased dashes still move
    assert not np.array_equal(first, env.render_frame())


def test_collision_and_timeout_outcomes():
    env = CopycatDrivingEnv()
    env.reset(seed=0)
    ped = env.state.pedestrians[0]
    ped.y, ped.x, ped.crosses = env.state.car_y + 6.0, 0.0, False  # standing in the lane, just ahead
    outcome = None
    while outcome is None:  # full throttle into them
        *_, info = env.step(np.array([1.0], np.float32))
        outcome = info["outcome"]
    assert outcome == "collision"
    env = CopycatDrivingEnv(max_steps=30)
    env.reset(seed=0)
    for _ in range(30):
        *_, terminated, truncated, info = env.step(np.array([-1.0], np.float32))
    assert truncated and info["outcome"] == "timeout"


def test_bad_actions_and_sizes_are_refused():
    env = CopycatDrivingEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="one finite number"):
        env.step(np.array([0.1, 0.2]))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan]))
    with pytest.raises(ValueError, match="image_size"):
        CopycatDrivingEnv(image_size=8)


def test_expert_actions_are_smooth_most_of_the_time():
    """The premise of the copycat problem (the paper's Table 1): most steps barely change the action."""
    changes = np.concatenate([np.diff(run_expert(CopycatDrivingEnv(), s)[2]) ** 2 for s in range(20)])
    assert np.mean(changes < 1e-3) > 0.6
    assert np.mean(changes >= 1e-1) > 0.005  # but the rare large changes exist: braking and restarting


def test_pedestrian_mask_marks_pedestrian_pixels():
    env = CopycatDrivingEnv()
    env.reset(seed=0)
    ped = env.state.pedestrians[0]
    env.state.car_y = ped.y - 10.0
    mask = env.pedestrian_mask()
    frame = env.render_frame().astype(int)
    assert mask.any()
    red = frame[..., 0] - frame[..., 1]
    assert red[mask].mean() > red[~mask].mean() + 50
    assert toy.COLORS["pedestrian"][0] > 200
