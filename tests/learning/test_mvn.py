"""Multivariate normal helpers against closed forms and scipy."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.distance import mahalanobis as scipy_mahalanobis
from scipy.stats import multivariate_normal

from takeapart.learning import mvn


def random_spd(rng: np.random.Generator, d: int, scale: float = 1.0) -> np.ndarray:
    A = rng.normal(size=(d, d))
    return scale * (A @ A.T + 0.1 * np.eye(d))


seeds = st.integers(0, 2**32 - 1)


@settings(max_examples=30, deadline=None)
@given(seed=seeds, d=st.integers(1, 5))
def test_log_pdf_matches_scipy(seed: int, d: int) -> None:
    rng = np.random.default_rng(seed)
    mean = rng.normal(size=d)
    cov = random_spd(rng, d)
    X = rng.normal(size=(20, d)) * 2
    ours = mvn.log_pdf(X, mean, cov)
    ref = multivariate_normal(mean, cov).logpdf(X)
    np.testing.assert_allclose(ours, np.atleast_1d(ref), rtol=1e-9, atol=1e-9)


def test_log_pdf_components_matches_one_at_a_time(rng: np.random.Generator) -> None:
    means = rng.normal(size=(4, 3))
    covs = np.stack([random_spd(rng, 3) for _ in range(4)])
    X = rng.normal(size=(50, 3))
    batched = mvn.log_pdf_components(X, means, covs)
    for k in range(4):
        np.testing.assert_allclose(batched[:, k], mvn.log_pdf(X, means[k], covs[k]), rtol=1e-12)


def test_mahalanobis_matches_scipy(rng: np.random.Generator) -> None:
    mean = rng.normal(size=3)
    cov = random_spd(rng, 3)
    X = rng.normal(size=(10, 3))
    ours = mvn.mahalanobis(X, mean, cov)
    VI = np.linalg.inv(cov)
    ref = [scipy_mahalanobis(x, mean, VI) for x in X]
    np.testing.assert_allclose(ours, ref, rtol=1e-10)


finite = st.floats(-100, 100, allow_nan=False)
positive = st.floats(1e-3, 100, allow_nan=False)


@settings(max_examples=100, deadline=None)
@given(m1=finite, m2=finite, s1=positive, s2=positive)
def test_product_of_two_1d_gaussians_is_the_closed_form(m1, m2, s1, s2) -> None:
    mean, cov = mvn.product(np.array([[m1], [m2]]), np.array([[[s1**2]], [[s2**2]]]))
    v1, v2 = s1**2, s2**2
    np.testing.assert_allclose(mean[0], (m1 * v2 + m2 * v1) / (v1 + v2), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(cov[0, 0], v1 * v2 / (v1 + v2), rtol=1e-9)


def test_product_density_is_proportional_to_the_product(rng: np.random.Generator) -> None:
    means = rng.normal(size=(3, 4))
    covs = np.stack([random_spd(rng, 4) for _ in range(3)])
    mean, cov = mvn.product(means, covs)
    X = rng.normal(size=(30, 4))
    lhs = sum(mvn.log_pdf(X, means[p], covs[p]) for p in range(3))
    diff = lhs - mvn.log_pdf(X, mean, cov)
    np.testing.assert_allclose(diff, diff[0], atol=1e-9)


def test_product_is_batched_over_components(rng: np.random.Generator) -> None:
    means = rng.normal(size=(2, 5, 3))  # P=2 frames, K=5 components
    covs = np.stack([[random_spd(rng, 3) for _ in range(5)] for _ in range(2)])
    mean, cov = mvn.product(means, covs)
    for k in range(5):
        m_k, c_k = mvn.product(means[:, k], covs[:, k])
        np.testing.assert_allclose(mean[k], m_k, rtol=1e-12)
        np.testing.assert_allclose(cov[k], c_k, rtol=1e-12)


@settings(max_examples=40, deadline=None)
@given(mi=finite, mo=finite, si=positive, so=positive, rho=st.floats(-0.95, 0.95), x=finite)
def test_conditioning_2d_is_the_closed_form(mi, mo, si, so, rho, x) -> None:
    mean = np.array([mi, mo])
    cov = np.array([[si**2, rho * si * so], [rho * si * so, so**2]])
    cm, cc = mvn.condition(mean, cov, [0], np.array([x]))
    np.testing.assert_allclose(cm[0], mo + rho * so / si * (x - mi), rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(cc[0, 0], so**2 * (1 - rho**2), rtol=1e-7, atol=1e-9)


def test_sample_moments(rng: np.random.Generator) -> None:
    mean = np.array([1.0, -2.0, 0.5])
    cov = random_spd(rng, 3, 0.2)
    X = mvn.sample(mean, cov, 200_000, rng)
    np.testing.assert_allclose(X.mean(axis=0), mean, atol=0.01)
    np.testing.assert_allclose(np.cov(X.T), cov, atol=0.02)


def test_not_positive_definite_is_reported() -> None:
    with pytest.raises(np.linalg.LinAlgError, match="positive definite"):
        mvn.cholesky(np.array([[1.0, 2.0], [2.0, 1.0]]))
