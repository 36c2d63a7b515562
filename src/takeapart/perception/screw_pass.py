"""Screws found by a second pass over each detected module, from its colour and depth
(issue 19).

Why not the network. The shipped YOLO model finds no screw: AP50 0.00 on its test
split (35 instances), and on the default pack with its six screws switched on, none in either
wrist camera's 640 x 480 frame nor in any 2x-upsampled quarter of it, at every confidence down
to 0.05 (measured for this module). A screw head is 12 mm across, about 7 px at the wrist
cameras' 1 m (fx 615 px); the model was trained at 320 px, where it is 4. Training at the resolution
screws need was not possible here (no GPU was lent, and two CPU cores). But a screw stands 8 mm
proud of its module's top face, which the depth camera resolves, and its head shows as a
patch of another shade on the face. So, for each detected module (crop to its footprint),
this second pass

1. fits the top-face plane to the module's own pixels (PCA, then the inliers within
   max(2 mm, 3 MAD) of it, three rounds: robust to the screws and to flying pixels);
2. takes the height above that plane of every pixel of the footprint (the mask with its holes
   filled, grown by `grow_px`, so that a screw at the module's rim, a notch in the mask, is
   in);
3. finds the candidates: with the colour image, the 4-connected blobs of the face (its outline
   left out) whose luminance differs from the face's local median by more than
   `contrast_min`; without it, the pixels `height_min_m`..`height_max_m` above the face
   after a median filter over `smooth_px` (exact depth only: at the wrist cameras' 1 m the
   D435's 3.8 mm RMS puts a flat face's 99.9th percentile at 7-10 mm even filtered, and
   depth alone gave 25 blobs for 6 screws);
4. keeps the blobs a screw's size on the face (`footprint_min_m`..`footprint_max_m`, at least
   `min_pixels`) that stand above it: the 90th percentile of the filtered heights over the
   blob and its flanks (a head of the face's own shade shows only by its shaded side and its
   shadow, which lie level with the face) between `height_min_m`, or `noise_sigmas` times
   the face's own robust height spread where the sensor is noisier, and `height_max_m` (a
   neighbour module is level with the face, the tray's wall and the service plug stand
   higher, the busbar and the cable lower; a mark or a shadow is level with it);
5. returns each blob, grown by up to `flank_px` onto the pixels around it that stand out in
   shade or height (the screw's flanks: `flank_min_m` above the face, and `flank_sigmas`
   times its height spread, so that under D435 noise the face's own noisy pixels do not
   widen the box: at one spread, boxes came out 2-3 px wider than the 11 px head and 66 % of
   the screws had a box IoU >= 0.5 on the tuning set; at two, 80 %), as a detection of the
   class `screw`, scored by its height (8 mm gives 0.95).

On the default pack with its screws on, from both wrist cameras' observation poses: 6 of 6
screws in each view, within 2-4 mm, on exact depth and under the D435 model.

Written here because no library does this particular test; the geometry is numpy and scipy's
morphology.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from takeapart.perception.camera import depth_to_points
from takeapart.perception.detector import InstanceMask
from takeapart.perception.metrics import mask_to_box
from takeapart.runtime.intrinsics import CameraIntrinsics

__all__ = ["WEAK_SCORE", "ScrewPassConfig", "find_screws"]


@dataclass(frozen=True)
class ScrewPassConfig:
    host_labels: tuple[str, ...] = ("leaf_cell",)
    min_host_score: float = 0.5
    height_min_m: float = 0.003
    height_max_m: float = 0.02
    footprint_min_m: float = 0.005
    footprint_max_m: float = 0.03
    min_pixels: int = 4
    grow_px: int = 6
    smooth_px: int = 3
    min_face_points: int = 200
    contrast_min: float = 0.05  # luminance (0-1) against the face's local median
    shade_px: int = 21  # the window of that median (a few screw heads)
    rim_px: int = 3  # the module's outline left out of the colour test (its edges are dark)
    join_px: int = 2  # fragments of one head this close are one blob
    flank_px: int = 5  # how far the mask grows onto the flanks
    flank_min_m: float = 0.002  # a flank pixel stands this much above the face
    flank_sigmas: float = 2.0  # ... and this many times the face's own height spread
    noise_sigmas: float = 2.0  # the height a blob needs, in the face's height spread
    label: str = "screw"
    #: also return the blobs that fail the height test (a head the noise hides, or a mark)
    #: and what the pass finds on modules under `min_host_score`, scored below `WEAK_SCORE`:
    #: under the service's `min_score`, so never a detection of the loop's; `detector eval`
    #: ranks them for the precision-recall curve, as it does the network's low-confidence
    #: boxes (ultralytics' val at conf 0.001)
    weak_candidates: bool = False


WEAK_SCORE = 0.2  # the highest score of a candidate that failed the height test


def _face_plane(points: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(centre, unit normal towards the camera at the origin) of the dominant plane."""
    keep = np.ones(len(points), dtype=bool)
    c = n = None
    for _ in range(3):
        p = points[keep]
        if len(p) < 3:
            return None
        c = p.mean(axis=0)
        _, V = np.linalg.eigh(np.cov((p - c).T))
        n = V[:, 0]
        res = (points - c) @ n
        mad = float(np.median(np.abs(res[keep] - np.median(res[keep]))))
        keep = np.abs(res) <= max(0.002, 3.0 * 1.4826 * mad)
    assert c is not None and n is not None
    if n @ (-c) < 0:  # towards the camera (the optical frame's origin)
        n = -n
    return c, n


