"""Start coordination between robots (ours, not the paper's): before an arm starts a planned
trajectory, it is checked against what every other arm is doing, and it waits while it would
come near an arm that is on its way.

Why: each planner plans against the other arms where they stand when it plans (as MoveIt's
planning scene holds the other arms' current states). Two arms that start at about the same
moment then drive into each other at full speed, and only the reactive layer stands between
them: under the concurrent schedule the default planner's arms closed at 1.6 m/s, the yielding
one came to rest 2 cm from the other, and in 3 of 10 trials they touched (the right-of-way
arm's avoidance drove into the arm that had yielded to it). Prioritised by start: the arm that
starts first goes; a later one checks its trajectory against the first one's rest and waits.

The check (`first_conflict`) pairs this arm's trajectory with each other arm's rest
(`JointController.ahead`) on one time grid, each held at its last configuration after its end.
Pairs up to `slack_s` apart in time are compared, since an arm's pace varies (speed and
separation monitoring slows it, a hold stops it for a while). The two must stay `clear_m`
apart (epsilon: the monitor then never sees them near) wherever one of them moves, except
where this arm's motion brings it no nearer than standing at its start would (an arm already
near another's way gains nothing by waiting, and starting may take it away). An arm that
stands now is one that stands where it is. The trajectory was planned against where the others
stood then (`ArmState.plan_others`): one that still stands there was in the plan's scene and is
not checked; one that has moved since is, as the monitor counts it a threat
(`Reactions._threatening`), and the plan is then made again from the world as it is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from takeapart.planning.sphere_scene import SphereScene, arm_arm_min

STILL_TOL_M = 0.01


@dataclass(frozen=True)
class Conflict:
    """The first place where this arm's trajectory would come near another arm's way."""

    robot: str  # the other arm
    t_s: float  # seconds from now (this arm's trajectory time)
    d_m: float  # the distance there
    moving: bool  # whether the other arm is on its way (else it stands where it is)


_PER_ROW = ("a", "b", "s", "h")  # the per-configuration arrays of `_Arm.geometry`


def _rows(g: dict, idx: np.ndarray) -> dict:
    """The geometry of the configurations `idx` of an `_Arm.geometry` result."""
    return {k: np.ascontiguousarray(v[idx]) if k in _PER_ROW else v for k, v in g.items()}


def _pair_distances(x: dict, y: dict, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """The distances between geometries x[i[k]] and y[j[k]]."""
    out = np.full(len(i), np.inf)
    arm_arm_min(_rows(x, i), _rows(y, j), out)
    return out


def paired_distances(fast: SphereScene, Q_own: np.ndarray, other: str, Q_other: np.ndarray):
    """Row k: the distance between this arm at Q_own[k] and arm `other` at Q_other[k] (with
    what each holds, as the fast scene has them)."""
    x = fast.own.geometry(np.ascontiguousarray(Q_own, dtype=float))
    y = fast.replicas[other].geometry(np.ascontiguousarray(Q_other, dtype=float))
    k = np.arange(len(Q_own))
    return _pair_distances(x, y, k, k)


def trajectory_samples(t: np.ndarray, q: np.ndarray, dt_s: float) -> np.ndarray:
    """A trajectory's configurations every `dt_s` from its start, its last one included."""
    grid = np.append(np.arange(0.0, t[-1], dt_s), t[-1])
    return np.stack([np.interp(grid, t, q[:, j]) for j in range(q.shape[1])], axis=1)


def first_conflict(
    fast: SphereScene,
    own: np.ndarray,
    others: dict[str, np.ndarray],
    dt_s: float,
    slack_s: float,
    clear_m: float,
) -> Conflict | None:
    """The first conflict of this arm's configurations `own` (every `dt_s` from now) with the
    others' ways (`others`: name -> configurations every `dt_s` from now; one row for an arm
    that stands), or None. See the module's docstring for the rule."""
    w = int(round(slack_s / dt_s))
    best: Conflict | None = None
    x = fast.own.geometry(np.ascontiguousarray(own, dtype=float))
    for name, Q in others.items():
        n, m = len(own), len(Q)
        horizon = max(n, m) + w
        i_all, j_all = [], []
        for off in range(-w, w + 1):
            i = np.arange(max(0, -off), min(horizon, horizon - off))
            i_all.append(i)
            j_all.append(i + off)
        i = np.concatenate(i_all)
        j = np.concatenate(j_all)
        keep = (i < n - 1) | (j < m - 1)  # two arms that both stand: the planner's business
        t_i = i[keep]  # this arm's time step of each pair
        i, j = np.minimum(t_i, n - 1), np.minimum(j[keep], m - 1)  # held at their ends
        if not len(i):
            continue
        y = fast.replicas[name].geometry(np.ascontiguousarray(Q, dtype=float))
        d = _pair_distances(x, y, i, j)
        # only where this arm's motion brings it nearer the other's way than standing still
        # would: an arm that stands near another's way already gains nothing by waiting
        d_still = _pair_distances(x, y, np.zeros(m, int), np.arange(m))[j]
        bad = np.flatnonzero((d < clear_m) & (d < d_still - STILL_TOL_M))
        if not len(bad):
            continue
        k = bad[np.argmin(t_i[bad])]
        c = Conflict(name, float(i[k] * dt_s), float(d[k]), m > 1)
        if best is None or c.t_s < best.t_s:
            best = c
    return best
