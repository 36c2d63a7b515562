"""Expert demonstrations generated in the simulated cell, recorded as the paper recorded them.

The paper taught its TP-GMMs from teleoperation: "one robot executed random motions within the
shared workspace, while the other was teleoperated by a human expert. The demonstrations
encode trajectories from start to goal poses while avoiding collisions with the other robot."
Here the human is replaced by a model of one, and every demonstration is checked before it is
kept. One call `DemoGenerator(cell, robot).generate(stage, rng)` gives one demonstration of
robot R (the expert) for the stage 'pick' or 'place':

Task (what the expert is asked to do)
  pick   start: the TCP pose at R's observation configuration perturbed by a few cm and
         degrees, or (with probability `GeneratorConfig.previous_place_prob`) the end of a
         previous place (the TCP just above a drop-off slot, the part released); goal: the
         top-down grasp (`cell_checks.top_down_grasp`) on a part of a class that R's tool
         handles (lookup table), at a random position and yaw inside the tray interior, with
         the class's real size, lying at the class's height in the pack (screws at the
         modules' top face; the modules themselves are not in the demonstration scene).
  place  start: that grasp lifted by 12-18 cm, the part held (its box is attached to the TCP
         in every check); goal: the part just above (3-5 cm) a random slot of its class's
         drop-off area, a few cm of jitter, square to the area.
  A grasp about a part's vertical axis is symmetric under a half turn; the expert takes the
  one nearer its current wrist orientation, as a person would.

The expert's motion (a human-like minimum-jerk model)
  Two segments. (1) The transfer: Flash & Hogan's minimum-jerk trajectory from the start,
  through a clearance via-point, to a pre-goal point straight above the goal, starting and
  ending at rest. For a given via time tau_1 it is x(tau) = sum_j a_j tau^j + c (tau - tau_1)_+^5,
  a quintic with a jump only in the fifth derivative at the via-point (the Euler-Lagrange
  solution of the jerk integral with an interior point constraint), solved as a 4x4 linear
  system per axis. (2) The approach: a slow straight minimum-jerk descent of 4-7 cm from the
  pre-goal to the goal in 0.6-1.0 s (a person slows down and lines up before touching). The
  orientation is slerped from start to goal during the transfer with the minimum-jerk
  profile and held during the approach.
  The via-point is a point a fraction 0.35-0.65 of the way from the start to the pre-goal,
  lifted to at least `clearance_m` (12-22 cm) above the pack's top (plus the held part's
  height), pushed horizontally away from the other robot's TCP at the start (the obstacle
  frame) when it lies within `push_radius_m`, and jittered by a few cm: the obstacle frame
  therefore explains the bend of the path, which is what the TP-GMM is to learn.
  Human variation: the via fraction, height, push gain and jitter, the mean speed (so the
  duration), the approach height and time, the start perturbation and the part's pose.

The other robot (random motion in the shared workspace)
  Smooth random joint-space motion: a clamped cubic spline through random waypoints whose
  TCP lies over the pack (x, y within the tray, 25-60 cm high, the tool roughly down), each
  solved by IK nearest the previous waypoint, each checked clear of the cell and itself, at
  a random fraction (15-30 %) of the joint speed limits. The expert's demonstration starts at
  a random time inside that motion, and both are sampled at the same time stamps.

Checks (every one must pass or the attempt is rejected and everything is resampled)
  * IK at every sample nearest the previous sample's configuration (`AnalyticIK`, within the
    joint limits); no joint may move faster than `joint_speed_fraction` of its limit between
    two samples, which rejects branch jumps (a jump is a change of radians in one sample).
  * Every sample clear by `margin_m` (default 0.02 m) in the exact coal `PlanningScene`: own
    links, the held part, the static cell and the replica of the other robot at its state at
    that time (d_total = min(d_env, d_self, d_robot) >= margin). Within `approach_zone_m` of
    the start or goal the environment term only needs `contact_margin_m` (default 4 mm): a
    grasp is made on a part lying a few mm above the tray floor, a release just above the
    table. A batched numpy screen runs first (exact capsule distances between the arms and
    within the arm, the held part by its covering spheres, as in `SphereScene`), where most
    rejections happen; the exact scene then confirms every sample.
  * Between samples (the resolution argument). The path between two samples is the straight
    joint-space segment a position controller streams. Rotating joint i by dq_i moves any
    point of the arm beyond it by at most L_i |dq_i|, where L_i bounds the distance from
    joint i's origin to any point of the links, tool and held part beyond it (a sum of the
    arm's fixed link offsets plus each link's extent: configuration independent,
    `reach_bounds`). So along the segment every point moves at most delta = sum_i L_i |dq_i|,
    the other robot's at most delta_o, and a pair of bodies whose distance is d_0 and d_1 at
    the ends is, at a fraction lambda of the segment, at least
    max(d_0 - lambda D, d_1 - (1 - lambda) D) >= (d_0 + d_1 - D) / 2 apart, with D = delta for
    the environment, delta + delta_o between the robots and, for self pairs whose lower link
    is a, only the joints beyond a: sum_{i > a} L_i |dq_i| (`motion_needs`). The segment is
    collision-free when d_0 + d_1 > D for every term; where this fails the segment is
    bisected (exact distances at the midpoint) down to 1/64 of a step. At 30 Hz the bound
    delta is a few cm per step (median about 4 cm, at most about 13 cm: the bound is
    conservative, L_1 is about 2 m) while most of the path is far more than that clear, so
    almost every step passes at once and the bisection spends its exact queries only on the
    few close steps (0-40 per demonstration): the recording rate is dense enough for the
    model, and the check's resolution refines itself where clearance is small. The other
    robot's own clearance of the cell is checked the same way on its conservative
    `SphereScene` (batched).
  * The simulator (PyBullet, the ground truth): at every sample `collisions() == []` with
    both arms at their states and the part attached (place) or lying in the tray (pick, the
    tool allowed to touch the part it grasps). The cell's own components are removed from
    the simulated world: the demonstration scene is the static cell, the tray and one part.

Recorded (`Demonstration`)
  Uniform time stamps at `rate_hz` (30 Hz default; the last sample exactly at the goal), the
  expert's TCP poses in R's base frame (the FK of the joint states, what an encoder-based
  recording gives) and the frames `takeapart.learning.frames.task_frames(first pose, last
  pose, the other robot's TCP at the start)` in R's base frame: the one convention the
  planner reproduces with.

Determinism: every random choice is drawn from the `numpy.random.Generator` passed in, in a
fixed order, so the same seed gives the same demonstrations bit for bit.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation, Slerp

from takeapart.cell_checks import top_down_grasp
from takeapart.errors import UserError
from takeapart.learning.demos import STAGES, Demonstration
from takeapart.learning.frames import task_frames
from takeapart.planning.scene import PlanningScene
from takeapart.planning.segments import point_segment_distance, segment_segment_distance
from takeapart.planning.sphere_scene import SphereScene, box_cover_spheres
from takeapart.robots.batch_fk import BatchFK
from takeapart.tasks.lookup import LookupTable
from takeapart.world.cell import Cell, CellRobot
from takeapart.world.transforms import inverse, pose

__all__ = [
    "DemoGenerator",
    "GeneratedDemo",
    "GenerationError",
    "GenerationResult",
    "GeneratorConfig",
    "PartClass",
    "generate_demonstrations",
    "min_jerk",
    "min_jerk_via",
    "motion_needs",
    "part_classes",
    "reach_bounds",
]


class GenerationError(RuntimeError):
    """No valid demonstration within the allowed number of attempts."""


@dataclass(frozen=True)
class GeneratorConfig:
    """The generator's settings (SI units). Ranges (lo, hi) are drawn uniformly."""

    rate_hz: float = 30.0
    margin_m: float = 0.02
    contact_margin_m: float = 0.004
    approach_zone_m: float = 0.09
    approach_height_m: tuple[float, float] = (0.04, 0.07)
    approach_time_s: tuple[float, float] = (0.6, 1.0)
    clearance_m: tuple[float, float] = (0.12, 0.22)
    via_fraction: tuple[float, float] = (0.35, 0.65)
    via_jitter_m: float = 0.025
    push_radius_m: float = 0.40
    push_gain: tuple[float, float] = (0.6, 1.0)
    speed_mps: tuple[float, float] = (0.25, 0.40)
    turn_rate_rad_s: float = 0.9
    min_transfer_s: float = 1.2
    start_jitter_m: float = 0.03
    start_jitter_rad: float = np.deg2rad(4.0)
    previous_place_prob: float = 0.3
    lift_m: tuple[float, float] = (0.12, 0.18)
    release_m: tuple[float, float] = (0.03, 0.05)
    slot_jitter_m: float = 0.02
    place_yaw_jitter_rad: float = np.deg2rad(5.0)
    part_wall_gap_m: float = 0.01
    joint_speed_fraction: float = 0.8
    other_speed_fraction: tuple[float, float] = (0.15, 0.30)
    other_height_m: tuple[float, float] = (0.25, 0.60)
    other_tilt_rad: float = 0.25
    other_yaw_rad: float = 0.6
    other_max_step_rad: float = 2.0
    horizon_s: float = 15.0
    max_bisection_depth: int = 6
    max_attempts: int = 200
    check_simulator: bool = True

    def __post_init__(self) -> None:
        if not self.rate_hz > 0:
            raise UserError(f"generator: rate_hz {self.rate_hz!r}: expected > 0")
        if self.margin_m < 0 or self.contact_margin_m < 0:
            raise UserError("generator: margins must be >= 0")
        if self.max_attempts < 1:
            raise UserError(f"generator: max_attempts {self.max_attempts!r}: expected >= 1")


