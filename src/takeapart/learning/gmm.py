"""Gaussian mixture models fitted by EM, and the choice of K by BIC.

Written here on numpy/scipy (in the spirit of the `gmr` library's `gmm.py`) because the
TP-GMM of `tpgmm.py` needs an EM that scikit-learn's `GaussianMixture` cannot run: one EM
over *stacked* frame-local data, where a component has one Gaussian per task frame and the
E-step multiplies the frame-local likelihoods. A plain GMM is the special case of one frame,
so this module holds the single EM implementation both use (`_em`), plus the plain `GMM`.

Covariance regularisation (the documented floor)
------------------------------------------------
Every covariance is kept above a diagonal floor F = diag(f) in the matrix sense,
Sigma >= F (all eigenvalues of F^{-1/2} Sigma F^{-1/2} are >= 1). The default f is
`REG_COVAR` = 1e-6 in every dimension: in metres a standard deviation of 1 mm, in normalised
time 1e-3 of a demonstration. The floor is applied as the *exact* M-step of the constrained
problem (the maximiser of the expected complete-data log-likelihood over {Sigma >= F} has the
eigenvectors of the weighted sample covariance S in F-whitened coordinates and its
eigenvalues clipped from below at 1). Because the constrained M-step is a true maximiser,
EM stays monotone: the log-likelihood history never decreases (beyond round-off). Adding a
constant to the diagonal after the M-step, as scikit-learn does, is not guaranteed to be.

Initialisation: 'kmeans++' (k-means++ seeding, then a few Lloyd iterations, seeded by the
caller's Generator) or 'time' (Calinon's time-based split: K equal bins of the time
dimension; deterministic, the natural choice for trajectories). Both give hard labels that
the first M-step turns into parameters.

BIC follows scikit-learn's GaussianMixture(covariance_type='full') exactly:
n_params = K D + K D (D + 1) / 2 + K - 1 and BIC = -2 log L + n_params log N.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from functools import cached_property
from typing import TypeVar

import numpy as np
from scipy.special import logsumexp

from takeapart.learning import mvn

REG_COVAR = 1e-6
"""Default covariance floor (variance units: m^2 for positions, phase^2 for time)."""

DEFAULT_TOL = 1e-6
"""Default convergence tolerance: EM stops when the mean log-likelihood per data point
improves by less than this between two iterations."""

DEFAULT_MAX_ITER = 300

_EPS = 10.0 * np.finfo(np.float64).eps

INITS = ("kmeans++", "time")

M = TypeVar("M")


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class GMM:
    """A Gaussian mixture: weights (K,), means (K, D), covariances (K, D, D)."""

    weights: np.ndarray
    means: np.ndarray
    covariances: np.ndarray

    def __post_init__(self) -> None:
        w = _readonly(self.weights).reshape(-1)
        m = _readonly(self.means)
        c = _readonly(self.covariances)
        if m.ndim != 2 or m.shape[0] != w.shape[0]:
            raise ValueError(f"means must have shape (K={w.shape[0]}, D), got {m.shape}")
        k, d = m.shape
        if c.shape != (k, d, d):
            raise ValueError(f"covariances must have shape {(k, d, d)}, got {c.shape}")
        object.__setattr__(self, "weights", w)
        object.__setattr__(self, "means", m)
        object.__setattr__(self, "covariances", c)

    @property
    def n_components(self) -> int:
        return int(self.means.shape[0])

    @property
    def n_dims(self) -> int:
        return int(self.means.shape[1])

    @cached_property
    def _whitening(self) -> tuple[np.ndarray, np.ndarray]:
        return mvn.precision_cholesky(self.covariances)

    def component_log_prob(self, X: np.ndarray) -> np.ndarray:
        """log(pi_k N(x | mu_k, Sigma_k)) for every point and component: (N, K)."""
        X = _as_points(X, self.n_dims)
        W, log_det = self._whitening
        maha = mvn.mahalanobis_sq_components(X, self.means, W)
        with np.errstate(divide="ignore"):
            log_w = np.log(self.weights)
        return log_w[None, :] - 0.5 * (self.n_dims * mvn.LOG_2PI + log_det[None, :] + maha)

    def score_samples(self, X: np.ndarray) -> np.ndarray:
        """log p(x) for every point: (N,)."""
        return logsumexp(self.component_log_prob(X), axis=1)

    def log_likelihood(self, X: np.ndarray) -> float:
        """Total log-likelihood sum_n log p(x_n)."""
        return float(np.sum(self.score_samples(X)))

    def responsibilities(self, X: np.ndarray) -> np.ndarray:
        """Posterior probability of each component for each point: (N, K), rows sum to 1."""
        lp = self.component_log_prob(X)
        return np.exp(lp - logsumexp(lp, axis=1, keepdims=True))

    def n_parameters(self) -> int:
        """Free parameters, as scikit-learn counts them for covariance_type='full'."""
        return n_parameters(self.n_components, self.n_dims)

    def bic(self, X: np.ndarray) -> float:
        """Bayesian information criterion -2 log L + n_params log N (lower is better)."""
        X = _as_points(X, self.n_dims)
        return bic(self.log_likelihood(X), self.n_parameters(), X.shape[0])

    def marginal(self, dims: Iterable[int]) -> GMM:
        """The mixture of the marginals over the dimensions `dims`."""
        m, c = mvn.marginal(self.means, self.covariances, list(dims))
        return GMM(self.weights, m, c)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """n draws (n, D) from the mixture."""
        comp = rng.choice(self.n_components, size=n, p=self.weights / self.weights.sum())
        L = mvn.cholesky(self.covariances)
        z = rng.standard_normal((n, self.n_dims))
        return self.means[comp] + np.einsum("nij,nj->ni", L[comp], z)


def n_parameters(n_components: int, n_dims: int, n_frames: int = 1) -> int:
    """Free parameters of a full-covariance mixture (per frame: means and covariances;
    shared: K - 1 weights). With n_frames = 1 this is scikit-learn's count."""
    k, d = n_components, n_dims
    return int(k * n_frames * (d + d * (d + 1) // 2) + k - 1)


def bic(log_likelihood: float, n_params: int, n_samples: int) -> float:
    """-2 log L + n_params log N."""
    return float(-2.0 * log_likelihood + n_params * np.log(n_samples))


def _as_points(X: np.ndarray, d: int | None = None) -> np.ndarray:
    X = np.asarray(X, dtype=np.float64)
    if X.ndim == 1:
        X = X.reshape(1, -1)
    if X.ndim != 2:
        raise ValueError(f"points must be an (N, D) array, got shape {X.shape}")
    if d is not None and X.shape[1] != d:
        raise ValueError(f"points must have D={d} columns, got {X.shape[1]}")
    return X


# ---------------------------------------------------------------------------------------
# EM over stacked frame-local data: X has shape (N, P, D); a plain GMM has P = 1.


def floor_covariances(S: np.ndarray, floor: np.ndarray) -> np.ndarray:
    """Project covariances S (..., D, D) onto {Sigma >= diag(floor)}.

    This is the exact maximiser of the Gaussian log-likelihood with sample covariance S over
    that set: in floor-whitened coordinates the eigenvalues of S are clipped at 1."""
    s = np.sqrt(np.asarray(floor, dtype=np.float64))
    scale = s[:, None] * s[None, :]
    Sw = mvn.symmetrise(S / scale)
    w, U = np.linalg.eigh(Sw)
    w = np.maximum(w, 1.0)
    out = (U * w[..., None, :]) @ np.swapaxes(U, -1, -2)
    return mvn.symmetrise(out * scale)


def _floor_vector(reg_covar: float | np.ndarray, d: int) -> np.ndarray:
    f = np.broadcast_to(np.asarray(reg_covar, dtype=np.float64), (d,)).copy()
    if not np.all(np.isfinite(f)) or np.any(f <= 0):
        raise ValueError(f"reg_covar must be positive and finite, got {reg_covar!r}")
    return f


@dataclass(frozen=True, eq=False)
class _Params:
    weights: np.ndarray  # (K,)
    means: np.ndarray  # (K, P, D)
    covariances: np.ndarray  # (K, P, D, D)


def _outer(X: np.ndarray) -> np.ndarray:
    """Per-point outer products x x^T of every frame, flattened: (N, P D D)."""
    n = X.shape[0]
    return (X[:, :, :, None] * X[:, :, None, :]).reshape(n, -1)


def _m_step(X: np.ndarray, O: np.ndarray, resp: np.ndarray, floor: np.ndarray) -> _Params:
    """Weights, means and floored covariances from responsibilities, through the
    sufficient statistics sum_n r_nk x_n and sum_n r_nk x_n x_n^T (two matrix products)."""
    n, p, d = X.shape
    k = resp.shape[1]
    nk = resp.sum(axis=0) + _EPS  # (K,)
    means = (resp.T @ X.reshape(n, -1)).reshape(k, p, d) / nk[:, None, None]
    second = (resp.T @ O).reshape(k, p, d, d) / nk[:, None, None, None]
    covs = second - means[..., :, None] * means[..., None, :]
    covs = floor_covariances(covs, floor)
    weights = nk / (n + k * _EPS)
    return _Params(weights, means, covs)


def _component_log_prob(X: np.ndarray, p: _Params, O: np.ndarray | None = None) -> np.ndarray:
    """log pi_k + sum_p log N(X_np | mu_kp, Sigma_kp): (N, K).

    The summed Mahalanobis terms are expanded as vec(x x^T) . vec(Lambda) - 2 x . Lambda mu
    + mu . Lambda mu over all frames at once, i.e. two matrix products over the data."""
    n, nf, d = X.shape
    k = p.weights.shape[0]
    if O is None:
        O = _outer(X)
    W, log_det = mvn.precision_cholesky(p.covariances)  # (K,P,D,D), (K,P)
    lam = W @ np.swapaxes(W, -1, -2)  # Sigma^{-1}
    eta = (lam @ p.means[..., None])[..., 0]  # (K, P, D)
    const = np.einsum("kpd,kpd->k", p.means, eta)
    maha = O @ lam.reshape(k, -1).T - 2.0 * (X.reshape(n, -1) @ eta.reshape(k, -1).T)
    maha += const[None, :]
    with np.errstate(divide="ignore"):
        log_w = np.log(p.weights)
    return log_w[None, :] - 0.5 * (nf * d * mvn.LOG_2PI + log_det.sum(axis=1)[None, :] + maha)


def _e_step(X: np.ndarray, O: np.ndarray, p: _Params) -> tuple[float, np.ndarray]:
    lp = _component_log_prob(X, p, O)
    lse = logsumexp(lp, axis=1, keepdims=True)
    return float(lse.sum()), np.exp(lp - lse)


def kmeans_plusplus(X: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """k-means++ seeding: indices (k,) of the chosen centres in X (N, D)."""
    n = X.shape[0]
    idx = np.empty(k, dtype=np.intp)
    idx[0] = rng.integers(n)
    d2 = np.sum((X - X[idx[0]]) ** 2, axis=1)
    for j in range(1, k):
        total = d2.sum()
        if total <= 0:
            idx[j] = rng.integers(n)
        else:
            idx[j] = rng.choice(n, p=d2 / total)
        d2 = np.minimum(d2, np.sum((X - X[idx[j]]) ** 2, axis=1))
    return idx


def kmeans_labels(
    X: np.ndarray, k: int, rng: np.random.Generator, n_iter: int = 20
) -> np.ndarray:
    """Hard labels (N,) from k-means++ seeding followed by at most `n_iter` Lloyd steps."""
    centres = X[kmeans_plusplus(X, k, rng)].copy()
    labels = np.full(X.shape[0], -1, dtype=np.intp)
    for _ in range(n_iter):
        d2 = np.sum((X[:, None, :] - centres[None, :, :]) ** 2, axis=2)
        new = np.argmin(d2, axis=1)
        if np.array_equal(new, labels):
            break
        labels = new
        for j in range(k):
            members = labels == j
            if np.any(members):
                centres[j] = X[members].mean(axis=0)
    return labels


def time_labels(t: np.ndarray, k: int) -> np.ndarray:
    """Calinon's time-based initialisation: K equal bins over the range of t."""
    t = np.asarray(t, dtype=np.float64)
    lo, hi = float(t.min()), float(t.max())
    span = hi - lo if hi > lo else 1.0
    return np.minimum(((t - lo) / span * k).astype(np.intp), k - 1)


@dataclass(frozen=True, eq=False)
class EMTrace:
    """What one EM run did: the log-likelihood of every parameter set it visited (the
    initial one first, the returned one last), whether it met the tolerance, and how many
    iterations it ran."""

    log_likelihood_history: np.ndarray
    converged: bool
    n_iter: int

    @property
    def log_likelihood(self) -> float:
        return float(self.log_likelihood_history[-1])


def _em(
    X: np.ndarray,
    n_components: int,
    rng: np.random.Generator,
    *,
    init: str,
    time_dim: int,
    reg_covar: float | np.ndarray,
    tol: float,
    max_iter: int,
) -> tuple[_Params, EMTrace]:
    """One EM run on stacked data X (N, P, D)."""
    n, _, d = X.shape
    k = n_components
    if init not in INITS:
        raise ValueError(f"init must be one of {INITS}, got {init!r}")
    if not 1 <= k <= n:
        raise ValueError(f"n_components must be between 1 and the {n} data points, got {k}")
    if max_iter < 0:
        raise ValueError(f"max_iter must be >= 0, got {max_iter}")
    floor = _floor_vector(reg_covar, d)
    # EM is translation invariant; centring keeps the sufficient statistics well scaled
    shift = X.mean(axis=0)
    X = X - shift
    O = _outer(X)
    if init == "time":
        labels = time_labels(X[:, 0, time_dim], k)
    else:
        labels = kmeans_labels(X.reshape(n, -1), k, rng)
    resp = np.zeros((n, k))
    resp[np.arange(n), labels] = 1.0
    params = _m_step(X, O, resp, floor)
    ll, resp = _e_step(X, O, params)
    history = [ll]
    converged = False
    while len(history) <= max_iter:
        params = _m_step(X, O, resp, floor)
        ll, resp = _e_step(X, O, params)
        history.append(ll)
        if abs(history[-1] - history[-2]) < tol * n:
            converged = True
            break
    it = len(history) - 1
    params = _Params(params.weights, params.means + shift[None], params.covariances)
    return params, EMTrace(np.asarray(history), converged, it)


@dataclass(frozen=True, eq=False)
class GMMFit:
    """A fitted GMM and the trace of the EM run that produced it."""

    gmm: GMM
    trace: EMTrace

    @property
    def log_likelihood_history(self) -> np.ndarray:
        return self.trace.log_likelihood_history

    @property
    def log_likelihood(self) -> float:
        return self.trace.log_likelihood


def fit_gmm(
    X: np.ndarray,
    n_components: int,
    rng: np.random.Generator,
    *,
    init: str = "kmeans++",
    time_dim: int = 0,
    reg_covar: float | np.ndarray = REG_COVAR,
    tol: float = DEFAULT_TOL,
    max_iter: int = DEFAULT_MAX_ITER,
    n_init: int = 1,
) -> GMMFit:
    """Fit a K-component full-covariance GMM to X (N, D) by EM.

    `init` is 'kmeans++' (seeded by `rng`) or 'time' (bins of column `time_dim`).
    `reg_covar` is the covariance floor (scalar or per dimension, see the module docstring).
    EM stops when the mean log-likelihood per point improves by less than `tol`, or after
    `max_iter` iterations. With `n_init` > 1 (k-means++ only) the best of that many runs is
    returned."""
    X = _as_points(X)
    if not np.all(np.isfinite(X)):
        raise ValueError("points contain NaN or infinite values")
    runs = 1 if init == "time" else max(1, int(n_init))
    best: tuple[_Params, EMTrace] | None = None
    for _ in range(runs):
        p, trace = _em(
            X[:, None, :],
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
    return GMMFit(GMM(p.weights, p.means[:, 0], p.covariances[:, 0]), trace)


# ---------------------------------------------------------------------------------------
# Choosing K by BIC


@dataclass(frozen=True)
class BicRow:
    k: int
    bic: float
    log_likelihood: float
    n_parameters: int
    n_iter: int
    converged: bool


@dataclass(frozen=True)
class BicTable:
    """BIC of every K tried (lower is better), with the K chosen (the minimum unless fixed)."""

    rows: tuple[BicRow, ...]
    n_samples: int
    chosen: int = field(default=-1)

    def __post_init__(self) -> None:
        if not self.rows:
            raise ValueError("a BIC table needs at least one row")
        if self.chosen == -1:
            object.__setattr__(self, "chosen", self.best_k)
        if self.chosen not in self.ks:
            raise ValueError(f"chosen K={self.chosen} is not in the table's K {self.ks}")

    @property
    def ks(self) -> tuple[int, ...]:
        return tuple(r.k for r in self.rows)

    @property
    def best_k(self) -> int:
        return min(self.rows, key=lambda r: (r.bic, r.k)).k

    def as_dict(self) -> dict[int, float]:
        """K -> BIC."""
        return {r.k: r.bic for r in self.rows}

    def row(self, k: int) -> BicRow:
        for r in self.rows:
            if r.k == k:
                return r
        raise KeyError(k)


def _check_k_range(k_range: Iterable[int], n_samples: int) -> list[int]:
    ks = sorted({int(k) for k in k_range})
    if not ks:
        raise ValueError("k_range is empty")
    if ks[0] < 1 or ks[-1] > n_samples:
        raise ValueError(f"every K must be in 1..{n_samples} (the data points), got {ks}")
    return ks


def bic_search(
    fit: Callable[[int], tuple[M, EMTrace, int, float]],
    ks: Iterable[int],
    n_samples: int,
) -> tuple[BicTable, dict[int, M]]:
    """Run `fit(k) -> (model, trace, n_params, bic)` for every K; return the table and the
    fitted models by K."""
    rows = []
    models: dict[int, M] = {}
    for k in ks:
        model, trace, n_par, b = fit(k)
        rows.append(
            BicRow(k, float(b), trace.log_likelihood, int(n_par), trace.n_iter, trace.converged)
        )
        models[k] = model
    return BicTable(tuple(rows), n_samples), models


def select_k_by_bic(
    X: np.ndarray,
    k_range: Iterable[int],
    rng: np.random.Generator,
    **fit_kwargs: object,
) -> tuple[int, BicTable]:
    """Fit a GMM for every K in `k_range` and return the K of lowest BIC and the table.
    `fit_kwargs` go to `fit_gmm` (init, reg_covar, tol, max_iter, n_init)."""
    X = _as_points(X)
    ks = _check_k_range(k_range, X.shape[0])

    def fit(k: int) -> tuple[GMM, EMTrace, int, float]:
        f = fit_gmm(X, k, rng, **fit_kwargs)  # type: ignore[arg-type]
        return f.gmm, f.trace, f.gmm.n_parameters(), f.gmm.bic(X)

    table, _ = bic_search(fit, ks, X.shape[0])
    return table.best_k, table
