"""Depth fusion: an instance mask + the depth image -> the instance's 3-D centre and pose.

The paper fuses YOLOv8-Seg masks with depth "to recover each component's 3D centroid and,
when required, its 6-DoF pose". Here:

1. **Clean the mask's pixels**: erode the mask (the outermost pixels of a mask are where the
   segmentation and the depth disagree most), drop depth holes (0, NaN, outside the sensor's
   range) and depth-edge pixels (flying pixels where depth jumps by more than
   ``edge_threshold``). Small masks (a screw is a handful of pixels) are eroded less, so that
   at least ``min_points`` survive.
2. **Back-project** the pixels into the world (`depth_to_points` with ``T_world_camera``).
3. **Top face**: the components are boxes seen from above, but a tall part seen obliquely
   (the service plug) shows a side face as large as its top, and one PCA plane through both
   would be neither. So each point gets a normal from its image neighbours (central
   differences of the organised cloud); the dominant normal directions (each held by at
   least 15 % of the points, within 15 degrees) are peeled off one by one and the most
   camera-facing one is the top face; a PCA plane refitted on its points (inliers within
   ``plane_inlier_m``) gives the normal, turned towards the camera: the pose's z axis. For
   a cable-like part (long, and its cross-section as deep as wide) the normal is taken
   perpendicular to the long axis, in the plane of the long axis and the viewing ray.
4. **The face alone, and its axes** (`face_outline`): of the points on the top-face plane,
   only the largest connected image region is the face (a mask that bled onto a neighbour's
   top face, or onto the table, brought points that are not the part's). x is the long side
   of the face's trimmed bounding rectangle of least area (the first principal axis of a
   face seen in part, or of a nearly square one, can be tens of degrees off), y = z x x.
   The extent along x and y is the 1st-99th percentile range of the inliers; the face's centre
   is the middle of that range (the mean would lean towards the camera, where perspective
   samples the face more densely).
   With a sensor model (``depth_sigma``: the depth RMS at a range, from the sensor's data
   sheet, as the map's self filter is told), the inlier band is at least ``noise_sigmas``
   times the RMS at the mask's median depth. A D435 at 0.9 m has an RMS of 3 mm, so a 4 mm
   band is 1.3 RMS and cuts into the face itself. On the 20 evaluation images' true masks
   under D435 noise, the service plug's centre was 8.0 mm off at the median with the 4 mm
   band, against 2.9 mm with the band widened (2.1 mm on exact depth).
5. **Height**: what the object stands on is seen in a ring of pixels around the mask; the
   median distance, below the top face, of the ring points that lie below it is the object's
   height. The object's centre is the face centre moved half the height down the normal.
   Without a usable ring the height is unknown (0) and the centre stays on the face.

The result is in the world frame; `FusedObject.pose_in` gives it in any other frame (each
robot's base frame: ``pose_in(robot.T_world_base)``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from takeapart.perception.camera import CameraIntrinsics, depth_to_points
from takeapart.perception.face_outline import connected_face, outline_axes

__all__ = ["FusionConfig", "FusedObject", "fuse_mask", "orientation_error_deg"]


@dataclass(frozen=True)
class FusionConfig:
    erode_px: int = 2
    edge_threshold: float = 0.008  # metres between 4-neighbours
    min_points: int = 12
    plane_inlier_m: float = 0.004
    # the sensor's depth RMS (m) at a depth (m), or None (exact depth); see step 3
    depth_sigma: Callable[[float], float] | None = None
    noise_sigmas: float = 2.5
    ring_px: int = 7  # width of the ring around the mask that shows the support
    ring_gap_px: int = 2  # pixels skipped between the mask and the ring
    max_points: int = 6000  # subsampled above this (PCA needs no more)


@dataclass(frozen=True)
class FusedObject:
    """One instance located in 3-D (world frame)."""

    T_world_obj: np.ndarray  # centre and axes: x long side, y, z top-face normal
    surface_centroid: np.ndarray  # mean of the visible points (world)
    face_center: np.ndarray  # centre of the visible top face (world)
    extent: tuple[float, float, float]  # length (x), width (y), height (z; 0 = unknown)
    n_points: int
    elongated: bool  # the normal came from the viewing direction, not from the face
    # |cos| of the angle between the face normal and the ray to the camera at the face centre:
    # near 0, the camera saw the face edge-on (or the plane fit took the noise spread along
    # the rays for the face), and its footprint is not to be trusted (`service._whole_views`)
    view_cos: float | None = None

    @property
    def centroid(self) -> np.ndarray:
        return self.T_world_obj[:3, 3].copy()

    def pose_in(self, T_world_frame: np.ndarray) -> np.ndarray:
        """The pose in another frame: ``T_frame_obj = inv(T_world_frame) @ T_world_obj``."""
        return np.linalg.solve(np.asarray(T_world_frame, dtype=float), self.T_world_obj)


def _erode(mask: np.ndarray, iterations: int) -> np.ndarray:
    if iterations <= 0:
        return mask
    from scipy import ndimage

    return ndimage.binary_erosion(mask, iterations=iterations)


def _plane(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centroid, eigenvalues (descending) and eigenvectors (columns) of a point set."""
    c = points.mean(axis=0)
    d = points - c
    w, V = np.linalg.eigh(d.T @ d / max(len(points), 1))
    return c, w[::-1], V[:, ::-1]