@dataclass(frozen=True, eq=False)
class PartClass:
    """A component class as the generator uses it: its label, box size and the height of its
    bottom face when it lies in the pack (taken from the cell's instances of the class)."""

    label: str
    size: np.ndarray
    rest_z: float


@dataclass(frozen=True, eq=False)
class GeneratedDemo:
    """One accepted demonstration with what a re-check needs: the expert's joint states `q`
    (N, 6) at the samples, the other robot's `q_other` (N, 6), the part (label, size, its
    world pose at the start: lying in the tray for a pick, held for a place) and, for a
    place, the held part's pose in the TCP frame."""

    demo: Demonstration
    q: np.ndarray
    other: str
    q_other: np.ndarray
    part_label: str
    part_size: np.ndarray
    T_world_part: np.ndarray
    T_tcp_part: np.ndarray | None
    attempts: int
    min_clearance_m: float
    bisections: int = 0


@dataclass(frozen=True)
class GenerationResult:
    """The demonstrations of one (robot, stage) and how many attempts were rejected, by
    reason."""

    robot: str
    stage: str
    records: tuple[GeneratedDemo, ...]
    rejected: dict[str, int] = field(default_factory=dict)
    wall_s: float = 0.0

    @property
    def demos(self) -> list[Demonstration]:
        return [r.demo for r in self.records]

    @property
    def n_rejected(self) -> int:
        return int(sum(self.rejected.values()))

    def summary(self) -> dict[str, Any]:
        d = self.demos
        lengths = [_path_length(x.positions) for x in d]
        return {
            "count": len(d),
            "robot": self.robot,
            "stage": self.stage,
            "rejected": self.n_rejected,
            "rejected_by_reason": dict(sorted(self.rejected.items())),
            "attempts": len(d) + self.n_rejected,
            "mean_duration_s": float(np.mean([x.duration_s for x in d])) if d else 0.0,
            "mean_path_length_m": float(np.mean(lengths)) if d else 0.0,
            "samples": int(sum(x.n_samples for x in d)),
            "min_clearance_m": float(min(r.min_clearance_m for r in self.records))
            if d
            else 0.0,
            "wall_s": float(self.wall_s),
            "wall_s_per_demo": float(self.wall_s / len(d)) if d else 0.0,
        }


