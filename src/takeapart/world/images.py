"""Camera frames as PNG images a person can read: RGB as is, depth through a colour map
(near = bright), segmentation with one distinct colour per body and black background."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from takeapart.fileio import atomic_write_bytes
from takeapart.world.sim import Frame


def _palette(n: int) -> np.ndarray:
    """n well-separated colours (golden-ratio hues at two brightness levels)."""
    import colorsys

    out = []
    for i in range(n):
        h = (i * 0.618033988749895) % 1.0
        v = 0.95 if i % 2 == 0 else 0.7
        out.append(colorsys.hsv_to_rgb(h, 0.85, v))
    return (np.array(out) * 255).astype(np.uint8)


def depth_image(depth: np.ndarray, lo: float | None = None, hi: float | None = None) -> np.ndarray:
    from matplotlib import colormaps

    valid = depth > 0
    if not valid.any():
        return np.zeros((*depth.shape, 3), np.uint8)
    lo = float(depth[valid].min()) if lo is None else lo
    hi = float(depth[valid].max()) if hi is None else hi
    t = np.clip((depth - lo) / max(hi - lo, 1e-6), 0.0, 1.0)
    rgb = (colormaps["viridis"](1.0 - t)[..., :3] * 255).astype(np.uint8)
    rgb[~valid] = 0
    return rgb


def segmentation_image(frame: Frame) -> np.ndarray:
    pal = _palette(len(frame.labels))
    out = np.zeros((*frame.segmentation.shape, 3), np.uint8)
    m = frame.segmentation >= 0
    out[m] = pal[frame.segmentation[m]]
    return out


def _png(arr: np.ndarray) -> bytes:
    import io

    buf = io.BytesIO()
    Image.fromarray(arr).save(buf, format="PNG")
    return buf.getvalue()


def write_frame_pngs(frame: Frame, out_dir: Path) -> dict[str, str]:
    """`<camera>_rgb.png`, `_depth.png` and `_segmentation.png` in out_dir."""
    paths = {}
    for kind, arr in (
        ("rgb", frame.rgb),
        ("depth", depth_image(frame.depth)),
        ("segmentation", segmentation_image(frame)),
    ):
        p = out_dir / f"{frame.camera}_{kind}.png"
        atomic_write_bytes(p, _png(arr))
        paths[kind] = str(p)
    return paths


def contact_sheet(frames: list[Frame], out_path: Path, width: int = 480) -> str:
    """One PNG: a row per camera with its RGB, depth and segmentation side by side."""
    rows = []
    for f in frames:
        tiles = [f.rgb, depth_image(f.depth), segmentation_image(f)]
        h = int(round(width * f.rgb.shape[0] / f.rgb.shape[1]))
        rows.append(
            np.concatenate(
                [np.asarray(Image.fromarray(t).resize((width, h), Image.NEAREST)) for t in tiles],
                axis=1,
            )
        )
    w = max(r.shape[1] for r in rows)
    rows = [np.pad(r, ((0, 4), (0, w - r.shape[1]), (0, 0))) for r in rows]
    atomic_write_bytes(out_path, _png(np.concatenate(rows, axis=0)))
    return str(out_path)
