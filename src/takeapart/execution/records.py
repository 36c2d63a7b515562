"""The executor's values: planning requests, the give-up rule, what a motion did, and each
arm's execution state."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from takeapart.execution.controller import JointController
from takeapart.execution.monitor import CollisionMonitor
from takeapart.execution.trajectory import JointTrajectory
from takeapart.planning.scene import PlanningScene
from takeapart.planning.sphere_scene import SphereScene


@dataclass(frozen=True)
class PlanRequest:
    robot: str
    q_start: np.ndarray
    q_goal: np.ndarray
    replan: bool  # False for the first plan of a motion
    stage: str = "pick"  # which TP-GMM guides it: pick or place
    # the condition-number limit of the plan's states (`planning.condition_limit`), or None
    max_condition: float | None = None
    # a motion to a pose goal under the MoveIt-like goal policy: every goal state (n, 6) the
    # planner may end at (goal-tree roots, the first connection wins; `q_goal` is the first)
    goal_states: np.ndarray | None = None


# A planner: (request, fast scene, exact scene) -> (trajectory or None, reason)
PlannerFn = Callable[[PlanRequest, SphereScene, PlanningScene], tuple[JointTrajectory | None, str]]


@dataclass(frozen=True)
class GiveUp:
    """When a motion is given up. `max_replans` quick replans (each right after a stop); then
    the way is waited for, replanning once every `retry_wait_s` (a bounded rate), until the
    motion has run `blocked_for_s` (the user's time; at most `timeout_s`).

    `max_condition` is not a give-up rule but the limit every plan keeps (the condition number
    of J J^T, `planning.condition_limit`; None: none), here because this is the executor's
    one user-set configuration (`takeapart run --max-condition`). `singular_condition` is
    where the avoidance stops steering and the arm escapes in joint space
    (`execution.singularity`); it gives up only when no escape is found."""

    max_replans: int = 15
    blocked_for_s: float = 60.0
    max_avoid_s: float = 4.0
    singular_condition: float = 1e4
    max_condition: float | None = 1e4
    max_escapes: int = 3  # joint-space escapes from a singularity per motion
    max_plan_failures: int = 10
    retry_wait_s: float = 1.0
    timeout_s: float = 120.0


@dataclass
class MotionRecord:
    """What one motion did (for metrics, reports and replays)."""

    robot: str
    label: str
    q_goal: np.ndarray
    t_start: float
    stage: str = "pick"
    t_end: float | None = None
    status: str = "running"  # running, done, failed
    reason: str = ""
    replans: int = 0
    yield_replans: int = 0  # replans after yielding to another robot
    near_collisions: int = 0
    contacts_predicted: int = 0
    planning_wall_s: float = 0.0
    q_path: list[np.ndarray] = field(default_factory=list)
    t_path: list[float] = field(default_factory=list)
    planned_paths: list[np.ndarray] = field(default_factory=list)
    straight: JointTrajectory | None = None  # a given (not planned) trajectory: `execute`
    # an escape (`execute(..., escape=True)`): a given motion out of a predicted contact, which
    # the monitor stops only while the gap closes
    escape: bool = False
    escapes: int = 0  # joint-space escapes from a singularity (`singular_escape`)
    # the goal states of a pose goal (MoveIt-like, `PlanRequest.goal_states`); `q_goal` is
    # then the one the latest accepted plan ends at
    goal_states: np.ndarray | None = None


@dataclass
class ArmState:
    """One arm as the executor drives it: its controller, scenes, monitor and state."""

    name: str
    controller: JointController
    monitor: CollisionMonitor
    fast: SphereScene
    exact: PlanningScene
    state: str = "idle"  # idle, planning, executing, avoiding, stopping, waiting, ...
    motion: MotionRecord | None = None
    busy_until: float = 0.0
    pending_traj: JointTrajectory | None = None
    avoid_since: float = 0.0
    plan_failures: int = 0
    last_d: float = float("inf")  # the near-collision distance of the previous cycle
    prev_d: float = float("inf")
    # the other robots' joint states when this robot's current trajectory was made
    plan_others: dict = field(default_factory=dict)
    yield_to: str = ""  # the robot this one yields to, while yielding
    last_moving_t: float = 0.0  # when its controller last moved
    way_wait_since: float | None = None  # waiting to start for another arm's way, since
    # the last stop's predicted contact was the held part against the map: the part may have
    # shifted in the tool (`ReactiveExecutor._refit_held` is tried before the replan)
    held_stop: bool = False


@dataclass
class LoopTimes:
    """Wall time spent in each part of the loop (seconds), for results and the bench."""

    camera: float = 0.0  # fixed-camera capture (render)
    map: float = 0.0  # map integration, distance field, monitors' map
    judge: float = 0.0  # the simulator's contact judge (filled in by the runtime's owner)
    monitor: float = 0.0  # decisions: monitors, avoidance, replanning triggers
    scans: float = 0.0  # eye-in-hand scans: renders, detector, fusion
    planning: float = 0.0  # planner calls
    recording: float = 0.0  # step hooks (the recorder)
    frames: int = 0  # fixed-camera frames due
    integrated: int = 0  # of those, integrated into the map

    def as_dict(self) -> dict:
        return dict(self.__dict__)
