"""Lesson 03's checks (``notebooks/03_mujoco_image.ipynb``): the share of steps whose action barely changes, a
frame rendered from a state, the R^2 of a per-joint linear copycat."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..data import Demonstrations
from .machinery import _hidden, demonstrations, expect, fail, forbidden, new_rng, passed, rule_out, sizes

_ACTION_CHANGE = "copycat_lite.analysis.action_change"
_TABLE1 = tuple((_ACTION_CHANGE, name) for name in ("action_change_fractions", "action_change_table", "repeat_baseline"))
SMALL = 1e-2  # the exercise's threshold on ||a_t - a_(t-1)||^2


def _changing_actions(rng: np.random.Generator, dim: int) -> Demonstrations:
    """Episodes whose one-step changes are zero, clearly below the threshold, clearly above it, or (with two
    joints or more) above it in their sum while every joint alone, or their mean, stays below it; the first actions
    are small."""
    lengths = [int(v) for v in rng.integers(4, 40, int(rng.integers(2, 6)))]
    kinds = ["zero", "small", "large", "spread", "one joint"]
    lengths[0] = max(lengths[0], len(kinds) + 1)
    rows = []
    for episode, k in enumerate(lengths):
        action = rng.uniform(-1, 1, dim) * np.sqrt(0.006 / dim)  # a small first action: a_(-1) = 0 is no change
        rows.append(action)
        for step in range(k - 1):
            kind = kinds[step] if episode == 0 and step < len(kinds) else rng.choice(kinds, p=[0.15, 0.3, 0.25, 0.15, 0.15])
            if kind == "spread" and dim > 1:
                squares = rng.uniform(SMALL * 1.3 / dim, SMALL * 0.95, dim)  # each below, the sum above
            elif kind == "one joint" and dim > 1:  # one joint above, the mean over the joints below
                squares = np.zeros(dim)
                squares[rng.integers(dim)] = rng.uniform(SMALL * 1.1, SMALL * 0.9 * dim)
            elif kind == "large" or kind == "spread":
                squares = rng.dirichlet(np.ones(dim)) * rng.uniform(SMALL * 1.3, 0.5)
            elif kind == "small":
                squares = rng.dirichlet(np.ones(dim)) * rng.uniform(0.0, SMALL * 0.7)
            else:
                squares = np.zeros(dim)
            action = np.clip(action + rng.choice([-1, 1], dim) * np.sqrt(squares), -3, 3)
            rows.append(action)
    return demonstrations(np.array(rows), lengths)


def _inside(d: Demonstrations, inside_only: bool) -> np.ndarray:
    """The rows inside episodes (the starts left out), or every row."""
    return ~np.asarray(d.episode_starts, bool) if inside_only else np.ones(len(d.actions), bool)


@_hidden
def _share_small(d: Demonstrations, inside_only: bool = True, reduce: str = "sum", denominator: str = "inside"):
    change = d.actions.astype(np.float64) - d.prev_actions.astype(np.float64)
    squared = {"sum": np.sum, "max": np.max, "mean": np.mean}[reduce](change ** 2, axis=1)
    inside = _inside(d, inside_only)
    count = np.sum(squared[inside] < SMALL)
    return float(count / (inside.sum() if denominator == "inside" else len(d.actions)))


def _run_on_demos(function: Callable, d: Demonstrations, step: str, namespace: dict | None):
    """``function(d)`` with Table 1's functions switched off, and ``d`` checked to be left as it was."""
    before = d.actions.copy(), d.prev_actions.copy()
    with forbidden(*_TABLE1, step=step, namespace=namespace):
        out = function(d)
    expect(np.array_equal(d.actions, before[0]) and np.array_equal(d.prev_actions, before[1]),
           "the demonstrations were changed in place: leave them as they are")
    return out


