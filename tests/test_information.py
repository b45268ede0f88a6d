"""Tests of copycat_lite.information: identities on random discrete joints, Theorem 1's steps,
Gaussian closed forms, the sample estimators against closed forms, and the bounds from a predictor."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from copycat_lite.analysis import information as info

# a local setting (not a global profile, which would change other test files too): keeps the file at a few seconds
few_examples = settings(max_examples=40, deadline=None)

TOL = 1e-9


# -- strategies ----------------------------------------------------------------

@st.composite
def joints(draw, min_axes=2, max_axes=3, max_size=4):
    """A random joint probability array: a few axes of a few cells, some cells exactly zero."""
    shape = tuple(draw(st.lists(st.integers(1, max_size), min_size=min_axes, max_size=max_axes)))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    p = rng.dirichlet(np.full(int(np.prod(shape)), draw(st.sampled_from([0.3, 1.0, 5.0]))))
    if draw(st.booleans()):  # sparsity: 0 log 0 must be 0
        p = np.where(rng.random(p.shape) < 0.3, 0.0, p)
        if p.sum() == 0:
            p[rng.integers(p.size)] = 1.0
        p = p / p.sum()
    return p.reshape(shape)


@st.composite
def copycat_joints(draw):
    """A joint p[m, a_prev, a] with integer-valued actions on random distinct grids."""
    sizes = (draw(st.integers(1, 3)), draw(st.integers(1, 4)), draw(st.integers(1, 4)))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    p = rng.dirichlet(np.ones(int(np.prod(sizes)))).reshape(sizes)
    prev_values = np.sort(rng.choice(np.arange(-4, 5), sizes[1], replace=False)).astype(float)
    action_values = np.sort(rng.choice(np.arange(-4, 5), sizes[2], replace=False)).astype(float)
    return p, prev_values, action_values


@st.composite
def covariances(draw, dim=3):
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    a = rng.normal(size=(dim, dim))
    return a @ a.T + 0.1 * np.eye(dim)


# -- discrete identities -------------------------------------------------------

@few_examples
@given(joints(min_axes=2, max_axes=2))
def test_chain_rule_two_variables(p):
    assert info.entropy(p) == pytest.approx(info.entropy(p, 0) + info.conditional_entropy(p, 1, 0), abs=TOL)


@few_examples
@given(joints(min_axes=3, max_axes=4))
def test_chain_rule_many_variables(p):
    total = sum(info.conditional_entropy(p, i, tuple(range(i))) for i in range(p.ndim))
    assert info.entropy(p) == pytest.approx(total, abs=TOL)


@few_examples
@given(joints(min_axes=2, max_axes=2))
def test_mutual_information_is_entropy_reduction_and_non_negative(p):
    mi = info.mutual_information(p, 0, 1)
    assert mi >= 0
    assert mi == pytest.approx(info.entropy(p, 0) - info.conditional_entropy(p, 0, 1), abs=TOL)
    assert mi == pytest.approx(info.entropy(p, 1) - info.conditional_entropy(p, 1, 0), abs=TOL)
    assert mi <= min(info.entropy(p, 0), info.entropy(p, 1)) + TOL


@few_examples
@given(joints(min_axes=2, max_axes=2))
def test_product_distribution_has_zero_mutual_information(p):
    product = np.outer(p.sum(axis=1), p.sum(axis=0))
    assert info.mutual_information(product, 0, 1) == pytest.approx(0.0, abs=TOL)


@few_examples
@given(joints(min_axes=3, max_axes=3))
def test_conditional_mutual_information_identities(p):
    cmi = info.conditional_mutual_information(p, 0, 1, 2)
    assert cmi >= 0
    assert cmi == pytest.approx(info.conditional_entropy(p, 0, 2) - info.conditional_entropy(p, 0, (1, 2)), abs=TOL)
    assert cmi == pytest.approx(info.conditional_mutual_information(p, 1, 0, 2), abs=TOL)  # symmetric
    # chain rule for mutual information: I(X; Y, Z) = I(X; Z) + I(X; Y | Z)
    assert info.mutual_information(p, 0, (1, 2)) == pytest.approx(info.mutual_information(p, 0, 2) + cmi, abs=TOL)


@few_examples
@given(joints(min_axes=2, max_axes=3))
def test_conditioning_never_increases_entropy(p):
    assert info.conditional_entropy(p, 0, tuple(range(1, p.ndim))) <= info.conditional_entropy(p, 0, 1) + TOL
    assert info.conditional_entropy(p, 0, 1) <= info.entropy(p, 0) + TOL


def test_self_information_is_entropy():
    p = np.array([[0.5, 0.0], [0.0, 0.5]])
    assert info.mutual_information(p, 0, 0) == pytest.approx(math.log(2))
    assert info.conditional_entropy(p, 0, 0) == 0.0


# -- Theorem 1, step by step -------------------------------------------------

@few_examples
@given(copycat_joints())
def test_theorem1_steps(joint):
    p, prev_values, action_values = joint
    q, residual_values = info.residual_joint(p, prev_values, action_values)  # q[m, a_prev, r]
    M, PREV, R = 0, 1, 2
    # the bijection a <-> r given a_prev moves probability, it does not change it
    assert q.sum() == pytest.approx(1.0)
    assert info.entropy(q, (PREV, R)) == pytest.approx(info.entropy(p, (1, 2)), abs=TOL)
    assert info.entropy(q) == pytest.approx(info.entropy(p), abs=TOL)
    lhs = info.conditional_mutual_information(p, 0, 2, 1)  # I(m; a | a_prev)
    # line 1: I(m; a | a') = I(m; r | a')
    line1 = info.conditional_mutual_information(q, M, R, PREV)
    # line 2 (the paper's): H(m | a') + H(r | a') - H(m, r | a')
    line2 = (info.conditional_entropy(q, M, PREV) + info.conditional_entropy(q, R, PREV)
             - info.conditional_entropy(q, (M, R), PREV))
    # line 3: H(r | a') - H(r | m, a')
    line3 = info.conditional_entropy(q, R, PREV) - info.conditional_entropy(q, R, (M, PREV))
    bound = info.conditional_entropy(q, R, PREV) - info.conditional_entropy(q, R, M)
    assert lhs == pytest.approx(line1, abs=TOL)
    assert line1 == pytest.approx(line2, abs=TOL)
    assert line2 == pytest.approx(line3, abs=TOL)
    assert line3 >= bound - TOL
    terms = info.theorem1_terms(p, prev_values, action_values)
    assert terms.mi_memory_action_given_prev == pytest.approx(lhs, abs=TOL)
    assert terms.lower_bound == pytest.approx(bound, abs=TOL)
    # the slack is exactly what a_prev still says about r once m is known
    assert terms.gap == pytest.approx(info.conditional_mutual_information(q, R, PREV, M), abs=TOL)
    assert np.all(np.diff(residual_values) > 0)


@few_examples
@given(st.integers(0, 2**32 - 1))
def test_theorem1_is_tight_when_residual_ignores_prev_given_memory(seed):
    rng = np.random.default_rng(seed)
    n_m, prev_values, residual_values = 3, np.array([-1.0, 0.0, 2.0]), np.array([-1.0, 0.0, 1.0])
    p_m = rng.dirichlet(np.ones(n_m))
    p_prev_given_m = rng.dirichlet(np.ones(3), size=n_m)
    p_r_given_m = rng.dirichlet(np.ones(3), size=n_m)
    action_values = np.unique(prev_values[:, None] + residual_values[None, :])
    p = np.zeros((n_m, 3, len(action_values)))
    for m in range(n_m):
        for i, a_prev in enumerate(prev_values):
            for j, r in enumerate(residual_values):
                k = int(np.flatnonzero(action_values == a_prev + r)[0])
                p[m, i, k] += p_m[m] * p_prev_given_m[m, i] * p_r_given_m[m, j]  # r independent of a_prev given m
    terms = info.theorem1_terms(p, prev_values, action_values)
    assert terms.gap == pytest.approx(0.0, abs=1e-9)
    assert terms.mi_memory_action_given_prev == pytest.approx(terms.lower_bound, abs=1e-9)


def test_residual_joint_rejects_mismatched_values():
    p = np.full((2, 2, 2), 1 / 8)
    with pytest.raises(ValueError, match="one value per cell"):
        info.residual_joint(p, [0.0, 1.0, 2.0], [0.0, 1.0])
    with pytest.raises(ValueError, match="distinct"):
        info.residual_joint(p, [0.0, 0.0], [0.0, 1.0])
    with pytest.raises(ValueError, match="different axes"):
        info.residual_joint(p, [0.0, 1.0], [0.0, 1.0], prev_axis=1, action_axis=1)


# -- units -----------------------------------------------------------------------

@few_examples
@given(joints(min_axes=2, max_axes=3))
def test_bits_and_nats(p):
    nats = info.entropy(p)
    bits = info.entropy(p, units="bits")
    assert bits * math.log(2) == pytest.approx(nats, abs=TOL)
    assert info.convert_units(nats, "nats", "bits") == pytest.approx(bits, abs=TOL)
    assert info.convert_units(bits, "bits", "nats") == pytest.approx(nats, abs=TOL)
    mi_bits = info.mutual_information(p, 0, 1, units="bits")
    assert mi_bits == pytest.approx(info.mutual_information(p, 0, 1) / math.log(2), abs=TOL)


@pytest.mark.parametrize("k", [1, 2, 3])
def test_uniform_distribution_has_k_bits(k):
    p = np.full((2,) * k, 1 / 2**k)
    assert info.entropy(p, units="bits") == pytest.approx(k)
    assert info.gaussian_mi_from_correlation(0.6, units="bits") == pytest.approx(-0.5 * math.log2(1 - 0.36))


# -- Gaussian closed forms ---------------------------------------------------

@pytest.mark.parametrize("rho", [-0.9, -0.3, 0.0, 0.5, 0.99])
def test_bivariate_gaussian_mutual_information(rho):
    cov = np.array([[2.0, rho * math.sqrt(2.0 * 0.5)], [rho * math.sqrt(2.0 * 0.5), 0.5]])
    expected = -0.5 * math.log(1 - rho**2)
    assert info.gaussian_mi_from_correlation(rho) == pytest.approx(expected)
    assert info.gaussian_mutual_information(cov, 0, 1) == pytest.approx(expected, abs=1e-12)


def test_univariate_gaussian_entropy():
    assert info.gaussian_entropy(4.0) == pytest.approx(0.5 * math.log(2 * math.pi * math.e * 4.0))
    assert info.gaussian_entropy(np.eye(3) * 4.0) == pytest.approx(3 * 0.5 * math.log(2 * math.pi * math.e * 4.0))


@few_examples
@given(covariances(dim=3))
def test_gaussian_chain_rule_and_conditional_mi(cov):
    h = info.gaussian_entropy
    assert h(cov) == pytest.approx(h(cov[:1, :1]) + info.gaussian_conditional_entropy(cov, [1, 2], [0]), abs=1e-9)
    cmi = info.gaussian_mutual_information(cov, 0, 1, [2])
    assert cmi >= 0
    assert cmi == pytest.approx(
        info.gaussian_conditional_entropy(cov, 0, [2]) - info.gaussian_conditional_entropy(cov, 0, [1, 2]), abs=1e-9
    )
    assert cmi == pytest.approx(info.gaussian_mutual_information(cov, 1, 0, [2]), abs=1e-9)


def test_gaussian_matches_the_discrete_definition_on_a_fine_grid():
    """Quantise a bivariate Gaussian finely: the discrete I tends to the continuous I, H(X_D) + log D to h(X)."""
    rho, step = 0.6, 0.04
    grid = np.arange(-7, 7 + step / 2, step)
    x, y = np.meshgrid(grid, grid, indexing="ij")
    density = np.exp(-(x**2 - 2 * rho * x * y + y**2) / (2 * (1 - rho**2)))
    p = density / density.sum()
    assert info.mutual_information(p, 0, 1) == pytest.approx(info.gaussian_mi_from_correlation(rho), abs=1e-3)
    assert info.entropy(p, 0) + math.log(step) == pytest.approx(info.gaussian_entropy(1.0), abs=1e-3)


@pytest.mark.parametrize("rho,beta", [(0.0, 0.0), (0.7, 0.0), (0.95, 1.0)])
def test_theorem1_steps_for_gaussians(rho, beta):
    cov = info.gaussian_copycat_covariance(rho, beta, noise=0.5)
    M, PREV, A, R = 0, 1, 2, 3
    lhs = info.gaussian_mutual_information(cov, M, A, [PREV])
    assert lhs == pytest.approx(0.5 * math.log(1 + 1 / 0.25))  # the innovation e seen through noise
    assert info.gaussian_mutual_information(cov, M, R, [PREV]) == pytest.approx(lhs)
    h_r_prev = info.gaussian_conditional_entropy(cov, R, [PREV])
    assert h_r_prev - info.gaussian_conditional_entropy(cov, R, [M, PREV]) == pytest.approx(lhs)
    assert lhs >= h_r_prev - info.gaussian_conditional_entropy(cov, R, [M]) - 1e-12
    with pytest.raises(ValueError, match="positive definite"):
        info.gaussian_entropy(cov[1:, 1:])  # r = a - a_prev: singular


# -- sample estimators against closed forms -----------------------------------

@pytest.fixture(scope="module")
def gaussian_samples():
    rho = 0.7
    cov = np.array([[1.0, rho], [rho, 1.0]])
    return cov, np.random.default_rng(12345).multivariate_normal([0.0, 0.0], cov, size=1500)


def test_ksg_and_sklearn_agree_with_closed_form(gaussian_samples):
    """Within 0.06 nats at N=1500 (KSG's error here is a few hundredths of a nat)."""
    cov, xy = gaussian_samples
    true = info.gaussian_mutual_information(cov, 0, 1)
    for method in ("ksg", "sklearn", "gaussian"):
        assert info.estimate_mutual_information(xy[:, 0], xy[:, 1], method=method) == pytest.approx(true, abs=0.06)
    bits = info.estimate_mutual_information(xy[:, 0], xy[:, 1], units="bits")
    assert bits == pytest.approx(info.ksg_mutual_information(xy[:, 0], xy[:, 1]) / math.log(2))


def test_ksg_is_near_zero_for_independent_samples():
    rng = np.random.default_rng(7)
    assert abs(info.ksg_mutual_information(rng.normal(size=1000), rng.normal(size=(1000, 2)))) < 0.05


def test_knn_entropy_agrees_with_closed_form(gaussian_samples):
    """Kozachenko-Leonenko within 0.08 nats in one and two dimensions at N=1500."""
    cov, xy = gaussian_samples
    assert info.knn_entropy(xy[:, :1]) == pytest.approx(info.gaussian_entropy(cov[:1, :1]), abs=0.08)
    assert info.knn_entropy(xy) == pytest.approx(info.gaussian_entropy(cov), abs=0.08)
    scaled = info.knn_entropy(3.0 * xy[:, 0])  # h(cX) = h(X) + log |c|
    assert scaled == pytest.approx(info.knn_entropy(xy[:, 0]) + math.log(3.0), abs=1e-9)
    assert info.knn_conditional_entropy(xy[:, 0], xy[:, 1]) == pytest.approx(
        info.gaussian_conditional_entropy(cov, 0, [1]), abs=0.1
    )


# -- the bound from a trained predictor ---------------------------------------

def test_theorem1_bound_continuous_matches_gaussian_closed_form():
    """Linear-Gaussian copycat model, predictor = E[r | m]: the bound is estimated within 0.1 nats."""
    rho, beta, noise = 0.8, 0.0, 0.5
    cov = info.gaussian_copycat_covariance(rho, beta, noise)
    samples = np.random.default_rng(3).multivariate_normal(np.zeros(4), cov, size=2000)
    m, prev, r = samples[:, 0], samples[:, 1], samples[:, 3]
    predicted = cov[3, 0] / cov[0, 0] * m  # the best predictor of r from m
    bound = info.theorem1_bound(r, prev, predicted_residual=predicted)
    true_h_r_prev = info.gaussian_conditional_entropy(cov, 3, [1])
    true_h_r_m = info.gaussian_conditional_entropy(cov, 3, [0])
    assert bound.entropy_residual_given_prev == pytest.approx(true_h_r_prev, abs=0.1)
    assert bound.entropy_residual_given_memory_upper == pytest.approx(true_h_r_m, abs=0.05)  # Gaussian: tight
    assert bound.lower_bound == pytest.approx(true_h_r_prev - true_h_r_m, abs=0.1)
    assert bound.lower_bound <= info.gaussian_mutual_information(cov, 0, 2, [1])
    from_mse = info.theorem1_bound(r, prev, mse=[np.mean((r - predicted) ** 2)])
    assert from_mse.entropy_residual_given_memory_upper == pytest.approx(bound.entropy_residual_given_memory_upper)
    assert bound.to_units("bits").lower_bound == pytest.approx(bound.lower_bound / math.log(2))
    assert "estimate" in bound.summary() and bound.units == "nats"


@st.composite
def quantised_data(draw):
    """Discrete memory m, a residual on a grid that depends on m, and an arbitrary predictor f(m)."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n, n_m = draw(st.integers(20, 200)), draw(st.integers(1, 4))
    step = draw(st.sampled_from([0.05, 0.1, 0.25]))
    m = rng.integers(n_m, size=n)
    r_cells = rng.integers(-3, 4, size=n) * (rng.random(n) < 0.6) + m  # atoms, like the toy expert's residual
    predictor = rng.normal(scale=2 * step, size=n_m) + np.arange(n_m) * step
    return m, r_cells * step, predictor[m], step


@few_examples
@given(quantised_data())
def test_upper_bounds_hold_on_the_empirical_distribution(data):
    """On the empirical distribution the bounds are exact inequalities: every one >= plug-in H(r_D | m)."""
    m, r, predicted, step = data
    cells = np.round(r / step).astype(int)
    joint, _ = info.empirical_joint(cells, m)
    h_r_m = info.conditional_entropy(joint, 0, 1)
    errors = r - predicted
    for model in ("gaussian", "laplace"):
        assert info.residual_entropy_upper_bound(errors, error_model=model, resolution=step) >= h_r_m - 1e-9
    assert info.mse_entropy_upper_bound(np.mean(errors**2), resolution=step) >= h_r_m - 1e-9
    for scale in (0.3 * step, step, 5 * step):
        assert info.grid_gaussian_cross_entropy(r, predicted, scale, step) >= h_r_m - 1e-9


@few_examples
@given(quantised_data())
def test_theorem1_bound_quantised_from_mse_is_more_cautious(data):
    m, r, predicted, step = data
    prev = np.round(np.random.default_rng(0).normal(size=len(r)) / step) * step
    full = info.theorem1_bound(r, prev, predicted_residual=predicted, resolution=step)
    from_mse = info.theorem1_bound(r, prev, mse=[np.mean((r - predicted) ** 2)], resolution=step)
    joint, _ = info.empirical_joint(np.round(r / step).astype(int), np.round(prev / step).astype(int))
    assert full.entropy_residual_given_prev == pytest.approx(info.conditional_entropy(joint, 0, 1), abs=1e-9)
    assert from_mse.lower_bound <= full.lower_bound + 1e-9


def test_grid_cross_entropy_is_accurate_far_in_the_tails():
    far = info.grid_gaussian_cross_entropy([[10.0]], [[0.0]], 0.1, 0.1)  # 100 standard deviations away
    assert math.isfinite(far) and far > 4000


# -- bad inputs --------------------------------------------------------------

@pytest.mark.parametrize(
    "p,match",
    [
        (np.array([0.5, 0.6]), "sum to 1"),
        (np.array([1.5, -0.5]), "non-negative"),
        (np.array([np.nan, 1.0]), "non-finite"),
        (np.array(1.0), "at least one axis"),
    ],
)
def test_invalid_distributions_raise(p, match):
    with pytest.raises(ValueError, match=match):
        info.entropy(p)


def test_bad_arguments_raise_clear_errors():
    p = np.full((2, 2), 0.25)
    with pytest.raises(ValueError, match="has 2 axes"):
        info.conditional_entropy(p, 0, 5)
    with pytest.raises(ValueError, match="at least one axis"):
        info.mutual_information(p, (), 1)
    with pytest.raises(ValueError, match="units"):
        info.entropy(p, units="decibels")
    with pytest.raises(ValueError, match="symmetric"):
        info.gaussian_entropy([[1.0, 0.5], [0.0, 1.0]])
    with pytest.raises(ValueError, match="positive definite"):
        info.gaussian_entropy([[1.0, 1.0], [1.0, 1.0]])
    with pytest.raises(ValueError, match="disjoint"):
        info.gaussian_mutual_information(np.eye(2), 0, 0)
    with pytest.raises(ValueError, match="overlap"):
        info.gaussian_conditional_entropy(np.eye(2), 0, [0])
    with pytest.raises(ValueError, match="between -1 and 1"):
        info.gaussian_mi_from_correlation(1.0)
    with pytest.raises(ValueError, match="between -1 and 1"):
        info.gaussian_copycat_covariance(1.0)
    with pytest.raises(ValueError, match="repeated samples"):
        info.knn_entropy(np.zeros(50))
    with pytest.raises(ValueError, match="k must be"):
        info.knn_entropy(np.arange(5.0), k=5)
    with pytest.raises(ValueError, match="same number of samples"):
        info.ksg_mutual_information(np.arange(5.0), np.arange(6.0))
    with pytest.raises(ValueError, match="one column"):
        info.estimate_mutual_information(np.ones((5, 2)), np.ones(5), method="sklearn")
    r = np.linspace(-1, 1, 30)
    with pytest.raises(ValueError, match="exactly one"):
        info.theorem1_bound(r, r)
    with pytest.raises(ValueError, match="exactly one"):
        info.theorem1_bound(r, r, predicted_residual=r, mse=[0.1])
    with pytest.raises(ValueError, match="needs a resolution"):
        info.theorem1_bound(r, r, predicted_residual=r, error_model="gaussian-grid")
    with pytest.raises(ValueError, match="needs predicted_residual"):
        info.theorem1_bound(r, r, mse=[0.1], error_model="laplace")
    with pytest.raises(ValueError, match="resolution"):
        info.theorem1_bound(r, r, mse=[0.1], resolution=-1)
    with pytest.raises(ValueError, match="repeated samples"):
        info.theorem1_bound(np.zeros(30), r, mse=[0.1])  # atoms: differential entropy is -inf
