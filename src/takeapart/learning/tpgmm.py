"""Task-parameterised GMM (TP-GMM): learning in task frames and reproduction for new frames.

Written here on numpy/scipy, following Calinon, "A tutorial on task-parameterized movement
learning and retrieval" (Intelligent Service Robotics, 2016), because no maintained library
does TP-GMM well: pbdlib is research code with module-level state and no packaging, and
scikit-learn's GaussianMixture cannot tie the frames of a component together.

Model. A data point is xi = [t, x, y, z]: the phase t in [0, 1] (time normalised per
demonstration) and the end-effector position in the reference (robot base) frame. A task
frame p is (A_p, b_p) with A_p = blockdiag(1, R_p), b_p = [0, p_p] built from the frame's
pose T_base_frame: it maps world data to frame-local data by A_p^{-1} (xi - b_p), leaving
time untouched. Every data point is seen in all P frames (start, goal, obstacle). A component
k has one Gaussian per frame, mu_k^(p), Sigma_k^(p), and one shared prior pi_k; the E-step
uses prod_p N(X^(p) | mu_k^(p), Sigma_k^(p)). That is one EM over the stacked frame-local
data with a block-diagonal covariance (`takeapart.learning.gmm._em`), so the same monotone
EM, floor and BIC apply: n_params = K P (D + D (D + 1) / 2) + K - 1.

Reproduction (the paper's eq. 7). For new frames, each component's frame-local Gaussians
are mapped into the world (A mu + b, A Sigma A^T) and fused by the product of Gaussians,
giving the adapted GMM {pi_k, xi_hat_k, Sigma_hat_k}. The implementation works in the
precision form: the local precisions Lambda = Sigma^{-1} and eta = Lambda mu are computed
once per model, and the world precision is A^{-T} Lambda A^{-1}, so a reproduction costs a
handful of batched numpy calls and one (K, D, D) inverse, with no Python loop over
components or frames. `reproduce_reference` is the straightforward per-component loop kept
as the benchmark baseline and test oracle.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.special import logsumexp

from takeapart.learning import mvn
from takeapart.learning.gmm import (
    DEFAULT_MAX_ITER,
    DEFAULT_TOL,
    GMM,
    REG_COVAR,
    EMTrace,
    _component_log_prob,
    _em,
    _Params,
    _readonly,
    bic,
    n_parameters,
)

FRAME_NAMES: tuple[str, ...] = ("start", "goal", "obstacle")
"""The task frames of the paper, in the order the model stores them."""

DIM_NAMES: tuple[str, ...] = ("t", "x", "y", "z")
"""The model's data dimensions: normalised time first, then position in metres."""

TIME_DIM = 0


