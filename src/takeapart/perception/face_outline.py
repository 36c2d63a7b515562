"""The seen top face of one instance, cleaned of what its mask took from elsewhere, and the
face's in-plane axes from its outline.

A segmentation mask bleeds: the detector's masks come from low-resolution prototypes cropped
to the instance's box, and on a pack turned on the table (its parts no longer along the image
axes) the box's corners take in a strip of the neighbour, or a blob of the table beyond the
tray. Measured on a random cell with the pack turned 37 degrees: one module's mask took in a
strip of its neighbour's top face (same height, so the top-face plane kept it), and the
module came out 0.376 x 0.297 m for 0.30 x 0.22 m, its yaw 38 degrees off; the vacuum
descent onto the neighbour then stopped on that box (`stop: predicted contact d=0.010`).

Two steps, both written here because they are small and specific to boxes seen from above:

1. **The connected face** (`connected_face`): of the mask's pixels whose points lie on the
   top-face plane, keep the largest 8-connected region in the image. A neighbour's top face
   is apart from the instance's by the gap between them, where the depth is the floor's;
   a blob of the table lies off the plane.
2. **The axes from the outline** (`outline_axes`): the in-plane direction whose trimmed
   bounding box (the 1st-99th percentile of the points along each axis) has the least area:
   a rectangle's own sides, whatever its aspect ratio, where the first principal axis of a
   part seen in part, or a nearly square one, can be tens of degrees off.
"""

from __future__ import annotations

import numpy as np

__all__ = ["connected_face", "outline_axes"]

TRIM_PERCENT = 0.5  # the trimmed bounding box: this percentile at each end
COARSE_STEP_DEG = 3.0
FINE_STEP_DEG = 0.25
COARSE_POINTS = 600  # the coarse angle search on this many points at most
MAX_OUTLINE_POINTS = 1500  # the fine one on this many


def connected_face(uv: np.ndarray, on_plane: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Which of the points with pixels `uv` (N,2: u, v) belong to the largest 8-connected
    image region of the points `on_plane` (N bool) marks; a bool mask (N). The region is
    found on the plane pixels closed by one pixel, so that a single missing return (a depth
    hole) does not split a face, and two faces a gap of three or more pixels apart stay
    apart."""
    from scipy import ndimage

    uv = np.asarray(uv, dtype=np.int64)
    on = np.asarray(on_plane, dtype=bool)
    if not on.any():
        return on
    img = np.zeros(shape, dtype=bool)
    img[uv[on, 1], uv[on, 0]] = True
    closed = ndimage.binary_closing(img, structure=np.ones((3, 3), bool), iterations=1) | img
    labels, n = ndimage.label(closed, structure=np.ones((3, 3), dtype=bool))
    if n <= 1:
        return on
    lab = labels[uv[:, 1], uv[:, 0]]
    counts = np.bincount(lab[on], minlength=n + 1)
    counts[0] = 0
    return on & (lab == int(np.argmax(counts)))


def _trimmed_areas(p2: np.ndarray, angles: np.ndarray) -> np.ndarray:
    c, s = np.cos(angles), np.sin(angles)
    a = np.outer(c, p2[:, 0]) + np.outer(s, p2[:, 1])  # (A, N) along the first axis
    b = np.outer(-s, p2[:, 0]) + np.outer(c, p2[:, 1])
    lo, hi = TRIM_PERCENT, 100.0 - TRIM_PERCENT
    ea = np.diff(np.percentile(a, [lo, hi], axis=1), axis=0)[0]
    eb = np.diff(np.percentile(b, [lo, hi], axis=1), axis=0)[0]
    return ea * eb


def outline_axes(points: np.ndarray, n: np.ndarray, x_hint: np.ndarray) -> np.ndarray:
    """The in-plane x axis (unit, perpendicular to the unit normal `n`) of a face with
    `points` (N,3): the side, the longer one, of the trimmed bounding rectangle of least
    area. `x_hint` (any in-plane direction, the first principal axis say) fixes the
    sign and is what comes back when the points are too few to say more."""
    n = np.asarray(n, float)
    e1 = np.asarray(x_hint, float) - (np.asarray(x_hint, float) @ n) * n
    if np.linalg.norm(e1) < 1e-9 or len(points) < 8:
        return e1 / max(np.linalg.norm(e1), 1e-12)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    rel = np.asarray(points, float) - np.mean(points, axis=0)
    if len(rel) > MAX_OUTLINE_POINTS:
        rel = rel[:: int(np.ceil(len(rel) / MAX_OUTLINE_POINTS))]
    p2 = np.stack([rel @ e1, rel @ e2], axis=1)
    coarse = np.radians(np.arange(0.0, 90.0, COARSE_STEP_DEG))
    few = p2[:: int(np.ceil(len(p2) / COARSE_POINTS))]
    best = coarse[int(np.argmin(_trimmed_areas(few, coarse)))]
    fine = best + np.radians(np.arange(-COARSE_STEP_DEG, COARSE_STEP_DEG + 1e-9, FINE_STEP_DEG))
    theta = float(fine[int(np.argmin(_trimmed_areas(p2, fine)))])
    x = np.cos(theta) * e1 + np.sin(theta) * e2
    y = np.cross(n, x)
    lo, hi = TRIM_PERCENT, 100.0 - TRIM_PERCENT
    along = np.diff(np.percentile(rel @ x, [lo, hi]))[0]
    across = np.diff(np.percentile(rel @ y, [lo, hi]))[0]
    if across > along:
        x = y
    return x if x @ e1 >= 0 else -x
