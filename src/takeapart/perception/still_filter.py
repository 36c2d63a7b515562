"""The self filter's verdicts against the bodies that stand still, kept per pixel.

The self filter drops a point within the padding of any excluded body. A fixed camera looks
at the static cell and the known parts (the planning scene's boxes) in every frame, and most
of its pixels see the same surface as in the last frame: the same depth gives the same
point, and the same point and the same still bodies give the same verdict. So the verdict
against the still bodies is kept per pixel and worked out again only for the pixels whose
depth changed (an arm moved over them), or for all of them when the still bodies or the
camera changed. The verdict against the moving bodies (the arms, what they hold) is worked
out every frame. A point is dropped when either verdict drops it: the least distance to the
union of the bodies is within the padding exactly when the least to one part of it is.
"""

from __future__ import annotations

import numpy as np

from takeapart.perception.exclusion import ExcludedBodies
from takeapart.perception.exclusion_kernels import least_distance_near


class StillVerdicts:
    """Per pixel of one camera: whether its point lies within the padding of a still body."""

    def __init__(self) -> None:
        self._key: tuple | None = None
        self._depth: np.ndarray | None = None
        self._drop: np.ndarray | None = None
        self.recomputed = 0  # pixels whose verdict was worked out (for tests and benches)

    @staticmethod
    def _bodies_key(still: ExcludedBodies) -> tuple:
        return (
            still.capsule_a.tobytes(),
            still.capsule_b.tobytes(),
            still.capsule_radius.tobytes(),
            still.sphere_center.tobytes(),
            still.sphere_radius.tobytes(),
            still.box_T_world_box.tobytes(),
            still.box_half_extents.tobytes(),
            still.padding,
        )

    def verdicts(
        self,
        depth: np.ndarray,
        T: np.ndarray,
        pixels: np.ndarray,
        points: np.ndarray,
        still: ExcludedBodies,
    ) -> np.ndarray:
        """(N,) bool for `points` (3,N rows, world), back-projected from the flat pixel
        indices `pixels` of `depth` seen from `T`: within `still.padding` of a still body."""
        z = np.asarray(depth, dtype=np.float64)
        key = (z.shape, np.asarray(T, float).tobytes(), self._bodies_key(still))
        if self._key != key or self._depth is None or self._drop is None:
            self._key = key
            self._depth = np.full(z.shape, np.nan)
            self._drop = np.zeros(z.shape, dtype=bool)
            stale = np.ones(pixels.shape[0], dtype=bool)
        else:
            flat_prev = self._depth.reshape(-1)[pixels]
            stale = flat_prev != z.reshape(-1)[pixels]  # NaN (never seen) compares unequal
        out = self._drop.reshape(-1)[pixels]
        if stale.any():
            idx = np.flatnonzero(stale)
            pts = np.ascontiguousarray(points[:, idx].T)
            out[idx] = least_distance_near(still, pts, still.padding) <= still.padding
            self._drop.reshape(-1)[pixels[idx]] = out[idx]
            self.recomputed += idx.size
        self._depth.reshape(-1)[pixels] = z.reshape(-1)[pixels]
        return out
