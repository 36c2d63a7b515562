"""The simulated implementation of the runtime seam, on a `SimulatedCell` (PyBullet).

`SimRuntime` owns the clock of the simulated cell. Each `step`: the joint commands written
this cycle are applied (a position-controlled arm reaches its command within the cycle), the
clock advances by one control period, the contact judge looks at the world (every
`contact_check_every` cycles) and the scripted obstacles move to the new time. The judge and
the obstacles are the simulator's own: experiments and tests read `real_contacts` and
`min_separation`; the executor never does.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from takeapart.runtime.fast import FastPaths
from takeapart.runtime.interfaces import Frame, JointCommand, JointState
from takeapart.sim.judge import ContactJudge
from takeapart.world.cell import Cell, FixedCamera
from takeapart.world.obstacles import ScriptedObstacle
from takeapart.world.sim import SimulatedCell


class SimRobot:
    """One arm of the simulated cell as a position-controlled hardware interface."""

    def __init__(self, runtime: SimRuntime, name: str):
        self.name = name
        self._rt = runtime
        self._cmd: np.ndarray | None = None

    def read(self) -> JointState:
        return JointState(self._rt.sim.joint_positions(self.name), self._rt.t)

    def write(self, cmd: JointCommand) -> None:
        self._cmd = np.asarray(cmd.q, float)

    def _apply(self) -> None:
        if self._cmd is not None:
            self._rt.sim.set_joint_positions(self.name, self._cmd)
            self._cmd = None


class SimGripper:
    """The tool of one arm: a grasp fixes the part to the TCP in the simulated world."""

    def __init__(self, sim: SimulatedCell, robot: str):
        self.sim, self.robot = sim, robot

    def grasp(self, part: str, known: bool = True) -> np.ndarray:
        self.sim.attach(part, self.robot, known=known)
        # the part's pose in the TCP frame as measured at the grasp (TCP and part poses)
        return np.linalg.inv(self.sim.link_pose(self.robot, "tcp")) @ self.sim.body_pose(part)

    def held(self) -> tuple[str, np.ndarray] | None:
        """What the tool holds and the pose it holds it in (the world's own record)."""
        for part, (robot, T) in self.sim._attached.items():
            if robot == self.robot and part not in self.sim._unknown_attached:
                return part, T.copy()
        return None

    def release(self, part: str) -> None:
        self.sim.detach(part)


class SimCamera:
    """A fixed depth camera of the simulated cell. With `reuse` (the camera fast path) a
    capture when nothing in the world has moved since the last render returns that frame
    again: the renderer is a function of the world's state, so it would draw the same."""

    def __init__(self, sim: SimulatedCell, cam: FixedCamera, reuse: bool = True):
        self.sim, self.cam = sim, cam
        self.name, self.rate_hz = cam.name, float(cam.rate_hz)
        self.reuse = reuse
        self._last: Frame | None = None
        self._version = -1
        self.renders = 0
        self.fail: Callable[[], bool] | None = None  # fault injection: True -> outage

    def capture(self) -> Frame | None:
        if self.fail is not None and self.fail():
            return None
        if self.reuse and self._last is not None and self._version == self.sim.version:
            return self._last
        self._version = self.sim.version
        self._last = self.sim.render_fixed_camera(self.cam.name, shadow=False)
        self.renders += 1
        return self._last


class SimHandCamera:
    """An arm's eye-in-hand camera (RGB-D, rendered with shadows, as a scan sees it)."""

    def __init__(self, sim: SimulatedCell, robot: str, name: str):
        self.sim, self.robot, self.name = sim, robot, name
        self.rate_hz = 0.0  # on demand (a scan)

    def capture(self) -> Frame | None:
        return self.sim.render_robot_camera(self.robot)


class SimRuntime:
    """The clock, robots, grippers and fixed cameras of a simulated cell, and its judge."""

    def __init__(
        self,
        cell: Cell,
        sim: SimulatedCell | None = None,
        rate_hz: float = 125.0,
        contact_check_every: int = 1,
        fast: FastPaths | None = None,
    ):
        self.cell = cell
        self.sim = sim if sim is not None else SimulatedCell(cell)
        self.rate_hz = rate_hz
        self.dt = 1.0 / rate_hz
        self._t = 0.0
        self._cycle = 0
        self.contact_check_every = contact_check_every
        fast = fast if fast is not None else FastPaths()
        self.fast = fast
        self.robots = {r.name: SimRobot(self, r.name) for r in cell.robots}
        self.grippers = {r.name: SimGripper(self.sim, r.name) for r in cell.robots}
        self.cameras = {c.name: SimCamera(self.sim, c, reuse=fast.camera) for c in cell.cameras}
        self.hand_cameras = {
            r.name: SimHandCamera(self.sim, r.name, r.camera.name)
            for r in cell.robots
            if r.camera is not None
        }
        self.judge = ContactJudge(self.sim, prune=fast.judge)
        self.real_contacts: list[tuple[float, str, str, float]] = []
        self.obstacles: list[ScriptedObstacle] = []
        self.judge_wall_s = 0.0

    @property
    def t(self) -> float:
        return self._t

    @property
    def min_separation(self) -> float:
        return self.judge.separation

    def add_obstacle(self, obstacle: ScriptedObstacle) -> None:
        """A scripted body that moves through the cell on the runtime's clock; the robots
        know of it only through the cameras."""
        self.sim.add_obstacle(obstacle.box)
        self.sim.set_body_pose(obstacle.box.name, obstacle.pose_at(self._t))
        self.obstacles.append(obstacle)

    def step(self) -> float:
        for r in self.robots.values():
            r._apply()
        self._t += self.dt
        self._cycle += 1
        if self._cycle % self.contact_check_every == 0:
            w0 = time.perf_counter()
            for c in self.judge.judge(list(self.robots)):
                self.real_contacts.append((self._t, c.a, c.b, c.distance))
            self.judge_wall_s += time.perf_counter() - w0
        for ob in self.obstacles:
            self.sim.set_body_pose(ob.box.name, ob.pose_at(self._t))
        return self._t

    def close(self) -> None:
        self.sim.close()
