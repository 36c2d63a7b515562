"""The region Q: membership, the chi-square bound, exact truncated sampling."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import chi2, kstest

from takeapart.learning.gmm import GMM
from takeapart.learning.region import RegionQ, chi2_bound
from takeapart.learning.synthetic import random_frames


def random_adapted(rng: np.random.Generator, k: int = 5) -> GMM:
    A = rng.normal(size=(k, 4, 4)) * 0.05
    covs = A @ np.swapaxes(A, -1, -2) + 1e-4 * np.eye(4)
    w = rng.uniform(0.1, 1, k)
    return GMM(w / w.sum(), rng.normal(size=(k, 4)) * 0.3, covs)


def test_bound_is_the_chi_square_quantile() -> None:
    assert chi2_bound(0.95, 3) == pytest.approx(chi2.ppf(0.95, 3), rel=1e-12)
    assert chi2_bound(0.95, 3) == pytest.approx(7.814727903251178)
    g = random_adapted(np.random.default_rng(0))
    assert RegionQ.from_gmm(g).bound_sq == pytest.approx(7.814727903251178)
    q2 = RegionQ.from_gmm(g, n_sigma=2.0)
    assert q2.bound_sq == 4.0
    assert q2.quantile == pytest.approx(chi2.cdf(4.0, 3))
    with pytest.raises(ValueError, match="quantile"):
        chi2_bound(1.5)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), quantile=st.floats(0.01, 0.999))
def test_sampled_points_are_members(seed: int, quantile: float) -> None:
    rng = np.random.default_rng(seed)
    Q = RegionQ.from_gmm(random_adapted(rng), quantile)
    pts = Q.sample(2000, rng)
    assert pts.shape == (2000, 3)
    assert np.all(Q.contains(pts))
    boxes = Q.bounds()
    assert np.all(pts >= boxes[0] - 1e-12) and np.all(pts <= boxes[1] + 1e-12)


def test_membership(rng: np.random.Generator) -> None:
    g = random_adapted(rng)
    Q = RegionQ.from_gmm(g)
    assert np.all(Q.contains(g.means[:, 1:]))
    assert Q.contains(g.means[0, 1:]) is True
    assert Q.contains(np.array([100.0, 0.0, 0.0])) is False
    # exactly on the bound along a principal axis of one isolated component
    g1 = GMM(np.ones(1), np.zeros((1, 4)), np.diag([1.0, 0.04, 0.01, 0.09])[None])
    Q1 = RegionQ.from_gmm(g1)
    r = np.sqrt(Q1.bound_sq)
    assert Q1.contains(np.array([0.2 * r * 0.999, 0, 0]))
    assert not Q1.contains(np.array([0.2 * r * 1.001, 0, 0]))
    assert Q1.contains(np.zeros((4, 3))).shape == (4,)


@pytest.mark.parametrize("quantile", [0.95, 0.1])  # rejection path and inverse-CDF path
def test_truncated_radius_distribution_is_exact(rng: np.random.Generator,
                                                quantile: float) -> None:
    cov = np.diag([1.0, 0.04, 0.01, 0.09])
    cov[1, 2] = cov[2, 1] = 0.01
    g = GMM(np.ones(1), np.array([[0.0, 1.0, 2.0, 3.0]]), cov[None])
    Q = RegionQ.from_gmm(g, quantile)
    pts = Q.sample(20_000, rng)
    d2 = Q.mahalanobis_sq(pts)[:, 0]
    b = Q.bound_sq
    res = kstest(d2, lambda x: chi2.cdf(np.minimum(x, b), 3) / chi2.cdf(b, 3))
    assert res.pvalue > 1e-3
    # mean of the whitened samples is the component mean (symmetry)
    np.testing.assert_allclose(pts.mean(axis=0), [1.0, 2.0, 3.0], atol=0.01)


def test_components_are_drawn_by_weight(rng: np.random.Generator) -> None:
    means = np.array([[0.0, 0, 0, 0], [0.0, 10, 0, 0], [0.0, 0, 10, 0]])
    covs = np.tile(np.eye(4) * 0.01, (3, 1, 1))
    w = np.array([0.6, 0.3, 0.1])
    Q = RegionQ.from_gmm(GMM(w, means, covs))
    pts = Q.sample(30_000, rng)
    comp = np.argmin(Q.mahalanobis_sq(pts), axis=1)
    np.testing.assert_allclose(np.bincount(comp, minlength=3) / 30_000, w, atol=0.01)
    # i.i.d. order: the first points are not all from one component
    assert len(set(comp[:50])) > 1


def test_sampling_is_reproducible_from_the_seed() -> None:
    g = random_adapted(np.random.default_rng(3))
    Q = RegionQ.from_gmm(g)
    a = Q.sample(100, np.random.default_rng(11))
    b = Q.sample(100, np.random.default_rng(11))
    np.testing.assert_array_equal(a, b)


def test_reference_path_of_a_reproduction(trained) -> None:
    model, _ = trained
    F = random_frames(np.random.default_rng(1))
    Q = RegionQ.from_gmm(model.reproduce_poses(F))
    path = Q.reference_path(40)
    assert path.positions.shape == (40, 3)
    assert path.covariances.shape == (40, 3, 3)
    assert np.all(Q.contains(path.positions))
    np.testing.assert_allclose(path.positions[0], F[0, :3, 3], atol=3e-3)
    np.testing.assert_allclose(path.positions[-1], F[1, :3, 3], atol=3e-3)
    assert 0.3 < path.length_m < 3.0
