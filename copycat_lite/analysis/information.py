"""Information measures with explicit units, and Theorem 1's bound as a number.

Everything here is taught in ``notebooks/02_mutual_information_bound.ipynb``.

Four groups of functions:

* **exact, discrete** - :func:`entropy`, :func:`conditional_entropy`,
  :func:`mutual_information`, :func:`conditional_mutual_information` of a joint
  probability array with one axis per variable, and :func:`residual_joint`, which
  turns the joint of ``(m, a_{t-1}, a_t)`` into that of ``(m, a_{t-1}, r_t)``;
  :func:`theorem1_terms` evaluates every line of the paper's proof on such a joint.
* **exact, jointly Gaussian** - :func:`gaussian_entropy`,
  :func:`gaussian_conditional_entropy`, :func:`gaussian_mutual_information` from a
  covariance matrix and index sets, :func:`gaussian_mi_from_correlation`, and
  :func:`gaussian_copycat_covariance`, a linear-Gaussian copycat model.
* **estimates from samples** - :func:`knn_entropy` (Kozachenko-Leonenko),
  :func:`ksg_mutual_information` (Kraskov-Stoegbauer-Grassberger, algorithm 1),
  :func:`knn_conditional_entropy`, :func:`estimate_mutual_information` (which can
  also call scikit-learn's ``mutual_info_regression``), and :func:`empirical_joint`
  (plug-in counts of discrete samples).
* **Theorem 1 from a trained model** - :func:`mse_entropy_upper_bound`,
  :func:`residual_entropy_upper_bound`, :func:`grid_gaussian_cross_entropy` and
  :func:`theorem1_bound`, which returns a :class:`Theorem1Bound` saying which of
  its numbers is an estimate and which a bound.

Units: every function takes ``units="nats"`` (natural logarithm, the default, and
what scikit-learn returns) or ``units="bits"`` (base-2). ``1 bit = ln 2 nats``.
Differential entropies (continuous variables) can be negative; mutual
informations never are (estimates can be, by estimation error).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np
from scipy.spatial import KDTree
from scipy.special import digamma, gammaln, log_ndtr

UNITS = {"nats": 1.0, "bits": 1.0 / math.log(2.0)}  # multiply a value in nats by this
DEFAULT_ATOL = 1e-6

AxesLike = int | Sequence[int]


# -- units and validation ------------------------------------------------------

def _unit_scale(units: str) -> float:
    try:
        return UNITS[units]
    except (KeyError, TypeError):
        raise ValueError(f"units must be one of {sorted(UNITS)}, got {units!r}") from None


def convert_units(value: float, from_units: str = "nats", to_units: str = "bits") -> float:
    """``value`` measured in ``from_units``, expressed in ``to_units`` (``"nats"`` or ``"bits"``).

    Taught in ``notebooks/02_mutual_information_bound.ipynb``.
    """
    return float(value) / _unit_scale(from_units) * _unit_scale(to_units)


def validate_distribution(p, atol: float = DEFAULT_ATOL) -> np.ndarray:
    """``p`` as a float array if it is a probability array; a clear ``ValueError`` if not.

    A probability array has at least one axis, finite non-negative entries, and
    sums to 1 within ``atol``. Taught in ``notebooks/02_mutual_information_bound.ipynb``.
    """
    arr = np.asarray(p, dtype=float)
    if arr.ndim == 0 or arr.size == 0:
        raise ValueError(f"a joint distribution needs at least one axis and one entry, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("the distribution has non-finite entries (nan or inf)")
    if np.any(arr < 0):
        raise ValueError(f"probabilities must be non-negative; the smallest entry is {arr.min():.3g}")
    total = float(arr.sum())
    if abs(total - 1.0) > atol:
        raise ValueError(f"probabilities must sum to 1 (within {atol:g}); these sum to {total:.9g}")
    return arr


def _axes(ndim: int, axes: AxesLike | None, what: str, allow_empty: bool = False) -> tuple[int, ...]:
    if axes is None:
        return tuple(range(ndim))
    items = (axes,) if isinstance(axes, (int, np.integer)) else tuple(axes)
    out = []
    for a in items:
        if not isinstance(a, (int, np.integer)) or isinstance(a, bool):
            raise ValueError(f"{what} must be axis numbers (ints), got {a!r}")
        if not -ndim <= a < ndim:
            raise ValueError(f"{what} names axis {a}, but the distribution has {ndim} axes (0..{ndim - 1})")
        out.append(int(a) % ndim)
    if not out and not allow_empty:
        raise ValueError(f"{what} must name at least one axis")
    return tuple(sorted(set(out)))


def marginal(p, axes: AxesLike, atol: float = DEFAULT_ATOL) -> np.ndarray:
    """The marginal distribution of the variables on ``axes`` (kept in increasing axis order).

    Taught in ``notebooks/02_mutual_information_bound.ipynb``.
    """
    arr = validate_distribution(p, atol)
    keep = _axes(arr.ndim, axes, "axes")
    drop = tuple(a for a in range(arr.ndim) if a not in keep)
    return arr.sum(axis=drop)


# -- exact, discrete -----------------------------------------------------------

def _entropy_nats(arr: np.ndarray, keep: tuple[int, ...]) -> float:
    if not keep:
        return 0.0
    drop = tuple(a for a in range(arr.ndim) if a not in keep)
    q = arr.sum(axis=drop).ravel()
    q = q[q > 0]  # 0 log 0 = 0
    return float(-(q * np.log(q)).sum())


def entropy(p, axes: AxesLike | None = None, *, units: str = "nats", atol: float = DEFAULT_ATOL) -> float:
    """Shannon entropy ``H`` of the variables on ``axes`` (all axes: the joint entropy).

    ``p`` is a joint probability array, one axis per variable. ``entropy(p, (0, 1))``
    is ``H(X0, X1)``. Taught in ``notebooks/02_mutual_information_bound.ipynb``.
    """
    arr = validate_distribution(p, atol)
    return _entropy_nats(arr, _axes(arr.ndim, axes, "axes")) * _unit_scale(units)


def conditional_entropy(p, target: AxesLike, given: AxesLike = (), *, units: str = "nats",
                        atol: float = DEFAULT_ATOL) -> float:
    """``H(target | given) = H(target, given) - H(given)`` (the chain rule).

    Taught in ``notebooks/02_mutual_information_bound.ipynb``.
    """
    arr = validate_distribution(p, atol)
    t = _axes(arr.ndim, target, "target")
    g = _axes(arr.ndim, given, "given", allow_empty=True)
    both = tuple(sorted(set(t) | set(g)))
    return (_entropy_nats(arr, both) - _entropy_nats(arr, g)) * _unit_scale(units)


def mutual_information(p, x: AxesLike, y: AxesLike, *, units: str = "nats", atol: float = DEFAULT_ATOL) -> float:
    """``I(X; Y) = H(X) + H(Y) - H(X, Y)``; never negative (up to rounding, clipped at 0).

    Taught in ``notebooks/02_mutual_information_bound.ipynb``.
    """
    return conditional_mutual_information(p, x, y, (), units=units, atol=atol)


def conditional_mutual_information(p, x: AxesLike, y: AxesLike, given: AxesLike, *, units: str = "nats",
                                   atol: float = DEFAULT_ATOL) -> float:
    """``I(X; Y | Z) = H(X, Z) + H(Y, Z) - H(X, Y, Z) - H(Z)``; never negative (clipped at 0).

    Taught in ``notebooks/02_mutual_information_bound.ipynb``.
    """
    arr = validate_distribution(p, atol)
    xs = set(_axes(arr.ndim, x, "x"))
    ys = set(_axes(arr.ndim, y, "y"))
    zs = set(_axes(arr.ndim, given, "given", allow_empty=True))
    h = lambda s: _entropy_nats(arr, tuple(sorted(s)))  # noqa: E731
    value = h(xs | zs) + h(ys | zs) - h(xs | ys | zs) - h(zs)
    return max(value, 0.0) * _unit_scale(units)


def residual_joint(p, prev_values: Sequence[float], action_values: Sequence[float], prev_axis: int = 1,
                   action_axis: int = 2, decimals: int = 9, atol: float = DEFAULT_ATOL) -> tuple[np.ndarray, np.ndarray]:
    """From the joint of ``(..., a_{t-1}, ..., a_t, ...)`` to that of ``(..., a_{t-1}, ..., r_t, ...)``.

    ``r_t = a_t - a_{t-1}``. Given ``a_{t-1}``, the map ``a_t -> r_t`` is a bijection
    (a translation), so the new array holds the same probabilities, moved to the
    residual's value. The action axis is replaced by a residual axis whose values
    (returned as the second item, sorted) are every ``a - a'`` on the grid, rounded
    to ``decimals`` so that equal residuals from different pairs share one cell.
    Taught in ``notebooks/02_mutual_information_bound.ipynb``.
    """
    arr = validate_distribution(p, atol)
    prev_axis, action_axis = (_axes(arr.ndim, a, "axis")[0] for a in (prev_axis, action_axis))
    if prev_axis == action_axis:
        raise ValueError("prev_axis and action_axis must be different axes")
    prev_values = np.asarray(prev_values, float)
    action_values = np.asarray(action_values, float)
    if prev_values.shape != (arr.shape[prev_axis],) or action_values.shape != (arr.shape[action_axis],):
        raise ValueError(
            f"need one value per cell: prev axis has {arr.shape[prev_axis]} cells, {prev_values.shape} values given; "
            f"action axis has {arr.shape[action_axis]} cells, {action_values.shape} values given"
        )
    if len(np.unique(action_values)) != len(action_values) or len(np.unique(prev_values)) != len(prev_values):
        raise ValueError("action_values and prev_values must each be distinct (one value per cell)")
    diffs = np.round(action_values[None, :] - prev_values[:, None], decimals)  # (prev, action)
    residual_values, index = np.unique(diffs, return_inverse=True)
    index = index.reshape(diffs.shape)
    moved = np.moveaxis(arr, (prev_axis, action_axis), (-2, -1))  # (..., prev, action)
    out = np.zeros(moved.shape[:-1] + (len(residual_values),))
    for i in range(len(prev_values)):
        for k in range(len(action_values)):
            out[..., i, index[i, k]] += moved[..., i, k]
    return np.moveaxis(out, (-2, -1), (prev_axis, action_axis)), residual_values


@dataclass(frozen=True)
class Theorem1Terms:
    """Every term of the proof of Theorem 1 on a discrete joint of ``(m, a_{t-1}, a_t)``, exactly.

    Taught in ``notebooks/02_mutual_information_bound.ipynb``.
    """

    mi_memory_action_given_prev: float  # I(m; a_t | a_{t-1})
    mi_memory_residual_given_prev: float  # I(m; r_t | a_{t-1})
    entropy_residual_given_prev: float  # H(r_t | a_{t-1})
    entropy_residual_given_memory_prev: float  # H(r_t | m, a_{t-1})
    entropy_residual_given_memory: float  # H(r_t | m)
    units: str

    @property
    def lower_bound(self) -> float:
        """Theorem 1's bound ``H(r | a') - H(r | m)``."""
        return self.entropy_residual_given_prev - self.entropy_residual_given_memory

    @property
    def gap(self) -> float:
        """``I(m; a | a') - bound = H(r | m) - H(r | m, a') = I(r; a' | m) >= 0``: zero iff r is independent of a' given m."""
        return self.mi_memory_action_given_prev - self.lower_bound


def theorem1_terms(p, prev_values: Sequence[float], action_values: Sequence[float], *, units: str = "nats",
                   atol: float = DEFAULT_ATOL) -> Theorem1Terms:
    """The terms of Theorem 1 for a joint ``p[m, a_{t-1}, a_t]`` (three axes, in that order).

    Taught in ``notebooks/02_mutual_information_bound.ipynb``.
    """
    arr = validate_distribution(p, atol)
    if arr.ndim != 3:
        raise ValueError(f"expected a joint over (m, a_prev, a) with 3 axes, got {arr.ndim} axes")
    q, _ = residual_joint(arr, prev_values, action_values, prev_axis=1, action_axis=2, atol=atol)
    M, PREV, X = 0, 1, 2  # X is a_t in p and r_t in q
    return Theorem1Terms(
        mi_memory_action_given_prev=conditional_mutual_information(arr, M, X, PREV, units=units, atol=atol),
        mi_memory_residual_given_prev=conditional_mutual_information(q, M, X, PREV, units=units, atol=atol),
        entropy_residual_given_prev=conditional_entropy(q, X, PREV, units=units, atol=atol),
        entropy_residual_given_memory_prev=conditional_entropy(q, X, (M, PREV), units=units, atol=atol),
        entropy_residual_given_memory=conditional_entropy(q, X, M, units=units, atol=atol),
        units=units,
    )


# -- exact, jointly Gaussian ---------------------------------------------------

def _covariance(cov, atol: float = 1e-9) -> np.ndarray:
    c = np.atleast_2d(np.asarray(cov, dtype=float))
    if c.ndim != 2 or c.shape[0] != c.shape[1]:
        raise ValueError(f"a covariance must be a square matrix, got shape {c.shape}")
    if not np.all(np.isfinite(c)):
        raise ValueError("the covariance has non-finite entries")
    if not np.allclose(c, c.T, atol=atol, rtol=1e-7):
        raise ValueError("a covariance must be symmetric")
    return 0.5 * (c + c.T)


def _index(n: int, idx, what: str, allow_empty: bool = False) -> list[int]:
    items = [idx] if isinstance(idx, (int, np.integer)) else list(idx)
    for i in items:
        if not isinstance(i, (int, np.integer)) or isinstance(i, bool) or not -n <= i < n:
            raise ValueError(f"{what} must be indices in 0..{n - 1}, got {i!r}")
    out = sorted({int(i) % n for i in items})
    if not out and not allow_empty:
        raise ValueError(f"{what} must name at least one variable")
    return out


SINGULAR_RTOL = 1e-10  # an eigenvalue below this fraction of the largest counts as zero


def _logdet_pd(c: np.ndarray, what: str) -> float:
    eigenvalues = np.linalg.eigvalsh(c)
    if eigenvalues[0] <= SINGULAR_RTOL * max(eigenvalues[-1], 0.0) or eigenvalues[-1] <= 0:
        raise ValueError(
            f"{what} is not positive definite (smallest eigenvalue {eigenvalues[0]:.3g}); "
            "a singular Gaussian, such as (a_t, a_{t-1}, r_t) together, has differential entropy -inf"
        )
    return float(np.log(eigenvalues).sum())


def _conditional_cov(c: np.ndarray, t: list[int], g: list[int]) -> np.ndarray:
    ctt = c[np.ix_(t, t)]
    if not g:
        return ctt
    cgg = c[np.ix_(g, g)]
    _logdet_pd(cgg, f"the covariance of the conditioning variables {g}")
    ctg = c[np.ix_(t, g)]
    return ctt - ctg @ np.linalg.solve(cgg, ctg.T)


def gaussian_entropy(cov, *, units: str = "nats") -> float:
    """Differential entropy ``h(X) = 0.5 log det(2 pi e Sigma)`` of ``X ~ N(mu, Sigma)``.

    A scalar ``cov`` is a variance. Taught in ``notebooks/02_mutual_information_bound.ipynb``.
    """
    c = _covariance(cov)
    d = c.shape[0]
    return 0.5 * (d * math.log(2 * math.pi * math.e) + _logdet_pd(c, "the covariance")) * _unit_scale(units)


def gaussian_conditional_entropy(cov, target, given=(), *, units: str = "nats") -> float:
    """``h(X_target | X_given)`` for jointly Gaussian variables: the entropy of the Schur complement.

    ``cov`` is the joint covariance; ``target`` and ``given`` are disjoint index sets.
    The answer does not depend on the value conditioned on. Taught in
    ``notebooks/02_mutual_information_bound.ipynb``.
    """
    c = _covariance(cov)
    t = _index(c.shape[0], target, "target")
    g = _index(c.shape[0], given, "given", allow_empty=True)
    if set(t) & set(g):
        raise ValueError(f"target {t} and given {g} overlap: h(X | X) is -inf for continuous variables")
    return gaussian_entropy(_conditional_cov(c, t, g), units=units)


def gaussian_mutual_information(cov, x, y, given=(), *, units: str = "nats") -> float:
    """``I(X; Y | Z) = h(X | Z) - h(X | Y, Z)`` for jointly Gaussian variables (index sets into ``cov``).

    ``x``, ``y``, ``given`` must be disjoint (``I(X; X)`` is infinite for continuous X).
    Taught in ``notebooks/02_mutual_information_bound.ipynb``.
    """
    c = _covariance(cov)
    n = c.shape[0]
    xs, ys = _index(n, x, "x"), _index(n, y, "y")
    zs = _index(n, given, "given", allow_empty=True)
    if set(xs) & set(ys) or (set(xs) | set(ys)) & set(zs):
        raise ValueError(f"x {xs}, y {ys} and given {zs} must be disjoint index sets")
    value = gaussian_conditional_entropy(c, xs, zs) - gaussian_conditional_entropy(c, xs, ys + zs)
    return max(value, 0.0) * _unit_scale(units)


def gaussian_mi_from_correlation(rho: float, *, units: str = "nats") -> float:
    """``I(X; Y) = -0.5 log(1 - rho^2)`` for a bivariate Gaussian with correlation ``rho``.

    Taught in ``notebooks/02_mutual_information_bound.ipynb``.
    """
    rho = float(rho)
    if not -1.0 < rho < 1.0:
        raise ValueError(f"the correlation must lie strictly between -1 and 1, got {rho}")
    return -0.5 * math.log1p(-rho * rho) * _unit_scale(units)


COPYCAT_GAUSSIAN_VARIABLES = ("m", "a_prev", "a", "r")


def gaussian_copycat_covariance(rho: float, beta: float = 0.0, noise: float = 0.5) -> np.ndarray:
    """Covariance of ``(m, a_prev, a, r)`` in the linear-Gaussian copycat model.

    ``a_prev ~ N(0, 1)``, ``a = rho a_prev + sqrt(1 - rho^2) e``, ``r = a - a_prev`` and
    ``m = e + beta a_prev + noise n`` with ``e, n ~ N(0, 1)`` independent: ``rho`` is the
    smoothness of the actions (the copycat regime is ``rho -> 1``), the memory ``m``
    sees the innovation ``e`` through noise, plus ``beta`` times the previous action.
    The matrix is singular (``r = a - a_prev``): use index sets without all three of
    ``a_prev, a, r``. Taught in ``notebooks/02_mutual_information_bound.ipynb``.
    """
    rho, beta, noise = float(rho), float(beta), float(noise)
    if not -1.0 < rho < 1.0:
        raise ValueError(f"rho must lie strictly between -1 and 1, got {rho}")
    if not noise > 0:
        raise ValueError(f"noise must be positive, got {noise}")
    s = math.sqrt(1.0 - rho * rho)
    # rows: m, a_prev, a, r as linear functions of the independent (a_prev, e, n)
    mixing = np.array([[beta, 1.0, noise], [1.0, 0.0, 0.0], [rho, s, 0.0], [rho - 1.0, s, 0.0]])
    return mixing @ mixing.T


# -- estimates from samples ----------------------------------------------------

def _samples(x, what: str, min_rows: int = 2) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ValueError(f"{what} must be (N,) or (N, d) samples, got shape {arr.shape}")
    if len(arr) < min_rows:
        raise ValueError(f"{what} needs at least {min_rows} samples, got {len(arr)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} has non-finite values")
    return arr


def _check_k(k: int, n: int) -> int:
    if not isinstance(k, (int, np.integer)) or k < 1 or k >= n:
        raise ValueError(f"k must be an integer between 1 and N-1={n - 1}, got {k!r}")
    return int(k)


def _no_zero_distances(dist: np.ndarray, what: str) -> None:
    if np.any(dist <= 0):
        raise ValueError(
            f"{what} has repeated samples (a k-th neighbour at distance 0), so its differential entropy is -inf "
            "or the k-NN estimate is undefined. Continuous estimators need continuous data: for values with "
            "atoms (such as actions that often repeat exactly) quantise them and use discrete entropies "
            "(theorem1_bound(..., resolution=...)), or raise k."
        )


def knn_entropy(samples, k: int = 3, *, units: str = "nats") -> float:
    """Kozachenko-Leonenko estimate of the differential entropy ``h(X)`` from samples ``(N, d)``.

    ``h ~ psi(N) - psi(k) + log V_d + (d / N) sum_i log rho_i`` with ``rho_i`` the
    Euclidean distance from sample i to its k-th nearest neighbour and
    ``V_d = pi^(d/2) / Gamma(d/2 + 1)`` the volume of the unit ball. An *estimate*:
    consistent, but with no guaranteed sign of its error at finite N. Raises
    ``ValueError`` on repeated samples. Taught in ``notebooks/02_mutual_information_bound.ipynb``.
    """
    x = _samples(samples, "samples")
    n, d = x.shape
    k = _check_k(k, n)
    dist = KDTree(x).query(x, k=k + 1)[0][:, k]
    _no_zero_distances(dist, "samples")
    log_unit_ball = 0.5 * d * math.log(math.pi) - gammaln(0.5 * d + 1.0)
    h = digamma(n) - digamma(k) + log_unit_ball + d * float(np.mean(np.log(dist)))
    return float(h) * _unit_scale(units)


def ksg_mutual_information(x, y, k: int = 3, *, units: str = "nats") -> float:
    """Kraskov-Stoegbauer-Grassberger estimate of ``I(X; Y)`` (their algorithm 1, max-norm).

    ``I ~ psi(k) + psi(N) - mean(psi(n_x + 1) + psi(n_y + 1))`` where ``n_x(i)`` counts
    the samples whose x lies strictly closer to ``x_i`` than the k-th neighbour of
    ``(x_i, y_i)`` in the joint space. ``x`` and ``y`` may be multivariate. An
    estimate; it can come out slightly negative for independent variables (not clipped).
    Taught in ``notebooks/02_mutual_information_bound.ipynb``.
    """
    xs, ys = _samples(x, "x"), _samples(y, "y")
    if len(xs) != len(ys):
        raise ValueError(f"x and y need the same number of samples, got {len(xs)} and {len(ys)}")
    n = len(xs)
    k = _check_k(k, n)
    joint = np.hstack([xs, ys])
    eps = KDTree(joint).query(joint, k=k + 1, p=np.inf)[0][:, k]
    _no_zero_distances(eps, "the joint samples (x, y)")
    radius = np.nextafter(eps, 0)  # strictly closer than the k-th joint neighbour
    nx = KDTree(xs).query_ball_point(xs, radius, p=np.inf, return_length=True) - 1
    ny = KDTree(ys).query_ball_point(ys, radius, p=np.inf, return_length=True) - 1
    value = digamma(k) + digamma(n) - float(np.mean(digamma(nx + 1) + digamma(ny + 1)))
    return float(value) * _unit_scale(units)


def knn_conditional_entropy(x, given, k: int = 3, *, units: str = "nats") -> float:
    """Estimate of ``h(X | Y) = h(X) - I(X; Y)``: Kozachenko-Leonenko for ``h(X)``, KSG for ``I``.

    An *estimate*, not a bound in either direction. Taught in
    ``notebooks/02_mutual_information_bound.ipynb``.
    """
    return knn_entropy(x, k, units=units) - ksg_mutual_information(x, given, k, units=units)


def estimate_mutual_information(x, y, *, method: str = "ksg", k: int = 3, units: str = "nats",
                                random_state: int = 0) -> float:
    """Estimate ``I(X; Y)`` from samples with one of three estimators.

    * ``"ksg"`` - :func:`ksg_mutual_information` (multivariate x and y);
    * ``"sklearn"`` - scikit-learn's ``mutual_info_regression`` (also Kraskov-style
      k-NN, ``n_neighbors=k``; it returns nats, rescales x and y, adds a tiny jitter
      seeded by ``random_state`` and clips at 0); only for one-column x and y;
    * ``"gaussian"`` - the Gaussian closed form applied to the sample covariance:
      exact in the limit for Gaussian data, otherwise the MI of a Gaussian with the
      same covariance (not a bound on the true MI in general).

    Taught in ``notebooks/02_mutual_information_bound.ipynb``.
    """
    xs, ys = _samples(x, "x"), _samples(y, "y")
    if len(xs) != len(ys):
        raise ValueError(f"x and y need the same number of samples, got {len(xs)} and {len(ys)}")
    if method == "ksg":
        return ksg_mutual_information(xs, ys, k, units=units)
    if method == "sklearn":
        if xs.shape[1] != 1 or ys.shape[1] != 1:
            raise ValueError("method='sklearn' estimates I between one column and one target; use method='ksg' "
                             f"for multivariate variables (got x {xs.shape}, y {ys.shape})")
        from sklearn.feature_selection import mutual_info_regression

        nats = mutual_info_regression(xs, ys[:, 0], n_neighbors=_check_k(k, len(xs)), random_state=random_state)
        return float(nats[0]) * _unit_scale(units)
    if method == "gaussian":
        cov = np.cov(np.hstack([xs, ys]), rowvar=False)
        dx = xs.shape[1]
        return gaussian_mutual_information(cov, range(dx), range(dx, dx + ys.shape[1]), units=units)
    raise ValueError(f"method must be 'ksg', 'sklearn' or 'gaussian', got {method!r}")


def empirical_joint(*variables) -> tuple[np.ndarray, list[np.ndarray]]:
    """Plug-in joint distribution of discrete samples: one axis per variable.

    Each variable is ``(N,)`` or ``(N, d)`` (a row is one value). Returns the
    probability array (counts / N) and, per axis, the distinct values in axis order.
    Entropies of it are *plug-in* estimates, biased low. Taught in
    ``notebooks/02_mutual_information_bound.ipynb``.
    """
    if not variables:
        raise ValueError("empirical_joint needs at least one variable")
    arrays = [np.asarray(v) for v in variables]
    n = len(arrays[0])
    if n == 0 or any(len(a) != n for a in arrays):
        raise ValueError(f"every variable needs the same, non-zero number of samples, got {[len(a) for a in arrays]}")
    values, codes = [], []
    for a in arrays:
        uniq, inverse = np.unique(a.reshape(n, -1), axis=0, return_inverse=True)
        values.append(uniq[:, 0] if a.ndim == 1 else uniq)
        codes.append(inverse.reshape(-1))
    counts = np.zeros(tuple(len(v) for v in values))
    np.add.at(counts, tuple(codes), 1.0)
    return counts / n, values


# -- Theorem 1 from a trained model --------------------------------------------

def _resolution(resolution) -> float | None:
    if resolution is None:
        return None
    r = float(resolution)
    if not (r > 0 and math.isfinite(r)):
        raise ValueError(f"resolution must be a positive number, got {resolution!r}")
    return r


def mse_entropy_upper_bound(mse, *, resolution: float | None = None, units: str = "nats") -> float:
    """Upper bound on ``H(r | m)`` from a predictor's per-dimension mean squared error.

    For any predictor ``r_hat(m)``, ``h(r | m) = h(r - r_hat(m) | m) <= h(r - r_hat(m))
    <= sum_j 0.5 log(2 pi e MSE_j)`` (translation invariance, conditioning reduces
    entropy, subadditivity, Gaussian maximum entropy at a fixed second moment).
    With ``resolution`` ``D`` the bound is on the *discrete* entropy of the residual
    quantised to a grid of step D: ``H(r_D | m) = h(r_D + U | m) - d log D`` for U
    uniform on one cell, so ``MSE_j`` becomes ``MSE_j + D^2 / 12`` and ``d log D`` is
    subtracted. ``mse`` must then be measured against the quantised residual.
    A bound given the *true* expected MSE; a validation average estimates it.
    Taught in ``notebooks/02_mutual_information_bound.ipynb``.
    """
    m = np.atleast_1d(np.asarray(mse, dtype=float))
    if m.ndim != 1 or not np.all(np.isfinite(m)) or np.any(m < 0):
        raise ValueError(f"mse must be finite, non-negative, one value per action dimension; got {mse!r}")
    res = _resolution(resolution)
    if res is not None:
        m = m + res * res / 12.0
    if np.any(m <= 0):
        raise ValueError("an MSE of 0 bounds a continuous entropy by -inf; pass resolution= for quantised residuals")
    nats = float(np.sum(0.5 * np.log(2 * math.pi * math.e * m)))
    if res is not None:
        nats -= len(m) * math.log(res)
    return nats * _unit_scale(units)


def residual_entropy_upper_bound(errors, *, error_model: str = "gaussian", resolution: float | None = None,
                                 units: str = "nats") -> float:
    """Upper bound on ``H(r | m)`` from the errors ``e = r - r_hat(m)``, shape ``(N, d)``.

    * ``"gaussian"``: ``0.5 log det(2 pi e S)``, ``S = mean(e e^T)`` the error's second
      moment matrix (its diagonal is the per-dimension MSE; by Hadamard's inequality
      this is at most :func:`mse_entropy_upper_bound`).
    * ``"laplace"``: ``sum_j 1 + log(2 E|e_j|)``, the maximum entropy at a fixed mean
      absolute error; tighter than the Gaussian one for spiky errors (many near 0).

    With ``resolution`` D: the bound on the quantised residual's discrete entropy, via
    the same uniform dither as :func:`mse_entropy_upper_bound`. Both bounds hold for
    the true expected error; a validation average estimates it. For a bound on the
    grid that is usually tighter, see :func:`grid_gaussian_cross_entropy`. Taught in
    ``notebooks/02_mutual_information_bound.ipynb``.
    """
    e = _samples(errors, "errors", min_rows=1)
    d = e.shape[1]
    res = _resolution(resolution)
    if error_model == "gaussian":
        second = e.T @ e / len(e)
        if res is not None:
            second = second + np.eye(d) * res * res / 12.0
        nats = 0.5 * (d * math.log(2 * math.pi * math.e) + _logdet_pd(second, "the error second-moment matrix"))
    elif error_model == "laplace":
        a = np.abs(e)
        if res is not None:  # E|e + U| for U uniform on (-D/2, D/2)
            a = np.where(a >= res / 2, a, (a * a + res * res / 4) / res)
        mae = a.mean(axis=0)
        if np.any(mae <= 0):
            raise ValueError("a mean absolute error of 0 bounds a continuous entropy by -inf; pass resolution=")
        nats = float(np.sum(1.0 + np.log(2.0 * mae)))
    else:
        raise ValueError(f"error_model must be 'gaussian' or 'laplace', got {error_model!r}")
    if res is not None:
        nats -= d * math.log(res)
    return nats * _unit_scale(units)


def _log_normal_interval(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``log(Phi(hi) - Phi(lo))`` for ``lo < hi``, accurate far in either tail."""
    flip = lo > 0  # use the mirror image, where the difference of two small numbers is well conditioned
    lo, hi = np.where(flip, -hi, lo), np.where(flip, -lo, hi)
    log_hi, log_lo = log_ndtr(hi), log_ndtr(lo)
    return log_hi + np.log1p(-np.exp(log_lo - log_hi))