def frame_from_pose(T_base_frame: np.ndarray, n_dims: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """(A, b) of a task frame from its 4x4 pose, for data [t, x, y, z]: A = blockdiag(1, R),
    b = [0, p]."""
    T = np.asarray(T_base_frame, dtype=np.float64)
    if T.shape != (4, 4):
        raise ValueError(f"a frame pose must be a 4x4 matrix, got shape {T.shape}")
    if n_dims != 4:
        raise ValueError(f"poses give frames for D=4 data [t, x, y, z], not D={n_dims}")
    A = np.eye(4)
    A[1:, 1:] = T[:3, :3]
    b = np.zeros(4)
    b[1:] = T[:3, 3]
    return A, b


def frames_from_poses(T_base_frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Stacked (A (P, 4, 4), b (P, 4)) from frame poses (P, 4, 4), vectorised."""
    T = np.asarray(T_base_frames, dtype=np.float64)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise ValueError(f"frame poses must have shape (P, 4, 4), got {T.shape}")
    p = T.shape[0]
    A = np.zeros((p, 4, 4))
    A[:, 0, 0] = 1.0
    A[:, 1:, 1:] = T[:, :3, :3]
    b = np.zeros((p, 4))
    b[:, 1:] = T[:, :3, 3]
    return A, b


def to_frame_local(data: np.ndarray, A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """World data (N, D) seen in each of P frames: A_p^{-1} (xi - b_p), shape (N, P, D)."""
    data = np.asarray(data, dtype=np.float64)
    A_inv = np.linalg.inv(np.asarray(A, dtype=np.float64))  # (P, D, D)
    diff = data[:, None, :] - np.asarray(b, dtype=np.float64)[None, :, :]  # (N, P, D)
    return np.einsum("pij,npj->npi", A_inv, diff)


@dataclass(frozen=True, eq=False)
class TPGMM:
    """A TP-GMM: weights (K,), frame-local means (K, P, D) and covariances (K, P, D, D)."""

    weights: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    frame_names: tuple[str, ...] = FRAME_NAMES
    dim_names: tuple[str, ...] = DIM_NAMES

    def __post_init__(self) -> None:
        w = _readonly(self.weights).reshape(-1)
        m = _readonly(self.means)
        c = _readonly(self.covariances)
        k = w.shape[0]
        p = len(self.frame_names)
        d = len(self.dim_names)
        if k < 1:
            raise ValueError("a TP-GMM needs at least one component")
        if m.shape != (k, p, d):
            raise ValueError(f"means must have shape (K, P, D) = {(k, p, d)}, got {m.shape}")
        if c.shape != (k, p, d, d):
            raise ValueError(
                f"covariances must have shape (K, P, D, D) = {(k, p, d, d)}, got {c.shape}"
            )
        object.__setattr__(self, "weights", w)
        object.__setattr__(self, "means", m)
        object.__setattr__(self, "covariances", c)
        object.__setattr__(self, "frame_names", tuple(str(f) for f in self.frame_names))
        object.__setattr__(self, "dim_names", tuple(str(f) for f in self.dim_names))

    @property
    def n_components(self) -> int:
        return int(self.weights.shape[0])

    @property
    def n_frames(self) -> int:
        return len(self.frame_names)

    @property
    def n_dims(self) -> int:
        return len(self.dim_names)

    @cached_property
    def _precision_form(self) -> tuple[np.ndarray, np.ndarray]:
        """Local precisions Lambda (K, P, D, D) and eta = Lambda mu (K, P, D)."""
        lam = mvn.symmetrise(np.linalg.inv(self.covariances))
        eta = (lam @ self.means[..., None])[..., 0]
        return lam, eta

    # -- reproduction -------------------------------------------------------------------

    def reproduce(self, A: np.ndarray, b: np.ndarray) -> GMM:
        """The adapted GMM in the world for new frames A (P, D, D), b (P, D) (eq. 7):
        every component's frame Gaussians mapped by (A mu + b, A Sigma A^T) and fused by
        their product."""
        A = np.asarray(A, dtype=np.float64)
        b = np.asarray(b, dtype=np.float64)
        p, d = self.n_frames, self.n_dims
        if A.shape != (p, d, d) or b.shape != (p, d):
            raise ValueError(
                f"frames must be A {(p, d, d)} and b {(p, d)}, got {A.shape} and {b.shape}"
            )
        lam, eta = self._precision_form
        A_inv = np.linalg.inv(A)  # (P, D, D)
        A_inv_t = np.swapaxes(A_inv, -1, -2)
        c = np.einsum("pij,pj->pi", A_inv, b)  # A^{-1} b, (P, D)
        lam_w = A_inv_t @ (lam @ A_inv)  # (K, P, D, D)
        v = eta + np.einsum("kpij,pj->kpi", lam, c)  # (K, P, D)
        eta_w = np.einsum("pji,kpj->ki", A_inv, v)  # sum_p A^{-T} v, (K, D)
        cov = mvn.symmetrise(np.linalg.inv(lam_w.sum(axis=1)))  # (K, D, D)
        mean = np.einsum("kij,kj->ki", cov, eta_w)
        return GMM(self.weights, mean, cov)

    def reproduce_poses(self, frames: np.ndarray | Sequence[np.ndarray] | Mapping) -> GMM:
        """`reproduce` for frames given as poses: an array (P, 4, 4) in `frame_names` order,
        or a mapping frame name -> 4x4 pose T_base_frame."""
        if isinstance(frames, Mapping):
            missing = [f for f in self.frame_names if f not in frames]
            if missing:
                raise ValueError(f"frames lack {missing}; the model needs {self.frame_names}")
            T = np.stack([np.asarray(frames[f], dtype=np.float64) for f in self.frame_names])
        else:
            T = np.asarray(frames, dtype=np.float64)
        if T.shape != (self.n_frames, 4, 4):
            raise ValueError(
                f"frame poses must have shape ({self.n_frames}, 4, 4) "
                f"for frames {self.frame_names}, got {T.shape}"
            )
        A, b = frames_from_poses(T)
        return self.reproduce(A, b)

    # -- likelihood and model selection --------------------------------------------------

    def component_log_prob(self, X_local: np.ndarray) -> np.ndarray:
        """log pi_k + sum_p log N(X^(p) | mu_k^(p), Sigma_k^(p)) for data (N, P, D): (N, K)."""
        X = self._check_local(X_local)
        return _component_log_prob(X, _Params(self.weights, self.means, self.covariances))

    def log_likelihood(self, X_local: np.ndarray) -> float:
        """The TP-GMM's training objective: sum_n log sum_k pi_k prod_p N(...)."""
        return float(logsumexp(self.component_log_prob(X_local), axis=1).sum())

    def n_parameters(self) -> int:
        return n_parameters(self.n_components, self.n_dims, self.n_frames)

    def bic(self, X_local: np.ndarray) -> float:
        X = self._check_local(X_local)
        return bic(self.log_likelihood(X), self.n_parameters(), X.shape[0])

    def _check_local(self, X_local: np.ndarray) -> np.ndarray:
        X = np.asarray(X_local, dtype=np.float64)
        if X.ndim != 3 or X.shape[1:] != (self.n_frames, self.n_dims):
            raise ValueError(
                f"frame-local data must have shape (N, {self.n_frames}, {self.n_dims}), "
                f"got {X.shape}"
            )
        return X


def reproduce_reference(model: TPGMM, A: np.ndarray, b: np.ndarray) -> GMM:
    """The straightforward reproduction, one component and one frame at a time (the
    benchmark baseline and a test oracle for `TPGMM.reproduce`)."""
    k_n, p_n, d = model.n_components, model.n_frames, model.n_dims
    means = np.zeros((k_n, d))
    covs = np.zeros((k_n, d, d))
    for k in range(k_n):
        prec_sum = np.zeros((d, d))
        eta = np.zeros(d)
        for p in range(p_n):
            mu = A[p] @ model.means[k, p] + b[p]
            sigma = A[p] @ model.covariances[k, p] @ A[p].T
            prec = np.linalg.inv(sigma)
            prec_sum += prec
            eta += prec @ mu
        covs[k] = np.linalg.inv(prec_sum)
        covs[k] = 0.5 * (covs[k] + covs[k].T)
        means[k] = covs[k] @ eta
    return GMM(model.weights, means, covs)


@dataclass(frozen=True, eq=False)
class TPGMMFit:
    model: TPGMM
    trace: EMTrace

    @property
    def log_likelihood_history(self) -> np.ndarray:
        return self.trace.log_likelihood_history


def fit_tpgmm(
    X_local: np.ndarray,
    n_components: int,
    rng: np.random.Generator,
    *,
    init: str = "time",
    time_dim: int = TIME_DIM,
    reg_covar: float | np.ndarray = REG_COVAR,
    tol: float = DEFAULT_TOL,
    max_iter: int = DEFAULT_MAX_ITER,
    n_init: int = 1,
    frame_names: tuple[str, ...] = FRAME_NAMES,
    dim_names: tuple[str, ...] = DIM_NAMES,
) -> TPGMMFit:
    """Fit a TP-GMM by one EM over frame-local data X_local (N, P, D).

    `init`: 'time' (default; K equal time bins) or 'kmeans++' on the stacked data (seeded by
    `rng`, best of `n_init` runs). `reg_covar`, `tol`, `max_iter` as in `fit_gmm`."""
    X = np.asarray(X_local, dtype=np.float64)
    if X.ndim != 3 or X.shape[1:] != (len(frame_names), len(dim_names)):
        raise ValueError(
            f"frame-local data must have shape (N, {len(frame_names)}, {len(dim_names)}), "
            f"got {X.shape}"
        )
    if not np.all(np.isfinite(X)):
        raise ValueError("frame-local data contain NaN or infinite values")
    runs = 1 if init == "time" else max(1, int(n_init))
    best: tuple[_Params, EMTrace] | None = None
    for _ in range(runs):
        p, trace = _em(
            X,
            n_components,
            rng,
            init=init,
            time_dim=time_dim,
            reg_covar=reg_covar,
            tol=tol,
            max_iter=max_iter,
        )
        if best is None or trace.log_likelihood > best[1].log_likelihood:
            best = (p, trace)
    assert best is not None
    p, trace = best
    model = TPGMM(p.weights, p.means, p.covariances, tuple(frame_names), tuple(dim_names))
    return TPGMMFit(model, trace)
