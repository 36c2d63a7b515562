"""The high-likelihood region Q of an adapted TP-GMM in Cartesian space, for the planner.

The paper's GMM-informed planner keeps only samples whose forward kinematics lie in Q, "the
high-likelihood region" of the reproduced model. Here Q is made precise and cheap:

* Marginalise out time: each adapted component k gives the spatial Gaussian
  N(mu_k, Sigma_k) over (x, y, z) (its spatial block).
* A point x is in Q when, for at least one component, the squared Mahalanobis distance
  (x - mu_k)^T Sigma_k^{-1} (x - mu_k) is at most the bound

      r^2 = chi2.ppf(quantile, 3),   quantile = 0.95 by default (r^2 = 7.815, r = 2.80),

  i.e. Q is the union of the ellipsoids that hold `quantile` of each component's mass. This
  is the 3-D counterpart of the 1-D "2 sigma" band (95.4 %); the authors' later sampler
  study truncated at a Mahalanobis distance of 2 (`RegionQ.from_gmm(gmm, n_sigma=2.0)`, which
  holds 73.9 % of a 3-D Gaussian's mass). Both are configurable. Components of weight below
  `min_weight` (default 0: all) can be left out of Q.
* Sampling in Q: pick a component by weight, then draw exactly from its Gaussian truncated to
  the ellipsoid. In whitened coordinates the Gaussian is spherical, so the direction is
  uniform on the sphere and the squared radius is chi-square(3) truncated to [0, r^2]. For
  the usual bounds (a ball holding >= 25 % of the mass) the draw is a standard normal
  rejected outside the ball in whitened space (exact; acceptance 95 % at the default
  bound), otherwise the radius comes from the inverse truncated chi-square CDF
  (`scipy.special.gammaincinv`, slower per draw). Vectorised, one matrix product per
  component, i.i.d. order, seeded by the caller's Generator. (Where ellipsoids overlap, the
  draw density is the sum of the truncated components, as in the authors' sampler; every
  draw is in Q.)

The reference path (GMR mean points with covariances) is exposed as `RegionQ.reference_path`
for planners that steer along the demonstrated trajectory.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy.special import gammainc, gammaincinv

from takeapart.learning import mvn
from takeapart.learning.gmm import GMM
from takeapart.learning.gmr import ReferencePath, reference_path

DEFAULT_QUANTILE = 0.95
"""Default chi-square quantile of the membership bound (per component)."""

SPATIAL_DIMS: tuple[int, ...] = (1, 2, 3)
TIME_DIM = 0


def chi2_bound(quantile: float = DEFAULT_QUANTILE, dof: int = 3) -> float:
    """Squared Mahalanobis bound holding `quantile` of a `dof`-dimensional Gaussian's mass."""
    if not 0.0 < quantile < 1.0:
        raise ValueError(f"quantile must be in (0, 1), got {quantile!r}")
    # chi2.ppf(q, k) = 2 P^{-1}(k/2, q), without scipy.stats' per-call overhead
    return float(2.0 * gammaincinv(0.5 * dof, quantile))


