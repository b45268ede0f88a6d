"""Lesson 07's checks (``notebooks/07_ablations.ipynb``): OURS without its stop-gradient, the residual
branches' targets, a verdict from seeds."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from ..methods.ours import ResidualActionPrediction
from .lesson01 import _ours_cases, compare_streams
from .machinery import _hidden, expect, fail, forbidden, new_rng, passed, sizes

# OURS's forward (streams, and model(h), its forward); the memory feature m_t stays allowed: the exercise reads it
_OURS_STREAMS = ((ResidualActionPrediction, "streams"), (ResidualActionPrediction, "forward"))


def check_streams_without_stop_gradient(my_streams: Callable, namespace: dict | None = None, n: int = 4) -> None:
    """Exercise 07·1: OURS's two streams with the policy head reading m_t itself (no stop-gradient)."""
    rng = new_rng()
    for model, history in _ours_cases(rng, n):
        with forbidden(*_OURS_STREAMS, step="the variant's forward (its two streams)", namespace=namespace):
            out = my_streams(model, history.clone())
        expect(model.stop_gradient, "the model's own settings were changed: build the streams from its parts "
                                    "and leave its options as they are")
        compare_streams(model, history, out, stop_gradient=False,
                        residual_message="the residual is predicted from the policy feature: the residual head reads m_t",
                        residual_fail="the residual must be the residual head on m_t, the memory feature of the whole "
                                      "history",
                        gradient_message="the action's gradient does not reach the memory encoder as it should: in "
                                         "this variant the policy head reads m_t itself, with no stop-gradient (no "
                                         ".detach()) in between")
    passed(f"{n} random OURS models (K, channels, action and image sizes drawn anew): the right values, and the "
           "action's gradient reaches the memory encoder")


# ---------------------------------------------------------------------------------------------
# Exercise 07·2: the residual branches' targets

def _random_episodes(rng: np.random.Generator, m: int, action_dim: int) -> tuple[np.ndarray, np.ndarray]:
    """Actions ``(N, A)`` and timesteps ``(N,)`` of a few consecutive episodes, some shorter than ``m``."""
    lengths = [int(v) for v in rng.integers(1, m + 6, int(rng.integers(2, 6)))]
    lengths[int(rng.integers(len(lengths)))] = int(rng.integers(1, m + 1))  # one episode shorter than the branches
    timesteps = np.concatenate([np.arange(k) for k in lengths]).astype(np.int32)
    actions = rng.uniform(-1, 1, (len(timesteps), action_dim)).astype(np.float32)
    return actions, timesteps


@_hidden
def _branch_targets(actions: np.ndarray, timesteps: np.ndarray, m: int, lag: int = 0, zero_before: bool = True,
                    sign: float = 1.0) -> np.ndarray:
    """``[n, i - 1] = a_t - a_(t-i)``; the keyword arguments give the likely slips, for the messages."""
    out = np.zeros((len(actions), m, actions.shape[1]))
    for n in range(len(actions)):
        for i in range(1, m + 1):
            back = i + lag
            if timesteps[n] >= back or not zero_before:  # the slip wraps as np.roll does, however far back
                earlier = actions[(n - back) % len(actions)]
            else:
                earlier = np.zeros(actions.shape[1])
            out[n, i - 1] = sign * (actions[n] - earlier)
    return out


