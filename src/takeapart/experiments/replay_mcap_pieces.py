"""The pieces of the MCAP replay (`takeapart.experiments.replay_mcap`): its constants, the
checks of the recording it reads, and the building blocks of its messages (stamps, poses,
transforms, scene entities, capsules, lines, log levels).
"""

from __future__ import annotations

import numpy as np
from mcap.writer import CompressionType

WORLD = "world"
SCENE_REFRESH_S = 1.0
NEAR_LIFETIME_S = 0.5
METADATA_NAME = "takeapart"

# Log levels of foxglove.Log
DEBUG, INFO, WARNING, ERROR, FATAL = 1, 2, 3, 4, 5
WARNING_KINDS = frozenset({"near_collision", "yield", "replan", "plan_failed", "avoid_timeout"})
ERROR_KINDS = frozenset({"stop", "failed", "task_failed"})
NEAR_KINDS = ("near_collision", "stop")

LINE_STRIP, LINE_LOOP, LINE_LIST = 0, 1, 2
DELETE_MATCHING_ID, DELETE_ALL = 0, 1

NEAR_COLOR = (1.0, 0.0, 0.0, 1.0)
MAP_COLOR = (0.35, 0.55, 0.95, 0.55)


def _compression() -> CompressionType:
    """zstd where the mcap install can compress with it, else lz4, else none."""
    import mcap.writer as mw

    if getattr(mw, "zstandard", None) is not None:
        return CompressionType.ZSTD
    if getattr(mw, "lz4", None) is not None:
        return CompressionType.LZ4
    return CompressionType.NONE


# ---------------------------------------------------------------------------------------------
# validation of the recording
# ---------------------------------------------------------------------------------------------
def _need(d: dict, key: str, where: str = "recording"):
    if not isinstance(d, dict):
        raise ValueError(f"{where} must be a dict, not {type(d).__name__}")
    if key not in d or d[key] is None:
        raise ValueError(f"{where} is missing '{key}'")
    return d[key]