class _Reject(Exception):
    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


# ---------------------------------------------------------------------------------------
# trajectory primitives


def min_jerk(s: np.ndarray) -> np.ndarray:
    """The minimum-jerk profile 10 s^3 - 15 s^4 + 6 s^5 on [0, 1]."""
    s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


def min_jerk_via(
    p0: np.ndarray, via: np.ndarray, p1: np.ndarray, tau_via: float, tau: np.ndarray
) -> np.ndarray:
    """Flash & Hogan's minimum-jerk path from rest at p0 through `via` at phase `tau_via` to
    rest at p1, at phases tau in [0, 1]: (M, 3)."""
    p0, via, p1 = (np.asarray(v, dtype=float) for v in (p0, via, p1))
    t1 = float(tau_via)
    if not 0.0 < t1 < 1.0:
        raise ValueError(f"tau_via must lie in (0, 1), got {tau_via!r}")
    u = 1.0 - t1
    # unknowns a3, a4, a5, c (a0 = p0, a1 = a2 = 0); rows: x(1), x'(1), x''(1), x(t1)
    M = np.array(
        [
            [1.0, 1.0, 1.0, u**5],
            [3.0, 4.0, 5.0, 5.0 * u**4],
            [6.0, 12.0, 20.0, 20.0 * u**3],
            [t1**3, t1**4, t1**5, 0.0],
        ]
    )
    rhs = np.stack([p1 - p0, np.zeros(3), np.zeros(3), via - p0])
    coef = np.linalg.solve(M, rhs)  # (4, 3)
    tau = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    basis = np.stack([tau**3, tau**4, tau**5, np.maximum(tau - t1, 0.0) ** 5], axis=-1)
    return p0 + basis @ coef


def _path_length(p: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))


def _rot_angle(Ra: np.ndarray, Rb: np.ndarray) -> float:
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def _half_turn_z(T: np.ndarray) -> np.ndarray:
    out = T.copy()
    out[:3, 0] = -T[:3, 0]
    out[:3, 1] = -T[:3, 1]
    return out


def _nearer_grasp(T: np.ndarray, R_ref: np.ndarray) -> np.ndarray:
    """T or T turned half a turn about its z axis, whichever is nearer R_ref."""
    F = _half_turn_z(T)
    return F if _rot_angle(R_ref, F[:3, :3]) < _rot_angle(R_ref, T[:3, :3]) else T


# ---------------------------------------------------------------------------------------
# geometry helpers


def reach_bounds(robot: CellRobot, held_size: np.ndarray | None = None,
                 T_tcp_part: np.ndarray | None = None) -> np.ndarray:
    """L_i (6,): an upper bound on the distance from joint i's origin to any point of the
    links, tool (and held part) that joint i moves, for every configuration: the sum of the
    fixed distances between consecutive joint origins plus the farthest body point of a link
    from its own origin (triangle inequality). Rotating joint i by dq moves any point by at
    most L_i |dq|."""
    fk = BatchFK(robot.params, robot.T_world_base)
    P = fk.link_poses(robot.home[None])[0]
    o = P[:, :3, 3]
    seg = np.linalg.norm(np.diff(o, axis=0), axis=1)  # (7,): |o_{l+1} - o_l|
    g = robot.geometry
    rho = np.zeros(8)
    ext = np.maximum(np.linalg.norm(g.a_local, axis=1), np.linalg.norm(g.b_local, axis=1))
    for k, li in enumerate(g.link_index):
        rho[li] = max(rho[li], float(ext[k] + g.radii[k]))
    if held_size is not None and T_tcp_part is not None:
        h = 0.5 * np.asarray(held_size, dtype=float)
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        T_fp = robot.tool.T_flange_tcp @ T_tcp_part
        pts = corners * h @ T_fp[:3, :3].T + T_fp[:3, 3]
        rho[7] = max(rho[7], float(np.linalg.norm(pts, axis=1).max()))
    L = np.zeros(6)
    for j in range(1, 7):
        L[j - 1] = max(float(seg[j:m].sum()) + rho[m] for m in range(j, 8))
    return L


class _ArmCapsules:
    """World capsules (and held-part spheres) of one arm for a batch of configurations, for
    the exact arm-against-arm distance with a time-varying other arm."""

    def __init__(self, robot: CellRobot):
        self.robot = robot
        self.fk = BatchFK(robot.params, robot.T_world_base)
        self.held_local: np.ndarray | None = None
        self.held_radii: np.ndarray | None = None

        g = robot.geometry
        i, j = g.self_pairs[:, 0], g.self_pairs[:, 1]
        self._pi, self._pj = i, j
        self._pair_group = np.minimum(g.link_index[i], g.link_index[j])
        hang = [g.links.index("wrist_3_link"), g.links.index("tool_link")]
        self._held_caps = np.flatnonzero(~np.isin(g.link_index, hang))

    def attach(self, size: np.ndarray, T_tcp_part: np.ndarray) -> None:
        c, r = box_cover_spheres(size)
        T = self.robot.tool.T_flange_tcp @ T_tcp_part
        self.held_local = c @ T[:3, :3].T + T[:3, 3]
        self.held_radii = r

    def detach(self) -> None:
        self.held_local = self.held_radii = None

    def geometry(self, Q: np.ndarray) -> dict[str, np.ndarray]:
        poses = self.fk.link_poses(Q)
        g = self.robot.geometry
        links = poses[:, g.link_index]
        R = links[..., :3, :3]
        p = links[..., :3, 3]
        out = {
            "a": np.einsum("ncij,cj->nci", R, g.a_local) + p,
            "b": np.einsum("ncij,cj->nci", R, g.b_local) + p,
            "r": g.radii,
            "tcp": poses[:, 7] @ self.robot.tool.T_flange_tcp,
        }
        if self.held_local is not None:
            Rt, pt = poses[:, 7, :3, :3], poses[:, 7, :3, 3]
            out["h"] = np.einsum("nij,sj->nsi", Rt, self.held_local) + pt[:, None, :]
            out["hr"] = self.held_radii
        return out

    def self_groups(self, x: dict[str, np.ndarray]) -> np.ndarray:
        """Self distances (N, 8): column a is the smallest distance of the pairs whose lower
        link index is a (capsule pairs the allowed-collision matrix keeps, exactly; the held
        part, on the tool link, against the links below the wrist, by its spheres)."""
        g = self.robot.geometry
        i, j = self._pi, self._pj
        d = (segment_segment_distance(x["a"][:, i], x["b"][:, i], x["a"][:, j], x["b"][:, j])
             - g.radii[i] - g.radii[j])
        out = np.full((d.shape[0], 8), np.inf)
        for a in np.unique(self._pair_group):
            out[:, a] = d[:, self._pair_group == a].min(axis=1)
        if "h" in x:
            k = self._held_caps
            dh = point_segment_distance(
                x["h"][:, :, None], x["a"][:, k][:, None], x["b"][:, k][:, None]
            ) - x["hr"][None, :, None] - g.radii[k][None, None, :]
            dh = dh.min(axis=1)
            for a in np.unique(g.link_index[k]):
                out[:, a] = np.minimum(out[:, a], dh[:, g.link_index[k] == a].min(axis=1))
        return out


