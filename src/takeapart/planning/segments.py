"""Batched closest distances between segments and points: capsule queries in numpy.

A capsule is the set of points within r of a segment, so the signed distance of two capsules
is exactly (segment distance) - r1 - r2, and of a sphere and a capsule (point-segment
distance) - r - r_c. These closed forms (Ericson, "Real-Time Collision Detection", 5.1.9) are
vectorised over any leading batch shape.
"""

from __future__ import annotations

import numpy as np

_EPS = 1e-12


def dot3(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Dot product over a last axis of length 3, spelled out: numpy's reductions over such a
    short axis cost several times more than three multiplies and two adds."""
    return u[..., 0] * v[..., 0] + u[..., 1] * v[..., 1] + u[..., 2] * v[..., 2]


def norm3(u: np.ndarray) -> np.ndarray:
    return np.sqrt(dot3(u, u))


def segment_segment_distance(
    p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray
) -> np.ndarray:
    """Distance between segments p1-q1 and p2-q2 (arrays (..., 3), broadcast); a segment of
    zero length is a point."""
    d1 = q1 - p1
    d2 = q2 - p2
    r = p1 - p2
    a = dot3(d1, d1)
    e = dot3(d2, d2)
    f = dot3(d2, r)
    c = dot3(d1, r)
    b = dot3(d1, d2)
    a_ok = a > _EPS
    e_ok = e > _EPS
    a_safe = np.where(a_ok, a, 1.0)
    e_safe = np.where(e_ok, e, 1.0)
    denom = a * e - b * b
    # general case: s from the lines' closest points (0 for parallel lines), then t from s
    s = np.where(
        denom > _EPS * np.maximum(a * e, _EPS),
        (b * f - c * e) / np.where(denom > 0, denom, 1.0),
        0.0,
    )
    s = np.clip(s, 0.0, 1.0)
    t = (b * s + f) / e_safe
    s = np.where(
        t < 0.0,
        np.clip(-c / a_safe, 0.0, 1.0),
        np.where(t > 1.0, np.clip((b - c) / a_safe, 0.0, 1.0), s),
    )
    t = np.clip(t, 0.0, 1.0)
    # degenerate segments: a point against a segment, or two points
    s = np.where(e_ok, s, np.clip(-c / a_safe, 0.0, 1.0))
    t = np.where(e_ok, t, 0.0)
    s = np.where(a_ok, s, 0.0)
    t = np.where(a_ok, t, np.clip(f / e_safe, 0.0, 1.0))
    t = np.where(a_ok | e_ok, t, 0.0)
    c1 = p1 + s[..., None] * d1
    c2 = p2 + t[..., None] * d2
    return norm3(c1 - c2)


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points p to segments a-b (arrays (..., 3), broadcast)."""
    ab = b - a
    t = dot3(p - a, ab) / np.maximum(dot3(ab, ab), _EPS)
    t = np.clip(t, 0.0, 1.0)
    return norm3(p - (a + t[..., None] * ab))