def check_share_small(my_share_small: Callable, namespace: dict | None = None, n: int = 6) -> None:
    """Exercise 03·2: the share of the steps inside episodes with ||a_t - a_(t-1)||^2 < 1e-2."""
    rng = new_rng()
    for dim in sizes(rng, 1, 6, n):
        d = _changing_actions(rng, dim)
        out = _run_on_demos(my_share_small, d, "the share of small changes", namespace)
        expect(isinstance(out, (float, np.floating)) and not isinstance(out, bool),
               f"return a float, not {type(out).__name__}")
        expected = _share_small(d)
        if abs(out - expected) < 1e-9:
            continue
        expect(0.0 <= out <= 1.0, "a share lies between 0 and 1: divide the count by the number of steps")
        slips = {"the episode starts are counted: a_(t-1) = 0 there is a convention, not an action; leave them out":
                     _share_small(d, inside_only=False),
                 "the count is divided by every step: divide by the number of steps inside episodes":
                     _share_small(d, denominator="all")}
        if dim > 1:
            slips["that is the largest joint's change: ||a_t - a_(t-1)||^2 sums the squares over the joints"] = \
                _share_small(d, reduce="max")
            slips["the squares are averaged over the joints: ||a_t - a_(t-1)||^2 is their sum"] = \
                _share_small(d, reduce="mean")
        rule_out(slips, out, expected, apart=1e-9, same=1e-9)
        fail("the share must count the steps inside episodes whose squared change, summed over the joints, is "
             "below 1e-2, over all the steps inside episodes")
    passed(f"{n} random sets of episodes (1 to 6 joints, changes on both sides of the threshold)")


# ---------------------------------------------------------------------------------------------
# Exercise 03·1: a frame rendered from a state

