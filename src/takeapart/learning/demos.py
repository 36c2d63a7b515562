"""Recorded demonstrations and their file formats (NPZ and CSV).

A demonstration is what the paper recorded in its teleoperation sessions: the demonstrating
robot's end-effector path from a start pose to a pick or place goal while avoiding an
obstacle (the other robot), together with the task frames the TP-GMM learns in.

One demonstration (`Demonstration`, a frozen dataclass):

* `robot`  the demonstrating robot's name (letters, digits, '_' and '-'; it names a model
  file in the store),
* `stage`  'pick' or 'place',
* `t`  (N,) time stamps in seconds, strictly increasing, N >= 2,
* `T_base_ee`  (N, 4, 4) end-effector poses in the robot's base frame (metres),
* `T_base_start`, `T_base_goal`, `T_base_obstacle`  (4, 4) task frames in the same base frame,
* `name`  an identifier (default 'demo<i>' on writing).

Every pose is a homogeneous matrix whose rotation block is orthonormal with determinant +1
(tolerance 1e-6) and whose last row is [0, 0, 0, 1].

NPZ (`.npz`, one file, many demonstrations; read with allow_pickle=False)
  `format`  'takeapart.demonstrations'      `version`  1
  `names`, `robots`, `stages`  (M,) unicode strings
  `offsets`  (M + 1,) int64: the samples of demonstration i are rows offsets[i]:offsets[i+1]
  `t`  (S,) float64 seconds       `T_base_ee`  (S, 4, 4) float64
  `T_base_start`, `T_base_goal`, `T_base_obstacle`  (M, 4, 4) float64

CSV (`.csv`, one file, many demonstrations, UTF-8): comment lines starting with '#' carry the
format line and the task frames, then a plain table with one row per sample:

    # takeapart-demonstrations,1
    # demo,robot,stage,frame,x,y,z,qx,qy,qz,qw
    # d000,ur10e_1,pick,start,0.40,-0.30,0.35,0,0,0,1
    # d000,ur10e_1,pick,goal,0.55,0.20,0.10,0,0,0.7071067811865476,0.7071067811865476
    # d000,ur10e_1,pick,obstacle,0.50,0.00,0.30,0,0,0,1
    demo,t,x,y,z,qx,qy,qz,qw
    d000,0.0,0.40,-0.30,0.35,0,0,0,1
    ...

Quaternions are unit, scalar last (x, y, z, w: ROS and scipy's convention); a norm further
than 1e-3 from 1 is an error (a typo, not round-off), otherwise they are normalised. Each
demonstration has exactly one row per frame (start, goal, obstacle) in the frame block and
its samples in the table (in any order between demonstrations, in increasing time within
one). Columns may come in any order; extra sample columns are ignored. Positions are metres,
times seconds. Pandas reads the sample table with `comment='#'`.

Orientation is recorded (and kept) but the current TP-GMM models [t, x, y, z] only.
Every reading error is a `DemoFormatError` (a `UserError`) that names the file, the line or
field, and what was expected. An MCAP/ROS-bag reader is not provided yet.
"""

from __future__ import annotations

import csv
import io
import os
import re
import zipfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from takeapart.errors import UserError
from takeapart.fileio import atomic_write_bytes, atomic_write_text

STAGES: tuple[str, ...] = ("pick", "place")
FRAME_NAMES: tuple[str, ...] = ("start", "goal", "obstacle")
FORMAT = "takeapart.demonstrations"
CSV_MAGIC = "takeapart-demonstrations"
FORMAT_VERSION = 1
FRAME_COLUMNS: tuple[str, ...] = (
    "demo", "robot", "stage", "frame", "x", "y", "z", "qx", "qy", "qz", "qw",
)
SAMPLE_COLUMNS: tuple[str, ...] = ("demo", "t", "x", "y", "z", "qx", "qy", "qz", "qw")
NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]*$")
DEMO_NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.:-]*$")
_POSE_TOL = 1e-6
_QUAT_TOL = 1e-3


