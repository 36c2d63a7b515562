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
         top-down grasp (`takeapart.grasping.top_down_grasp`) on a part of a class that R's tool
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

Where it lives. The generator drives a simulated cell and the planner's scenes, so it sits
above planning and world (learning only reads what it records): `config` (what is asked and
returned), `motion` (trajectory primitives), `clearance` (the motion bound), `checks` (every
check), `generator` (`DemoGenerator`, `generate_demonstrations`).
"""

from __future__ import annotations

from takeapart.demos.clearance import motion_needs, reach_bounds
from takeapart.demos.config import (
    GeneratedDemo,
    GenerationError,
    GenerationResult,
    GeneratorConfig,
    PartClass,
    part_classes,
)
from takeapart.demos.generator import DemoGenerator, generate_demonstrations
from takeapart.demos.motion import min_jerk, min_jerk_via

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