@_hidden
def _render(env, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """The frame of the state (qpos, qvel), from MuJoCo data of its own (the env's is left alone)."""
    import mujoco

    data = mujoco.MjData(env.mj_model)
    data.qpos[:], data.qvel[:] = qpos, qvel
    mujoco.mj_forward(env.mj_model, data)
    return env.renderer.render(data).copy()


def check_frame_of(frame_of: Callable, env, namespace: dict | None = None, n: int = 4) -> None:
    """Exercise 03·1: ``frame_of(env, qpos, qvel)`` puts the state in ``env.mj_data`` and renders it."""
    rng = new_rng()
    size = env.image_size
    for _ in range(n):
        env.reset(seed=int(rng.integers(2**31)))  # the env's own state (and kinematics) is another one
        qpos = env.mj_data.qpos + rng.normal(0.0, rng.uniform(0.05, 0.3), env.mj_model.nq)
        qvel = rng.normal(0.0, rng.uniform(0.5, 3.0), env.mj_model.nv)
        given = qpos.copy(), qvel.copy()
        with forbidden(step="rendering a state", namespace=namespace):
            out = frame_of(env, given[0], given[1])
        expect(np.array_equal(given[0], qpos) and np.array_equal(given[1], qvel),
               "qpos or qvel was changed in place: leave the arrays you are given as they are")
        expect(isinstance(out, np.ndarray) and out.shape == (size, size, 3) and out.dtype == np.uint8,
               f"return the RGB frame the renderer gives, a uint8 array of shape (size, size, 3) = {(size, size, 3)}")
        expect(np.allclose(env.mj_data.qpos, qpos, rtol=0, atol=1e-12),
               "env.mj_data.qpos is not the pose given: write qpos into env.mj_data.qpos, and do not step the "
               "simulation (stepping moves the pose)")
        expect(np.allclose(env.mj_data.qvel, qvel, rtol=0, atol=1e-12),
               "env.mj_data.qvel is not the velocities given: write qvel into env.mj_data.qvel too (that is the "
               "state whose frame the exercise compares)")
        expected = _render(env, qpos, qvel)
        if np.array_equal(out, expected):
            continue
        stale = env.renderer.render(env.mj_data)
        expect(not np.array_equal(out, stale) or np.array_equal(stale, expected),
               "the frame shows the pose before the one you wrote: after writing qpos, let MuJoCo compute the bodies' "
               "positions (mujoco.mj_forward) and then render")
        fail("the frame is not the given pose's: write qpos and qvel into env.mj_data, run mujoco.mj_forward, "
             "and render env.mj_data with env.renderer")
    passed(f"{n} random poses and velocities: the state written into env.mj_data, and the frame of that very pose")


# ---------------------------------------------------------------------------------------------
# Exercise 03·3: the R^2 of a per-joint linear copycat

def _linear_copycat_actions(rng: np.random.Generator, dim: int) -> Demonstrations:
    """Episodes in which each joint follows its own line a_t = beta_j a_(t-1) + c_j + noise, with its own scale."""
    lengths = [int(v) for v in rng.integers(6, 60, int(rng.integers(2, 7)))]
    beta, c = rng.uniform(-0.8, 0.95, dim), rng.uniform(-0.5, 0.5, dim)
    noise = rng.uniform(0.05, 0.6, dim)
    rows = []
    for k in lengths:
        action = rng.normal(0.0, 1.0, dim)  # the first action: no line leads to it
        rows.append(action)
        for _ in range(k - 1):
            action = beta * action + c + noise * rng.normal(0.0, 1.0, dim)
            rows.append(action)
    return demonstrations(np.array(rows) * rng.uniform(0.2, 2.0, dim), lengths)


@_hidden
def _r2(d: Demonstrations, inside_only: bool = True, fit: str = "per joint", pooled: bool = True) -> float:
    inside = _inside(d, inside_only)
    y, x = d.actions[inside].astype(np.float64), d.prev_actions[inside].astype(np.float64)
    if fit == "per joint":
        xc, yc = x - x.mean(0), y - y.mean(0)
        slope = (xc * yc).sum(0) / np.where((xc ** 2).sum(0) > 0, (xc ** 2).sum(0), 1.0)
        fitted = y.mean(0) + slope * xc
    elif fit == "shared":
        slope, c = np.polyfit(x.ravel(), y.ravel(), 1)
        fitted = slope * x + c
    elif fit == "no intercept":
        fitted = x * (x * y).sum(0) / np.where((x ** 2).sum(0) > 0, (x ** 2).sum(0), 1.0)
    else:  # the plain copycat a_t = a_(t-1)
        fitted = x
    sse, sst = ((y - fitted) ** 2).sum(0), ((y - y.mean(0)) ** 2).sum(0)
    return float(1 - sse.sum() / sst.sum()) if pooled else float(np.mean(1 - sse / sst))


def check_copycat_r2(my_copycat_r2: Callable, namespace: dict | None = None, n: int = 6) -> None:
    """Exercise 03·3: R^2 of a_t fitted by one least-squares line of a_(t-1) per joint, inside episodes."""
    rng = new_rng()
    dims = sizes(rng, 1, 6, n)
    if max(dims) < 4:  # one case with more joints than Hopper's three: a joint count written in fails every run
        dims[int(rng.integers(len(dims)))] = int(rng.integers(4, 7))
    for dim in dims:
        d = _linear_copycat_actions(rng, dim)
        out = _run_on_demos(my_copycat_r2, d, "the linear copycat's R^2", namespace)
        try:
            out = float(out)
        except (TypeError, ValueError):
            fail(f"return one number, the R^2 over all joints together, not {type(out).__name__}")
        expected = _r2(d)
        if abs(out - expected) < 1e-5:
            continue
        slips = {"the episode starts are in the fit: leave them out (a_(t-1) = 0 there is a convention)":
                     _r2(d, inside_only=False),
                 "that is the plain copycat a_t = a_(t-1): fit a slope and an intercept per joint": _r2(d, fit="copy"),
                 "the lines have no intercept: fit a_t = beta_j a_(t-1) + c_j, with c_j": _r2(d, fit="no intercept")}
        if dim > 1:
            slips["one line is shared by every joint: fit one slope and one intercept per joint"] = _r2(d, fit="shared")
            slips["that is the mean of the joints' own R^2: pool the squared errors and the variances over the joints "
                  "first, R^2 = 1 - sum(SSE) / sum(SST)"] = _r2(d, pooled=False)
        rule_out(slips, out, expected, apart=1e-5, same=1e-4)
        fail("R^2 must be 1 - SSE / SST with one least-squares line a_t = beta_j a_(t-1) + c_j per joint, fitted "
             "inside episodes, both sums over the steps and the joints")
    passed(f"{n} random sets of episodes (1 to 6 joints, each with its own line, scale and noise)")