def fuse_mask(
    mask: np.ndarray,
    depth: np.ndarray,
    intrinsics: CameraIntrinsics,
    T_world_camera: np.ndarray,
    config: FusionConfig | None = None,
) -> FusedObject | None:
    """Locate one instance; None when too few valid depth points remain."""
    cfg = config or FusionConfig()
    m = np.asarray(mask, dtype=bool)
    z = np.asarray(depth, dtype=np.float64)
    K = intrinsics
    if m.shape != z.shape or z.shape != (K.height, K.width):
        raise ValueError(f"mask {m.shape}, depth {z.shape}, intrinsics {(K.height, K.width)}")
    T = np.asarray(T_world_camera, dtype=np.float64)
    valid = np.isfinite(z) & (z >= K.near) & (z <= K.far)
    pts = None
    eroded = 0
    for it in range(cfg.erode_px, -1, -1):
        mm = _erode(m, it) & valid
        if mm.sum() < cfg.min_points:
            continue
        p, uv = depth_to_points(
            z, K, mask=mm, edge_threshold=cfg.edge_threshold, T=T, return_pixels=True
        )
        if len(p) >= cfg.min_points or it == 0:
            pts, eroded = p, it
            break
    if pts is None or len(pts) < cfg.min_points:
        return None
    if cfg.depth_sigma is not None:  # the inlier band no narrower than the sensor's noise
        band = cfg.noise_sigmas * float(cfg.depth_sigma(float(np.median(z[mm]))))
        cfg = replace(cfg, plane_inlier_m=max(cfg.plane_inlier_m, band))
    cam = T[:3, 3]
    normals = _pixel_normals(pts, uv, z.shape)
    pts_all, step = pts, 1
    if len(pts) > cfg.max_points:
        step = int(np.ceil(len(pts) / cfg.max_points))
        pts, normals = pts[::step], normals[::step]
    surface_centroid = pts.mean(axis=0)
    c, w, V, top = _top_face(pts, normals, cam, cfg)
    # what the mask took from elsewhere (a strip of a neighbour's top face, a blob of the
    # table) is not connected to the face in the image: `face_outline`
    on_plane = np.abs((pts_all - c) @ V[:, 2]) < cfg.plane_inlier_m
    face = connected_face(uv, on_plane, z.shape)[::step][top]
    if not face.all() and face.sum() >= cfg.min_points:
        kept = pts[top[face]]
        c, w, V, keep = _fit_plane(kept, cfg)
        inl = kept[keep]
    else:
        inl = pts[top]
    x = V[:, 0]
    # a cable-like object: long, and its cross-section shows as much depth as width
    elongated = bool(w[1] < 0.04 * max(w[0], 1e-12) and w[2] > 0.1 * max(w[1], 1e-12))
    if elongated:
        view = c - cam
        view /= max(np.linalg.norm(view), 1e-12)
        n = -(view - (view @ x) * x)
        nn = np.linalg.norm(n)
        n = V[:, 2] if nn < 1e-9 else n / nn
    else:
        n = V[:, 2]
    if n @ (cam - c) < 0:
        n = -n
    x = outline_axes(inl, n, x)
    y = np.cross(n, x)
    # in-plane extent and face centre
    rel = inl - c
    px, py = rel @ x, rel @ y
    lo_x, hi_x = np.percentile(px, [1.0, 99.0])
    lo_y, hi_y = np.percentile(py, [1.0, 99.0])
    face = c + x * (lo_x + hi_x) / 2 + y * (lo_y + hi_y) / 2
    # what the erosion, the normals (one pixel at each edge) and the percentiles took off,
    # in pixel footprints at the face's distance
    pix = float(np.linalg.norm(face - cam)) / K.fx * (2 * eroded + 3)
    length = float(hi_x - lo_x) + pix
    width = float(hi_y - lo_y) + pix
    height = _height_from_ring(m, z, K, T, face, n, cfg)
    center = face - n * height / 2.0
    Tw = np.eye(4)
    Tw[:3, 0], Tw[:3, 1], Tw[:3, 2], Tw[:3, 3] = x, y, n, center
    return FusedObject(
        T_world_obj=Tw,
        surface_centroid=surface_centroid,
        face_center=face,
        extent=(length, width, float(height)),
        n_points=int(len(pts)),
        elongated=elongated,
        view_cos=float(abs(n @ (cam - face)) / max(float(np.linalg.norm(cam - face)), 1e-12)),
    )


