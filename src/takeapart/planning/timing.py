"""Time parameterisation of a joint path (toppra), sampled at the controller rate, limits
verified at every sample.

The geometric path. The planner returns waypoints joined by straight joint-space segments
(each certified collision-free). A C2 cubic spline through the waypoints, over the cumulative
joint-space arc length (toppra's `SplineInterpolator`, not-a-knot ends) lets the arm pass the
waypoints without stopping, but bends away from the segments near sharp corners. So the sampled
trajectory is checked by the caller (`check`, the certified path check of the fast scene); when
it fails, the polyline is densified (waypoints every `spacing` rad along each segment, which
pulls the spline onto the segments) and refitted, and as a last resort the exact polyline is
used (cubic Hermite segments with zero end velocities: stops at every waypoint, always on the
certified segments). That last geometry is not handed to `check`: its samples lie on the
segments the planner certified (verified here to 1e-7 rad, `_off_polyline`), and re-checking
them state by state can refuse a certified path. The fast scene's map distance is a lower
bound of the exact one that is not continuous (the eight-corner envelope of the distance field
changes corners at each cell face: jumps of 1.2 cm measured on a 3 cm grid), so a state on an
edge certified against the exact distance may read below d_min; five of 200 slip trials failed
their "back to observation" on this, every attempt.

Limits. UR10e joint velocity limits (120 deg/s base and shoulder, 180 deg/s elbow and wrists)
and the project's documented acceleration limits (`URParameters.a_max`: 3 rad/s^2 on the big
joints, 6 on the wrists; UR publishes none). toppra enforces them at its grid points only; its
default spline parametriser overshoots the acceleration by 4-8 % between them (shared/STACK.md).
We use toppra's constant-acceleration parametriser and then check velocity and acceleration at
every controller sample (analytic derivatives of the parameterised trajectory); on any excess the
limits handed to toppra are scaled down by the worst ratio (times 0.995) and the path retimed, up
to `max_retimes` times. A trajectory that cannot be brought within the limits is an error, never
returned silently.

Sampled at `rate_hz` (default 125 Hz, the UR ROS driver's trajectory rate on the CB3/e-series
interface the paper's ROS stack used); the last sample is the end of the motion.
"""

from __future__ import annotations

import importlib
import logging
import sys
import types
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

logging.getLogger("toppra").setLevel(logging.WARNING)

CONTROLLER_RATE_HZ = 125.0


class TimingError(Exception):
    """No trajectory within the limits (reason in the message)."""


@dataclass(frozen=True, eq=False)
class TimedTrajectory:
    """Samples at the controller rate: t (K,), q, qd, qdd (K, 6)."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    rate_hz: float
    velocity_ratio: float  # max |qd| / v_max over all samples and joints
    acceleration_ratio: float  # max |qdd| / a_max
    retimes: int  # how often the limits had to be scaled down
    geometry: str  # "spline", "spline-densified", "polyline-stops"

    @property
    def duration_s(self) -> float:
        return float(self.t[-1])

    def to_dict(self) -> dict:
        return {
            "duration_s": self.duration_s,
            "rate_hz": self.rate_hz,
            "n_samples": int(len(self.t)),
            "velocity_ratio": self.velocity_ratio,
            "acceleration_ratio": self.acceleration_ratio,
            "retimes": self.retimes,
            "geometry": self.geometry,
        }


def _toppra():
    """toppra, imported on first use, not when the planning stack is imported.

    toppra's own import runs `import matplotlib.pyplot` (`toppra.algorithm.algorithm`,
    `toppra.parametrizer`) for plotting helpers that nothing here calls: matplotlib and
    pyplot take 0.4-0.8 s, a third of a `takeapart plan`. Unless they are loaded already,
    toppra is imported with stand-ins for both (`_Deferred`) that leave `sys.modules` right
    after: toppra's modules keep the pyplot stand-in as their `plt`, which imports the real
    pyplot on first use, so toppra's plots still work and anyone else's `import matplotlib`
    gets the real modules."""
    if "toppra" in sys.modules or "matplotlib.pyplot" in sys.modules:
        import toppra

        return toppra
    stand_ins = {"matplotlib.pyplot": _Deferred("matplotlib.pyplot")}
    if "matplotlib" not in sys.modules:
        stand_ins["matplotlib"] = _Deferred("matplotlib")
        stand_ins["matplotlib"].pyplot = stand_ins["matplotlib.pyplot"]
    sys.modules.update(stand_ins)
    try:
        import toppra
    finally:
        for name, module in stand_ins.items():
            if sys.modules.get(name) is module:
                del sys.modules[name]
    return toppra


class _Deferred(types.ModuleType):
    """Stands in for the module of its name: any attribute it does not have itself (its
    `__spec__` is None) is the real module's, imported on first access."""

    def __getattr__(self, name: str):
        if name.startswith("__"):
            raise AttributeError(name)
        return getattr(importlib.import_module(self.__name__), name)


def _arc(path: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])


def _dedupe(path: np.ndarray) -> np.ndarray:
    keep = np.concatenate([[True], np.linalg.norm(np.diff(path, axis=0), axis=1) > 1e-9])
    return path[keep]


