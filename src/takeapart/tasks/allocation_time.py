"""Stage 3 for robots that work at once: the allocation that shortens the makespan.

Under the paper's one-at-a-time schedule the makespan is the sum of all task times, whoever
does them, so the paper's distance cost (`allocation.allocate`: the least accumulated
travel) is as good as any. When the robots work at once the makespan is the time of the
robot that finishes last, and a task shared by several robots' tools should go to the robot
that will be free soonest with it done, not to the nearest one alone. The rule (greedy list
scheduling, Graham's LPT-free variant, on estimated times):

- every robot j has an estimated time B_j at which it is free (at first `busy_s`: the rest
  of the task it is doing now, 0 when idle);
- a task i takes robot j `task_time(i, j)`: the TCP's round trip from where the robot rests
  (its end effector now) to the part, on to its class's drop-off and back, at
  `TCP_SPEED_MPS`, plus `HANDLING_S` for the descents, lifts, set-down and re-scan. Both are
  estimates from the default job's measured per-object times (12.6 to 14.5 s for 2.9 to 3.9 m
  of TCP path: four straight motions of about 2 s each, transfers at about 0.5 m/s);
- priority level by priority level, repeatedly take the pair (task i, robot j able to do it)
  with the smallest B_j + task_time(i, j), give i to j and add the time to B_j. Ties go to the
  robot with fewer tasks, then the earlier robot, then the earlier task.

With disjoint tool sets this is the paper's partition again; where tools are shared it hands a
task to the other robot as soon as the nearer one's queue would finish later.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from takeapart.tasks.allocation import Allocation, RobotCapability, assign_greedily
from takeapart.tasks.objects import Task

TCP_SPEED_MPS = 0.5
HANDLING_S = 8.0


def task_time(task: Task, robot: RobotCapability) -> float:
    """The estimated time (s) `robot` takes for `task` (module docstring)."""
    home = robot.ee_position
    part = np.asarray(task.position, float)
    place = None if robot.places is None else robot.places.get(task.label)
    place = part if place is None else np.asarray(place, float)
    trip = np.linalg.norm(part - home) + np.linalg.norm(place - part) + np.linalg.norm(home - place)
    return float(trip) / TCP_SPEED_MPS + HANDLING_S


def allocate_by_time(tasks: Sequence[Task], robots: Sequence[RobotCapability]) -> Allocation:
    """Assign every task to one robot that can do it (tool and reach, as `allocate`), by the
    earliest estimated finish (module docstring)."""
    free_at = [float(r.busy_s) for r in robots]

    def commit(t: Task, j: int) -> None:
        free_at[j] += task_time(t, robots[j])

    return assign_greedily(tasks, robots, lambda t, j: free_at[j] + task_time(t, robots[j]), commit)