class DemoFormatError(UserError):
    """A demonstration (file) that does not follow the documented format."""

    def __init__(self, source: str, field: str, problem: str):
        self.source = source
        self.field = field
        self.problem = problem
        super().__init__(f"{source}: {field}: {problem}")


def _pose_problem(T: np.ndarray) -> str | None:
    if not np.all(np.isfinite(T)):
        return "contains NaN or infinite values"
    if not np.allclose(T[..., 3, :], [0.0, 0.0, 0.0, 1.0], atol=_POSE_TOL):
        return "last row is not [0, 0, 0, 1]"
    R = T[..., :3, :3]
    err = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-2, -1))
    if np.any(err > _POSE_TOL):
        i = int(np.argmax(np.atleast_1d(err)))
        where = f" (sample {i})" if T.ndim == 3 else ""
        return f"rotation block is not orthonormal{where}"
    if np.any(np.linalg.det(R) < 0):
        return "rotation block has determinant -1 (a reflection)"
    return None


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Demonstration:
    """One recorded demonstration (see the module docstring for the fields)."""

    robot: str
    stage: str
    t: np.ndarray
    T_base_ee: np.ndarray
    T_base_start: np.ndarray
    T_base_goal: np.ndarray
    T_base_obstacle: np.ndarray
    name: str = ""

    def __post_init__(self) -> None:
        src = f"demonstration '{self.name}'" if self.name else "demonstration"

        def fail(field: str, problem: str) -> None:
            raise DemoFormatError(src, field, problem)

        if not isinstance(self.robot, str) or not NAME_PATTERN.match(self.robot):
            fail("robot", f"{self.robot!r} is not a name of letters, digits, '_' and '-'")
        if self.stage not in STAGES:
            fail("stage", f"{self.stage!r} is not one of {'|'.join(STAGES)}")
        if self.name and not DEMO_NAME_PATTERN.match(self.name):
            fail("name", f"{self.name!r} is not letters, digits and '_.:-'")
        try:
            t = _frozen(self.t)
            T = _frozen(self.T_base_ee)
            frames = {f: _frozen(getattr(self, f"T_base_{f}")) for f in FRAME_NAMES}
        except (TypeError, ValueError) as exc:
            raise DemoFormatError(src, "arrays", f"not numeric: {exc}") from exc
        if t.ndim != 1 or t.shape[0] < 2:
            fail("t", f"expected shape (N,) with N >= 2, got {t.shape}")
        if not np.all(np.isfinite(t)):
            fail("t", "contains NaN or infinite values")
        steps = np.diff(t)
        if np.any(steps <= 0):
            i = int(np.argmax(steps <= 0)) + 1
            fail("t", f"time stamps must be strictly increasing (sample {i}: {float(t[i])!r} "
                 f"s after {float(t[i - 1])!r} s)")
        if T.shape != (t.shape[0], 4, 4):
            fail("T_base_ee", f"expected shape ({t.shape[0]}, 4, 4), got {T.shape}")
        problem = _pose_problem(T)
        if problem:
            fail("T_base_ee", problem)
        for f, F in frames.items():
            if F.shape != (4, 4):
                fail(f"T_base_{f}", f"expected shape (4, 4), got {F.shape}")
            problem = _pose_problem(F)
            if problem:
                fail(f"T_base_{f}", problem)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "T_base_ee", T)
        for f, F in frames.items():
            object.__setattr__(self, f"T_base_{f}", F)

    @classmethod
    def from_positions(
        cls,
        robot: str,
        stage: str,
        t: np.ndarray,
        positions: np.ndarray,
        T_base_start: np.ndarray,
        T_base_goal: np.ndarray,
        T_base_obstacle: np.ndarray,
        quaternions: np.ndarray | None = None,
        name: str = "",
    ) -> Demonstration:
        """Build from positions (N, 3) and optional unit quaternions (N, 4), x y z w
        (identity orientation when omitted)."""
        p = np.asarray(positions, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3:
            raise DemoFormatError(name or "demonstration", "positions",
                                  f"expected shape (N, 3), got {p.shape}")
        T = np.tile(np.eye(4), (p.shape[0], 1, 1))
        T[:, :3, 3] = p
        if quaternions is not None:
            T[:, :3, :3] = Rotation.from_quat(np.asarray(quaternions, float)).as_matrix()
        return cls(robot, stage, t, T, T_base_start, T_base_goal, T_base_obstacle, name)

    @property
    def n_samples(self) -> int:
        return int(self.t.shape[0])

    @property
    def duration_s(self) -> float:
        return float(self.t[-1] - self.t[0])

    @property
    def positions(self) -> np.ndarray:
        """End-effector positions (N, 3)."""
        return self.T_base_ee[:, :3, 3]

    @property
    def quaternions(self) -> np.ndarray:
        """End-effector orientations (N, 4) as unit quaternions x y z w."""
        return Rotation.from_matrix(self.T_base_ee[:, :3, :3]).as_quat()

    @property
    def phase(self) -> np.ndarray:
        """Time normalised to [0, 1] over this demonstration."""
        return (self.t - self.t[0]) / (self.t[-1] - self.t[0])

    @property
    def frames(self) -> np.ndarray:
        """The task frames (3, 4, 4) in the order start, goal, obstacle."""
        return np.stack([self.T_base_start, self.T_base_goal, self.T_base_obstacle])


def _rename(d: Demonstration, i: int) -> str:
    return d.name or f"demo{i:03d}"


def _rewrap(path: Path, name: str, exc: DemoFormatError) -> DemoFormatError:
    return DemoFormatError(str(path), f"demo '{name}': {exc.field}", exc.problem)


# ---------------------------------------------------------------------------------------
# NPZ


def save_npz(path: str | os.PathLike[str], demos: Sequence[Demonstration]) -> Path:
    """Write demonstrations to one NPZ file (atomically)."""
    demos = list(demos)
    if not demos:
        raise UserError(f"{path}: no demonstrations to write")
    names = [_rename(d, i) for i, d in enumerate(demos)]
    offsets = np.concatenate([[0], np.cumsum([d.n_samples for d in demos])]).astype(np.int64)
    arrays = {
        "format": np.array(FORMAT),
        "version": np.array(FORMAT_VERSION, dtype=np.int64),
        "names": np.array(names, dtype=str),
        "robots": np.array([d.robot for d in demos], dtype=str),
        "stages": np.array([d.stage for d in demos], dtype=str),
        "offsets": offsets,
        "t": np.concatenate([d.t for d in demos]),
        "T_base_ee": np.concatenate([d.T_base_ee for d in demos]),
    }
    for f in FRAME_NAMES:
        arrays[f"T_base_{f}"] = np.stack([getattr(d, f"T_base_{f}") for d in demos])
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return atomic_write_bytes(path, buf.getvalue())


def load_npz(path: str | os.PathLike[str]) -> list[Demonstration]:
    """Read the demonstrations of an NPZ file (format in the module docstring)."""
    path = Path(path)
    src = str(path)
    if not path.is_file():
        raise DemoFormatError(src, "file", "does not exist or is not a file")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as exc:
        raise DemoFormatError(
            src, "file", f"not a readable NPZ archive (truncated or corrupt?): {exc}"
        ) from exc

    def get(key: str) -> np.ndarray:
        if key not in data:
            raise DemoFormatError(src, key, f"missing (the file has {sorted(data)})")
        return data[key]

    fmt = get("format")
    if fmt.shape != () or str(fmt) != FORMAT:
        raise DemoFormatError(src, "format", f"expected '{FORMAT}', got {fmt!r}")
    version = get("version")
    if version.shape != () or not np.issubdtype(version.dtype, np.integer):
        raise DemoFormatError(src, "version", f"expected an integer, got {version!r}")
    if int(version) != FORMAT_VERSION:
        raise DemoFormatError(
            src, "version", f"format version {int(version)}, this reader knows {FORMAT_VERSION}"
        )
    names, robots, stages = get("names"), get("robots"), get("stages")
    offsets = get("offsets")
    m = names.shape[0] if names.ndim == 1 else -1
    for key, arr in (("names", names), ("robots", robots), ("stages", stages)):
        if arr.ndim != 1 or arr.dtype.kind != "U" or arr.shape[0] != m:
            raise DemoFormatError(src, key, f"expected ({m},) strings, got {arr.dtype} "
                                  f"{arr.shape}")
    if m < 1:
        raise DemoFormatError(src, "names", "the file holds no demonstrations")
    if (offsets.shape != (m + 1,) or not np.issubdtype(offsets.dtype, np.integer)
            or offsets[0] != 0 or np.any(np.diff(offsets) < 0)):
        raise DemoFormatError(src, "offsets", f"expected ({m + 1},) non-decreasing integers "
                              f"from 0, got {offsets.dtype} {offsets.shape}")
    t, T = get("t"), get("T_base_ee")
    s = int(offsets[-1])
    if t.shape != (s,):
        raise DemoFormatError(src, "t", f"expected shape ({s},) (offsets[-1]), got {t.shape}")
    if T.shape != (s, 4, 4):
        raise DemoFormatError(src, "T_base_ee", f"expected shape ({s}, 4, 4), got {T.shape}")
    frames = {}
    for f in FRAME_NAMES:
        F = get(f"T_base_{f}")
        if F.shape != (m, 4, 4):
            raise DemoFormatError(src, f"T_base_{f}", f"expected shape ({m}, 4, 4), got "
                                  f"{F.shape}")
        frames[f] = F
    demos = []
    for i in range(m):
        a, b = int(offsets[i]), int(offsets[i + 1])
        name = str(names[i])
        try:
            demos.append(Demonstration(
                str(robots[i]), str(stages[i]), t[a:b], T[a:b],
                frames["start"][i], frames["goal"][i], frames["obstacle"][i], name,
            ))
        except DemoFormatError as exc:
            raise _rewrap(path, name, exc) from None
    return demos


# ---------------------------------------------------------------------------------------
# CSV


def _fmt(x: float) -> str:
    return repr(float(x))


def _pose_row(T: np.ndarray) -> list[str]:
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
    w.writerow(SAMPLE_COLUMNS)
    for d, name in zip(demos, names, strict=True):
        q = d.quaternions
        p = d.positions
        for j in range(d.n_samples):
            w.writerow([name, _fmt(d.t[j]), *(_fmt(v) for v in p[j]), *(_fmt(v) for v in q[j])])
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
    sidx = _columns(src, header_line, rows[0], SAMPLE_COLUMNS, "sample")
    samples: dict[str, tuple[list[float], list[np.ndarray], int]] = {}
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
                                       have["goal"], have["obstacle"], demo))
        except DemoFormatError as exc:
            at = line_no if exc.field in ("robot", "stage", "name") else first
            raise DemoFormatError(f"{src}:{at}", f"demo '{demo}': {exc.field}",
                                  exc.problem) from None
    return demos


# ---------------------------------------------------------------------------------------


def load_demonstrations(path: str | os.PathLike[str]) -> list[Demonstration]:
    """Read a demonstration file by its suffix: .npz or .csv."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".npz":
        return load_npz(path)
    if suffix == ".csv":
        return load_csv(path)
    raise DemoFormatError(str(path), "file name", f"suffix {path.suffix!r}: expected .npz or .csv")


def save_demonstrations(path: str | os.PathLike[str], demos: Sequence[Demonstration]) -> Path:
    """Write a demonstration file by its suffix: .npz or .csv."""
    suffix = Path(path).suffix.lower()
    if suffix == ".npz":
        return save_npz(path, demos)
    if suffix == ".csv":
        return save_csv(path, demos)
    raise UserError(f"{path}: file name suffix {Path(path).suffix!r}: expected .npz or .csv")