def grid_gaussian_cross_entropy(residual_on_grid, predicted_residual, scale, resolution: float, *,
                                units: str = "nats") -> float:
    """Cross-entropy of grid residuals under a Gaussian predictor, evaluated on the grid.

    The predictive pmf is ``q(r_D | m) = prod_j P(r_D,j - D/2 < X_j < r_D,j + D/2)``,
    ``X_j ~ N(r_hat_j(m), scale_j^2)``: the Gaussian whose maximum likelihood is the
    L2 loss, with the probability of each grid cell. For *any* fixed ``scale`` (pick
    it on training data, e.g. the root of the training MSE),
    ``E[-log q(r_D | m)] = H(r_D | m) + KL >= H(r_D | m)``, so the validation average
    estimates an upper bound on ``H(r_D | m)``. ``residual_on_grid`` holds values on
    the grid ``D * integer``. Taught in ``notebooks/02_mutual_information_bound.ipynb``.
    """
    r = _samples(residual_on_grid, "residual_on_grid", min_rows=1)
    pred = _samples(predicted_residual, "predicted_residual", min_rows=1)
    if r.shape != pred.shape:
        raise ValueError(f"residual_on_grid {r.shape} and predicted_residual {pred.shape} must have the same shape")
    res = _resolution(resolution)
    if res is None:
        raise ValueError("grid_gaussian_cross_entropy needs a resolution (the grid step)")
    sigma = np.broadcast_to(np.asarray(scale, dtype=float), (r.shape[1],))
    if not np.all(np.isfinite(sigma)) or np.any(sigma <= 0):
        raise ValueError(f"scale must be positive and finite, one value or one per dimension; got {scale!r}")
    log_q = _log_normal_interval((r - res / 2 - pred) / sigma, (r + res / 2 - pred) / sigma)
    return float(-np.mean(log_q.sum(axis=1))) * _unit_scale(units)