def motion_needs(
    dq: np.ndarray, L: np.ndarray, dq_other: np.ndarray | None = None,
    L_other: np.ndarray | None = None,
) -> np.ndarray:
    """What d_0 + d_1 must exceed on a joint-space segment (10,), for the terms
    [env, robot, self_0 .. self_7] (self_a: pairs whose lower link index is a): the largest
    motion of any point relative to what it is measured against. Joint i moves link i and
    everything beyond it, so relative to link a only joints a+1.. count."""
    m = np.abs(np.asarray(dq, dtype=float)) * L
    delta = float(m.sum())
    delta_o = 0.0 if dq_other is None or L_other is None else float(np.abs(dq_other) @ L_other)
    tail = np.concatenate([np.cumsum(m[::-1])[::-1], [0.0, 0.0]])
    return np.concatenate([[delta, delta + delta_o], tail])


def _robot_distance(x: dict[str, np.ndarray], y: dict[str, np.ndarray]) -> np.ndarray:
    """Row-wise arm-against-arm distance (N,) of two batches of equal length: capsules
    exactly, a held part by its covering spheres (a lower bound)."""
    d = segment_segment_distance(
        x["a"][:, :, None], x["b"][:, :, None], y["a"][:, None], y["b"][:, None]
    )
    out = (d - x["r"][None, :, None] - y["r"][None, None, :]).min(axis=(1, 2))
    for u, v in ((x, y), (y, x)):
        if "h" in u:
            dh = point_segment_distance(u["h"][:, :, None], v["a"][:, None], v["b"][:, None])
            out = np.minimum(
                out, (dh - u["hr"][None, :, None] - v["r"][None, None, :]).min(axis=(1, 2))
            )
    return out


def part_classes(cell: Cell, labels: list[str]) -> list[PartClass]:
    """The classes of `labels` that the cell has instances of (enabled or not), with the size
    of the first instance and the lowest bottom-face height of all instances."""
    out = []
    for label in labels:
        inst = [c for c in cell.all_components if c.label == label]
        if not inst:
            continue
        size = np.array(inst[0].size, dtype=float)
        rest = min(float(c.T_world_part[2, 3] - c.size[2] / 2) for c in inst)
        out.append(PartClass(label, size, rest))
    return out


# ---------------------------------------------------------------------------------------
# the generator


@dataclass(frozen=True)
class _Task:
    T_world_start: np.ndarray
    q_start: np.ndarray
    T_world_goal: np.ndarray
    part: PartClass
    T_world_part: np.ndarray  # the part at the start (lying, or held)
    T_tcp_part: np.ndarray | None  # held part (place)
    low_start: bool


