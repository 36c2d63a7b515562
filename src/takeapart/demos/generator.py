"""The demonstration generator: the task the expert is asked to do, the other robot's random
motion, the expert's human-like motion and its joint path; every attempt is checked
(`takeapart.demos.checks`) and resampled until it passes (the method is `takeapart.demos`'s
docstring).
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable
from dataclasses import replace

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation, Slerp

from takeapart.demos.checks import DemoChecks
from takeapart.demos.clearance import _ArmCapsules, reach_bounds
from takeapart.demos.config import (
    GeneratedDemo,
    GenerationError,
    GenerationResult,
    GeneratorConfig,
    PartClass,
    _Reject,
    _Task,
    part_classes,
)
from takeapart.demos.motion import _nearer_grasp, _rot_angle, min_jerk, min_jerk_via
from takeapart.errors import UserError
from takeapart.grasping import top_down_grasp
from takeapart.learning.demos import STAGES, Demonstration
from takeapart.learning.frames import task_frames
from takeapart.planning.scene import PlanningScene
from takeapart.planning.sphere_scene import SphereScene
from takeapart.tasks.lookup import LookupTable
from takeapart.world.cell import Cell
from takeapart.world.transforms import inverse, pose


class DemoGenerator(DemoChecks):
    """Expert demonstrations of robot `robot` in `cell` (see `takeapart.demos`).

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
        if len(cell.robots) < 2:
            raise UserError(f"cell '{cell.name}': the demonstration generator needs two robots "
                            f"or more (one expert, one moving at random), got {len(names)}")
        self.robot = cell.robot(robot)
        # the robot moving at random: with three or more, the one whose base is nearest the
        # expert's (the others stand at their home configurations in the planning scene)
        self.other = min(
            (r for r in cell.robots if r.name != robot),
            key=lambda r: float(np.linalg.norm(r.T_world_base[:3, 3]
                                               - self.robot.T_world_base[:3, 3])),
        )  # fmt: skip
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
        # the tray's inside in the pack frame (parts are drawn there, then put in the world by
        # the cell's pack pose) and the height of its rim in the world
        tray = cell.spec.pack.tray
        c, s, w = np.asarray(tray.center, float), np.asarray(tray.size, float), float(tray.wall)
        self._tray_lo = c[:2] - s[:2] / 2 + w
        self._tray_hi = c[:2] + s[:2] / 2 - w
        self._T_pack = np.asarray(cell.T_world_pack, float)
        self._pack_yaw = float(np.arctan2(self._T_pack[1, 0], self._T_pack[0, 0]))
        self._pack_top = float(c[2] + s[2] + self._T_pack[2, 3])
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
        xy = self._pack_xy(rng.uniform(np.minimum(lo, hi), np.maximum(lo, hi)))
        return pose((xy[0], xy[1], pc.rest_z + pc.size[2] / 2), (0.0, 0.0, yaw + self._pack_yaw))

    def _pack_xy(self, xy: np.ndarray) -> np.ndarray:
        """A point of the pack frame's xy plane in world xy (the pack pose turns about z)."""
        return self._T_pack[:2, :2] @ np.asarray(xy, float) + self._T_pack[:2, 3]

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
            xy = self._pack_xy(rng.uniform(self._tray_lo, self._tray_hi))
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
        # the joint configurations go with the poses: the branch the arm kept (the path is
        # tracked by IK nearest the previous sample, so the expert never flips its posture
        # mid-motion) is what the planner's learned goal rule reads (`learned_goal`)
        demo = Demonstration(self.robot.name, stage, t, T_base_ee, frames[0], frames[1],
                             frames[2], name, Q)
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
