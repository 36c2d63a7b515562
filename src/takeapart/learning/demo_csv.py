"""The CSV demonstration format: comment lines with the format line and the task frames,
then one row per sample (layout in `takeapart.learning.demos`).
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from takeapart.errors import UserError
from takeapart.fileio import atomic_write_text
from takeapart.learning.demo_record import (
    _QUAT_TOL,
    CSV_MAGIC,
    FORMAT_VERSION,
    FRAME_COLUMNS,
    FRAME_NAMES,
    JOINT_COLUMNS,
    SAMPLE_COLUMNS,
    DemoFormatError,
    Demonstration,
    _rename,
    joint_columns_of,
)


def _fmt(x: float) -> str:
    return repr(float(x))


def _pose_row(T: np.ndarray) -> list[str]:
    from scipy.spatial.transform import Rotation

    q = Rotation.from_matrix(T[:3, :3]).as_quat()
    return [_fmt(v) for v in T[:3, 3]] + [_fmt(v) for v in q]


def save_csv(path: str | os.PathLike[str], demos: Sequence[Demonstration]) -> Path:
    """Write demonstrations to one CSV file (atomically; format in the module docstring)."""
    demos = list(demos)
    if not demos:
        raise UserError(f"{path}: no demonstrations to write")
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    out.write(f"# {CSV_MAGIC},{FORMAT_VERSION}\n")
    out.write("# " + ",".join(FRAME_COLUMNS) + "\n")
    names = [_rename(d, i) for i, d in enumerate(demos)]
    if len(set(names)) != len(names):
        raise UserError(f"{path}: demonstration names must be unique to write CSV")
    for d, name in zip(demos, names, strict=True):
        for f in FRAME_NAMES:
            out.write("# ")
            w.writerow([name, d.robot, d.stage, f, *_pose_row(getattr(d, f"T_base_{f}"))])
    joints = joint_columns_of(path, demos)
    w.writerow(SAMPLE_COLUMNS + (JOINT_COLUMNS if joints else ()))
    for d, name in zip(demos, names, strict=True):
        q = d.quaternions
        p = d.positions
        for j in range(d.n_samples):
            extra = [_fmt(v) for v in d.q[j]] if joints else []
            w.writerow([name, _fmt(d.t[j]), *(_fmt(v) for v in p[j]), *(_fmt(v) for v in q[j]),
                        *extra])  # fmt: skip
    return atomic_write_text(path, out.getvalue())


def _columns(src: str, line_no: int, header: list[str], required: Iterable[str],
             what: str) -> dict[str, int]:
    header = [h.strip() for h in header]
    missing = [c for c in required if c not in header]
    if missing:
        raise DemoFormatError(
            f"{src}:{line_no}", f"{what} header",
            f"missing column(s) {missing}; expected {','.join(required)}, got {','.join(header)}",
        )
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise DemoFormatError(f"{src}:{line_no}", f"{what} header", f"duplicate columns {dup}")
    return {c: header.index(c) for c in required}


def _float(src: str, line_no: int, col: str, value: str) -> float:
    try:
        v = float(value)
    except ValueError:
        raise DemoFormatError(f"{src}:{line_no}", f"column '{col}'",
                              f"{value!r} is not a number") from None
    if not np.isfinite(v):
        raise DemoFormatError(f"{src}:{line_no}", f"column '{col}'", f"{value!r} is not finite")
    return v


def _pose_from(src: str, line_no: int, row: list[str], idx: dict[str, int]) -> np.ndarray:
    vals = {c: _float(src, line_no, c, row[idx[c]])
            for c in ("x", "y", "z", "qx", "qy", "qz", "qw")}
    q = np.array([vals["qx"], vals["qy"], vals["qz"], vals["qw"]])
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > _QUAT_TOL:
        raise DemoFormatError(f"{src}:{line_no}", "quaternion qx,qy,qz,qw",
                              f"norm {norm:.6g}, expected a unit quaternion (x, y, z, w)")
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(q / norm).as_matrix()
    T[:3, 3] = [vals["x"], vals["y"], vals["z"]]
    return T


def load_csv(path: str | os.PathLike[str]) -> list[Demonstration]:
    """Read the demonstrations of a CSV file (format in the module docstring)."""
    path = Path(path)
    src = str(path)
    if not path.is_file():
        raise DemoFormatError(src, "file", "does not exist or is not a file")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise DemoFormatError(src, "file", f"not readable as UTF-8 text: {exc}") from exc
    lines = text.splitlines()
    if not lines:
        raise DemoFormatError(src, "file", "is empty")
    magic = [c.strip() for c in lines[0].lstrip("#").split(",")]
    if not lines[0].startswith("#") or magic[0] != CSV_MAGIC or len(magic) != 2:
        raise DemoFormatError(f"{src}:1", "format line",
                              f"expected '# {CSV_MAGIC},{FORMAT_VERSION}', got {lines[0]!r}")
    if magic[1] != str(FORMAT_VERSION):
        raise DemoFormatError(f"{src}:1", "format version",
                              f"{magic[1]!r}, this reader knows {FORMAT_VERSION}")
    # frame block: comment lines after the format line
    frame_idx: dict[str, int] | None = None
    frames: dict[str, dict[str, np.ndarray]] = {}
    meta: dict[str, tuple[str, str, int]] = {}
    i = 1
    while i < len(lines) and lines[i].startswith("#"):
        line_no = i + 1
        body = lines[i][1:].strip()
        i += 1
        if not body:
            continue
        row = next(csv.reader([body]))
        if frame_idx is None:
            frame_idx = _columns(src, line_no, row, FRAME_COLUMNS, "frame")
            continue
        if len(row) < len(FRAME_COLUMNS):
            raise DemoFormatError(f"{src}:{line_no}", "frame row",
                                  f"expected {len(FRAME_COLUMNS)} values, got {len(row)}")
        demo = row[frame_idx["demo"]].strip()
        robot = row[frame_idx["robot"]].strip()
        stage = row[frame_idx["stage"]].strip()
        kind = row[frame_idx["frame"]].strip()
        if kind not in FRAME_NAMES:
            raise DemoFormatError(f"{src}:{line_no}", "column 'frame'",
                                  f"{kind!r} is not one of {'|'.join(FRAME_NAMES)}")
        if demo in meta and meta[demo][:2] != (robot, stage):
            raise DemoFormatError(f"{src}:{line_no}", f"demo '{demo}'",
                                  f"robot/stage {robot}/{stage} differ from line "
                                  f"{meta[demo][2]} ({meta[demo][0]}/{meta[demo][1]})")
        meta.setdefault(demo, (robot, stage, line_no))
        if kind in frames.setdefault(demo, {}):
            raise DemoFormatError(f"{src}:{line_no}", f"demo '{demo}'",
                                  f"frame '{kind}' given twice")
        frames[demo][kind] = _pose_from(src, line_no, row, frame_idx)
    if frame_idx is None:
        raise DemoFormatError(src, "frame block",
                              f"missing: expected a comment line '# {','.join(FRAME_COLUMNS)}' "
                              "and one comment row per demo and frame")
    # sample table
    rows = list(csv.reader(lines[i:]))
    if not rows:
        raise DemoFormatError(src, "sample table", f"missing: expected a header "
                              f"'{','.join(SAMPLE_COLUMNS)}' and one row per sample")
    header_line = i + 1
    header = [h.strip() for h in rows[0]]
    given = [c for c in JOINT_COLUMNS if c in header]
    if given and len(given) != len(JOINT_COLUMNS):
        raise DemoFormatError(f"{src}:{header_line}", "sample header",
                              f"joint columns {','.join(given)}: expected all of "
                              f"{','.join(JOINT_COLUMNS)} or none")
    joints = bool(given)
    sidx = _columns(src, header_line, rows[0], SAMPLE_COLUMNS + (JOINT_COLUMNS if joints else ()),
                    "sample")  # fmt: skip
    samples: dict[str, tuple[list[float], list[np.ndarray], int]] = {}
    qs: dict[str, list[list[float]]] = {}
    width = max(sidx.values()) + 1
    for j, row in enumerate(rows[1:], start=header_line + 1):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) < width:
            raise DemoFormatError(f"{src}:{j}", "sample row",
                                  f"expected at least {width} values, got {len(row)}")
        demo = row[sidx["demo"]].strip()
        if demo not in meta:
            raise DemoFormatError(f"{src}:{j}", f"demo '{demo}'",
                                  "has samples but no frames in the frame block")
        ts, Ts, _ = samples.setdefault(demo, ([], [], j))
        tj = _float(src, j, "t", row[sidx["t"]])
        if ts and tj <= ts[-1]:
            raise DemoFormatError(f"{src}:{j}", f"demo '{demo}': column 't'",
                                  f"time stamps must be strictly increasing ({tj!r} s after "
                                  f"{ts[-1]!r} s)")
        ts.append(tj)
        Ts.append(_pose_from(src, j, row, sidx))
        if joints:
            qs.setdefault(demo, []).append([_float(src, j, c, row[sidx[c]]) for c in JOINT_COLUMNS])
    demos = []
    for demo, (robot, stage, line_no) in meta.items():
        have = frames[demo]
        missing = [f for f in FRAME_NAMES if f not in have]
        if missing:
            raise DemoFormatError(f"{src}:{line_no}", f"demo '{demo}'",
                                  f"frame block lacks {missing}")
        if demo not in samples:
            raise DemoFormatError(f"{src}:{line_no}", f"demo '{demo}'",
                                  "has frames but no sample rows")
        ts, Ts, first = samples[demo]
        try:
            demos.append(Demonstration(robot, stage, np.array(ts), np.stack(Ts), have["start"],
                                       have["goal"], have["obstacle"], demo,
                                       np.array(qs[demo]) if joints else None))
        except DemoFormatError as exc:
            at = line_no if exc.field in ("robot", "stage", "name") else first
            raise DemoFormatError(f"{src}:{at}", f"demo '{demo}': {exc.field}",
                                  exc.problem) from None
    return demos
