"""Instance masks as YOLO-seg polygons and back: the outer contour of a mask, simplified
(Ramer-Douglas-Peucker), in continuous image coordinates with the origin at the image's
top-left corner; and their rasterisation, as ultralytics does it.
"""

from __future__ import annotations

import numpy as np


def _rdp_open(pts: np.ndarray, tol: float) -> np.ndarray:
    """Douglas-Peucker on an open polyline (iterative, keeps both end points)."""
    n = len(pts)
    if n < 3:
        return pts
    keep = np.zeros(n, dtype=bool)
    keep[0] = keep[-1] = True
    stack = [(0, n - 1)]
    while stack:
        i, j = stack.pop()
        if j <= i + 1:
            continue
        a, b = pts[i], pts[j]
        seg = b - a
        L = float(np.hypot(*seg))
        rel = pts[i + 1 : j] - a
        if L < 1e-12:
            d = np.hypot(rel[:, 0], rel[:, 1])
        else:
            d = np.abs(seg[0] * rel[:, 1] - seg[1] * rel[:, 0]) / L
        k = int(np.argmax(d))
        if d[k] > tol:
            m = i + 1 + k
            keep[m] = True
            stack.append((i, m))
            stack.append((m, j))
    return pts[keep]


def simplify_polygon(poly: np.ndarray, tol: float) -> np.ndarray:
    """Douglas-Peucker on a closed polygon (N,2), split at the vertex farthest from the
    first one so that both halves are open polylines."""
    poly = np.asarray(poly, dtype=float)
    if len(poly) > 1 and np.allclose(poly[0], poly[-1]):
        poly = poly[:-1]
    if len(poly) <= 4 or tol <= 0:
        return poly
    far = int(np.argmax(np.hypot(*(poly - poly[0]).T)))
    a = _rdp_open(poly[: far + 1], tol)
    b = _rdp_open(np.vstack([poly[far:], poly[:1]]), tol)
    out = np.vstack([a, b[1:-1]])
    return out if len(out) >= 3 else poly


def _polygon_area(p: np.ndarray) -> float:
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _outer_contour(fragment: np.ndarray) -> np.ndarray | None:
    """Outer boundary (N,2) (corner-origin x, y) of one connected binary fragment: the 0.5
    iso-line of the mask sampled at pixel centres, i.e. the pixel edges between inside and
    outside pixels (with the corners between diagonal neighbours cut)."""
    import contourpy

    z = np.pad(fragment.astype(np.float64), 1)
    gen = contourpy.contour_generator(
        z=z, line_type=contourpy.LineType.Separate, name="serial", corner_mask=False
    )
    lines = [ln for ln in gen.lines(0.5) if len(ln) >= 4]
    if not lines:
        return None
    best = max(lines, key=lambda ln: abs(_polygon_area(ln)))
    # padded index coordinates -> pixel-centre coordinates -> corner-origin coordinates
    return best - 1.0 + 0.5


def mask_to_polygon(
    mask: np.ndarray, min_fragment_px: int = 6, tolerance_px: float = 0.7
) -> np.ndarray | None:
    """One polygon (N,2), in corner-origin pixel coordinates, for a binary instance mask.

    Each connected fragment (8-connected) of at least ``min_fragment_px`` pixels contributes
    its outer contour; several fragments (an instance cut in two by an occluder) are joined
    into one polygon by zero-width bridges between their nearest vertices, the way
    ultralytics merges multi-part COCO masks, since a YOLO-seg label has one polygon per
    instance. Holes are not represented. Returns None when nothing is left.
    """
    from scipy import ndimage

    m = np.asarray(mask, dtype=bool)
    lab, n = ndimage.label(m, structure=np.ones((3, 3), dtype=bool))
    if n == 0:
        return None
    sizes = np.bincount(lab.ravel(), minlength=n + 1)[1:]
    order = [int(k) + 1 for k in np.argsort(-sizes) if sizes[k] >= min_fragment_px]
    slices = ndimage.find_objects(lab)
    polys = []
    for k in order:
        sl = slices[k - 1]
        frag = lab[sl] == k
        c = _outer_contour(frag)
        if c is None:
            continue
        c = simplify_polygon(c, tolerance_px)
        c = c + np.array([sl[1].start, sl[0].start], dtype=float)
        polys.append(c)
    if not polys:
        return None
    merged = polys[0]
    for p in polys[1:]:
        d = np.hypot(merged[:, None, 0] - p[None, :, 0], merged[:, None, 1] - p[None, :, 1])
        i, j = np.unravel_index(int(np.argmin(d)), d.shape)
        loop = np.vstack([np.roll(p, -j, axis=0), p[j : j + 1]])
        merged = np.vstack([merged[: i + 1], loop, merged[i:]])
    return merged


def rasterize_polygon(poly: np.ndarray, width: int, height: int) -> np.ndarray:
    """Binary (H,W) mask of the pixels whose centres lie inside ``poly`` (N,2), given in
    corner-origin pixel coordinates (even-odd rule, so zero-width bridges add nothing)."""
    from matplotlib.path import Path as MplPath

    poly = np.asarray(poly, dtype=float)
    out = np.zeros((height, width), dtype=bool)
    if len(poly) < 3:
        return out
    x0 = max(int(np.floor(poly[:, 0].min())), 0)
    x1 = min(int(np.ceil(poly[:, 0].max())), width)
    y0 = max(int(np.floor(poly[:, 1].min())), 0)
    y1 = min(int(np.ceil(poly[:, 1].max())), height)
    if x1 <= x0 or y1 <= y0:
        return out
    uu, vv = np.meshgrid(np.arange(x0, x1) + 0.5, np.arange(y0, y1) + 0.5)
    inside = MplPath(poly).contains_points(np.column_stack([uu.ravel(), vv.ravel()]))
    out[y0:y1, x0:x1] = inside.reshape(uu.shape)
    return out


# -- the randomised scene -------------------------------------------------------------------