def _off_polyline(q: np.ndarray, pts: np.ndarray) -> float:
    """The largest joint-space distance (rad) of the samples q (K, 6) from the polyline pts."""
    a, d = pts[:-1], np.diff(pts, axis=0)  # (S, 6)
    dd = np.maximum(np.einsum("sj,sj->s", d, d), 1e-300)
    worst = 0.0
    for chunk in np.array_split(q, max(1, len(q) // 256)):
        rel = chunk[:, None, :] - a[None]  # (k, S, 6)
        u = np.clip(np.einsum("ksj,sj->ks", rel, d) / dd, 0.0, 1.0)
        gap = np.linalg.norm(rel - u[..., None] * d[None], axis=2).min(axis=1)
        worst = max(worst, float(gap.max()))
    return worst


def densify_joint(path: np.ndarray, spacing: float) -> np.ndarray:
    """Waypoints every `spacing` rad (joint-space norm) along each segment."""
    out = [path[:1]]
    for a, b in zip(path[:-1], path[1:], strict=True):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing)))
        s = (np.arange(1, n + 1) / n)[:, None]
        out.append(a + s * (b - a))
    return np.concatenate(out)


def _sample(
    geom,
    ss_end: float,
    v_max: np.ndarray,
    a_max: np.ndarray,
    rate_hz: float,
    max_retimes: int,
    grid: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, float, int]:
    ta = _toppra()
    algo, constraint = ta.algorithm, ta.constraint
    scale_v, scale_a = 1.0, 1.0
    for attempt in range(max_retimes + 1):
        vl, al = v_max * scale_v, a_max * scale_a
        inst = algo.TOPPRA(
            [
                constraint.JointVelocityConstraint(np.stack([-vl, vl], axis=1)),
                constraint.JointAccelerationConstraint(np.stack([-al, al], axis=1)),
            ],
            geom,
            gridpoints=np.linspace(0.0, ss_end, grid),
            parametrizer="ParametrizeConstAccel",
        )
        traj = inst.compute_trajectory(0.0, 0.0)
        if traj is None:
            raise TimingError("toppra found no parameterisation (path not traversable)")
        T = float(traj.duration)
        n = int(np.floor(T * rate_hz + 1e-9))
        t = np.arange(n + 1) / rate_hz
        if t[-1] < T - 1e-12:
            t = np.append(t, T)
        q = np.asarray(traj(t))
        qd = np.asarray(traj(t, 1))
        qdd = np.asarray(traj(t, 2))
        rv = float(np.max(np.abs(qd) / v_max))
        ra = float(np.max(np.abs(qdd) / a_max))
        if rv <= 1.0 + 1e-9 and ra <= 1.0 + 1e-9:
            return t, q, qd, qdd, rv, ra, attempt
        if rv > 1.0:
            scale_v *= 0.995 / rv
        if ra > 1.0:
            scale_a *= 0.995 / ra
    raise TimingError(
        f"limits still exceeded after {max_retimes} retimes (velocity x{rv:.4f}, "
        f"acceleration x{ra:.4f})"
    )


def time_parameterise(
    path: np.ndarray,
    v_max: np.ndarray,
    a_max: np.ndarray,
    *,
    check: Callable[[np.ndarray], bool] | None = None,
    rate_hz: float = CONTROLLER_RATE_HZ,
    max_retimes: int = 4,
    spacings: tuple[float, ...] = (0.2, 0.05),
) -> TimedTrajectory:
    """The time-optimal trajectory along `path` (n, 6) within the limits, at rest at both
    ends, sampled at `rate_hz`; `check(q_samples)` (if given) must accept the samples of a
    spline (the polyline's samples lie on the path itself and are not checked again)."""
    path = _dedupe(np.atleast_2d(np.asarray(path, dtype=float)))
    v_max = np.asarray(v_max, dtype=float)
    a_max = np.asarray(a_max, dtype=float)
    if len(path) < 2:
        z = np.zeros((1, 6))
        return TimedTrajectory(np.zeros(1), path[:1].copy(), z, z, rate_hz, 0.0, 0.0, 0, "none")
    candidates: list[tuple[str, np.ndarray, bool]] = [("spline", path, True)]
    candidates += [("spline-densified", densify_joint(path, s), True) for s in spacings]
    candidates.append(("polyline-stops", path, False))
    last_error = ""
    ta = _toppra()
    for name, pts, smooth in candidates:
        ss = _arc(pts)
        if smooth:
            geom = ta.SplineInterpolator(ss, pts)
        else:
            geom = ta.SimplePath(ss, pts, np.zeros_like(pts))
        grid = int(np.clip(20 * (len(pts) - 1) + 1, 101, 801))
        try:
            # the last resort gets twice the retimes: stopping at every waypoint, toppra's
            # acceleration overshoots by 1-4 % on about 1 in 300 random polylines for more
            # than four rounds (all met within six)
            retimes = max_retimes if smooth else 2 * max_retimes
            t, q, qd, qdd, rv, ra, k = _sample(
                geom, float(ss[-1]), v_max, a_max, rate_hz, retimes, grid
            )
        except TimingError as exc:
            last_error = str(exc)
            continue
        if not smooth:
            off = _off_polyline(q, pts)
            if off > 1e-7:
                last_error = f"{name}: the samples leave the segments by {off:.2g} rad"
                continue
        elif check is not None and not check(q):
            last_error = f"{name}: the sampled trajectory leaves the checked path"
            continue
        return TimedTrajectory(t, q, qd, qdd, rate_hz, rv, ra, k, name)
    raise TimingError(last_error or "no trajectory")