@dataclass(frozen=True, eq=False)
class RegionQ:
    """Q: the union of the components' Mahalanobis ellipsoids d^2 <= bound_sq in (x, y, z).

    weights (K,), means (K, 3), covariances (K, 3, 3) are the spatial marginals of the
    adapted GMM `gmm` (kept for the reference path; None when Q was built from spatial
    Gaussians directly)."""

    weights: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    bound_sq: float
    gmm: GMM | None = field(default=None, compare=False)
    time_dim: int = TIME_DIM
    spatial_dims: tuple[int, ...] = SPATIAL_DIMS

    def __post_init__(self) -> None:
        for name in ("weights", "means", "covariances"):
            a = np.array(getattr(self, name), dtype=np.float64, copy=True)
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        k = self.weights.shape[0]
        if k < 1 or self.means.ndim != 2 or self.means.shape[0] != k:
            raise ValueError(f"means must have shape (K={k}, D), got {self.means.shape}")
        d = self.means.shape[1]
        if self.covariances.shape != (k, d, d):
            raise ValueError(f"covariances must be {(k, d, d)}, got {self.covariances.shape}")
        if not (np.isfinite(self.bound_sq) and self.bound_sq > 0):
            raise ValueError(f"bound_sq must be positive, got {self.bound_sq!r}")
        object.__setattr__(self, "bound_sq", float(self.bound_sq))

    @classmethod
    def from_gmm(
        cls,
        gmm: GMM,
        quantile: float = DEFAULT_QUANTILE,
        *,
        n_sigma: float | None = None,
        spatial_dims: Sequence[int] = SPATIAL_DIMS,
        time_dim: int = TIME_DIM,
        min_weight: float = 0.0,
    ) -> RegionQ:
        """Q of an adapted GMM: the spatial block of each component, with the bound
        chi2.ppf(quantile, 3), or n_sigma^2 when `n_sigma` is given."""
        dims = tuple(int(i) for i in spatial_dims)
        bound_sq = chi2_bound(quantile, len(dims)) if n_sigma is None else float(n_sigma) ** 2
        m, c = mvn.marginal(gmm.means, gmm.covariances, dims)
        keep = gmm.weights >= min_weight
        if not np.any(keep):
            raise ValueError(f"no component has weight >= min_weight={min_weight}")
        w = gmm.weights[keep]
        return cls(w / w.sum(), m[keep], c[keep], bound_sq, gmm, time_dim, dims)

    @property
    def n_components(self) -> int:
        return int(self.weights.shape[0])

    @property
    def quantile(self) -> float:
        """Mass of each component inside its ellipsoid."""
        return float(gammainc(0.5 * self.means.shape[1], 0.5 * self.bound_sq))

    @cached_property
    def _factors(self) -> tuple[np.ndarray, np.ndarray]:
        """Cholesky factors L (K, 3, 3) and whitening matrices W = L^{-T}."""
        L = mvn.cholesky(self.covariances)
        W = np.swapaxes(np.linalg.inv(L), -1, -2)
        return L, W

    # -- membership --------------------------------------------------------------------

    def mahalanobis_sq(self, points: np.ndarray) -> np.ndarray:
        """Squared Mahalanobis distances (N, K) of points (N, 3) to every component."""
        P = np.asarray(points, dtype=np.float64).reshape(-1, self.means.shape[1])
        _, W = self._factors
        return mvn.mahalanobis_sq_components(P, self.means, W)

    def contains(self, points: np.ndarray) -> bool | np.ndarray:
        """Whether points are in Q: a bool for one point (3,), a bool array (N,) for (N, 3)."""
        arr = np.asarray(points, dtype=np.float64)
        inside = np.any(self.mahalanobis_sq(arr) <= self.bound_sq, axis=1)
        if arr.ndim == 1:
            return bool(inside[0])
        return inside

    def log_density(self, points: np.ndarray) -> np.ndarray:
        """Log-density (N,) of the untruncated spatial mixture at points (N, 3)."""
        return GMM(self.weights, self.means, self.covariances).score_samples(points)

    # -- sampling ----------------------------------------------------------------------

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """n points (n, 3) in Q, i.i.d.: a component by weight, then its Gaussian truncated
        to the bound (exact)."""
        n = int(n)
        if n < 0:
            raise ValueError(f"n must be >= 0, got {n}")
        L, _ = self._factors
        z = self._truncated_standard(n, rng)
        counts = rng.multinomial(n, self.weights / self.weights.sum())
        out = np.empty_like(z)
        start = 0
        for k in np.flatnonzero(counts):  # K blocks, each one matrix product
            stop = start + int(counts[k])
            np.matmul(z[start:stop], L[k].T, out=out[start:stop])
            out[start:stop] += self.means[k]
            start = stop
        return out[rng.permutation(n)]

    def _truncated_standard(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """n draws of a standard normal in D dimensions truncated to |z|^2 <= bound_sq.

        When the ball holds a good share of the mass (the usual case, e.g. 95 %), by
        rejection in whitened space (exact, acceptance = that share); otherwise direction
        uniform on the sphere and squared radius by the inverse truncated chi-square CDF."""
        d = self.means.shape[1]
        mass = float(gammainc(0.5 * d, 0.5 * self.bound_sq))
        if mass >= 0.25:
            out = np.empty((n, d))
            have = 0
            while have < n:
                need = n - have
                z = rng.standard_normal((int(need / mass * 1.05) + 16, d))
                z = z[np.einsum("nd,nd->n", z, z) <= self.bound_sq]
                take = min(need, z.shape[0])
                out[have : have + take] = z[:take]
                have += take
            return out
        direction = rng.standard_normal((n, d))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        # a hair inside the bound so that no draw rounds out of it
        cdf_max = gammainc(0.5 * d, 0.5 * self.bound_sq * (1.0 - 1e-9))
        r = np.sqrt(2.0 * gammaincinv(0.5 * d, rng.random(n) * cdf_max))
        return direction * r[:, None]

    # -- geometry for planners ---------------------------------------------------------

    def component_boxes(self) -> np.ndarray:
        """Axis-aligned boxes (K, 2, 3) (min corner, max corner) enclosing each ellipsoid."""
        half = np.sqrt(self.bound_sq * np.diagonal(self.covariances, axis1=1, axis2=2))
        return np.stack([self.means - half, self.means + half], axis=1)

    def bounds(self) -> np.ndarray:
        """The axis-aligned box (2, 3) enclosing all of Q."""
        boxes = self.component_boxes()
        return np.stack([boxes[:, 0].min(axis=0), boxes[:, 1].max(axis=0)])

    def reference_path(
        self, n_points: int = 50, times: np.ndarray | None = None
    ) -> ReferencePath:
        """The GMR reference path (mean points over the phase [0, 1], with covariances) of
        the adapted model Q came from."""
        if self.gmm is None:
            raise ValueError("this Q was built without its adapted GMM: no reference path")
        return reference_path(
            self.gmm, times, n_points, time_dim=self.time_dim, out_idx=self.spatial_dims
        )