class DemoGenerator:
    """Expert demonstrations of robot `robot` in `cell` (see the module docstring).

    Holds the expert's exact planning scene, the other robot's sphere scene and one simulated
    cell (imported lazily: the simulator is the ground truth the demonstrations are checked
    against, as in `cell_checks`); call `close()` (or use it as a context manager) to free
    the simulator."""

    def __init__(
        self,
        cell: Cell,
        robot: str,
        config: GeneratorConfig | None = None,
        lookup: LookupTable | None = None,
    ):
        self.cell = cell
        self.config = config or GeneratorConfig()
        names = [r.name for r in cell.robots]
        if robot not in names:
            raise UserError(f"robot {robot!r}: not in cell '{cell.name}' (robots: "
                            f"{', '.join(names)})")
        if len(cell.robots) != 2:
            raise UserError(f"cell '{cell.name}': the demonstration generator needs exactly two "
                            f"robots (one expert, one moving at random), got {len(names)}")
        self.robot = cell.robot(robot)
        self.other = next(r for r in cell.robots if r.name != robot)
        for r in (self.robot, self.other):
            if r.observation is None:
                raise UserError(f"cell '{cell.name}': robot '{r.name}' has no observation "
                                "configuration (the start of a demonstration)")
        lookup = lookup or LookupTable.default()
        labels = [row.label for row in lookup.rows if row.tool == self.robot.tool_name]
        self.classes = part_classes(cell, labels)
        if not self.classes:
            raise UserError(f"robot {robot!r}: its tool '{self.robot.tool_name}' handles no "
                            f"class that the cell has (lookup classes {labels})")
        tray = cell.spec.pack.tray
        c, s, w = np.asarray(tray.center, float), np.asarray(tray.size, float), float(tray.wall)
        self._tray_lo = c[:2] - s[:2] / 2 + w
        self._tray_hi = c[:2] + s[:2] / 2 - w
        self._pack_top = float(c[2] + s[2])
        self.scene = PlanningScene(cell, robot)
        self.other_spheres = SphereScene(cell, self.other.name)
        self._own_caps = _ArmCapsules(self.robot)
        self._other_caps = _ArmCapsules(self.other)
        self._T_base_world = inverse(self.robot.T_world_base)
        self._L_other = reach_bounds(self.other)
        self._L = reach_bounds(self.robot)
        self._obs_T = self.robot.kinematics.fk(self.robot.observation)
        self._vmax = self.robot.params.velocity_limits
        self._vmax_o = self.other.params.velocity_limits
        self.bisections = 0
        self.sim = None
        self._sim_parts: dict[str, str] = {}
        if self.config.check_simulator:
            self._open_sim()

    # -- simulator --------------------------------------------------------------------------
    def _open_sim(self) -> None:
        from takeapart.world.cell import Box
        from takeapart.world.sim import SimulatedCell

        self.sim = SimulatedCell(self.cell)
        for comp in self.cell.components:
            self.sim.remove_body(comp.id)
        for i, pc in enumerate(self.classes):
            name = f"demo_part_{pc.label}"
            self.sim.add_obstacle(Box(name, self._park(i), pc.size))
            self._sim_parts[pc.label] = name

    def _park(self, i: int) -> np.ndarray:
        return pose((30.0 + 2.0 * i, 30.0, 0.0))

    def close(self) -> None:
        if self.sim is not None:
            self.sim.close()
            self.sim = None

    def __enter__(self) -> DemoGenerator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- sampling the task ------------------------------------------------------------------
    def _random_part_pose(self, pc: PartClass, rng: np.random.Generator) -> np.ndarray:
        yaw = rng.uniform(-np.pi / 2, np.pi / 2)
        hx, hy = pc.size[0] / 2, pc.size[1] / 2
        ex = abs(np.cos(yaw)) * hx + abs(np.sin(yaw)) * hy
        ey = abs(np.sin(yaw)) * hx + abs(np.cos(yaw)) * hy
        gap = self.config.part_wall_gap_m
        lo = self._tray_lo + np.array([ex, ey]) + gap
        hi = self._tray_hi - np.array([ex, ey]) - gap
        xy = rng.uniform(np.minimum(lo, hi), np.maximum(lo, hi))
        return pose((xy[0], xy[1], pc.rest_z + pc.size[2] / 2), (0.0, 0.0, yaw))

    def _perturbed(self, T: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        cfg = self.config
        out = T.copy()
        out[:3, 3] += rng.uniform(-cfg.start_jitter_m, cfg.start_jitter_m, 3)
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = rng.uniform(0.0, cfg.start_jitter_rad)
        out[:3, :3] = Rotation.from_rotvec(angle * axis).as_matrix() @ T[:3, :3]
        return out

    def _place_goal(
        self, pc: PartClass, T_tcp_part: np.ndarray, R_ref: np.ndarray, rng: np.random.Generator
    ) -> np.ndarray:
        """TCP pose that holds the part just above a random slot of its drop-off area."""
        cfg = self.config
        area = self.cell.dropoffs.get(pc.label)
        if area is None:
            raise UserError(f"cell '{self.cell.name}': no drop-off area for class '{pc.label}'")
        nx = max(1, int(area.size[0] // (pc.size[0] + 0.02)))
        ny = max(1, int(area.size[1] // (pc.size[1] + 0.02)))
        slot = area.slot(int(rng.integers(nx * ny)), pc.size)
        slot[:2] += rng.uniform(-cfg.slot_jitter_m, cfg.slot_jitter_m, 2)
        slot[2] += rng.uniform(*cfg.release_m)
        yaw = rng.uniform(-cfg.place_yaw_jitter_rad, cfg.place_yaw_jitter_rad)
        best = None
        for base in (0.0, np.pi):
            T = pose(slot, (0.0, 0.0, base + yaw)) @ inverse(T_tcp_part)
            if best is None or _rot_angle(R_ref, T[:3, :3]) < _rot_angle(R_ref, best[:3, :3]):
                best = T
        assert best is not None
        return best

    def _ik(self, T: np.ndarray, q_ref: np.ndarray, reason: str) -> np.ndarray:
        q = self.robot.ik.solve_nearest(T, q_ref)
        if q is None:
            raise _Reject(reason)
        return q

    def _sample_task(self, stage: str, rng: np.random.Generator) -> _Task:
        cfg = self.config
        pc = self.classes[int(rng.integers(len(self.classes)))]
        T_part = self._random_part_pose(pc, rng)
        q_obs = self.robot.observation
        assert q_obs is not None
        if stage == "pick":
            low = bool(rng.uniform() < cfg.previous_place_prob)
            if low:
                prev = self.classes[int(rng.integers(len(self.classes)))]
                T_prev = self._random_part_pose(prev, rng)
                G = _nearer_grasp(top_down_grasp(T_prev, prev.size), self._obs_T[:3, :3])
                T_start = self._place_goal(prev, inverse(G) @ T_prev, self._obs_T[:3, :3], rng)
            else:
                T_start = self._perturbed(self._obs_T, rng)
            q0 = self._ik(T_start, q_obs, "start_ik")
            T_start = self.robot.kinematics.fk(q0)
            T_goal = _nearer_grasp(top_down_grasp(T_part, pc.size), T_start[:3, :3])
            return _Task(T_start, q0, T_goal, pc, T_part, None, low)
        G = _nearer_grasp(top_down_grasp(T_part, pc.size), self._obs_T[:3, :3])
        T_tcp_part = inverse(G) @ T_part
        T_start = G.copy()
        T_start[2, 3] += rng.uniform(*cfg.lift_m)
        q0 = self._ik(T_start, q_obs, "start_ik")
        T_start = self.robot.kinematics.fk(q0)
        T_goal = self._place_goal(pc, T_tcp_part, T_start[:3, :3], rng)
        return _Task(T_start, q0, T_goal, pc, T_start @ T_tcp_part, T_tcp_part, False)

    # -- the other robot's random motion ----------------------------------------------------
    def _other_waypoint(
        self, q_prev: np.ndarray, R_ref: np.ndarray, rng: np.random.Generator
    ) -> np.ndarray | None:
        cfg = self.config
        for _ in range(20):
            xy = rng.uniform(self._tray_lo, self._tray_hi)
            z = rng.uniform(*cfg.other_height_m)
            tilt = rng.uniform(-cfg.other_tilt_rad, cfg.other_tilt_rad, 2)
            yaw = rng.uniform(-cfg.other_yaw_rad, cfg.other_yaw_rad)
            R = Rotation.from_euler("zyx", [yaw, tilt[0], tilt[1]]).as_matrix() @ R_ref
            T = np.eye(4)
            T[:3, :3] = R
            T[:3, 3] = (xy[0], xy[1], z)
            q = self.other.ik.solve_nearest(T, q_prev)
            if q is None or np.abs(q - q_prev).max() > cfg.other_max_step_rad:
                continue
            d = self.other_spheres.distances_batch(q[None])
            if min(float(d.d_env[0]), float(d.d_self[0])) < cfg.margin_m:
                continue
            return q
        return None

    def _other_motion(self, rng: np.random.Generator) -> tuple[CubicSpline, float]:
        """The other robot's random motion: a joint-space spline through random waypoints
        over the pack, and the time in it at which the demonstration starts. It covers at
        least `horizon_s` after that time."""
        cfg = self.config
        q_obs = self.other.observation
        assert q_obs is not None
        R_ref = self.other.kinematics.fk(q_obs)[:3, :3]
        frac = rng.uniform(*cfg.other_speed_fraction)
        q = self._other_waypoint(q_obs, R_ref, rng)
        if q is None:
            raise _Reject("other_motion")
        Q, times = [q], [0.0]
        t_off = -1.0
        while True:
            qn = self._other_waypoint(Q[-1], R_ref, rng)
            if qn is None:
                raise _Reject("other_motion")
            dt = max(0.8, float(np.max(np.abs(qn - Q[-1]) / (frac * self._vmax_o))))
            Q.append(qn)
            times.append(times[-1] + dt)
            if t_off < 0:
                t_off = float(rng.uniform(0.0, dt))
            if times[-1] >= t_off + cfg.horizon_s:
                break
        return CubicSpline(np.array(times), np.stack(Q), axis=0, bc_type="clamped"), t_off

    def _other_states(self, spline: CubicSpline, t_off: float, t: np.ndarray) -> np.ndarray:
        """The other robot's joint states (N, 6) at the demonstration's times, checked: within
        its limits and speed, clear of the cell and itself at and between the samples."""
        cfg = self.config
        ts = t_off + t
        Qo = spline(ts)
        if np.any(np.abs(spline(ts, 1)) > cfg.joint_speed_fraction * self._vmax_o):
            raise _Reject("other_motion")
        lo, hi = self.other.kinematics.lower, self.other.kinematics.upper
        if np.any(Qo < lo) or np.any(Qo > hi):
            raise _Reject("other_motion")
        D = self._other_terms_batch(Qo)
        if float(D.min()) < cfg.margin_m:
            raise _Reject("other_motion")
        for k in range(len(t) - 1):
            if not self._segment_free(self._other_terms, self._other_needs, Qo[k], Qo[k + 1],
                                      Qo[k], Qo[k + 1], D[k], D[k + 1], 0):
                raise _Reject("other_motion")
        return Qo

    def _other_terms_batch(self, Qo: np.ndarray) -> np.ndarray:
        """The other robot's own terms (N, 10): env (sphere scene, conservative), no robot
        term (that one is the expert's), self groups (capsules)."""
        env = self.other_spheres.distances_batch(Qo).d_env
        groups = self._other_caps.self_groups(self._other_caps.geometry(Qo))
        return np.column_stack([env, np.full(len(env), np.inf), groups])

    def _other_terms(self, q: np.ndarray, qo: np.ndarray) -> np.ndarray:
        return self._other_terms_batch(qo[None])[0]

    def _other_needs(self, q0: np.ndarray, q1: np.ndarray, qo0: np.ndarray,
                     qo1: np.ndarray) -> np.ndarray:
        return motion_needs(qo1 - qo0, self._L_other)

    # -- the expert's path ------------------------------------------------------------------
    def _expert_path(
        self, task: _Task, p_obstacle: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Times (N,), TCP poses in the world (N, 4, 4), the pre-goal point and the via-point
        of one human-like motion from the task's start to its goal."""
        cfg = self.config
        p_s = task.T_world_start[:3, 3]
        p_g = task.T_world_goal[:3, 3]
        p_pre = p_g + np.array([0.0, 0.0, rng.uniform(*cfg.approach_height_m)])
        lam = rng.uniform(*cfg.via_fraction)
        via = p_s + lam * (p_pre - p_s)
        held_h = float(task.part.size[2]) if task.T_tcp_part is not None else 0.0
        z_clear = self._pack_top + held_h + rng.uniform(*cfg.clearance_m)
        via[2] = max(via[2], z_clear)
        dxy = via[:2] - p_obstacle[:2]
        dist = float(np.linalg.norm(dxy))
        gain = rng.uniform(*cfg.push_gain)
        if dist < cfg.push_radius_m:
            direction = dxy / dist if dist > 1e-9 else np.array([0.0, 1.0])
            via[:2] += gain * (cfg.push_radius_m - dist) * direction
        via = via + rng.normal(0.0, cfg.via_jitter_m, 3)
        l1 = float(np.linalg.norm(via - p_s))
        l2 = float(np.linalg.norm(p_pre - via))
        tau_via = float(np.clip(l1 / max(l1 + l2, 1e-9), 0.3, 0.7))
        speed = rng.uniform(*cfg.speed_mps)
        turn = _rot_angle(task.T_world_start[:3, :3], task.T_world_goal[:3, :3])
        T_a = max(cfg.min_transfer_s, (l1 + l2) / speed, turn / cfg.turn_rate_rad_s)
        T_b = rng.uniform(*cfg.approach_time_s)
        T = T_a + T_b
        n = int(np.ceil(T * cfg.rate_hz)) + 1
        t = np.linspace(0.0, T, n)
        in_a = t <= T_a
        P = np.empty((n, 3))
        P[in_a] = min_jerk_via(p_s, via, p_pre, tau_via, t[in_a] / T_a)
        s_b = min_jerk((t[~in_a] - T_a) / T_b)
        P[~in_a] = p_pre + s_b[:, None] * (p_g - p_pre)
        rots = Rotation.from_matrix(np.stack([task.T_world_start[:3, :3],
                                              task.T_world_goal[:3, :3]]))
        R = Slerp([0.0, 1.0], rots)(min_jerk(np.minimum(t / T_a, 1.0))).as_matrix()
        Tw = np.tile(np.eye(4), (n, 1, 1))
        Tw[:, :3, :3] = R
        Tw[:, :3, 3] = P
        Tw[-1] = task.T_world_goal
        return t, Tw, p_pre, via

    def _joint_path(self, task: _Task, t: np.ndarray, Tw: np.ndarray) -> np.ndarray:
        cfg = self.config
        Q = np.empty((len(t), 6))
        Q[0] = task.q_start
        dt = float(t[1] - t[0])
        step = cfg.joint_speed_fraction * self._vmax * dt
        for k in range(1, len(t)):
            q = self.robot.ik.solve_nearest(Tw[k], Q[k - 1])
            if q is None:
                raise _Reject("path_ik")
            if np.any(np.abs(q - Q[k - 1]) > step):
                raise _Reject("joint_step")
            Q[k] = q
        return Q

    # -- checks -----------------------------------------------------------------------------
    def _exact_terms(self, q: np.ndarray, qo: np.ndarray) -> np.ndarray:
        """The expert's terms (10,) at (q, qo): exact env and robot distances (coal), self
        groups (capsules)."""
        self.scene.set_joint_state(self.other.name, qo)
        d = self.scene.distances(q)
        groups = self._own_caps.self_groups(self._own_caps.geometry(q[None]))[0]
        return np.concatenate([[d.d_env, d.d_robot], groups])

    def _expert_needs(self, q0: np.ndarray, q1: np.ndarray, qo0: np.ndarray,
                      qo1: np.ndarray) -> np.ndarray:
        return motion_needs(q1 - q0, self._L, qo1 - qo0, self._L_other)

    def _segment_free(
        self,
        terms: Callable[[np.ndarray, np.ndarray], np.ndarray],
        needs: Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray],
        q0: np.ndarray, q1: np.ndarray, qo0: np.ndarray, qo1: np.ndarray,
        d0: np.ndarray, d1: np.ndarray, depth: int,
    ) -> bool:
        """Whether the joint-space segment (q0, qo0) -> (q1, qo1) is collision-free by the
        motion bound, bisecting where the bound alone cannot tell (module docstring)."""
        if np.all(d0 + d1 > needs(q0, q1, qo0, qo1)):
            return True
        if depth >= self.config.max_bisection_depth or np.any(d0 <= 0) or np.any(d1 <= 0):
            return False
        self.bisections += 1
        qm, qom = 0.5 * (q0 + q1), 0.5 * (qo0 + qo1)
        dm = terms(qm, qom)
        if np.any(dm <= 0):
            return False
        return self._segment_free(
            terms, needs, q0, qm, qo0, qom, d0, dm, depth + 1
        ) and self._segment_free(terms, needs, qm, q1, qom, qo1, dm, d1, depth + 1)

    @contextmanager
    def _holding(self, task: _Task) -> Iterator[np.ndarray]:
        """Attach the held part (place) in the scenes for the duration of the checks; yields
        the expert's reach bounds L (6,)."""
        held = task.T_tcp_part is not None
        if held:
            assert task.T_tcp_part is not None
            size = task.part.size
            self.scene.attach(f"demo_{task.part.label}", size, task.T_tcp_part)
            self._own_caps.attach(size, task.T_tcp_part)
            self._L = reach_bounds(self.robot, size, task.T_tcp_part)
        else:
            self._L = reach_bounds(self.robot)
        try:
            yield self._L
        finally:
            if held:
                self.scene.detach()
                self._own_caps.detach()

    def _check(self, task: _Task, t: np.ndarray, Q: np.ndarray, Qo: np.ndarray) -> float:
        """Every check of the module docstring but the simulator's; returns the smallest
        exact d_total over the samples."""
        cfg = self.config
        x = self._own_caps.geometry(Q)
        p = x["tcp"][:, :3, 3]
        near = (np.linalg.norm(p - task.T_world_goal[:3, 3], axis=1) <= cfg.approach_zone_m) | (
            np.linalg.norm(p - task.T_world_start[:3, 3], axis=1) <= cfg.approach_zone_m
        )
        env_need = np.where(near, cfg.contact_margin_m, cfg.margin_m)
        # screen, batched in numpy: exact capsule distances between the arms and within the
        # arm (the held part by its covering spheres); most rejections happen here
        if float(_robot_distance(x, self._other_caps.geometry(Qo)).min()) < cfg.margin_m:
            raise _Reject("clearance_robot")
        groups = self._own_caps.self_groups(x)
        if float(groups.min()) < cfg.margin_m:
            raise _Reject("clearance_self")
        # confirm: the exact scene at every sample
        D = np.empty((len(t), 10))
        d_self = np.empty(len(t))
        for k in range(len(t)):
            self.scene.set_joint_state(self.other.name, Qo[k])
            d = self.scene.distances(Q[k])
            D[k, 0], D[k, 1], d_self[k] = d.d_env, d.d_robot, d.d_self
        D[:, 2:] = groups
        if np.any(D[:, 0] < env_need):
            raise _Reject("clearance_env")
        if np.any(d_self < cfg.margin_m):
            raise _Reject("clearance_self")
        if np.any(D[:, 1] < cfg.margin_m):
            raise _Reject("clearance_robot")
        # between the samples
        for k in range(len(t) - 1):
            if not self._segment_free(self._exact_terms, self._expert_needs, Q[k], Q[k + 1],
                                      Qo[k], Qo[k + 1], D[k], D[k + 1], 0):
                raise _Reject("between_samples")
        return float(min(D[:, :2].min(), d_self.min()))

    def _check_simulator(self, task: _Task, Q: np.ndarray, Qo: np.ndarray) -> None:
        sim = self.sim
        if sim is None:
            return
        name = self._sim_parts[task.part.label]
        me, other = self.robot.name, self.other.name
        idx = [pc.label for pc in self.classes].index(task.part.label)
        held = task.T_tcp_part is not None
        sim.set_joint_positions(me, Q[0])
        sim.set_joint_positions(other, Qo[0])
        sim.set_body_pose(name, task.T_world_part)
        if held:
            sim.attach(name, me)
        else:
            sim.allow_contact(f"{me}/tool_link", name)
        try:
            for k in range(len(Q)):
                sim.set_joint_positions(me, Q[k])
                sim.set_joint_positions(other, Qo[k])
                if sim.collisions():
                    raise _Reject("simulator")
        finally:
            if held:
                sim.detach(name)
            else:
                sim.allow_contact(f"{me}/tool_link", name, allowed=False)
            sim.set_body_pose(name, self._park(idx))

    # -- one demonstration ------------------------------------------------------------------
    def _attempt(self, stage: str, rng: np.random.Generator, name: str) -> GeneratedDemo:
        task = self._sample_task(stage, rng)
        spline, t_off = self._other_motion(rng)
        p_obst = self.other.kinematics.fk(spline(t_off))[:3, 3]
        t, Tw, _, _ = self._expert_path(task, p_obst, rng)
        if t[-1] > self.config.horizon_s:
            raise _Reject("too_long")
        Qo = self._other_states(spline, t_off, t)
        Q = self._joint_path(task, t, Tw)
        with self._holding(task):
            clearance = self._check(task, t, Q, Qo)
        self._check_simulator(task, Q, Qo)
        T_base_ee = self._T_base_world @ self._own_caps.geometry(Q)["tcp"]
        p_base_obst = (self._T_base_world @ np.append(p_obst, 1.0))[:3]
        frames = task_frames(T_base_ee[0], T_base_ee[-1], p_base_obst)
        demo = Demonstration(self.robot.name, stage, t, T_base_ee, frames[0], frames[1],
                             frames[2], name)
        return GeneratedDemo(
            demo=demo,
            q=Q,
            other=self.other.name,
            q_other=Qo,
            part_label=task.part.label,
            part_size=task.part.size.copy(),
            T_world_part=task.T_world_part.copy(),
            T_tcp_part=None if task.T_tcp_part is None else task.T_tcp_part.copy(),
            attempts=1,
            min_clearance_m=clearance,
        )

    def generate(
        self,
        stage: str,
        rng: np.random.Generator,
        name: str = "",
        rejected: Counter[str] | None = None,
    ) -> GeneratedDemo:
        """One checked demonstration for `stage`; rejected attempts are counted by reason in
        `rejected`. Raises `GenerationError` after `max_attempts` rejections."""
        if stage not in STAGES:
            raise UserError(f"stage {stage!r}: expected one of {'|'.join(STAGES)}")
        counter = rejected if rejected is not None else Counter()
        for attempt in range(1, self.config.max_attempts + 1):
            self.bisections = 0
            try:
                rec = self._attempt(stage, rng, name)
            except _Reject as r:
                counter[r.reason] += 1
                continue
            return replace(rec, attempts=attempt, bisections=self.bisections)
        raise GenerationError(
            f"no valid {stage} demonstration for robot '{self.robot.name}' in "
            f"{self.config.max_attempts} attempts (rejections: {dict(counter)})"
        )

    def generate_many(
        self,
        stage: str,
        count: int,
        rng: np.random.Generator,
        progress: Callable[[int, GeneratedDemo], None] | None = None,
    ) -> GenerationResult:
        if count < 1:
            raise UserError(f"count {count!r}: expected at least 1 demonstration")
        t0 = time.perf_counter()
        rejected: Counter[str] = Counter()
        records = []
        for i in range(count):
            rec = self.generate(stage, rng, f"{self.robot.name}-{stage}-{i:03d}", rejected)
            records.append(rec)
            if progress is not None:
                progress(i, rec)
        return GenerationResult(self.robot.name, stage, tuple(records), dict(rejected),
                                time.perf_counter() - t0)


def generate_demonstrations(
    robot: str,
    stage: str,
    count: int,
    rng: np.random.Generator,
    *,
    cell: Cell | None = None,
    config: GeneratorConfig | None = None,
    progress: Callable[[int, GeneratedDemo], None] | None = None,
) -> GenerationResult:
    """`count` checked demonstrations of `robot` for `stage` in `cell` (default: the built-in
    cell), drawn from `rng`."""
    if stage not in STAGES:
        raise UserError(f"stage {stage!r}: expected one of {'|'.join(STAGES)}")
    if count < 1:
        raise UserError(f"count {count!r}: expected at least 1 demonstration")
    cell = cell if cell is not None else Cell.load()
    with DemoGenerator(cell, robot, config) as gen:
        return gen.generate_many(stage, count, rng, progress)
