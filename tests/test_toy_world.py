import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from copycat_lite.worlds import TOY_ENV_ID, CopycatDrivingEnv, ToyExpert
from copycat_lite.worlds import toy


def run_policy(env, seed, policy=None):
    """One episode: (outcome, frames, actions, infos); ``policy=None`` lets the expert drive."""
    obs, info = env.reset(seed=seed)
    expert = ToyExpert(env)
    frames, actions, infos = [obs], [], [info]
    while True:
        action = expert() if policy is None else policy(env)
        obs, _, terminated, truncated, info = env.step(action)
        frames.append(obs)
        actions.append(action[0])
        infos.append(info)
        if terminated or truncated:
            return info["outcome"], np.stack(frames), np.array(actions), infos


def without_frames(env):
    """``env`` with every observation one blank frame: the expert drives from the state, never the picture, so
    its many routes in these tests need no rendering (most of a step's time)."""
    blank = np.zeros_like(env.render_frame())
    env.render_frame = lambda: blank
    return env


def test_passes_gymnasium_env_checker():
    check_env(gym.make(TOY_ENV_ID).unwrapped, skip_render_check=True)


def test_registered_and_observation_is_an_image():
    env = gym.make(TOY_ENV_ID)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (32, 32, 3) and obs.dtype == np.uint8
    assert env.action_space.shape == (1,)


def test_deterministic_under_seed():
    a = run_policy(CopycatDrivingEnv(), seed=7)
    b = run_policy(CopycatDrivingEnv(), seed=7)
    assert a[0] == b[0] and np.array_equal(a[1], b[1]) and np.array_equal(a[2], b[2])
    c = run_policy(CopycatDrivingEnv(), seed=8)
    assert not np.array_equal(a[1][:50], c[1][:50])


@pytest.mark.parametrize("crossing", [False, True])
@pytest.mark.parametrize("traffic", ["regular", "dense"])
def test_expert_succeeds_in_at_least_95_percent_of_episodes(traffic, crossing):
    env = CopycatDrivingEnv(traffic=traffic, crossing=crossing)
    without_frames(env)
    outcomes = [run_policy(env, seed)[0] for seed in range(100)]
    assert outcomes.count("success") >= 95, outcomes


def test_expert_meets_red_lights_and_obeys_them():
    env = CopycatDrivingEnv(traffic="dense")
    met = 0
    for seed in range(20):
        _, _, _, infos = run_policy(env, seed)
        met += infos[-1]["red_lights_met"]
        assert infos[-1]["red_lights_run"] == 0
    assert met >= 20  # most dense routes make it stop at both of their lights


def test_conditions_change_the_look_not_the_route():
    """New town / weather (NoCrash's held-out conditions): other pixels, the same traffic and expert."""
    a = run_policy(CopycatDrivingEnv(traffic="regular"), seed=3)
    for town, weather in (("A", "dusk"), ("B", "clear"), ("B", "dusk")):
        b = run_policy(CopycatDrivingEnv(traffic="regular", town=town, weather=weather), seed=3)
        assert np.array_equal(a[2], b[2])
        assert not np.array_equal(a[1][10], b[1][10])


def test_mixed_traffic_draws_both_densities():
    env = CopycatDrivingEnv()
    drawn = {env.reset(seed=s)[1]["traffic"] for s in range(20)}
    assert drawn == {"regular", "dense"}


def test_neither_speed_is_in_a_single_frame():
    """States that differ only in the ego's or the lead's speed render the same image: one frame is not Markov."""
    env = CopycatDrivingEnv()
    env.reset(seed=1)
    frame = env.render_frame()
    env.state.speed = 0.0 if env.state.speed > 0.5 else 1.5
    env.state.lead.speed += 0.7
    assert np.array_equal(frame, env.render_frame())


def test_motion_shows_between_frames():
    env = CopycatDrivingEnv()
    env.reset(seed=1)
    first = env.render_frame()
    env.state.car_y += 0.4  # less than a pixel row: the anti-aliased texture and dashes still move
    assert not np.array_equal(first, env.render_frame())
    moved = env.render_frame()
    env.state.lead.y += 0.2  # the gap grows by a fifth of a row: the lead car's edge shows it
    assert not np.array_equal(moved, env.render_frame())


def test_the_expert_needs_the_closing_speed():
    """Same gap, same ego speed: the expert brakes behind a braking lead and drives on behind one driving away."""
    env = CopycatDrivingEnv()
    env.reset(seed=0)
    st = env.state
    st.speed, st.lead.y = 1.0, st.car_y + 6.0
    st.lead.speed = 0.4
    closing = toy.expert_action(st)
    st.lead.speed = 1.6
    opening = toy.expert_action(st)
    assert closing < -0.2 and opening > 0.5


def test_driving_flat_out_does_not_succeed():
    env = CopycatDrivingEnv()
    outcomes = [run_policy(env, seed, lambda e: np.array([1.0], np.float32))[0] for seed in range(30)]
    assert "success" not in outcomes


