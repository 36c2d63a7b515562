"""Multivariate normal helpers: log-density, Mahalanobis distance, conditioning, products.

Why this is written here on numpy/scipy rather than imported: the learning layer needs a few
small, batched Gaussian operations (one log-density for K components at once, a product of P
Gaussians for every component at once, conditioning of every component on time) and no
library offers them batched, with the conventions TP-GMM needs, without a heavy dependency.
The module follows the spirit of the `gmr` library's `mvn.py`, written from the formulas.

Conventions: a point set is an (N, D) array; a stack of Gaussians has means (..., D) and
covariances (..., D, D) with any leading batch shape; everything is float64. Densities are
evaluated through the Cholesky factor of the covariance, never through an explicit inverse
of the covariance and never through `det`, so a badly scaled (but positive definite)
covariance still gives a finite, accurate log-density.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

LOG_2PI = float(np.log(2.0 * np.pi))


def cholesky(cov: np.ndarray) -> np.ndarray:
    """Lower Cholesky factors L (L L^T = cov) of one or a stack of covariances (..., D, D).

    Raises `numpy.linalg.LinAlgError` with a readable message when a covariance is not
    positive definite."""
    cov = np.asarray(cov, dtype=np.float64)
    try:
        return np.linalg.cholesky(cov)
    except np.linalg.LinAlgError as exc:
        raise np.linalg.LinAlgError(
            f"covariance of shape {cov.shape} is not symmetric positive definite"
        ) from exc


def precision_cholesky(cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Whitening matrices and log-determinants of one or a stack of covariances.

    Returns (W, log_det) with W = L^{-T} (shape (..., D, D)) so that for a row vector
    d = x - mu, `d @ W` has identity covariance and |d @ W|^2 is the squared Mahalanobis
    distance; log_det = log|cov| (shape (...)).
    """
    L = cholesky(cov)
    d = L.shape[-1]
    eye = np.broadcast_to(np.eye(d), L.shape)
    # inverse of a lower-triangular factor; D is small (<= ~10) so a batched solve is fine
    L_inv = np.linalg.solve(L, eye)
    W = np.swapaxes(L_inv, -1, -2)
    log_det = 2.0 * np.sum(np.log(np.diagonal(L, axis1=-2, axis2=-1)), axis=-1)
    return W, log_det


