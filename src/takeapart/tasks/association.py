"""Association of detections with known instances: the Hungarian method on Euclidean
distance within a gate (`scipy.optimize.linear_sum_assignment`), points on an instance's
footprint, and views smaller than what was seen of it before (a piece of it seen), for the
task book."""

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


def on_footprints(boxes: Sequence[tuple], points: np.ndarray) -> list[tuple[int, int]]:
    """Pairs (box, point), each at most once, of points that lie on a box's footprint:
    within half its extent's first two sides in its own frame (`boxes`: (T_world, extent);
    one with no extent holds nothing). The nearest free point to each box's centre first."""
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    pairs: list[tuple[int, int]] = []
    taken: set[int] = set()
    for bi, (T, extent) in enumerate(boxes):
        if extent is None or len(P) == 0:
            continue
        T = np.asarray(T, dtype=np.float64)
        local = (P - T[:3, 3]) @ T[:3, :3]
        inside = np.all(np.abs(local[:, :2]) <= np.asarray(extent, float)[:2] / 2, axis=1)
        order = np.argsort(np.linalg.norm(local, axis=1))
        free = [i for i in order if inside[i] and i not in taken]
        if free:
            taken.add(int(free[0]))
            pairs.append((bi, int(free[0])))
    return pairs


PIECE_SHRINK = 0.8  # a top face side under this share of the one seen before is a piece


def smaller_view(seen, known) -> bool:
    """Whether a top face of `seen` (an extent: two sides, then the height) is a piece of the
    one `known` from before: either side, each sorted, under `PIECE_SHRINK` of its side. An
    occluding box over a module left 0.221 x 0.205 m of its 0.30 x 0.22 m, centred 5 cm off
    and still inside the gate; the grasp then took the module 5 cm off where the loop believed
    it to be in the tool. Depth fusion measures a side within about 1 cm. A view that is
    larger, or unmeasured, is not a piece."""
    if seen is None or known is None:
        return False
    a = np.sort(np.asarray(seen, dtype=np.float64).reshape(-1)[:2])
    b = np.sort(np.asarray(known, dtype=np.float64).reshape(-1)[:2])
    return bool(np.all(np.isfinite(a)) and np.any(a < PIECE_SHRINK * b))
