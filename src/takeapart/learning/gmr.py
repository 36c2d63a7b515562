"""Gaussian mixture regression (GMR): a reference trajectory and its covariance from a GMM.

Written on numpy (no library needed: it is conditioning of every component, batched). For
the adapted GMM of a reproduction, conditioning on the phase t gives, per component,

    mu_k(t) = mu_k,x + S_k,xt S_k,tt^{-1} (t - mu_k,t),  S_k = S_k,xx - S_k,xt S_k,tt^{-1} S_k,tx,

with weights h_k(t) proportional to pi_k N(t | mu_k,t, S_k,tt). The regression returns the
mixture mean sum_k h_k mu_k(t) and the mixture's total covariance
sum_k h_k (S_k + mu_k mu_k^T) - mu mu^T (law of total covariance). Calinon's tutorial
sometimes keeps only sum_k h_k^2 S_k or sum_k h_k S_k; the total covariance is the exact
second moment of the conditional mixture and also grows where components disagree, which is
what a planner wants to know.

The phase t is normalised time in [0, 1] (see `takeapart.learning.train`); multiply by a
duration (for example the training summary's mean demonstration duration) for seconds.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.special import logsumexp

from takeapart.learning import mvn
from takeapart.learning.gmm import GMM


@dataclass(frozen=True, eq=False)
class ReferencePath:
    """GMR output at M query times: times (M,), means (M, Dout), covariances (M, Dout, Dout).
    For the adapted TP-GMM, `means` are Cartesian positions in the base frame (metres)."""

    times: np.ndarray
    means: np.ndarray
    covariances: np.ndarray

    def __post_init__(self) -> None:
        for name in ("times", "means", "covariances"):
            a = np.array(getattr(self, name), dtype=np.float64, copy=True)
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def positions(self) -> np.ndarray:
        """Alias of `means`: the reference path's points (M, 3)."""
        return self.means

    @property
    def length_m(self) -> float:
        """Polyline length of the mean path."""
        return float(np.sum(np.linalg.norm(np.diff(self.means, axis=0), axis=1)))


def regress(
    gmm: GMM,
    x_in: np.ndarray,
    in_idx: Sequence[int] = (0,),
    out_idx: Sequence[int] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """GMR of the dimensions `out_idx` (default: all but `in_idx`) on `in_idx`.

    x_in: (M,) for one input dimension, or (M, Din). Returns means (M, Dout), covariances
    (M, Dout, Dout) and the component weights h (M, K)."""
    i = np.asarray(in_idx, dtype=np.intp).reshape(-1)
    o = (
        np.setdiff1d(np.arange(gmm.n_dims), i)
        if out_idx is None
        else np.asarray(out_idx, dtype=np.intp).reshape(-1)
    )
    x = np.asarray(x_in, dtype=np.float64)
    if x.ndim == 1 and i.size == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[1] != i.size:
        raise ValueError(f"x_in must have shape (M, {i.size}), got {np.shape(x_in)}")
    mu_i, cov_i = mvn.marginal(gmm.means, gmm.covariances, i)
    with np.errstate(divide="ignore"):
        log_h = mvn.log_pdf_components(x, mu_i, cov_i) + np.log(gmm.weights)[None, :]
    h = np.exp(log_h - logsumexp(log_h, axis=1, keepdims=True))  # (M, K)
    cond_mean, cond_cov = mvn.condition(gmm.means, gmm.covariances, i, x, o)  # (K,M,Do),(K,Do,Do)
    mean = np.einsum("mk,kmd->md", h, cond_mean)
    second = np.einsum("mk,kde->mde", h, cond_cov) + np.einsum(
        "mk,kmd,kme->mde", h, cond_mean, cond_mean
    )
    cov = mvn.symmetrise(second - mean[:, :, None] * mean[:, None, :])
    return mean, cov, h


def reference_path(
    gmm: GMM,
    times: np.ndarray | None = None,
    n_points: int = 50,
    time_dim: int = 0,
    out_idx: Sequence[int] | None = None,
) -> ReferencePath:
    """The GMR reference trajectory of an adapted GMM over the phase: at `times`, or at
    `n_points` evenly spaced phases in [0, 1]. `out_idx` defaults to every dimension but
    time (for [t, x, y, z]: the position)."""
    t = np.linspace(0.0, 1.0, int(n_points)) if times is None else np.asarray(times, float)
    t = t.reshape(-1)
    mean, cov, _ = regress(gmm, t, (time_dim,), out_idx)
    return ReferencePath(t, mean, cov)