def test_collision_timeout_and_red_light_outcomes():
    env = CopycatDrivingEnv()
    assert run_policy(env, 0, lambda e: np.array([1.0], np.float32))[0] == "collision"
    env = CopycatDrivingEnv(max_steps=30)
    env.reset(seed=0)
    for _ in range(30):
        *_, truncated, info = env.step(np.array([-1.0], np.float32))
    assert truncated and info["outcome"] == "timeout"
    # drive as the expert, but never brake once the lead car has turned off: the first red light is run
    env = CopycatDrivingEnv(traffic="regular", crossing=True)
    outcome, *_ = run_policy(env, 0, lambda e: np.array([toy.expert_action(e.state) if e.state.lead.in_lane
                                                         or e.state.crossing_ahead() else 0.6], np.float32))
    assert outcome == "red_light"
    # a pedestrian in the lane, driven into: a collision, and info names what was hit
    env = CopycatDrivingEnv(crossing=True)
    env.reset(seed=0)
    ped, env.state.lead.x = env.state.pedestrians[0], 10.0  # the lead car has turned off
    ped.mode, ped.x, env.state.car_y, env.state.speed = "walking", 0.0, env.state.pedestrians[0].y - 1.0, 1.0
    *_, terminated, _, info = env.step(np.array([1.0], np.float32))
    assert terminated and info["outcome"] == "collision" and info["hit"] == 3


def test_bad_actions_sizes_and_conditions_are_refused():
    env = CopycatDrivingEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="one finite number"):
        env.step(np.array([0.1, 0.2]))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan]))
    with pytest.raises(ValueError, match="image_size"):
        CopycatDrivingEnv(image_size=8)
    with pytest.raises(ValueError, match="town"):
        CopycatDrivingEnv(town="C")
    with pytest.raises(ValueError, match="traffic"):
        CopycatDrivingEnv(traffic="heavy")


def test_expert_actions_are_smooth_most_of_the_time():
    """The premise of the copycat problem (the paper's Table 1): most steps barely change the action."""
    changes = np.concatenate([np.diff(run_policy(CopycatDrivingEnv(), s)[2]) ** 2 for s in range(20)])
    assert np.mean(changes < 1e-3) > 0.6
    assert np.mean(changes >= 1e-1) > 0.005  # but the rare large changes exist: braking and restarting


def test_masks_mark_the_lead_car_and_the_lights():
    env = CopycatDrivingEnv()
    env.reset(seed=0)
    mask = env.lead_mask()
    frame = env.render_frame().astype(int)
    assert mask.any()
    yellow = frame[..., 0] + frame[..., 1] - 2 * frame[..., 2]
    assert yellow[mask].mean() > yellow[~mask].mean() + 100
    env.state.car_y = env.state.lights[0].y - 10.0
    assert env.light_mask().any()


def test_expert_waits_at_every_crossing_and_drives_on_once_the_lane_is_clear():
    """The copycat's trigger: a stop behind a pedestrian, a long still wait, a restart nothing in the frame marks."""
    env = CopycatDrivingEnv(crossing=True)
    waits = []
    for seed in range(30):
        outcome, _, actions, infos = run_policy(env, seed)
        assert outcome == "success" and infos[-1]["hit"] == 0
        crossing = np.array([i["crossing"] for i in infos[:-1]], bool)
        standing = np.array([i["speed"] for i in infos[:-1]]) < toy.HOLD_BRAKE_BELOW
        assert np.all(actions[crossing & standing] == -1.0)  # it holds the brake while the pedestrian blocks
        waits.append(int(np.sum(crossing & standing)))
        after = np.flatnonzero(crossing)[-1] + 1  # the first step with the lane clear
        if standing[after]:
            assert actions[after] > 0  # and drives on at once
    assert np.median(waits) >= 10 and max(waits) >= 40


def test_a_pedestrian_in_view_is_on_its_way():
    """Its intention is in every frame of a free road: it steps out before it comes into view, never turns back."""
    env = CopycatDrivingEnv(crossing=True)
    for seed in range(10):
        env.reset(seed=seed)
        ped = env.state.pedestrians[0]
        expert = ToyExpert(env)
        xs = []
        while True:
            *_, terminated, truncated, _ = env.step(expert())
            if env.pedestrian_mask().any() and not env.state.lead.in_lane:
                assert ped.mode != "waiting"
                xs.append(ped.x)
            if terminated or truncated:
                break
        assert xs and np.all(np.diff(xs) <= 0) and xs[-1] == toy.PED_STAND_X


def test_pedestrian_mask_and_nearest():
    env = CopycatDrivingEnv(crossing=True)
    env.reset(seed=0)
    ped = env.state.pedestrians[0]
    env.state.car_y = ped.y - 8.0
    env.state.lead.x = 10.0  # turned off
    mask = env.pedestrian_mask()
    frame = env.render_frame().astype(int)
    assert mask.any()
    magenta = frame[..., 0] + frame[..., 2] - 2 * frame[..., 1]
    assert magenta[mask].mean() > magenta[~mask].mean() + 100
    assert toy.NEAREST[env.state.nearest()] == "crossing"
    env.state.car_y = ped.y + 5.0
    assert toy.NEAREST[env.state.nearest()] in ("free", "light")


