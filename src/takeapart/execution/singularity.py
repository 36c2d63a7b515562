"""Keeping the avoidance away from singular configurations, and leaving one in joint space.

What the paper has: avoid_collision steers the tool's velocity by eqs. 8-9 (`avoidance.steer`)
and maps it to the joints; its "Failure modes" report that such a manoeuvre can drive an arm
near a singularity, where the local planner gets stuck while the other robot waits. What is
ours (issue 18), none of it in the paper:

1. **Singular-value-dependent damping** (`sv_damping`): the damped least squares map
   qd = J^T (J J^T + lambda^2 I)^-1 twist damps by `base` everywhere and, once the smallest
   singular value of J falls below `sigma_band`, by up to `extra` more (Maciejewski and
   Klein's rule, lambda^2 = base^2 + (1 - (sigma_min / band)^2) extra^2): full tracking away
   from singularities, bounded joint speeds near them.
2. **A barrier on the condition number** (`keep_conditioned`): with h(q) = log c_max -
   log cond(q) (cond = lambda_max / lambda_min of J J^T, the measure the case studies
   report), the joint velocity must satisfy dh/dt = -g . qd >= -alpha h, g = d log cond /
   dq (a control barrier function: h may shrink only in proportion to what is left, so it
   never crosses 0 in continuous time). A velocity that breaks it loses its component along
   g that does (the least change of qd that keeps it); one already beyond c_max is pushed
   back along -g. The tool then deviates from the steered velocity; the look-ahead (which
   checks where qd takes the arm) still decides whether it may move.
3. **An escape in joint space** (`escape_path`): when the avoidance nevertheless reaches the
   executor's singular limit, instead of failing at once the arm follows the gradient of
   log cond downhill in joint space (the wrist joint leaves 0/pi, the elbow straightens less,
   the shoulder moves the wrist off the base axis: whatever the gradient says), in small
   steps each checked against the fast scene, until cond is below `target`; then it replans.
   Give-up stays the last resort, when no such path is found.
"""

from __future__ import annotations

import numpy as np

from takeapart.execution.trajectory import JointTrajectory
from takeapart.robots.singularity import SingularityMeasure


def sv_damping(J: np.ndarray, base: float = 0.05, extra: float = 0.15,
               sigma_band: float = 0.08) -> float:  # fmt: skip
    """The damping lambda of the DLS map for Jacobian J (see the module docstring, 1)."""
    s_min = float(np.linalg.svd(J, compute_uv=False)[-1])
    if s_min >= sigma_band:
        return base
    return float(np.sqrt(base**2 + (1.0 - (s_min / sigma_band) ** 2) * extra**2))


def keep_conditioned(
    measure: SingularityMeasure,
    q: np.ndarray,
    qd: np.ndarray,
    c_max: float,
    alpha: float = 4.0,
    push: float = 0.3,
) -> tuple[np.ndarray, float]:
    """(qd changed as little as needed to satisfy the barrier -g . qd >= -alpha h, cond(q)).
    Beyond c_max (h < 0) the arm is also driven back at `push` rad/s along -g."""
    lc, g = measure.log_condition_gradient(q)
    h = float(np.log(c_max) - lc)
    gg = float(g @ g)
    qd = np.asarray(qd, dtype=float)
    if gg < 1e-12:
        return qd, float(np.exp(lc))
    excess = float(g @ qd) - alpha * h  # > 0: the barrier is broken
    if excess > 0.0:
        qd = qd - excess / gg * g
    if h < 0.0:
        qd = qd - push * g / np.sqrt(gg)
    return qd, float(np.exp(lc))


def escape_path(
    measure: SingularityMeasure,
    q: np.ndarray,
    clearance,
    target: float,
    v_max: np.ndarray,
    step_rad: float = 0.02,
    max_rad: float = 0.6,
    d_min: float = 0.02,
    speed: float = 0.25,
) -> JointTrajectory | None:
    """A short joint-space path from q down the gradient of log cond until cond < `target`,
    each state at least `d_min` clear (`clearance(Q) -> (N,) distances`, the fast scene's
    d_total), at most `max_rad` of joint travel; timed at `speed` of the joint limits. None
    where there is none (a step would meet something, or the gradient vanishes)."""
    path = [np.asarray(q, dtype=float).copy()]
    travelled = 0.0
    while travelled < max_rad:
        lc, g = measure.log_condition_gradient(path[-1])
        if np.exp(lc) < target:
            break
        n = float(np.max(np.abs(g)))
        if n < 1e-9:
            return None
        path.append(path[-1] - step_rad * g / n)
        travelled += step_rad
    else:
        if measure.condition_numbers(path[-1])[0] >= target:
            return None
    if len(path) < 2:
        return None
    P = np.array(path)
    if float(np.min(clearance(P[1:]))) < d_min:
        return None
    dt = np.max(np.abs(np.diff(P, axis=0)) / (speed * np.asarray(v_max)), axis=1)
    t = np.concatenate([[0.0], np.cumsum(np.maximum(dt, 1e-3))])
    return JointTrajectory.from_positions(t, P)
