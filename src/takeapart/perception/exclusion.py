"""The self filter's bodies: capsules, spheres and oriented boxes (robot links, held parts,
the static cell) whose points never enter the occupancy map, with exact signed distances
and a pruned variant that computes them only where they can decide."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from takeapart.perception.camera import Box, Capsule, Sphere

__all__ = ["ExcludedBodies"]


def _empty3() -> np.ndarray:
    return np.zeros((0, 3))


def _empty1() -> np.ndarray:
    return np.zeros(0)


@dataclass(frozen=True, eq=False)
class ExcludedBodies:
    """Bodies whose points must never enter the map (robot links, attached parts).

    Capsules (segments ``capsule_a``-``capsule_b``, (M,3) each, with ``capsule_radius``
    (M,)), spheres, and oriented boxes (``box_T_world_box`` (B,4,4), ``box_half_extents``
    (B,3)), all in the world frame. A point is excluded when its distance to a body is at
    most ``padding`` (metres), MoveIt's self-filter padding.
    """

    capsule_a: np.ndarray = field(default_factory=_empty3)
    capsule_b: np.ndarray = field(default_factory=_empty3)
    capsule_radius: np.ndarray = field(default_factory=_empty1)
    sphere_center: np.ndarray = field(default_factory=_empty3)
    sphere_radius: np.ndarray = field(default_factory=_empty1)
    box_T_world_box: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 4)))
    box_half_extents: np.ndarray = field(default_factory=_empty3)
    padding: float = 0.04

    def __post_init__(self) -> None:
        def arr(name: str, shape_tail: tuple[int, ...]) -> np.ndarray:
            a = np.asarray(getattr(self, name), dtype=np.float64)
            a = a.reshape((-1, *shape_tail)) if a.size else np.zeros((0, *shape_tail))
            object.__setattr__(self, name, a)
            return a

        a = arr("capsule_a", (3,))
        b = arr("capsule_b", (3,))
        r = arr("capsule_radius", ())
        c = arr("sphere_center", (3,))
        s = arr("sphere_radius", ())
        T = arr("box_T_world_box", (4, 4))
        h = arr("box_half_extents", (3,))
        if not (a.shape[0] == b.shape[0] == r.shape[0]):
            raise ValueError("capsule_a, capsule_b and capsule_radius must have equal lengths")
        if c.shape[0] != s.shape[0]:
            raise ValueError("sphere_center and sphere_radius must have equal lengths")
        if T.shape[0] != h.shape[0]:
            raise ValueError("box_T_world_box and box_half_extents must have equal lengths")
        if self.padding < 0:
            raise ValueError(f"padding must be >= 0, got {self.padding}")

    @classmethod
    def from_shapes(
        cls,
        capsules: Sequence[Capsule] = (),
        spheres: Sequence[Sphere] = (),
        boxes: Sequence[Box] = (),
        padding: float = 0.04,
    ) -> ExcludedBodies:
        return cls(
            capsule_a=np.array([c.a for c in capsules], dtype=float).reshape(-1, 3),
            capsule_b=np.array([c.b for c in capsules], dtype=float).reshape(-1, 3),
            capsule_radius=np.array([c.radius for c in capsules], dtype=float),
            sphere_center=np.array([s.center for s in spheres], dtype=float).reshape(-1, 3),
            sphere_radius=np.array([s.radius for s in spheres], dtype=float),
            box_T_world_box=np.array([b.T_world_box for b in boxes], dtype=float).reshape(-1, 4, 4),
            box_half_extents=np.array([b.half_extents for b in boxes], dtype=float).reshape(-1, 3),
            padding=padding,
        )

    def merged(self, other: ExcludedBodies) -> ExcludedBodies:
        """Both sets of bodies; the larger padding."""
        return ExcludedBodies(
            np.concatenate([self.capsule_a, other.capsule_a]),
            np.concatenate([self.capsule_b, other.capsule_b]),
            np.concatenate([self.capsule_radius, other.capsule_radius]),
            np.concatenate([self.sphere_center, other.sphere_center]),
            np.concatenate([self.sphere_radius, other.sphere_radius]),
            np.concatenate([self.box_T_world_box, other.box_T_world_box]),
            np.concatenate([self.box_half_extents, other.box_half_extents]),
            max(self.padding, other.padding),
        )

    @property
    def empty(self) -> bool:
        return (
            self.capsule_radius.size == 0
            and self.sphere_radius.size == 0
            and self.box_half_extents.shape[0] == 0
        )

    @property
    def n_bodies(self) -> int:
        """Capsules, then spheres, then boxes."""
        return self.capsule_radius.size + self.sphere_radius.size + self.box_half_extents.shape[0]

    def surface_distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (N,) from each point to the union of the bodies (negative
        inside, no padding); +inf when there are no bodies."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if self.n_bodies == 0:
            return np.full(p.shape[0], np.inf)
        return self.body_distances(p).min(axis=1)

    def body_distances(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (N, n_bodies) from each point to each body (no padding)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        out = np.empty((p.shape[0], self.n_bodies))
        for j in range(self.n_bodies):
            out[:, j] = self.body_distance(p, j)
        return out

    def bounding_spheres(self) -> tuple[np.ndarray, np.ndarray]:
        """Centre (n_bodies,3) and radius (n_bodies,) of a sphere around each body."""
        c = np.concatenate(
            [
                0.5 * (self.capsule_a + self.capsule_b),
                self.sphere_center,
                self.box_T_world_box[:, :3, 3],
            ]
        )
        r = np.concatenate(
            [
                0.5 * np.linalg.norm(self.capsule_b - self.capsule_a, axis=1) + self.capsule_radius,
                self.sphere_radius,
                np.linalg.norm(self.box_half_extents, axis=1),
            ]
        )
        return c.reshape(-1, 3), r

    def body_distances_near(self, points: np.ndarray, cutoff: float) -> np.ndarray:
        """``body_distances``, exact wherever the distance can be at most ``cutoff`` and
        +inf elsewhere (where a bounding sphere puts the body farther than ``cutoff``).
        ``points`` sorted by x (as voxel keys are) make the pruning cheap: each body looks
        only at the x slab it can reach."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        out = np.full((p.shape[0], self.n_bodies), np.inf)
        if p.shape[0] == 0:
            return out
        c, r = self.bounding_spheres()
        x = p[:, 0]
        x_sorted = bool(np.all(x[1:] >= x[:-1]))
        reach = r + cutoff + 1e-9  # a hair of slack: never prune a body on a rounding tie
        for j in range(self.n_bodies):
            if x_sorted:
                i0 = np.searchsorted(x, c[j, 0] - reach[j], "left")
                i1 = np.searchsorted(x, c[j, 0] + reach[j], "right")
                sl = np.arange(i0, i1)
            else:
                sl = np.arange(p.shape[0])
            if sl.size == 0:
                continue
            d = p[sl] - c[j]
            sel = sl[np.einsum("ij,ij->i", d, d) <= reach[j] ** 2]
            if sel.size:
                out[sel, j] = self.body_distance(p[sel], j)
        return out

    def body_distance(self, points: np.ndarray, j: int) -> np.ndarray:
        """Signed distance (N,) from each point to body ``j`` (no padding)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        nc, ns = self.capsule_radius.size, self.sphere_radius.size
        if j < nc:
            a, b = self.capsule_a[j], self.capsule_b[j]
            ab = b - a
            ap = p - a
            ab2 = float(ab @ ab)
            t = np.clip(ap @ ab / ab2, 0.0, 1.0) if ab2 > 0 else np.zeros(p.shape[0])
            ap -= t[:, None] * ab
            return np.sqrt(np.einsum("ij,ij->i", ap, ap)) - self.capsule_radius[j]
        if j < nc + ns:
            d = p - self.sphere_center[j - nc]
            return np.sqrt(np.einsum("ij,ij->i", d, d)) - self.sphere_radius[j - nc]
        T = self.box_T_world_box[j - nc - ns]
        q = np.abs((p - T[:3, 3]) @ T[:3, :3]) - self.box_half_extents[j - nc - ns]
        outside = np.sqrt(np.einsum("ij,ij->i", np.maximum(q, 0.0), np.maximum(q, 0.0)))
        return outside + np.minimum(q.max(axis=1), 0.0)

    def contains(self, points: np.ndarray) -> np.ndarray:
        """True for points within ``padding`` of a body (the points the filter removes)."""
        return self.surface_distance(points) <= self.padding