def check_branch_targets(my_branch_targets: Callable, namespace: dict | None = None, n: int = 6) -> None:
    """Exercise 07·2: ``(N, m, A)`` targets, branch ``i`` predicting ``a_t - a_(t-i)``, zero before an episode."""
    rng = new_rng()
    for m, dim in zip(sizes(rng, 1, 5, n), sizes(rng, 1, 3, n)):
        actions, timesteps = _random_episodes(rng, m, dim)
        given = actions.copy(), timesteps.copy()
        with forbidden((ResidualActionPrediction, "memory_targets"), (ResidualActionPrediction, "prepare"),
                       ("copycat_lite.methods.keyframe", "previous_actions"),
                       step="the residual branches' targets", namespace=namespace):
            out = my_branch_targets(*given, m)
        expect(np.array_equal(given[0], actions) and np.array_equal(given[1], timesteps),
               "an input was changed in place: leave the actions and the timesteps as they are")
        try:
            out = np.asarray(out.detach() if isinstance(out, torch.Tensor) else out, dtype=np.float64)
        except (TypeError, ValueError):
            fail(f"return an array of shape (N, m, A), not {type(out).__name__}")
        shape = (len(actions), m, dim)
        expect(out.shape == shape, f"for N = {len(actions)} rows, m = {m} branches and A = {dim} action dimensions "
                                   f"the targets have shape (N, m, A) = {shape}, yours {out.shape}: N, m and A change "
                                   "from case to case, so read them from the inputs")
        expected = _branch_targets(actions, timesteps, m)
        if np.allclose(out, expected, atol=1e-6):
            continue
        slips = {
            "the sign is the wrong way round: branch i predicts a_t - a_(t-i), the current action minus the earlier one":
                _branch_targets(actions, timesteps, m, sign=-1.0),
            "before an episode's first step a_(t-i) is 0: the rows of the previous episode (or the array's end) "
            "leak into the first steps of an episode": _branch_targets(actions, timesteps, m, zero_before=False),
            "off by one: branch i (index i - 1) reaches back i steps, a_t - a_(t-i), and branch 1 is a_t - a_(t-1)":
                _branch_targets(actions, timesteps, m, lag=1),
            "the branches are in reverse order: index i - 1 holds branch i, so index 0 is a_t - a_(t-1)":
                expected[:, ::-1],
        }
        for message, wrong in slips.items():
            expect(not np.allclose(out, wrong, atol=1e-6), message)
        first = timesteps == 0
        expect(np.allclose(out[first], np.repeat(actions[first, None], m, axis=1), atol=1e-6),
               "at an episode's first step every earlier action is 0, so every branch's target is a_t itself")
        for i in range(1, m + 1):
            expect(np.allclose(out[:, i - 1], expected[:, i - 1], atol=1e-6),
                   f"branch {i} (index {i - 1}) must be a_t - a_(t-{i}), with a_(t-{i}) = 0 where t - {i} < 0")
        fail("branch i must be a_t - a_(t-i), zero before the episode's start")
    passed(f"{n} random sets of episodes (m from 1 to 5 branches, 1 to 3 action dimensions, episodes shorter "
           "than m among them)")


# ---------------------------------------------------------------------------------------------
# Exercise 07·3: a verdict from seeds

MIN_SEEDS = 3  # fewer seeds of either side: no verdict


@_hidden
def _verdict(a, b, ddof: int = 1, standard_errors: float = 2.0, min_seeds: int = MIN_SEEDS) -> str:
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if min(len(a), len(b)) < min_seeds:
        return "n/a"
    spread = [np.sum((x - x.mean()) ** 2) / (len(x) - ddof) / len(x) for x in (a, b)]
    gap, se = a.mean() - b.mean(), float(np.sqrt(sum(spread)))
    return "yes" if gap > standard_errors * se else "no" if gap < -standard_errors * se else "unclear"


def _seed_case(rng: np.random.Generator, kind: str) -> tuple[np.ndarray, np.ndarray]:
    """Two arrays of seed values whose gap is ``z`` sample standard errors, ``z`` chosen for ``kind``."""
    na, nb = (int(v) for v in rng.integers(3, 8, 2))
    if kind == "few seeds of a":
        na = 2
    if kind == "few seeds of b":
        nb = 2
    if kind == "sample std":  # the gap is under 2 SE with sample stds, above it with population ones
        na = nb = int(rng.integers(3, 6))
    scale, centre = float(rng.choice([0.05, 1.0, 30.0, 500.0])), float(rng.uniform(-100, 100))
    a, b = rng.normal(centre, scale, na), rng.normal(centre, scale * rng.uniform(0.5, 2.0), nb)
    se = np.sqrt(a.var(ddof=1) / na + b.var(ddof=1) / nb)
    side = rng.choice([-1, 1])
    # near the threshold: a gap a hair over two standard errors, and one further over but under 2.3, is a verdict;
    # a hair under, and further under, is not. A threshold 0.01 or more from 2 (1.96, 2.02, 2.2, ...) fails on one
    # of the hairs, every run
    z = {"yes": rng.uniform(2.3, 6.0), "no": -rng.uniform(2.3, 6.0), "unclear": rng.uniform(-1.6, 1.6),
         "sample std": side * rng.uniform(1.9, 1.97), "one SE": side * rng.uniform(1.2, 1.8),
         "a hair over two": side * rng.uniform(2.001, 2.01), "just over two": side * rng.uniform(2.01, 2.299),
         "a hair under two": side * rng.uniform(1.99, 1.999), "just under two": side * rng.uniform(1.7, 1.99),
         }.get(kind, side * rng.uniform(4.0, 8.0))  # few seeds: far apart, but no verdict
    a = a - a.mean() + b.mean() + z * se
    return a, b


