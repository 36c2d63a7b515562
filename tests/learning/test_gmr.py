"""Gaussian mixture regression against conditioning and the law of total covariance."""

from __future__ import annotations

import numpy as np
import pytest

from takeapart.learning import mvn
from takeapart.learning.gmm import GMM, fit_gmm
from takeapart.learning.gmr import reference_path, regress


def test_one_component_gmr_is_conditioning(rng: np.random.Generator) -> None:
    A = rng.normal(size=(4, 4))
    cov = A @ A.T + 0.1 * np.eye(4)
    mean = rng.normal(size=4)
    g = GMM(np.ones(1), mean[None], cov[None])
    t = np.linspace(-1, 1, 9)
    m, c, h = regress(g, t)
    cm, cc = mvn.condition(mean, cov, [0], t[:, None])
    np.testing.assert_allclose(m, cm, atol=1e-12)
    np.testing.assert_allclose(c, np.broadcast_to(cc, c.shape), atol=1e-12)
    np.testing.assert_allclose(h, 1.0)


def test_gmr_covariance_is_the_total_covariance() -> None:
    # two components at the same time with different outputs: mixture mean in between,
    # covariance = within + between
    means = np.array([[0.0, -1.0], [0.0, 1.0]])
    covs = np.array([np.diag([1.0, 0.04]), np.diag([1.0, 0.04])])
    g = GMM(np.array([0.5, 0.5]), means, covs)
    m, c, _ = regress(g, np.array([0.0]))
    np.testing.assert_allclose(m, [[0.0]], atol=1e-12)
    np.testing.assert_allclose(c, [[[0.04 + 1.0]]], atol=1e-12)


def test_gmr_follows_a_learned_curve(rng: np.random.Generator) -> None:
    t = rng.uniform(0, 1, 3000)
    y = np.column_stack([np.sin(2 * np.pi * t), t**2]) + rng.normal(0, 0.01, (3000, 2))
    g = fit_gmm(np.column_stack([t, y]), 8, rng, init="time").gmm
    q = np.linspace(0.05, 0.95, 19)
    path = reference_path(g, q)
    truth = np.column_stack([np.sin(2 * np.pi * q), q**2])
    assert np.abs(path.positions - truth).max() < 0.05
    assert path.covariances.shape == (19, 2, 2)
    assert np.all(np.linalg.eigvalsh(path.covariances) > 0)


def test_regress_checks_its_input(rng: np.random.Generator) -> None:
    g = GMM(np.ones(1), np.zeros((1, 3)), np.eye(3)[None])
    with pytest.raises(ValueError, match="x_in"):
        regress(g, np.zeros((4, 2)), in_idx=(0,))