def _contrast_blobs(rgb: np.ndarray, own: np.ndarray, foot: np.ndarray,
                    cfg: ScrewPassConfig) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Pixels of the footprint whose luminance differs from the face's local median (over
    `shade_px`, a few heads wide) by more than `contrast_min` (a screw head's shade against its
    module's), and that difference over the footprint."""
    from scipy import ndimage

    L = np.asarray(rgb, dtype=np.float64)[..., :3] @ np.array([0.299, 0.587, 0.114]) / 255.0
    # the outline, not the image border (a module cut off by the frame keeps its screws)
    # and with the notches a screw at the rim leaves in the module's mask closed
    whole = ndimage.binary_fill_holes(ndimage.binary_closing(own, iterations=cfg.grow_px))
    inner = ndimage.binary_erosion(whole, iterations=cfg.rim_px, border_value=1)
    if not inner.any():
        return np.zeros(own.shape, dtype=bool), np.zeros(own.shape)
    face = np.where(inner, L, np.median(L[own]))
    # the median over `shade_px`, on every third pixel (nine times fewer, and the shade
    # changes over a module, not over a head), brought back by bilinear interpolation
    k = 3
    small = ndimage.median_filter(face[::k, ::k], size=max(3, cfg.shade_px // k | 1))
    bg = ndimage.zoom(small, k, order=1, grid_mode=False)[: face.shape[0], : face.shape[1]]
    if bg.shape != face.shape:  # zoom's size is k times the subsample's: pad the far rim
        bg = np.pad(bg, [(0, face.shape[0] - bg.shape[0]), (0, face.shape[1] - bg.shape[1])],
                    mode="edge")  # fmt: skip
    diff = np.where(foot, np.abs(L - bg), 0.0)
    return inner & (diff > cfg.contrast_min), diff


def find_screws(
    hosts: Sequence[InstanceMask],
    depth: np.ndarray,
    intrinsics: CameraIntrinsics,
    class_id: int,
    config: ScrewPassConfig | None = None,
    rgb: np.ndarray | None = None,
) -> list[InstanceMask]:
    """Screw detections on the detected modules among `hosts` (the module docstring), in the
    image's pixel coordinates; one per screw even where two modules' footprints overlap.
    With `rgb` the candidates are the blobs that stand out of the face's shade
    (`_contrast_blobs`) and depth confirms each (its height over the face, step 4 of the module
    docstring); without,
    the candidates are depth's own (exact depth only: at the wrist cameras' 1 m the D435's
    3.8 mm RMS puts a flat face's 99.9th percentile at 7-10 mm even after the median filter)."""
    from scipy import ndimage

    cfg = config or ScrewPassConfig()
    z_full = np.asarray(depth, dtype=np.float64)
    K_full = intrinsics
    rgb_full = None if rgb is None else np.asarray(rgb)
    found: list[InstanceMask] = []
    taken_full = np.zeros(z_full.shape, dtype=bool)
    for host in hosts:
        unsure = host.score < cfg.min_host_score  # weak candidates only, scored under it
        if host.label not in cfg.host_labels or (unsure and not cfg.weak_candidates):
            continue
        full = np.asarray(host.mask, dtype=bool)
        if not full.any():
            continue
        # everything below on the module's window (its box, padded by what the filters reach)
        ys, xs = np.nonzero(full)
        pad = cfg.grow_px + cfg.shade_px + cfg.flank_px + 2
        y0, x0 = max(0, ys.min() - pad), max(0, xs.min() - pad)
        y1, x1 = min(z_full.shape[0], ys.max() + 1 + pad), min(z_full.shape[1], xs.max() + 1 + pad)
        win = (slice(y0, y1), slice(x0, x1))
        own, z, taken = full[win], z_full[win], taken_full[win]
        K = dataclasses.replace(K_full, width=x1 - x0, height=y1 - y0, cx=K_full.cx - x0,
                                cy=K_full.cy - y0)  # fmt: skip
        face_px = ndimage.binary_erosion(own, iterations=2)
        face = depth_to_points(z, K, mask=face_px, edge_threshold=0.008)
        if len(face) < cfg.min_face_points:
            continue
        plane = _face_plane(face[:: max(1, len(face) // 3000)])  # 3000 points fix a plane
        if plane is None:
            continue
        c, n = plane
        foot = ndimage.binary_dilation(ndimage.binary_fill_holes(own), iterations=cfg.grow_px)
        pts, uv = depth_to_points(z, K, mask=foot, return_pixels=True)
        if len(pts) == 0:
            continue
        h = np.full(z.shape, -1.0)
        h[uv[:, 1], uv[:, 0]] = (pts - c) @ n
        if cfg.smooth_px > 1:
            h = ndimage.median_filter(h, size=cfg.smooth_px)
        # what the face's own noise reaches (the filtered heights' robust spread over it): a
        # blob must stand above that as well as above `height_min_m`
        hf = h[face_px & (h > -0.5)]
        spread = 1.4826 * float(np.median(np.abs(hf - np.median(hf)))) if len(hf) else 0.0
        h_min = max(cfg.height_min_m, cfg.noise_sigmas * spread)
        # a flank pixel: above the face by `flank_min_m` and by `flank_sigmas` of its spread
        up = foot & (h >= max(cfg.flank_min_m, cfg.flank_sigmas * spread))
        up &= h <= cfg.height_max_m
        if rgb_full is None:
            cand = foot & (h >= cfg.height_min_m) & (h <= cfg.height_max_m)
            flank = up
        else:
            cand, diff = _contrast_blobs(rgb_full[win], own, foot, cfg)
            flank = up | (foot & (diff > 0.5 * cfg.contrast_min))
        # a head and its flanks in one blob (a lit top and a shaded side came apart)
        cand = ndimage.binary_closing(cand, iterations=cfg.join_px) & foot & ~taken
        labels, count = ndimage.label(cand)
        if count == 0:
            continue
        seen = np.zeros(z.shape, dtype=bool)  # the pixels with a depth return
        seen[uv[:, 1], uv[:, 0]] = True
        for k, sl in enumerate(ndimage.find_objects(labels), start=1):
            blob = labels[sl] == k
            if blob.sum() < cfg.min_pixels:
                continue
            zb = z[sl][blob & seen[sl]]
            if len(zb) < cfg.min_pixels:
                continue
            # its extent on the face: the blob's pixel extent at its depth (robust to noise)
            ys, xs = np.nonzero(blob)
            size = (max(np.ptp(xs), np.ptp(ys)) + 1) * float(np.median(zb)) / K.fx
            if not cfg.footprint_min_m <= size <= cfg.footprint_max_m:
                continue
            mask = np.zeros(z.shape, dtype=bool)
            mask[sl] = blob
            # its height: the 90th percentile of the (filtered) heights over the blob and its
            # flanks, as a head of the face's own shade shows only by its shaded side and
            # shadow, and those lie level with the face
            grown = ndimage.binary_dilation(mask, iterations=cfg.flank_px)
            hb = h[grown & foot]
            hb = hb[hb > -0.5]
            height = float(np.percentile(hb, 90)) if len(hb) else -1.0
            low = not h_min <= height <= cfg.height_max_m
            if low and not (cfg.weak_candidates and 0.0 < height < h_min):
                continue  # level with the face (a mark, a shadow) or far above it
            # the screw's flanks: the pixels around it that stand out in shade or height
            with_flanks, _ = ndimage.label(mask | (grown & flank & ~taken))
            head = mask
            mask = with_flanks == with_flanks[mask][0]  # the part connected to the head
            mask = ndimage.binary_opening(mask) | head  # without the stray pixels (noise)
            score = float(min(0.99, 0.55 + 50.0 * height))
            if low:  # ranked by how near the test it came
                score = WEAK_SCORE * height / h_min
            if unsure:  # on a module the network is unsure of
                score = min(score, WEAK_SCORE * host.score / cfg.min_host_score)
            if not (low or unsure):  # a weak candidate takes no pixel from the others
                taken |= mask
            out = np.zeros(z_full.shape, dtype=bool)
            out[win] = mask
            found.append(InstanceMask(cfg.label, class_id, score, mask_to_box(out), out))
    return found
