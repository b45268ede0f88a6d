"""Lesson 02's checks (``notebooks/02_mutual_information_bound.ipynb``): the chain rule's terms, a tight and a
loose bound, the covariance of a memory that reads the previous action."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from .machinery import _hidden, expect, fail, forbidden, new_rng, passed, sizes

_INFO = "copycat_lite.analysis.information"


# ---------------------------------------------------------------------------------------------
# Exercise 02·1: the chain rule, numerically

@_hidden
def _h(p: np.ndarray, keep: tuple[int, ...]) -> float:
    """Shannon entropy (nats) of the variables on ``keep``, from the joint array ``p``."""
    drop = tuple(a for a in range(p.ndim) if a not in keep)
    q = np.asarray(p, np.float64).sum(axis=drop).ravel() if drop else np.asarray(p, np.float64).ravel()
    q = q[q > 0]
    return float(-np.sum(q * np.log(q)))


def _random_joint(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    p = rng.dirichlet(np.full(int(np.prod(shape)), float(rng.choice([0.3, 1.0, 3.0]))))
    p[rng.random(p.size) < 0.15] = 0.0  # some impossible cells
    if p.sum() == 0:
        p[0] = 1.0
    return (p / p.sum()).reshape(shape)


def check_chain_terms(chain_terms: Callable, namespace: dict | None = None, n: int = 6) -> None:
    """Exercise 02·1: ``[H(X0), H(X1 | X0), H(X2 | X0, X1)]`` of a joint over three variables."""
    rng = new_rng()
    for shape in zip(sizes(rng, 2, 5, n), sizes(rng, 2, 5, n), sizes(rng, 2, 5, n)):
        p = _random_joint(rng, shape)
        given = p.copy()
        with forbidden((_INFO, "conditional_entropy"), (_INFO, "mutual_information"),
                       (_INFO, "conditional_mutual_information"),
                       step="the chain rule's terms (from joint entropies alone)", namespace=namespace):
            out = chain_terms(given)
        expect(np.array_equal(given, p), "the joint was changed in place: leave p as it is")
        try:
            out = [float(v) for v in out]
        except (TypeError, ValueError):
            fail(f"return a list of three numbers, not {type(out).__name__}")
        expect(len(out) == 3, f"return three numbers, H(X0), H(X1 | X0), H(X2 | X0, X1); yours has {len(out)}")
        h0, h1, h2 = _h(p, (0,)), _h(p, (1,)), _h(p, (2,))
        h01, h02, h12, h012 = _h(p, (0, 1)), _h(p, (0, 2)), _h(p, (1, 2)), _h(p, (0, 1, 2))
        expected = [h0, h01 - h0, h012 - h01]
        if np.allclose(out, expected, rtol=0, atol=1e-9):
            continue
        expect(abs(out[0] - h0) < 1e-9, "the first term must be H(X0), the entropy of the first variable alone")
        for i, (mine, right, marginal, joint, wrong_given, what) in enumerate((
                (out[1], expected[1], h1, h01, (h01 - h1,), "H(X1 | X0) = H(X0, X1) - H(X0)"),
                (out[2], expected[2], h2, h012, (h012 - h12, h012 - h02),
                 "H(X2 | X0, X1) = H(X0, X1, X2) - H(X0, X1)")), start=2):
            if abs(mine - right) < 1e-9:
                continue
            expect(abs(mine - marginal) > 1e-9, f"term {i} is the entropy of one variable alone: it is conditional, "
                                                f"{what}")
            expect(abs(mine - joint) > 1e-9, f"term {i} is a joint entropy: subtract the entropy of what it is "
                                             f"conditioned on, {what}")
            expect(all(abs(mine - w) > 1e-9 for w in wrong_given),
                   f"term {i} is conditioned on the wrong variables: {what}")
            fail(f"term {i} must be {what}")
        fail("the terms must be H(X0), H(X1 | X0) and H(X2 | X0, X1)")
    passed(f"{n} random joints over three variables (2 to 5 values each): the terms, and their sum the joint entropy")


# ---------------------------------------------------------------------------------------------
# Exercise 02·2: a tight and a loose bound

@_hidden
def _theorem1(p: np.ndarray, prev_values: np.ndarray, action_values: np.ndarray) -> tuple[float, float]:
    """(the objective I(m; a | a'), the slack I(r; a' | m)) of a joint p[m, a', a], in nats (float64 arrays,
    as :func:`_valid_joint` returns them)."""
    # I(m; a | a') = H(m, a') + H(a, a') - H(m, a', a) - H(a')
    objective = _h(p, (0, 1)) + _h(p, (1, 2)) - _h(p, (0, 1, 2)) - _h(p, (1,))
    residuals = np.round(action_values[None, :] - prev_values[:, None], 9)
    values = np.unique(residuals)
    q = np.zeros((p.shape[0], p.shape[1], len(values)))
    for i in range(p.shape[1]):
        for j in range(p.shape[2]):
            q[:, i, np.searchsorted(values, residuals[i, j])] += p[:, i, j]
    # I(r; a' | m) = H(r, m) + H(a', m) - H(m, a', r) - H(m)
    slack = _h(q, (0, 2)) + _h(q, (0, 1)) - _h(q, (0, 1, 2)) - _h(q, (0,))
    return objective, slack


def _valid_joint(name: str, p, prev_values, action_values) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    try:
        p = np.asarray(p, np.float64)
        prev_values, action_values = np.asarray(prev_values, np.float64), np.asarray(action_values, np.float64)
    except (TypeError, ValueError):
        fail(f"({name}) the joint and its two grids must be arrays of numbers")
    expect(p.ndim == 3, f"({name}) the joint must have three axes, p[m, a_prev, a]; yours has {p.ndim}")
    expect(prev_values.ndim == 1 and len(prev_values) == p.shape[1],
           f"({name}) the grid of a_prev must have one value per index of axis 1 of the joint")
    expect(action_values.ndim == 1 and len(action_values) == p.shape[2],
           f"({name}) the grid of a_t must have one value per index of axis 2 of the joint")
    expect(len(np.unique(prev_values)) == len(prev_values) and len(np.unique(action_values)) == len(action_values),
           f"({name}) a grid holds each action value once")
    expect(np.all(np.isfinite(p)) and np.all(p >= 0), f"({name}) probabilities are never negative")
    expect(abs(p.sum() - 1.0) < 1e-9, f"({name}) the probabilities must add up to 1")
    return p, prev_values, action_values


def check_tight_and_loose(tight: tuple, loose: tuple) -> None:
    """Exercise 02·2: ``tight = (p, prev_values, action_values)`` with slack below 1e-9 and an objective of at
    least 0.5 nats; ``loose`` the same with a slack of at least 0.5 nats."""
    objective, slack = _theorem1(*_valid_joint("a", *tight))
    expect(slack < 1e-9, "(a) the bound is not tight: the residual still depends on a_prev once m is known")
    expect(objective >= 0.5, "(a) the objective I(m; a_t | a_prev) is below 0.5 nats: the memory must say more "
                             "about a_t than a_prev does")
    _, slack = _theorem1(*_valid_joint("b", *loose))
    expect(slack >= 0.5, "(b) the bound is loose by less than 0.5 nats: a_prev must say more about the residual "
                         "than the memory does")
    passed("(a) tight with an objective of at least 0.5 nats, (b) loose by at least 0.5 nats")


# ---------------------------------------------------------------------------------------------
# Exercise 02·3: the covariance of a memory with a second coordinate that reads a_prev

VARIABLES = ("m1", "m2", "a_prev", "a", "r")
_DEFINITIONS = {"m1": "m1 = e + sigma n", "m2": "m2 = a_prev + noise n2 (noise: the third argument)",
                "a_prev": "a_prev ~ N(0, 1)", "a": "a = rho a_prev + sqrt(1 - rho^2) e", "r": "r = a - a_prev"}


@_hidden
def _two_coordinate_covariance(rho: float, sigma: float, noise: float) -> np.ndarray:
    """Cov of (m1, m2, a', a, r), entry by entry (a' ~ N(0, 1), a = rho a' + s e, m1 = e + sigma n,
    m2 = a' + noise n2, r = a - a')."""
    s = math.sqrt(1 - rho * rho)
    c = np.zeros((5, 5))
    m1, m2, prev, a, r = range(5)
    c[m1, m1], c[m1, a], c[m1, r] = 1 + sigma ** 2, s, s
    c[m2, m2], c[m2, prev], c[m2, a], c[m2, r] = 1 + noise ** 2, 1.0, rho, rho - 1
    c[prev, prev], c[prev, a], c[prev, r] = 1.0, rho, rho - 1
    c[a, a], c[a, r] = 1.0, 1 - rho
    c[r, r] = 2 - 2 * rho
    return np.triu(c) + np.triu(c, 1).T


def _same_covariance(a: np.ndarray, b: np.ndarray, entrywise: bool = False):
    return (np.isclose if entrywise else np.allclose)(a, b, rtol=1e-9, atol=1e-12)


def check_two_coordinate_covariance(my_covariance: Callable, namespace: dict | None = None, n: int = 6) -> None:
    """Exercise 02·3: ``my_covariance(rho, sigma, noise)``, the 5x5 covariance of (m1, m2, a_prev, a, r)."""
    rng = new_rng()
    for _ in range(n):
        rho, sigma, noise = float(rng.uniform(-0.9, 0.97)), float(rng.uniform(0.1, 2.0)), float(rng.uniform(0.05, 1.0))
        with forbidden((_INFO, "gaussian_copycat_covariance"), step="the memory's covariance", namespace=namespace):
            out = my_covariance(rho, sigma, noise)
        try:
            out = np.asarray(out, np.float64)
        except (TypeError, ValueError):
            fail(f"return a 5x5 array, not {type(out).__name__}")
        expect(out.shape == (5, 5), f"the covariance of (m1, m2, a_prev, a, r) is 5x5; yours has shape {out.shape}")
        expect(np.allclose(out, out.T, atol=1e-12), "a covariance matrix is symmetric")
        expected = _two_coordinate_covariance(rho, sigma, noise)
        if _same_covariance(out, expected):
            continue
        reads_action = expected.copy()  # m2 = a_t + noise n2
        reads_action[1] = [expected[0, 3], 1 + noise ** 2, rho, 1.0, 1 - rho]
        reads_action[:, 1] = reads_action[1]
        expect(not _same_covariance(out, reads_action),
               "m2 reads the current action a_t: in this exercise it reads the previous one, m2 = a_prev + noise n2")
        for name, fixed in (("rho", (0.5, sigma, noise)), ("sigma", (rho, 0.5, noise)), ("noise", (rho, sigma, 0.1))):
            expect(not _same_covariance(out, _two_coordinate_covariance(*fixed)),
                   f"{name} is written in: it changes from case to case, so read it from the function's arguments")
        off = ~_same_covariance(out, expected, entrywise=True)
        wrong = [i for i in range(5) if off[i, i] or off[i].sum() > 1]  # a variable's own row, not one entry of it
        if not wrong or len(wrong) == 5:
            fail("the covariances are off: write each of m1, m2, a_prev, a, r as a combination of the independent "
                 "(a_prev, e, n, n2), with the function's rho, sigma and noise, and take mixing @ mixing.T")
        fail(f"the entries of {', '.join(VARIABLES[i] for i in wrong)} are wrong (rows and columns "
             f"{', '.join(str(i) for i in wrong)}): " + "; ".join(_DEFINITIONS[VARIABLES[i]] for i in wrong)
             + ". rho, sigma and noise change from case to case: read them from the arguments")
    passed(f"{n} random (rho, sigma, noise): the covariance of (m1, m2, a_prev, a, r)")
