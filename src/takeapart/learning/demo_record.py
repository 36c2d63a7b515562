"""One demonstration (`Demonstration`), its checks and the format constants.

The fields and both file formats are documented in `takeapart.learning.demos`; the readers
and writers are `demo_npz` and `demo_csv`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from takeapart.errors import UserError

STAGES: tuple[str, ...] = ("pick", "place")
FRAME_NAMES: tuple[str, ...] = ("start", "goal", "obstacle")
FORMAT = "takeapart.demonstrations"
CSV_MAGIC = "takeapart-demonstrations"
FORMAT_VERSION = 1
FRAME_COLUMNS: tuple[str, ...] = (
    "demo", "robot", "stage", "frame", "x", "y", "z", "qx", "qy", "qz", "qw",
)
SAMPLE_COLUMNS: tuple[str, ...] = ("demo", "t", "x", "y", "z", "qx", "qy", "qz", "qw")
JOINTS = 6
JOINT_COLUMNS: tuple[str, ...] = tuple(f"q{j + 1}" for j in range(JOINTS))
"""Optional sample columns: the demonstrating arm's joint configuration (rad), all or none."""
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
    q: np.ndarray | None = None  # (N, 6) joint configurations (rad), where recorded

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
        if self.q is not None:
            try:
                q = _frozen(self.q)
            except (TypeError, ValueError) as exc:
                raise DemoFormatError(src, "q", f"not numeric: {exc}") from exc
            if q.shape != (t.shape[0], JOINTS):
                fail("q", f"expected shape ({t.shape[0]}, {JOINTS}), got {q.shape}")
            if not np.all(np.isfinite(q)):
                fail("q", "contains NaN or infinite values")
            object.__setattr__(self, "q", q)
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
        q: np.ndarray | None = None,
    ) -> Demonstration:
        """Build from positions (N, 3) and optional unit quaternions (N, 4), x y z w
        (identity orientation when omitted), and optional joint configurations (N, 6)."""
        p = np.asarray(positions, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3:
            raise DemoFormatError(name or "demonstration", "positions",
                                  f"expected shape (N, 3), got {p.shape}")
        T = np.tile(np.eye(4), (p.shape[0], 1, 1))
        T[:, :3, 3] = p
        if quaternions is not None:
            from scipy.spatial.transform import Rotation

            T[:, :3, :3] = Rotation.from_quat(np.asarray(quaternions, float)).as_matrix()
        return cls(robot, stage, t, T, T_base_start, T_base_goal, T_base_obstacle, name, q)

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
        from scipy.spatial.transform import Rotation

        return Rotation.from_matrix(self.T_base_ee[:, :3, :3]).as_quat()

    @property
    def phase(self) -> np.ndarray:
        """Time normalised to [0, 1] over this demonstration."""
        return (self.t - self.t[0]) / (self.t[-1] - self.t[0])

    @property
    def frames(self) -> np.ndarray:
        """The task frames (3, 4, 4) in the order start, goal, obstacle."""
        return np.stack([self.T_base_start, self.T_base_goal, self.T_base_obstacle])


def joint_columns_of(path: str | Path, demos: list[Demonstration]) -> bool:
    """Whether a file of `demos` carries joint configurations: all of them or none (a user
    mistake otherwise: the file would lose some demonstrations' configurations)."""
    have = [d.q is not None for d in demos]
    if any(have) and not all(have):
        names = [_rename(d, i) for i, d in enumerate(demos) if d.q is None]
        raise UserError(f"{path}: {len(names)} of {len(demos)} demonstrations carry no joint "
                        f"configurations (q), the others do (e.g. {names[0]}): a file holds "
                        "them for all or for none")
    return bool(have) and all(have)


def _rename(d: Demonstration, i: int) -> str:
    return d.name or f"demo{i:03d}"


def _rewrap(path: Path, name: str, exc: DemoFormatError) -> DemoFormatError:
    return DemoFormatError(str(path), f"demo '{name}': {exc.field}", exc.problem)
