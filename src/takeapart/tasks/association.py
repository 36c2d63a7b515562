"""Association of detections with known instances: the Hungarian method on Euclidean
distance within a gate (`scipy.optimize.linear_sum_assignment`), for the task book."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment


def associate(
    anchors: Sequence[np.ndarray], points: np.ndarray, gate: float
) -> list[tuple[int, int]]:
    """Hungarian matching of anchors to points on Euclidean distance; pairs beyond `gate`
    are dropped (and never forced: out-of-gate entries carry a prohibitive cost)."""
    if len(anchors) == 0 or len(points) == 0:
        return []
    A = np.asarray(anchors, dtype=np.float64).reshape(-1, 3)
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    C = np.linalg.norm(A[:, None, :] - P[None, :, :], axis=2)
    big = 1e6 * (1.0 + gate + float(C.max()))
    rows, cols = linear_sum_assignment(np.where(C <= gate, C, big))
    return [(int(r), int(c)) for r, c in zip(rows, cols, strict=True) if C[r, c] <= gate]
