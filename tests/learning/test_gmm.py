"""EM for GMMs: parameter recovery, monotone log-likelihood, the covariance floor, BIC."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linear_sum_assignment
from sklearn.mixture import GaussianMixture
from sklearn.mixture._gaussian_mixture import _compute_precision_cholesky

from takeapart.learning.gmm import (
    GMM,
    fit_gmm,
    floor_covariances,
    n_parameters,
    select_k_by_bic,
)

TRUE_MEANS = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 1.0], [0.0, 4.0, -2.0]])
TRUE_WEIGHTS = np.array([0.5, 0.3, 0.2])


def true_covariances() -> np.ndarray:
    return np.array([
        [[0.30, 0.05, 0.00], [0.05, 0.20, 0.02], [0.00, 0.02, 0.10]],
        [[0.10, 0.00, 0.03], [0.00, 0.25, 0.00], [0.03, 0.00, 0.15]],
        [[0.20, -0.05, 0.0], [-0.05, 0.10, 0.0], [0.0, 0.0, 0.30]],
    ])


def sample_true(n: int, rng: np.random.Generator) -> np.ndarray:
    return GMM(TRUE_WEIGHTS, TRUE_MEANS, true_covariances()).sample(n, rng)


def match(est_means: np.ndarray, true_means: np.ndarray) -> np.ndarray:
    cost = np.linalg.norm(est_means[:, None] - true_means[None], axis=2)
    rows, cols = linear_sum_assignment(cost)
    order = np.empty(len(cols), dtype=int)
    order[cols] = rows
    return order  # est index for each true component


@pytest.mark.parametrize("init", ["kmeans++", "time"])
def test_em_recovers_known_gaussians(rng: np.random.Generator, init: str) -> None:
    X = sample_true(6000, rng)
    fit = fit_gmm(X, 3, rng, init=init, n_init=3)
    g = fit.gmm
    order = match(g.means, TRUE_MEANS)
    np.testing.assert_allclose(g.means[order], TRUE_MEANS, atol=0.05)
    np.testing.assert_allclose(g.covariances[order], true_covariances(), atol=0.03)
    np.testing.assert_allclose(g.weights[order], TRUE_WEIGHTS, atol=0.03)
    assert fit.trace.converged


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(1, 6), init=st.sampled_from(
    ["kmeans++", "time"]))
def test_log_likelihood_never_decreases(seed: int, k: int, init: str) -> None:
    rng = np.random.default_rng(seed)
    # overlapping, anisotropic data with a nearly degenerate dimension: a hard case
    X = sample_true(400, rng)
    X[:, 2] = 0.01 * X[:, 0] + 1e-5 * rng.normal(size=400)
    fit = fit_gmm(X, k, rng, init=init, max_iter=60, tol=0.0, reg_covar=1e-6)
    h = fit.log_likelihood_history
    assert len(h) >= 2
    steps = np.diff(h)
    assert np.all(steps >= -1e-9 * np.abs(h[1:])), steps.min()


def test_history_ends_at_the_returned_model(rng: np.random.Generator) -> None:
    X = sample_true(1000, rng)
    fit = fit_gmm(X, 3, rng)
    np.testing.assert_allclose(fit.log_likelihood, fit.gmm.log_likelihood(X), rtol=1e-10)


def test_covariance_floor_is_respected(rng: np.random.Generator) -> None:
    X = rng.normal(size=(500, 3))
    X[:, 1] = 2.0  # a constant column: its variance would be 0 without the floor
    floor = np.array([1e-4, 1e-3, 1e-4])
    fit = fit_gmm(X, 2, rng, reg_covar=floor)
    for c in fit.gmm.covariances:
        s = np.sqrt(floor)
        w = np.linalg.eigvalsh(c / np.outer(s, s))
        assert w.min() >= 1.0 - 1e-9
    np.testing.assert_allclose(fit.gmm.covariances[:, 1, 1], 1e-3, rtol=1e-6)


def _objective(sigma: np.ndarray, S: np.ndarray) -> float:
    sign, logdet = np.linalg.slogdet(sigma)
    assert sign > 0
    return -logdet - np.trace(np.linalg.solve(sigma, S))


def test_floor_is_the_constrained_maximiser(rng: np.random.Generator) -> None:
    """Among covariances above the floor, the projected one maximises the Gaussian
    log-likelihood of the sample covariance S (what keeps EM monotone)."""
    floor = np.array([0.5, 0.2, 0.3])
    for _ in range(20):
        A = rng.normal(size=(3, 2)) * 0.5
        S = A @ A.T  # rank 2: below the floor in some direction
        best = floor_covariances(S, floor)
        f_best = _objective(best, S)
        for _ in range(50):
            B = rng.normal(size=(3, 3)) * rng.uniform(0.01, 1)
            cand = floor_covariances(S + B @ B.T, floor)  # another feasible point
            assert _objective(cand, S) <= f_best + 1e-9


def test_bic_equals_scikit_learn_on_the_same_model(rng: np.random.Generator) -> None:
    X = sample_true(1500, rng)
    g = fit_gmm(X, 3, rng).gmm
    sk = GaussianMixture(n_components=3, covariance_type="full")
    sk.weights_ = g.weights
    sk.means_ = g.means
    sk.covariances_ = g.covariances
    sk.precisions_cholesky_ = _compute_precision_cholesky(g.covariances, "full")
    sk.converged_ = True
    sk.n_iter_ = 1
    sk.lower_bound_ = 0.0
    assert g.n_parameters() == sk._n_parameters() == n_parameters(3, 3)
    np.testing.assert_allclose(g.bic(X), sk.bic(X), rtol=1e-10)
    # the formula written out
    d, k, n = 3, 3, X.shape[0]
    n_par = k * d + k * d * (d + 1) / 2 + k - 1
    np.testing.assert_allclose(g.bic(X), -2 * g.log_likelihood(X) + n_par * np.log(n))


def test_bic_picks_the_true_k(rng: np.random.Generator) -> None:
    X = sample_true(1500, rng)
    k, table = select_k_by_bic(X, range(1, 7), rng, n_init=3)
    assert k == 3
    assert table.ks == (1, 2, 3, 4, 5, 6)
    assert table.chosen == 3
    assert min(table.as_dict(), key=table.as_dict().get) == 3


def test_kmeans_init_is_reproducible_from_the_seed() -> None:
    X = sample_true(500, np.random.default_rng(1))
    a = fit_gmm(X, 3, np.random.default_rng(7)).gmm
    b = fit_gmm(X, 3, np.random.default_rng(7)).gmm
    np.testing.assert_array_equal(a.means, b.means)


def test_bad_arguments_are_refused(rng: np.random.Generator) -> None:
    X = rng.normal(size=(5, 2))
    with pytest.raises(ValueError, match="n_components"):
        fit_gmm(X, 6, rng)
    with pytest.raises(ValueError, match="init"):
        fit_gmm(X, 2, rng, init="random")
    with pytest.raises(ValueError, match="reg_covar"):
        fit_gmm(X, 2, rng, reg_covar=-1.0)
    with pytest.raises(ValueError, match="k_range"):
        select_k_by_bic(X, [], rng)