@dataclass(frozen=True)
class Theorem1Bound:
    """Theorem 1 as numbers: ``I(m; a_t | a_{t-1}) >= H(r | a_{t-1}) - H(r | m)``.

    Which term is what:

    * ``entropy_residual_given_prev`` - an **estimate** of ``H(r_t | a_{t-1})``
      (``entropy_estimator`` says which);
    * ``entropy_residual_given_memory_upper`` - an **upper bound** on ``H(r_t | m_t)``
      (``error_model`` says which), exact for the predictor's true expected error and
      estimated here by its validation error;
    * ``lower_bound`` - their difference: an estimate of a **lower bound** on
      ``I(m_t; a_t | a_{t-1})``. Negative means the bound says nothing (I >= 0 always).

    With ``resolution`` set, all three are about actions quantised to that grid
    (discrete Shannon entropies); without it, differential entropies.
    Taught in ``notebooks/02_mutual_information_bound.ipynb``.
    """

    entropy_residual_given_prev: float
    entropy_residual_given_memory_upper: float
    mse: tuple[float, ...]
    units: str
    resolution: float | None
    error_model: str
    entropy_estimator: str
    n_samples: int
    scale: tuple[float, ...] | None = None  # the Gaussian's standard deviation, for error_model="gaussian-grid"

    @property
    def lower_bound(self) -> float:
        return self.entropy_residual_given_prev - self.entropy_residual_given_memory_upper

    @property
    def informative(self) -> bool:
        """Whether the bound says more than ``I >= 0``."""
        return self.lower_bound > 0

    def to_units(self, units: str) -> "Theorem1Bound":
        convert = lambda v: convert_units(v, self.units, units)  # noqa: E731
        return replace(self, entropy_residual_given_prev=convert(self.entropy_residual_given_prev),
                       entropy_residual_given_memory_upper=convert(self.entropy_residual_given_memory_upper),
                       units=units)

    def summary(self) -> str:
        grid = f"actions quantised to {self.resolution:g}" if self.resolution else "differential entropies"
        return (
            f"H(r | a_prev)     ~ {self.entropy_residual_given_prev:7.3f} {self.units}  (estimate: {self.entropy_estimator})\n"
            f"H(r | m)         <= {self.entropy_residual_given_memory_upper:7.3f} {self.units}  "
            f"({self.error_model} bound; MSE {', '.join(f'{v:.3g}' for v in self.mse)})\n"
            f"I(m; a | a_prev) >= {self.lower_bound:7.3f} {self.units}  ({grid}; N = {self.n_samples})"
        )


