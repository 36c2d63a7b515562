"""Is a part where it was set down? The fixed depth camera's evidence for one expected box.

The loop confirms a drop-off by what a camera sees, never by the world's record of where the
part was let go of (the paper's re-scan: "confirmed at its destination"). The occupancy map
cannot answer this: it filters the objects the planning scenes already hold (a part set down
becomes one), so a probe of the map at the slot is empty whether or not the part is there.
The depth image can. For the box the loop expects (the pose the gripper held the part in at
the release, the size its detection measured):

- points on the inner part of the expected top face (inset by a fifth of each side, at least
  1 cm: a detected extent is often a little too large, and an edge pixel mixes the top with
  what lies beside it), on a 1 cm grid, are projected into the image;
- each such pixel's measured depth is turned back into the world point it sees. Below
  ``PRESENT_SHARE`` of the part's height above the expected bottom, the camera sees past where
  the part should be (the area's floor): **absent**. Up to the expected top plus a tolerance
  (half the height, at least 2 cm: a measured height is not exact) it sees the part:
  **present**. Higher, something stands between (an arm, another part): **occluded**, no
  evidence either way; nor is a pixel with no return (beyond the camera's range, a hole);
- the part is there when at least ``min_share`` of the pixels with evidence are present and
  at least ``min_pixels`` pixels have evidence at all. Too few pixels with evidence is
  "unknown" (the caller looks again after a back-off), never "absent".

The same test tells a part that slipped in the gripper (set down off its slot: part of the
top face absent) from one that landed where planned.

A noisy camera decides only where it can (`resolves`). Under Gaussian depth noise of RMS sigma
(the camera's at the face's range), a pixel of a face that is there lands above the present
band with probability 1 - Phi(u) (no evidence), u = max(2 cm, h / 2) / sigma, and in the band
with probability Phi(u) - Phi(-l), where l = (1 - PRESENT_SHARE) h / sigma. So the expected
present share among the pixels with evidence is (Phi(u) - Phi(-l)) / Phi(u)
(`present_share`). Where that is below ``RESOLVE_PRESENT``, a part that is there reads as
absent too often. An 8 mm busbar 2.6 m from a D435 (sigma 25 mm) gives 0.46, and a 35 mm
module 0.75. Such a camera gives no verdict on that part, and a nearer one decides: the
placing robot's wrist camera, from above the slot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from takeapart.runtime.intrinsics import CameraIntrinsics

GRID_M = 0.01
SMALL_SIDE_POINTS = 5  # points across a side too short for the 1 cm inset
MIN_SHARE = 0.6
MIN_PIXELS = 8
PRESENT_SHARE = 0.4  # below this share of the height above the expected bottom: absent
RESOLVE_PRESENT = 0.8  # a camera decides where a face pixel is present this likely (`resolves`)


@dataclass(frozen=True)
class TopFaceEvidence:
    """What one depth image says about one expected box's top face."""

    present: int  # pixels whose depth matches the expected top face
    absent: int  # pixels that see deeper than the top face (through where it should be)
    occluded: int  # pixels that see something above the expected top
    no_return: int = 0  # pixels with no depth (out of range, a hole)

    @property
    def with_evidence(self) -> int:
        return self.present + self.absent

    def verdict(self, min_share: float = MIN_SHARE, min_pixels: int = MIN_PIXELS) -> str:
        """"present", "absent" or "unknown" (too few pixels with evidence)."""
        if self.with_evidence < min_pixels:
            return "unknown"
        return "present" if self.present >= min_share * self.with_evidence else "absent"


def face_height(T_world_box: np.ndarray, size: np.ndarray) -> float:
    """The box's extent along the axis nearest the world's vertical (its top face's height
    above its bottom)."""
    T = np.asarray(T_world_box, float)
    return float(np.asarray(size, float)[int(np.argmax(np.abs(T[2, :3])))])


def _phi(z: float) -> float:
    return 0.5 * (1.0 + math.erf(z / math.sqrt(2.0)))


def present_share(height_m: float, sigma_m: float) -> float:
    """The expected share of present pixels among those with evidence, for a top face
    `height_m` above its floor that is there, seen with Gaussian depth noise of RMS `sigma_m`
    (module docstring); 1 for an exact camera."""
    if sigma_m <= 0.0:
        return 1.0
    h, s = float(height_m), float(sigma_m)
    u = _phi(max(0.02, 0.5 * h) / s)
    return (u - _phi(-(1.0 - PRESENT_SHARE) * h / s)) / u


def resolves(height_m: float, sigma_m: float) -> bool:
    """Whether a camera whose depth RMS at the face is `sigma_m` decides a top face `height_m`
    above its floor: `present_share` at least `RESOLVE_PRESENT`. An exact camera always does."""
    return present_share(height_m, sigma_m) >= RESOLVE_PRESENT