NEAR_TWO = ("a hair over two", "just over two", "a hair under two", "just under two")
KINDS = ("yes", "no", "unclear", "sample std", "one SE", *NEAR_TWO, "few seeds of a", "few seeds of b")


def check_verdict(my_verdict: Callable, namespace: dict | None = None, n: int = 16) -> None:
    """Exercise 07·3: "yes", "no", "unclear" or "n/a" from two arrays of seed values, at two standard errors."""
    rng = new_rng()
    kinds = list(KINDS) + [str(k) for k in rng.choice(KINDS, max(n - len(KINDS), 0))]
    rng.shuffle(kinds)
    answers = []  # (kind, a, b, the student's verdict)
    for kind in kinds:
        a, b = _seed_case(rng, kind)
        as_list = bool(rng.integers(2))
        given = (list(a), list(b)) if as_list else (a.copy(), b.copy())
        with forbidden(("copycat_lite.reports.verdicts", "two_sample_verdict"),
                       step="the verdict", namespace=namespace):
            out = my_verdict(*given)
        expect(out in ("yes", "no", "unclear", "n/a"),
               f"return one of the strings 'yes', 'no', 'unclear', 'n/a', not {out!r}")
        answers.append((kind, a, b, out))
    wrong = [(kind, a, b, out) for kind, a, b, out in answers if out != _verdict(a, b)]
    if wrong:
        # the message names the slip that explains every answer, not only the first wrong one: near two standard
        # errors a looser threshold and population standard deviations can give the same verdict on one case
        kind, a, b, out = wrong[0]
        expected = _verdict(a, b)
        sizes_text = f"this case has {len(a)} seeds of a and {len(b)} of b"
        if expected == "n/a":
            fail(f"with fewer than three seeds of either side there is no verdict ({sizes_text}): return 'n/a'")
        expect(out != "n/a", f"{sizes_text}: three or more of each are enough for a verdict")
        expect({out, expected} != {"yes", "no"}, "the verdict is the wrong way round: 'yes' when mean(a) - mean(b) "
                                                 "is above two standard errors, 'no' when below minus two")
        def fits(**slip):  # every answer is the verdict with this slip
            return all(out == _verdict(a, b, **slip) for _, a, b, out in answers)
        population, one = fits(ddof=0), fits(standard_errors=1.0)
        expect(not fits(ddof=0, standard_errors=1.0), "the threshold is two standard errors, each from sample "
                                                      "standard deviations (n - 1 in the denominator)")
        expect(not one, "the threshold is two standard errors, not one")
        # a threshold near 2 but not 2 (1.96, 2.2, ...); near two standard errors it can give the same verdicts
        # as population standard deviations, and then the message names both
        threshold = any(fits(standard_errors=float(t)) for t in np.arange(1.8, 2.205, 0.005) if abs(t - 2) > 1e-9)
        exactly = ("the threshold is two standard errors exactly: compare mean(a) - mean(b) with 2 * SE itself, not "
                   "a rounder or safer number (a gap a little over 2 SE is a verdict, 'yes' or 'no'; a little under "
                   "is 'unclear')")
        sample = ("the standard deviations must be sample ones, with n - 1 in the denominator (np.var's ddof=1), "
                  "not the population's n")
        expect(not (population and threshold), f"near two standard errors your verdicts are off: {exactly}; and {sample}")
        expect(not population, sample)
        expect(not threshold, exactly)
        fail("compare mean(a) - mean(b) with plus and minus 2 * sqrt(s_a^2 / n_a + s_b^2 / n_b), s the sample "
             "standard deviations")
    passed(f"{len(kinds)} random pairs of seed arrays (3 to 7 seeds, gaps drawn around the two standard errors, "
           "some a hair either side of them, some sides with two seeds only)")