def _quantise(values: np.ndarray, resolution: float) -> np.ndarray:
    return np.round(values / resolution).astype(np.int64)


ERROR_MODELS = ("gaussian", "laplace", "gaussian-grid")


def theorem1_bound(residual, prev_action, *, predicted_residual=None, mse=None, resolution: float | None = None,
                   error_model: str = "gaussian", scale=None, k: int = 3, units: str = "nats") -> Theorem1Bound:
    """Theorem 1's lower bound on ``I(m_t; a_t | a_{t-1})`` for a trained residual predictor.

    ``residual`` (r_t), ``prev_action`` (a_{t-1}) and ``predicted_residual``
    (``r_hat(m_t)``) are ``(N,)`` or ``(N, d)`` arrays on the same validation rows.
    Give either ``predicted_residual`` or the per-dimension validation ``mse``.

    ``H(r | a')`` is always an *estimate*:

    * ``resolution=None`` (continuous actions): :func:`knn_conditional_entropy`
      (no guaranteed sign of its error). Data with repeated values is refused: its
      differential entropy is -inf.
    * ``resolution=D``: actions are quantised, ``a_D = D round(a / D)`` for ``a_t`` and
      ``a_{t-1}``, and ``r_D = a_D - a'_D`` (still a bijection given ``a'_D``). ``H(r_D | a'_D)``
      is the plug-in estimate from counts, biased low, so it errs on the cautious
      side. Everything then bounds ``I(m; a_D | a'_D)``.

    ``H(r | m)`` is bounded by ``error_model``:

    * ``"gaussian"`` / ``"laplace"``: :func:`residual_entropy_upper_bound` of the errors
      (measured against ``r_D`` when quantised); from ``mse`` alone,
      :func:`mse_entropy_upper_bound`, with the errors against ``r_D`` bounded by
      Minkowski's inequality, ``sqrt(MSE_D) <= sqrt(MSE) + D``;
    * ``"gaussian-grid"`` (needs ``resolution`` and ``predicted_residual``):
      :func:`grid_gaussian_cross_entropy` with standard deviation ``scale``; pass one
      chosen on training data (default: the root of the validation MSE, a one-number
      fit on the data it is evaluated on, so very slightly optimistic).

    Taught in ``notebooks/02_mutual_information_bound.ipynb``.
    """
    r = _samples(residual, "residual")
    prev = _samples(prev_action, "prev_action")
    if r.shape != prev.shape:
        raise ValueError(f"residual and prev_action must have the same shape, got {r.shape} and {prev.shape}")
    if (predicted_residual is None) == (mse is None):
        raise ValueError("give exactly one of predicted_residual= (the predictor's outputs) or mse= (per dimension)")
    if error_model not in ERROR_MODELS:
        raise ValueError(f"error_model must be one of {ERROR_MODELS}, got {error_model!r}")
    if mse is not None and error_model != "gaussian":
        raise ValueError(f"error_model={error_model!r} needs predicted_residual=, not mse=")
    res = _resolution(resolution)
    if error_model == "gaussian-grid" and res is None:
        raise ValueError("error_model='gaussian-grid' needs a resolution= (the grid it evaluates the Gaussian on)")
    if scale is not None and error_model != "gaussian-grid":
        raise ValueError("scale= is only used by error_model='gaussian-grid'")
    n, d = r.shape
    if res is None:
        h_prev = knn_conditional_entropy(r, prev, k, units="nats")
        estimator = f"Kozachenko-Leonenko h(r) minus KSG I(r; a_prev), k={k}"
        target = r
    else:
        prev_q = _quantise(prev, res)
        r_q = _quantise(r + prev, res) - prev_q
        joint, _ = empirical_joint(r_q, prev_q)
        h_prev = conditional_entropy(joint, 0, 1)
        estimator = f"plug-in counts of actions quantised to {res:g}"
        target = r_q * res
    used_scale = None
    if predicted_residual is not None:
        pred = _samples(predicted_residual, "predicted_residual")
        if pred.shape != r.shape:
            raise ValueError(f"predicted_residual must have the residual's shape {r.shape}, got {pred.shape}")
        errors = target - pred
        mse_values = tuple(float(v) for v in np.mean(errors ** 2, axis=0))
        if error_model == "gaussian-grid":
            sigma = np.sqrt(mse_values) if scale is None else np.broadcast_to(np.asarray(scale, float), (d,))
            used_scale = tuple(float(v) for v in sigma)
            h_memory = grid_gaussian_cross_entropy(target, pred, sigma, res)
        else:
            h_memory = residual_entropy_upper_bound(errors, error_model=error_model, resolution=res)
    else:
        m = np.atleast_1d(np.asarray(mse, dtype=float))
        if m.shape != (d,):
            raise ValueError(f"mse needs one value per action dimension ({d}), got shape {m.shape}")
        if res is not None:
            m = (np.sqrt(m) + res) ** 2  # errors against r_D, by Minkowski's inequality
        mse_values = tuple(float(v) for v in m)
        h_memory = mse_entropy_upper_bound(m, resolution=res)
    scale_units = _unit_scale(units)
    return Theorem1Bound(
        entropy_residual_given_prev=h_prev * scale_units,
        entropy_residual_given_memory_upper=h_memory * scale_units,
        mse=mse_values,
        units=units,
        resolution=res,
        error_model=error_model,
        entropy_estimator=estimator,
        n_samples=n,
        scale=used_scale,
    )


__all__ = [
    "UNITS", "convert_units", "validate_distribution", "marginal",
    "entropy", "conditional_entropy", "mutual_information", "conditional_mutual_information",
    "residual_joint", "Theorem1Terms", "theorem1_terms",
    "gaussian_entropy", "gaussian_conditional_entropy", "gaussian_mutual_information", "gaussian_mi_from_correlation",
    "COPYCAT_GAUSSIAN_VARIABLES", "gaussian_copycat_covariance",
    "knn_entropy", "ksg_mutual_information", "knn_conditional_entropy", "estimate_mutual_information",
    "empirical_joint",
    "mse_entropy_upper_bound", "residual_entropy_upper_bound", "grid_gaussian_cross_entropy",
    "ERROR_MODELS", "Theorem1Bound", "theorem1_bound",
]
