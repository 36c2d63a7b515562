"""Pinhole depth-camera geometry: intrinsics, back-projection, projection, analytic depth.

Frames
------
Every camera pose in the project is ``T_world_optical``: the camera's *optical* frame, the
OpenCV convention (x right in the image, y down, z forward along the optical axis), in
world coordinates. A point ``p`` in the optical frame lands on pixel

    u = fx * x / z + cx,    v = fy * y / z + cy,

with pixel coordinates whose *integer values are pixel centres* (OpenCV): column ``u`` and
row ``v`` run from 0 to ``width - 1`` and ``height - 1``; the image spans
``[-0.5, width - 0.5] x [-0.5, height - 0.5]``. A centred principal point is therefore
``cx = (width - 1) / 2``, ``cy = (height - 1) / 2``. Depth images hold the z coordinate in
metres (not the ray length), 0 or NaN where the sensor gave no return.

OpenGL renderers (PyBullet's ``getCameraImage``) look down their -z axis with y up.
``T_gl_optical`` (diag(1, -1, -1, 1)) maps optical coordinates to OpenGL camera coordinates
and is its own inverse: ``T_world_gl = T_world_optical @ T_gl_optical``. The view matrix a
GL renderer wants is ``inv(T_world_gl)`` (column-major for PyBullet). ``projection_matrix_gl``
is the matching projection, so a renderer configured from these intrinsics produces images
in which ``depth_to_points`` recovers the scene.

Why an analytic ray caster lives here
-------------------------------------
``raycast_depth`` renders exact depth images of boxes, spheres and capsules in numpy. Tests
and benchmarks use it as ground truth that depends on no renderer, so the occupancy map and
the self filter can be checked against geometry known in closed form.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

# the camera model is part of the cell's description (runtime/intrinsics.py); re-exported here
from takeapart.runtime.intrinsics import CameraIntrinsics

__all__ = [
    "CameraIntrinsics",
    "T_gl_optical",
    "Box",
    "Sphere",
    "Capsule",
    "depth_to_points",
    "depth_edge_mask",
    "project_points",
    "transform_points",
    "look_at_optical",
    "raycast_depth",
    "pixel_rays",
]

# Optical (x right, y down, z forward) -> OpenGL camera (x right, y up, -z forward).
T_gl_optical = np.diag([1.0, -1.0, -1.0, 1.0])
T_gl_optical.flags.writeable = False




@dataclass(frozen=True, eq=False)
class Box:
    """An oriented box: pose of its centre ``T_world_box`` and half extents (metres)."""

    T_world_box: np.ndarray
    half_extents: np.ndarray

    @classmethod
    def aabb(cls, lo: Sequence[float], hi: Sequence[float]) -> Box:
        lo_a = np.asarray(lo, dtype=float)
        hi_a = np.asarray(hi, dtype=float)
        T = np.eye(4)
        T[:3, 3] = (lo_a + hi_a) / 2.0
        return cls(T, (hi_a - lo_a) / 2.0)


@dataclass(frozen=True, eq=False)
class Sphere:
    center: np.ndarray
    radius: float


@dataclass(frozen=True, eq=False)
class Capsule:
    """Segment a-b swept by a ball of ``radius``."""

    a: np.ndarray
    b: np.ndarray
    radius: float


def transform_points(T: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Apply the 4x4 pose ``T`` (``T_to_from``) to points (N,3) given in frame ``from``."""
    T = np.asarray(T, dtype=np.float64)
    pts = np.asarray(pts, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[0] < 4096:
        return pts @ T[:3, :3].T + T[:3, 3]
    # Large clouds: elementwise, not BLAS (an (N,3)x(3,3) product gains nothing from
    # threads and stalls badly on a loaded machine).
    out = np.empty_like(pts)
    x, y, z = pts[:, 0], pts[:, 1], pts[:, 2]
    for i in range(3):
        out[:, i] = T[i, 0] * x + T[i, 1] * y + T[i, 2] * z + T[i, 3]
    return out


def depth_edge_mask(depth_m: np.ndarray, threshold: float) -> np.ndarray:
    """Pixels whose depth differs from one of their 4 neighbours by more than ``threshold``
    metres: the flying pixels that a depth sensor leaves between a foreground edge and the
    background. Invalid neighbours (0 or NaN) do not count."""
    z = np.asarray(depth_m, dtype=np.float64)
    z = np.where(z > 0, z, np.nan)
    edge = np.zeros(z.shape, dtype=bool)
    with np.errstate(invalid="ignore"):
        dx = np.abs(z[:, 1:] - z[:, :-1]) > threshold
        dy = np.abs(z[1:, :] - z[:-1, :]) > threshold
    edge[:, 1:] |= dx
    edge[:, :-1] |= dx
    edge[1:, :] |= dy
    edge[:-1, :] |= dy
    return edge


def depth_to_points(
    depth_m: np.ndarray,
    intrinsics: CameraIntrinsics,
    stride: int = 1,
    mask: np.ndarray | None = None,
    edge_threshold: float | None = None,
    return_pixels: bool = False,
    T: np.ndarray | None = None,
    rows: bool = False,
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Back-project a depth image (H,W, metres of z) to points (N,3) in the optical frame,
    or, given a pose ``T`` (``T_world_optical``, say), in that pose's target frame.

    Drops invalid pixels: 0, NaN/inf, below ``near`` or beyond ``far``. ``mask`` (H,W bool)
    keeps only the pixels where it is true (a segmentation, say). ``edge_threshold`` (metres)
    also drops depth-edge pixels (``depth_edge_mask``), found at full resolution before the
    ``stride`` subsampling. With ``return_pixels`` also returns the (N,2) integer (u, v) of
    each point. With ``rows`` the points come as a C-contiguous (3,N) array (x, y, z rows;
    ``.T`` is the (N,3) view) for callers that work coordinate by coordinate.
    """
    z = np.asarray(depth_m, dtype=np.float64)
    K = intrinsics
    if z.shape != (K.height, K.width):
        raise ValueError(f"depth image is {z.shape}, intrinsics say {(K.height, K.width)}")
    keep = np.isfinite(z) & (z >= K.near) & (z <= K.far)
    if mask is not None:
        keep &= np.asarray(mask, dtype=bool)
    if edge_threshold is not None:
        keep &= ~depth_edge_mask(z, edge_threshold)
    s = int(stride)
    if s < 1:
        raise ValueError(f"stride must be >= 1, got {stride}")
    if s > 1:
        z = z[::s, ::s]
        keep = keep[::s, ::s]
    flat = np.flatnonzero(keep)
    vs, us = np.divmod(flat, keep.shape[1])
    zz = z.ravel()[flat]
    if s > 1:
        us = us * s
        vs = vs * s
    xz = ((np.arange(K.width) - K.cx) / K.fx)[us]
    xz *= zz
    yz = ((np.arange(K.height) - K.cy) / K.fy)[vs]
    yz *= zz
    if T is None:
        out = np.stack([xz, yz, zz])
    else:
        M = np.asarray(T, dtype=np.float64)
        out = np.empty((3, zz.shape[0]))
        for i in range(3):
            r = out[i]
            np.multiply(xz, M[i, 0], out=r)
            r += M[i, 1] * yz
            r += M[i, 2] * zz
            r += M[i, 3]
    pts = out if rows else np.ascontiguousarray(out.T)
    if return_pixels:
        return pts, np.column_stack([us, vs])
    return pts


def project_points(
    pts_optical: np.ndarray, intrinsics: CameraIntrinsics
) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates (N,2) (u, v; integers are pixel centres) and depth z (N,) of
    points given in the optical frame. Points with z <= 0 get NaN pixel coordinates."""
    p = np.asarray(pts_optical, dtype=np.float64).reshape(-1, 3)
    z = p[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.where(z > 0, 1.0 / z, np.nan)
    K = intrinsics
    uv = np.column_stack([K.fx * p[:, 0] * inv + K.cx, K.fy * p[:, 1] * inv + K.cy])
    return uv, z


def look_at_optical(
    eye: Sequence[float], target: Sequence[float], up: Sequence[float] = (0.0, 0.0, 1.0)
) -> np.ndarray:
    """``T_world_optical`` of a camera at ``eye`` looking at ``target``: z forward, y down
    (against ``up``), x right. When the view is parallel to ``up`` the world y axis serves
    as up instead (then world x axis)."""
    eye_a = np.asarray(eye, dtype=float)
    z = np.asarray(target, dtype=float) - eye_a
    nz = np.linalg.norm(z)
    if nz == 0:
        raise ValueError("eye and target coincide")
    z = z / nz
    y = None
    for u in (np.asarray(up, dtype=float), np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0])):
        y_try = -(u - (u @ z) * z)
        n = np.linalg.norm(y_try)
        if n > 1e-6:
            y = y_try / n
            break
    assert y is not None
    x = np.cross(y, z)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye_a
    return T


def pixel_rays(intrinsics: CameraIntrinsics) -> np.ndarray:
    """(H,W,3) ray directions in the optical frame scaled to z = 1, so that a ray parameter
    equals the depth value."""
    K = intrinsics
    u = (np.arange(K.width) - K.cx) / K.fx
    v = (np.arange(K.height) - K.cy) / K.fy
    d = np.empty((K.height, K.width, 3))
    d[..., 0] = u[None, :]
    d[..., 1] = v[:, None]
    d[..., 2] = 1.0
    return d


def _ray_box(o: np.ndarray, d: np.ndarray, box: Box) -> np.ndarray:
    T = np.asarray(box.T_world_box, dtype=float)
    h = np.asarray(box.half_extents, dtype=float)
    R = T[:3, :3]
    ob = R.T @ (o - T[:3, 3])
    db = d @ R
    db = np.where(np.abs(db) < 1e-300, 1e-300, db)
    t1 = (-h - ob) / db
    t2 = (h - ob) / db
    tmin = np.minimum(t1, t2).max(axis=-1)
    tmax = np.maximum(t1, t2).min(axis=-1)
    hit = (tmax >= tmin) & (tmin > 0)
    return np.where(hit, tmin, np.inf)


def _ray_sphere(o: np.ndarray, d: np.ndarray, c: np.ndarray, r: float) -> np.ndarray:
    m = o - np.asarray(c, dtype=float)
    a = np.einsum("...i,...i->...", d, d)
    b = 2.0 * (d @ m)
    cc = m @ m - r * r
    disc = b * b - 4 * a * cc
    with np.errstate(invalid="ignore"):
        t = (-b - np.sqrt(disc)) / (2 * a)
    return np.where((disc >= 0) & (t > 0), t, np.inf)


def _ray_capsule(o: np.ndarray, d: np.ndarray, cap: Capsule) -> np.ndarray:
    a = np.asarray(cap.a, dtype=float)
    b = np.asarray(cap.b, dtype=float)
    r = float(cap.radius)
    t_best = np.minimum(_ray_sphere(o, d, a, r), _ray_sphere(o, d, b, r))
    axis = b - a
    L = np.linalg.norm(axis)
    if L < 1e-12:
        return t_best
    w = axis / L
    m = o - a
    dw = d @ w
    d_perp = d - dw[..., None] * w
    m_perp = m - (m @ w) * w
    A = np.einsum("...i,...i->...", d_perp, d_perp)
    B = 2.0 * (d_perp @ m_perp)
    C = m_perp @ m_perp - r * r
    disc = B * B - 4 * A * C
    with np.errstate(invalid="ignore", divide="ignore"):
        t = (-B - np.sqrt(disc)) / (2 * A)
    s = (m @ w) + t * dw
    ok = (disc >= 0) & (A > 1e-300) & (t > 0) & (s >= 0) & (s <= L)
    return np.minimum(t_best, np.where(ok, t, np.inf))


def raycast_depth(
    intrinsics: CameraIntrinsics,
    T_world_optical: np.ndarray,
    boxes: Sequence[Box] = (),
    spheres: Sequence[Sphere] = (),
    capsules: Sequence[Capsule] = (),
) -> np.ndarray:
    """Exact depth image (H,W, metres of z) of boxes, spheres and capsules seen by a pinhole
    camera at ``T_world_optical``; 0 where a ray hits nothing within [near, far]."""
    T = np.asarray(T_world_optical, dtype=float)
    d = pixel_rays(intrinsics) @ T[:3, :3].T  # world directions, ray parameter = depth
    o = T[:3, 3]
    t = np.full(d.shape[:2], np.inf)
    for bx in boxes:
        t = np.minimum(t, _ray_box(o, d, bx))
    for sp in spheres:
        t = np.minimum(t, _ray_sphere(o, d, sp.center, float(sp.radius)))
    for cp in capsules:
        t = np.minimum(t, _ray_capsule(o, d, cp))
    valid = np.isfinite(t) & (t >= intrinsics.near) & (t <= intrinsics.far)
    return np.where(valid, t, 0.0)