def top_face_points(T_world_box: np.ndarray, size: np.ndarray, grid: float = GRID_M):
    """World points on the inner part of the box's top face (its face nearest +z in the
    world), `grid` apart, inset by a fifth of each side and at least 1 cm. A face too small
    for that to give `MIN_PIXELS` points (a screw head: one point) is inset by a fifth alone
    and sampled at `SMALL_SIDE_POINTS` points a side: with fewer points than a verdict needs
    pixels (`TopFaceEvidence.verdict`), no camera could ever confirm the part."""
    T = np.asarray(T_world_box, float)
    h = 0.5 * np.asarray(size, float)
    up = int(np.argmax(np.abs(T[2, :3])))  # the box axis nearest the world's vertical
    axes = [a for a in range(3) if a != up]
    spans = []
    for a in axes:
        inner = h[a] - max(0.01, 0.4 * h[a])
        spans.append(np.arange(-inner, inner + 1e-9, grid) if inner > 0 else np.array([0.0]))
    if spans[0].size * spans[1].size < MIN_PIXELS:
        spans = [np.linspace(-0.6 * h[a], 0.6 * h[a], SMALL_SIDE_POINTS) for a in axes]
    g0, g1 = np.meshgrid(*spans, indexing="ij")
    local = np.zeros((g0.size, 3))
    local[:, axes[0]] = g0.ravel()
    local[:, axes[1]] = g1.ravel()
    local[:, up] = h[up] * np.sign(T[2, up])
    return local @ T[:3, :3].T + T[:3, 3]


def top_face_evidence(
    depth: np.ndarray,
    intrinsics: CameraIntrinsics,
    T_world_camera: np.ndarray,
    T_world_box: np.ndarray,
    size: np.ndarray,
) -> TopFaceEvidence:
    """Compare a depth image (metres of z in the optical frame `T_world_camera`) with the
    expected top face of a box; see the module docstring."""
    T_box = np.asarray(T_world_box, float)
    size = np.asarray(size, float)
    height = face_height(T_box, size)
    bottom = float(T_box[2, 3]) - 0.5 * height
    low = bottom + PRESENT_SHARE * height
    high = bottom + height + max(0.02, 0.5 * height)
    pts = top_face_points(T_box, size)
    T_wc = np.asarray(T_world_camera, float)
    T_cw = np.linalg.inv(T_wc)
    p = pts @ T_cw[:3, :3].T + T_cw[:3, 3]
    z = p[:, 2]
    K = intrinsics
    ok = z > K.near
    u = np.full(z.shape, -1, int)
    v = np.full(z.shape, -1, int)
    u[ok] = np.rint(K.fx * p[ok, 0] / z[ok] + K.cx).astype(int)
    v[ok] = np.rint(K.fy * p[ok, 1] / z[ok] + K.cy).astype(int)
    ok &= (u >= 0) & (u < K.width) & (v >= 0) & (v < K.height)
    pix = np.unique(v[ok] * K.width + u[ok])  # one vote a pixel
    pu, pv = pix % K.width, pix // K.width
    d = np.asarray(depth, float).ravel()[pix]
    valid = np.isfinite(d) & (d >= K.near) & (d <= K.far)
    rays = np.column_stack([(pu - K.cx) / K.fx, (pv - K.cy) / K.fy, np.ones(pix.size)])
    seen_z = (rays * d[:, None]) @ T_wc[2, :3] + T_wc[2, 3]  # world z of what each pixel sees
    present = valid & (seen_z >= low) & (seen_z <= high)
    absent = valid & (seen_z < low)
    n_present, n_absent, n_valid = int(present.sum()), int(absent.sum()), int(valid.sum())
    return TopFaceEvidence(
        n_present, n_absent, n_valid - n_present - n_absent, int(pix.size) - n_valid
    )


def face_pixels(
    intrinsics: CameraIntrinsics,
    T_world_camera: np.ndarray,
    T_world_box: np.ndarray,
    size: np.ndarray,
) -> int:
    """How many pixels of the camera the points of a box's top face (`top_face_points`)
    fall on, within the camera's depth range. Geometry only: whatever stands in front of
    the face now (an arm above it) does not change that the camera will see the place once
    it has moved away; a face beyond the range it never sees, however near an arm in front
    of it comes."""
    pts = top_face_points(np.asarray(T_world_box, float), np.asarray(size, float))
    T_cw = np.linalg.inv(np.asarray(T_world_camera, float))
    p = pts @ T_cw[:3, :3].T + T_cw[:3, 3]
    z = p[:, 2]
    K = intrinsics
    ok = (z > K.near) & (z <= K.far)
    u = np.rint(K.fx * p[ok, 0] / z[ok] + K.cx).astype(int)
    v = np.rint(K.fy * p[ok, 1] / z[ok] + K.cy).astype(int)
    inside = (u >= 0) & (u < K.width) & (v >= 0) & (v < K.height)
    return int(np.unique(v[inside] * K.width + u[inside]).size)


def face_in_view(
    intrinsics: CameraIntrinsics,
    T_world_camera: np.ndarray,
    T_world_box: np.ndarray,
    size: np.ndarray,
    min_pixels: int = MIN_PIXELS,
) -> bool:
    """Whether the camera sees the place of a box's top face at all: at least `min_pixels`
    of its pixels (`face_pixels`)."""
    return face_pixels(intrinsics, T_world_camera, T_world_box, size) >= min_pixels