def mahalanobis_sq(X: np.ndarray, mean: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """Squared Mahalanobis distances (N,) of the points X (N, D) to one Gaussian."""
    X = np.atleast_2d(np.asarray(X, dtype=np.float64))
    W, _ = precision_cholesky(cov)
    z = (X - np.asarray(mean, dtype=np.float64)) @ W
    return np.einsum("nd,nd->n", z, z)


def mahalanobis(X: np.ndarray, mean: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """Mahalanobis distances (N,) of the points X (N, D) to one Gaussian."""
    return np.sqrt(mahalanobis_sq(X, mean, cov))


def mahalanobis_sq_components(X: np.ndarray, means: np.ndarray, W: np.ndarray) -> np.ndarray:
    """Squared Mahalanobis distances (N, K) of points X (N, D) to K Gaussians given by
    means (K, D) and whitening matrices W (K, D, D) from `precision_cholesky`."""
    diff = X[None, :, :] - means[:, None, :]  # (K, N, D)
    z = diff @ W  # (K, N, D)
    return np.einsum("knd,knd->nk", z, z)


def log_pdf(X: np.ndarray, mean: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """Log-density (N,) of the points X (N, D) (or one point (D,)) under N(mean, cov)."""
    X = np.atleast_2d(np.asarray(X, dtype=np.float64))
    W, log_det = precision_cholesky(cov)
    z = (X - np.asarray(mean, dtype=np.float64)) @ W
    d = X.shape[1]
    return -0.5 * (d * LOG_2PI + log_det + np.einsum("nd,nd->n", z, z))


def log_pdf_components(X: np.ndarray, means: np.ndarray, covs: np.ndarray) -> np.ndarray:
    """Log-densities (N, K) of the points X (N, D) under each of K Gaussians
    (means (K, D), covariances (K, D, D)), in one batched evaluation."""
    X = np.atleast_2d(np.asarray(X, dtype=np.float64))
    means = np.asarray(means, dtype=np.float64)
    W, log_det = precision_cholesky(covs)
    maha = mahalanobis_sq_components(X, means, W)
    d = X.shape[1]
    return -0.5 * (d * LOG_2PI + log_det[None, :] + maha)


def _index(idx: Sequence[int] | np.ndarray) -> np.ndarray:
    return np.asarray(idx, dtype=np.intp).reshape(-1)


def condition(
    mean: np.ndarray,
    cov: np.ndarray,
    in_idx: Sequence[int] | np.ndarray,
    x_in: np.ndarray,
    out_idx: Sequence[int] | np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Condition one or a stack of Gaussians on the values of some dimensions.

    mean (..., D), cov (..., D, D); `in_idx` are the observed dimensions, `out_idx` the ones
    returned (default: all others). `x_in` is one observation (Din,) or M observations
    (M, Din). Returns the conditional means ((..., Dout) or (..., M, Dout)) and the
    conditional covariance (..., Dout, Dout), which does not depend on the observation:

        mu_o|i = mu_o + S_oi S_ii^{-1} (x_i - mu_i),   S_o|i = S_oo - S_oi S_ii^{-1} S_io.
    """
    mean = np.asarray(mean, dtype=np.float64)
    cov = np.asarray(cov, dtype=np.float64)
    d = mean.shape[-1]
    i = _index(in_idx)
    o = np.setdiff1d(np.arange(d), i) if out_idx is None else _index(out_idx)
    x = np.asarray(x_in, dtype=np.float64)
    single = x.ndim == 1
    x2 = x.reshape(1, -1) if single else x
    if x2.shape[-1] != i.size:
        raise ValueError(f"x_in has {x2.shape[-1]} values per observation, expected {i.size}")
    S_ii = cov[..., i[:, None], i[None, :]]
    S_io = cov[..., i[:, None], o[None, :]]
    S_oo = cov[..., o[:, None], o[None, :]]
    # gain^T = S_ii^{-1} S_io : (..., Din, Dout)
    gain_t = np.linalg.solve(S_ii, S_io)
    mu_i = mean[..., i]
    mu_o = mean[..., o]
    cond_mean = mu_o[..., None, :] + (x2 - mu_i[..., None, :]) @ gain_t  # (..., M, Dout)
    cond_cov = S_oo - np.swapaxes(S_io, -1, -2) @ gain_t
    cond_cov = 0.5 * (cond_cov + np.swapaxes(cond_cov, -1, -2))
    if single:
        cond_mean = cond_mean[..., 0, :]
    return cond_mean, cond_cov


def marginal(
    mean: np.ndarray, cov: np.ndarray, idx: Sequence[int] | np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Marginal over the dimensions `idx` of one or a stack of Gaussians."""
    i = _index(idx)
    mean = np.asarray(mean, dtype=np.float64)
    cov = np.asarray(cov, dtype=np.float64)
    return mean[..., i], cov[..., i[:, None], i[None, :]]


def product(means: np.ndarray, covs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Product of P Gaussians (precision-weighted fusion) along the first axis.

    means (P, ..., D), covs (P, ..., D, D). The (renormalised) product of Gaussian densities
    is Gaussian with precision sum_p Sigma_p^{-1} and mean
    Sigma (sum_p Sigma_p^{-1} mu_p). Returns (mean (..., D), cov (..., D, D)).
    In 1-D this is the closed form mu = (mu1 s2^2 + mu2 s1^2)/(s1^2 + s2^2),
    s^2 = s1^2 s2^2 / (s1^2 + s2^2).
    """
    means = np.asarray(means, dtype=np.float64)
    covs = np.asarray(covs, dtype=np.float64)
    prec = np.linalg.inv(covs)
    prec_sum = prec.sum(axis=0)
    eta = (prec @ means[..., None]).sum(axis=0)
    cov = np.linalg.inv(prec_sum)
    cov = 0.5 * (cov + np.swapaxes(cov, -1, -2))
    mean = (cov @ eta)[..., 0]
    return mean, cov


def sample(mean: np.ndarray, cov: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """n draws (n, D) from N(mean, cov)."""
    mean = np.asarray(mean, dtype=np.float64)
    L = cholesky(cov)
    z = rng.standard_normal((n, mean.shape[-1]))
    return mean + z @ L.T


def symmetrise(cov: np.ndarray) -> np.ndarray:
    """(cov + cov^T) / 2 over the last two axes."""
    return 0.5 * (cov + np.swapaxes(cov, -1, -2))
