"""TP-GMM: frames, reproduction (eq. 7) and learning from demonstrations in moving frames."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from takeapart.errors import UserError
from takeapart.learning import mvn
from takeapart.learning.gmr import reference_path
from takeapart.learning.synthetic import random_frames, synthetic_demos
from takeapart.learning.tpgmm import (
    TPGMM,
    fit_tpgmm,
    frames_from_poses,
    reproduce_reference,
    to_frame_local,
)
from takeapart.learning.train import tpgmm_dataset, train_tpgmm


def random_pose(rng: np.random.Generator) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    T[:3, 3] = rng.uniform(-1, 1, 3)
    return T


def random_model(rng: np.random.Generator, k: int = 5, p: int = 3, d: int = 4) -> TPGMM:
    A = rng.normal(size=(k, p, d, d))
    covs = A @ np.swapaxes(A, -1, -2) + 0.05 * np.eye(d)
    w = rng.uniform(0.1, 1, k)
    return TPGMM(w / w.sum(), rng.normal(size=(k, p, d)), covs)


def test_frames_map_world_to_local_and_back(rng: np.random.Generator) -> None:
    T = np.stack([random_pose(rng) for _ in range(3)])
    A, b = frames_from_poses(T)
    data = np.column_stack([np.linspace(0, 1, 7), rng.normal(size=(7, 3))])
    local = to_frame_local(data, A, b)
    for p in range(3):
        np.testing.assert_allclose(local[:, p, 0], data[:, 0])  # time untouched
        np.testing.assert_allclose(local[:, p] @ A[p].T + b[p], data, atol=1e-12)
        R, o = T[p, :3, :3], T[p, :3, 3]
        np.testing.assert_allclose(local[:, p, 1:], (data[:, 1:] - o) @ R, atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_vectorised_reproduction_equals_the_loop(seed: int) -> None:
    rng = np.random.default_rng(seed)
    model = random_model(rng)
    # general (non-rigid, well-conditioned) task parameters, not only poses
    U = np.linalg.qr(rng.normal(size=(3, 4, 4)))[0]
    V = np.linalg.qr(rng.normal(size=(3, 4, 4)))[0]
    A = U * rng.uniform(0.5, 2.0, size=(3, 1, 4)) @ V
    b = rng.normal(size=(3, 4))
    fast = model.reproduce(A, b)
    slow = reproduce_reference(model, A, b)
    np.testing.assert_allclose(fast.means, slow.means, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(fast.covariances, slow.covariances, rtol=1e-8, atol=1e-12)
    np.testing.assert_array_equal(fast.weights, model.weights)


def test_reproduction_is_eq7_product_of_world_gaussians(rng: np.random.Generator) -> None:
    model = random_model(rng)
    T = np.stack([random_pose(rng) for _ in range(3)])
    A, b = frames_from_poses(T)
    g = model.reproduce_poses(T)
    for k in range(model.n_components):
        mu_w = np.stack([A[p] @ model.means[k, p] + b[p] for p in range(3)])
        cov_w = np.stack([A[p] @ model.covariances[k, p] @ A[p].T for p in range(3)])
        m, c = mvn.product(mu_w, cov_w)
        np.testing.assert_allclose(g.means[k], m, atol=1e-10)
        np.testing.assert_allclose(g.covariances[k], c, atol=1e-10)


def test_reproduction_moves_with_the_frames(rng: np.random.Generator) -> None:
    """Moving every frame by one rigid motion G moves the adapted model by G."""
    model = random_model(rng)
    T = np.stack([random_pose(rng) for _ in range(3)])
    G = random_pose(rng)
    g0 = model.reproduce_poses(T)
    g1 = model.reproduce_poses(G @ T)
    R, o = G[:3, :3], G[:3, 3]
    np.testing.assert_allclose(g1.means[:, 1:], g0.means[:, 1:] @ R.T + o, atol=1e-9)
    np.testing.assert_allclose(g1.covariances[:, 1:, 1:], R @ g0.covariances[:, 1:, 1:] @ R.T,
                               atol=1e-9)


def test_reproduce_poses_accepts_a_mapping(rng: np.random.Generator) -> None:
    model = random_model(rng)
    T = np.stack([random_pose(rng) for _ in range(3)])
    a = model.reproduce_poses(T)
    b = model.reproduce_poses({"obstacle": T[2], "goal": T[1], "start": T[0]})
    np.testing.assert_array_equal(a.means, b.means)
    with pytest.raises(ValueError, match="obstacle"):
        model.reproduce_poses({"start": T[0], "goal": T[1]})
    with pytest.raises(ValueError, match=r"\(3, 4, 4\)"):
        model.reproduce_poses(T[:2])


def test_tpgmm_em_is_monotone(train_demos) -> None:
    X = tpgmm_dataset(train_demos)
    fit = fit_tpgmm(X, 5, np.random.default_rng(0), tol=0.0, max_iter=80)
    h = fit.log_likelihood_history
    assert np.all(np.diff(h) >= -1e-9 * np.abs(h[1:]))
    np.testing.assert_allclose(h[-1], fit.model.log_likelihood(X), rtol=1e-9)
    kfit = fit_tpgmm(X, 5, np.random.default_rng(0), init="kmeans++", tol=0.0, max_iter=40)
    hk = kfit.log_likelihood_history
    assert np.all(np.diff(hk) >= -1e-9 * np.abs(hk[1:]))


def test_bic_table_is_kept_and_consistent(trained, train_demos) -> None:
    model, table = trained
    assert table.ks == tuple(range(2, 9))
    assert table.chosen == model.n_components == table.best_k
    X = tpgmm_dataset(train_demos)
    assert table.n_samples == X.shape[0]
    np.testing.assert_allclose(table.row(table.chosen).bic, model.bic(X), rtol=1e-9)
    k, p, d = model.n_components, 3, 4
    assert model.n_parameters() == k * p * (d + d * (d + 1) // 2) + k - 1


def test_held_out_frames_reproduce_start_and_goal_within_millimetres(trained) -> None:
    model, _ = trained
    rng = np.random.default_rng(99)  # frames never seen in training
    errs = []
    for _ in range(10):
        F = random_frames(rng)
        path = reference_path(model.reproduce_poses(F), n_points=101)
        errs.append([
            np.linalg.norm(path.positions[0] - F[0, :3, 3]),
            np.linalg.norm(path.positions[-1] - F[1, :3, 3]),
        ])
    errs = np.array(errs)
    assert errs.max() < 3e-3, errs.max()


def test_held_out_path_follows_the_obstacle_frame(trained) -> None:
    """Midway the reproduced path passes near the clearance via-point of the new obstacle
    frame, much nearer than the straight start-goal line does."""
    model, _ = trained
    rng = np.random.default_rng(7)
    for _ in range(5):
        F = random_frames(rng)
        via = F[2, :3, :3] @ [0.0, 0.0, 0.15] + F[2, :3, 3]
        path = reference_path(model.reproduce_poses(F), n_points=201)
        d_path = np.linalg.norm(path.positions - via, axis=1).min()
        line = F[0, :3, 3] + np.linspace(0, 1, 201)[:, None] * (F[1, :3, 3] - F[0, :3, 3])
        d_line = np.linalg.norm(line - via, axis=1).min()
        assert d_path < 0.05
        assert d_path < 0.5 * d_line


def test_train_refuses_unusable_input() -> None:
    rng = np.random.default_rng(0)
    a = synthetic_demos(2, rng, robot="r1", n_samples=20)
    b = synthetic_demos(2, rng, robot="r2", n_samples=20)
    with pytest.raises(UserError, match="one \\(robot, stage\\)"):
        train_tpgmm(a + b, rng=rng)
    with pytest.raises(UserError, match="no demonstrations"):
        train_tpgmm([], rng=rng)
    with pytest.raises(UserError, match="out of range"):
        train_tpgmm(a, rng=rng, components=1000)