def _fit_plane(
    pts: np.ndarray, cfg: FusionConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """PCA plane refitted on its inliers: centroid, eigenvalues, eigenvectors, inlier mask."""
    c, w, V = _plane(pts)
    keep = np.ones(len(pts), dtype=bool)
    for _ in range(3):
        d = np.abs((pts - c) @ V[:, 2])
        k = d < cfg.plane_inlier_m
        if k.sum() < cfg.min_points:
            break
        keep = k
        c, w, V = _plane(pts[keep])
    return c, w, V, keep


def _pixel_normals(pts: np.ndarray, uv: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Unit normal (N,3) at each point from its image neighbours (central differences of the
    organised cloud); NaN where a neighbour is missing."""
    H, W = shape
    u, v = uv[:, 0], uv[:, 1]
    u0, v0 = int(u.min()), int(v.min())
    h, w = int(v.max()) - v0 + 1, int(u.max()) - u0 + 1
    grid = np.full((h + 2, w + 2, 3), np.nan)
    grid[v - v0 + 1, u - u0 + 1] = pts
    r, c = v - v0 + 1, u - u0 + 1
    du = grid[r, c + 1] - grid[r, c - 1]
    dv = grid[r + 1, c] - grid[r - 1, c]
    n = np.cross(du, dv)
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return n / norm


def _top_face(
    pts: np.ndarray, normals: np.ndarray, cam: np.ndarray, cfg: FusionConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The face of the object that looks most towards the camera: the points whose pixel
    normals agree (within 15 degrees) with one of the dominant normal directions holding at
    least 15 % of the points, the most camera-facing such direction chosen; then a PCA plane
    refitted on those points (the indices of its inliers come back). A tall part seen
    obliquely shows a side face as large as its top, and one PCA plane through both would be
    neither."""
    ok = np.all(np.isfinite(normals), axis=1)
    nv = normals[ok]
    if len(nv) >= cfg.min_points:
        view = cam - pts[ok]
        view /= np.linalg.norm(view, axis=1, keepdims=True)
        flip = np.sum(nv * view, axis=1) < 0
        nv = np.where(flip[:, None], -nv, nv)  # all normals towards the camera
        cos_tol = np.cos(np.radians(15.0))
        idx = np.flatnonzero(ok)
        rest = np.ones(len(nv), dtype=bool)
        best = None
        for _ in range(4):
            if rest.sum() < max(cfg.min_points, 0.15 * len(nv)):
                break
            cand = nv[rest]
            # the densest direction among the remaining normals (a few probes suffice)
            probes = cand[:: max(1, len(cand) // 64)]
            support = (probes @ cand.T > cos_tol).sum(axis=1)
            d = probes[int(np.argmax(support))]
            members = rest & (nv @ d > cos_tol)
            d = nv[members].mean(axis=0)
            d /= np.linalg.norm(d)
            members = rest & (nv @ d > cos_tol)
            if members.sum() < max(cfg.min_points, 0.15 * len(nv)):
                break
            facing = float(np.mean(np.sum(nv[members] * view[members], axis=1)))
            if best is None or facing > best[0] + 0.05:
                best = (facing, idx[members])
            rest &= ~members
        if best is not None:
            c, w, V, keep = _fit_plane(pts[best[1]], cfg)
            return c, w, V, best[1][keep]
    c, w, V, keep = _fit_plane(pts, cfg)
    return c, w, V, np.flatnonzero(keep)


def _height_from_ring(
    mask: np.ndarray,
    depth: np.ndarray,
    K: CameraIntrinsics,
    T: np.ndarray,
    face: np.ndarray,
    n: np.ndarray,
    cfg: FusionConfig,
) -> float:
    from scipy import ndimage

    inner = ndimage.binary_dilation(mask, iterations=cfg.ring_gap_px)
    outer = ndimage.binary_dilation(inner, iterations=cfg.ring_px)
    ring = outer & ~inner
    if not ring.any():
        return 0.0
    pts = depth_to_points(depth, K, mask=ring, edge_threshold=cfg.edge_threshold, T=T)
    if len(pts) < cfg.min_points:
        return 0.0
    d = (pts - face) @ n
    below = d[d < -0.002]
    if len(below) < max(cfg.min_points, 0.15 * len(d)):
        return 0.0
    return float(-np.median(below))


def orientation_error_deg(
    T_est: np.ndarray,
    T_gt: np.ndarray,
    size_gt: tuple[float, float, float] | np.ndarray,
    square_ratio: float = 1.15,
) -> float:
    """Angle (degrees) between an estimated pose (x long side, z face normal) and a box's
    true pose, up to the box's symmetries.

    The true frame is made canonical the same way: z is the box axis closest to the estimated
    normal (the face that was seen), x the longer of the other two. A box is symmetric under a
    half turn about its normal, so the smaller of the two angles counts; when the seen face
    is (nearly) square its in-plane axes cannot be told apart and only the normals count.
    """
    Re = np.asarray(T_est, dtype=float)[:3, :3]
    Rg = np.asarray(T_gt, dtype=float)[:3, :3]
    size = np.asarray(size_gt, dtype=float)
    ne = Re[:, 2]
    k = int(np.argmax(np.abs(Rg.T @ ne)))
    zg = Rg[:, k] * np.sign(Rg[:, k] @ ne)
    others = [i for i in range(3) if i != k]
    a, b = sorted(others, key=lambda i: -size[i])
    normal_angle = float(np.degrees(np.arccos(np.clip(zg @ ne, -1.0, 1.0))))
    if size[a] / max(size[b], 1e-12) < square_ratio:
        return normal_angle
    xg = Rg[:, a]
    yg = np.cross(zg, xg)
    Rc = np.column_stack([xg, yg, zg])
    best = 180.0
    for flip in (1.0, -1.0):
        Rf = Rc @ np.diag([flip, flip, 1.0])
        cos = (np.trace(Rf.T @ Re) - 1.0) / 2.0
        best = min(best, float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))))
    return best