def _array_of(value, shape: tuple, where: str) -> np.ndarray:
    """`value` as a float array of `shape` (None: any length); ValueError naming `where`."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{where} is not a numeric array: {e}") from None
    ok = a.ndim == len(shape) and all(
        s is None or s == n for s, n in zip(shape, a.shape, strict=True)
    )
    if not ok:
        want = " x ".join("N" if s is None else str(s) for s in shape)
        raise ValueError(f"{where} has shape {a.shape}, expected ({want})")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{where} has non-finite values")
    return a


def _times(rec: dict) -> np.ndarray:
    t = _array_of(_need(rec, "t"), (None,), "recording 't'")
    if len(t) == 0:
        raise ValueError("recording 't' is empty: nothing to replay")
    if np.any(np.diff(t) <= 0):
        raise ValueError("recording 't' is not strictly increasing")
    return t


def _robots(rec: dict, n: int) -> list[dict]:
    robots = _need(rec, "robots")
    if not isinstance(robots, list) or not robots:
        raise ValueError("recording 'robots' must be a non-empty list")
    out = []
    for i, r in enumerate(robots):
        where = f"recording 'robots'[{i}]"
        name = str(_need(r, "name", where))
        where = f"robot {name!r}"
        links = [str(x) for x in _need(r, "links", where)]
        q = _array_of(_need(r, "q", where), (n, 6), f"{where} 'q'")
        poses = _array_of(_need(r, "poses", where), (n, len(links), 7), f"{where} 'poses'")
        tcp = _array_of(_need(r, "tcp", where), (n, 3), f"{where} 'tcp'")
        out.append({**r, "name": name, "links": links, "q": q, "poses": poses, "tcp": tcp})
    return out


def _bodies(rec: dict, key: str, id_key: str, n: int) -> list[dict]:
    out = []
    for i, b in enumerate(rec.get(key) or []):
        bid = str(_need(b, id_key, f"recording '{key}'[{i}]"))
        where = f"{key[:-1]} {bid!r}"
        poses = _array_of(_need(b, "poses", where), (n, 7), f"{where} 'poses'")
        size = _array_of(_need(b, "size", where), (3,), f"{where} 'size'")
        out.append({**b, id_key: bid, "poses": poses, "size": size})
    return out


# ---------------------------------------------------------------------------------------------
# message pieces
# ---------------------------------------------------------------------------------------------
def _ns(t: float) -> int:
    return round(float(t) * 1e9)


def _stamp(ns: int, nsec: str = "nsec") -> dict:
    sec, rem = divmod(int(ns), 1_000_000_000)
    return {"sec": sec, nsec: rem}


def _xyz(p) -> dict:
    return {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])}


def _xyzw(q) -> dict:
    return {"x": float(q[0]), "y": float(q[1]), "z": float(q[2]), "w": float(q[3])}


def _pose_of(p7=None) -> dict:
    if p7 is None:
        return {"position": _xyz((0, 0, 0)), "orientation": _xyzw((0, 0, 0, 1))}
    return {"position": _xyz(p7[:3]), "orientation": _xyzw(p7[3:7])}


def _rgba(c, default=(0.6, 0.6, 0.6, 1.0)) -> dict:
    c = list(default if c is None else c) + [1.0] * 4
    return {"r": float(c[0]), "g": float(c[1]), "b": float(c[2]), "a": float(c[3])}


def _transform(ns: int, child: str, p7) -> dict:
    return {
        "timestamp": _stamp(ns),
        "parent_frame_id": WORLD,
        "child_frame_id": child,
        "translation": _xyz(p7[:3]),
        "rotation": _xyzw(p7[3:7]),
    }


def _entity(
    ns: int,
    frame_id: str,
    eid: str,
    *,
    lifetime_ns: int = 0,
    frame_locked: bool = False,
    metadata: dict | None = None,
    **primitives,
) -> dict:
    e = {
        "timestamp": _stamp(ns),
        "frame_id": frame_id,
        "id": eid,
        "lifetime": _stamp(lifetime_ns),
        "frame_locked": frame_locked,
        "metadata": [{"key": str(k), "value": str(v)} for k, v in (metadata or {}).items()],
        "arrows": [],
        "cubes": [],
        "spheres": [],
        "cylinders": [],
        "lines": [],
        "triangles": [],
        "texts": [],
        "models": [],
    }
    e.update(primitives)
    return e


def _cube(p7, size, color) -> dict:
    return {"pose": _pose_of(p7), "size": _xyz(size), "color": _rgba(color)}


def _sphere(center, diameter: float, color) -> dict:
    return {
        "pose": _pose_of([*map(float, center), 0.0, 0.0, 0.0, 1.0]),
        "size": _xyz((diameter, diameter, diameter)),
        "color": _rgba(color),
    }


def _z_to(d: np.ndarray) -> list[float]:
    """Quaternion (x, y, z, w) turning +z onto the unit vector d."""
    c = float(d[2])
    if c < -1.0 + 1e-9:
        return [1.0, 0.0, 0.0, 0.0]
    v = np.cross([0.0, 0.0, 1.0], d)
    q = np.array([v[0], v[1], v[2], 1.0 + c])
    return (q / np.linalg.norm(q)).tolist()


def _capsule(a, b, r: float, color) -> tuple[list[dict], list[dict]]:
    """A capsule as (cylinders, spheres): a cylinder from a to b and a sphere at each end."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    spheres = [_sphere(a, 2 * r, color), _sphere(b, 2 * r, color)]
    d = b - a
    length = float(np.linalg.norm(d))
    if length < 1e-9:
        return [], spheres[:1]
    mid = 0.5 * (a + b)
    cyl = {
        "pose": _pose_of([*mid.tolist(), *_z_to(d / length)]),
        "size": _xyz((2 * r, 2 * r, length)),
        "bottom_scale": 1.0,
        "top_scale": 1.0,
        "color": _rgba(color),
    }
    return [cyl], spheres


def _line(points, color, thickness: float, kind: int = LINE_STRIP) -> dict:
    return {
        "type": kind,
        "pose": _pose_of(),
        "thickness": thickness,
        "scale_invariant": False,
        "points": [_xyz(p) for p in points],
        "color": _rgba(color),
        "colors": [],
        "indices": [],
    }


def _fade(color, alpha: float) -> list[float]:
    c = list(color or (0.6, 0.6, 0.6, 1.0)) + [1.0] * 4
    return [c[0], c[1], c[2], alpha]


def _level(kind: str) -> int:
    if kind in ERROR_KINDS:
        return ERROR
    if kind in WARNING_KINDS:
        return WARNING
    return INFO