def test_the_world_without_crossing_is_the_one_before_it():
    """``crossing=False`` (the preset's records) draws and drives exactly as before the crossing existed."""
    env = CopycatDrivingEnv()
    env.reset(seed=5)
    assert env.route_length == toy.ROUTE_LENGTH and not env.state.pedestrians
    assert env.state.lights[0].y >= toy.JUNCTION_AT[env.state.traffic] + 20.0
    _, _, _, infos = run_policy(env, 5)
    assert all(i["crossing"] == 0.0 and i["nearest"] != 3 for i in infos)
    with pytest.raises(ValueError, match="pedestrian_speed"):
        CopycatDrivingEnv(crossing=True, pedestrian_speed=0.0)


def test_a_crossing_share_empties_some_crossings_and_keeps_every_route():
    """``crossing_share`` < 1: that share of routes has its pedestrian; each route is otherwise the one of
    ``crossing_share=1`` on the same seed (same traffic, lead car and lights), and a share of 1 changes nothing."""
    every, some = CopycatDrivingEnv(crossing=True), CopycatDrivingEnv(crossing=True, crossing_share=0.5)
    with_pedestrian = 0
    for seed in range(40):
        every.reset(seed=seed)
        some.reset(seed=seed)
        assert (some.state.traffic, some.state.lead.y, some.state.lead.events) == \
            (every.state.traffic, every.state.lead.y, every.state.lead.events)
        assert [(light.y, light.red_steps) for light in some.state.lights] == \
            [(light.y, light.red_steps) for light in every.state.lights]
        assert some.state.pedestrians in ([], every.state.pedestrians)
        with_pedestrian += bool(some.state.pedestrians)
    assert 10 <= with_pedestrian <= 30  # seeded: a fair coin per route lands here (Binomial(40, 0.5): 99.8%)
    one = CopycatDrivingEnv(crossing=True, crossing_share=1.0)
    one.reset(seed=3)
    every.reset(seed=3)
    assert one.state.pedestrians == every.state.pedestrians and len(one.state.pedestrians) == 1
    for bad in (0.0, 1.5):
        with pytest.raises(ValueError, match="crossing_share"):
            CopycatDrivingEnv(crossing=True, crossing_share=bad)


def test_a_traffic_setting_holds_every_route_and_condition_to_one_density():
    """``traffic``: the demonstrations, the evaluation and the held-out conditions all draw that density;
    ``mixed`` (the default) is the world of the records before the setting, and a bad value is one clear error."""
    from copycat_lite.data.collect import toy_env
    from copycat_lite.experiments.worlds import make_world, parse_overrides

    dense = make_world("toy", "smoke", parse_overrides("toy", ["traffic=dense"], "smoke"))
    assert dense.record_world == "toy+traffic=dense"
    for env in (toy_env(dense.settings), dense.make_env(), dense.make_env("new_town_weather")):
        assert {env.reset(seed=s)[1]["traffic"] for s in range(8)} == {"dense"}
    mixed = make_world("toy", "smoke")
    assert {mixed.make_env().reset(seed=s)[1]["traffic"] for s in range(8)} == {"regular", "dense"}
    assert mixed.make_env(traffic="regular").reset(seed=0)[1]["traffic"] == "regular"  # a caller's traffic wins
    with pytest.raises(ValueError, match="traffic must be one of regular, dense, mixed"):
        make_world("toy", "smoke", {"traffic": "heavy"})


def test_a_larger_pedestrian_is_seen_larger_and_the_expert_still_waits_for_it():
    """``pedestrian_size`` (world E): the side of its square. The same routes; at 2 m it covers about four
    times the pixels of the 1 m default (2 of the frame's 1,024); the expert still stops before it, waits until the lane is clear and
    finishes the routes; a size out of (0, 4] is one clear error. The default is the world before the setting."""
    small, large = CopycatDrivingEnv(crossing=True), CopycatDrivingEnv(crossing=True, pedestrian_size=2.0)
    areas = []
    for env in (small, large):
        env.reset(seed=0)
        ped = env.state.pedestrians[0]
        env.state.car_y, env.state.lead.x = ped.y - 12.0, 10.0  # the lead car has turned off
        areas.append(float(env._pedestrian_cover(ped).sum()))  # in pixels: 1 m x 0.5 m each at 32 px
        assert ped.half_size == env.pedestrian_size / 2 and env.pedestrian_mask().any()
    assert areas == pytest.approx([2.0, 8.0])
    assert (small.reset(seed=3)[0] == CopycatDrivingEnv(crossing=True, pedestrian_size=1.0).reset(seed=3)[0]).all()
    for traffic in ("regular", "dense"):
        env = CopycatDrivingEnv(crossing=True, pedestrian_size=2.0, traffic=traffic)
        without_frames(env)
        outcomes = [run_policy(env, seed)[0] for seed in range(40)]
        assert outcomes.count("success") >= 38, outcomes
    for bad in (0.0, -1.0, 4.5):
        with pytest.raises(ValueError, match="pedestrian_size"):
            CopycatDrivingEnv(crossing=True, pedestrian_size=bad)
