"""Path metrics: the paper's comparison figures for one planned motion.

- Cartesian TCP path length: the cumulative Euclidean distance between consecutive TCP
  positions (the paper's "cumulative path length"), over the path densified so that no point
  of the arm moves more than `step_m` between states (so the curved TCP trace of a straight
  joint-space segment is measured, not its chord).
- Joint-space length: sum of the Euclidean norms of the joint steps between waypoints (rad).
- Duration: of the time-parameterised trajectory (s).
- Minimum clearance: the minimum exact d_total (coal `PlanningScene`) over the densified
  path (the exact clearance between two checked states is at least that minus step / 2);
  where the exact re-check is skipped, the fast scene's lower bound instead (named so).
- Manipulability profile: Yoshikawa's w = sqrt(det(J J^T)) and the condition number of
  J J^T (the paper's w_lambda) at `n_profile` states evenly spread along the path.
- The share of TCP samples inside the region Q (base frame), for the GMM planner's report.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from takeapart.learning.region import RegionQ
from takeapart.planning.exact_check import exact_path_clearance
from takeapart.planning.reach import densify
from takeapart.planning.scene import PlanningScene
from takeapart.robots.tcp import tcp_path_length as tcp_path_length
from takeapart.robots.tcp import tcp_positions as tcp_positions
from takeapart.world.cell import CellRobot


@dataclass(frozen=True, eq=False)
class PathMetrics:
    path_length_m: float
    joint_length_rad: float
    duration_s: float
    min_clearance_m: float
    clearance_source: str  # "exact" or "fast-lower-bound"
    yoshikawa: np.ndarray  # (n_profile,)
    condition_number: np.ndarray

    def to_dict(self) -> dict:
        return {
            "path_length_m": self.path_length_m,
            "joint_length_rad": self.joint_length_rad,
            "duration_s": self.duration_s,
            "min_clearance_m": self.min_clearance_m,
            "clearance_source": self.clearance_source,
            "manipulability": {
                "yoshikawa_min": float(self.yoshikawa.min()) if len(self.yoshikawa) else None,
                "yoshikawa_mean": float(self.yoshikawa.mean()) if len(self.yoshikawa) else None,
                "condition_number_max": float(self.condition_number.max())
                if len(self.condition_number)
                else None,
                "yoshikawa": self.yoshikawa.tolist(),
                "condition_number": self.condition_number.tolist(),
            },
        }


PATH_LENGTH_STEP_M = 0.005
"""A planned path's TCP length is measured on the path densified to this displacement bound."""


def joint_length(path: np.ndarray) -> float:
    path = np.atleast_2d(path)
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) if len(path) > 1 else 0.0


def fraction_in_region(
    robot: CellRobot, region: RegionQ, path: np.ndarray, R: np.ndarray, step_m: float = 0.01
) -> float:
    """Share of the densified path's TCP samples (base frame) inside Q."""
    P = tcp_positions(robot, densify(path, R, step_m), world=False)
    return float(np.mean(region.contains(P)))


def manipulability_profile(
    robot: CellRobot, path: np.ndarray, R: np.ndarray, n_profile: int = 25
) -> tuple[np.ndarray, np.ndarray]:
    dense = densify(path, R, 0.01)
    idx = np.unique(np.linspace(0, len(dense) - 1, n_profile).round().astype(int))
    w, c = [], []
    for q in dense[idx]:
        m = robot.kinematics.manipulability(q)
        w.append(m.yoshikawa)
        c.append(m.condition_number)
    return np.asarray(w), np.asarray(c)


def path_metrics(
    robot: CellRobot,
    path: np.ndarray,
    R: np.ndarray,
    duration_s: float,
    *,
    exact: PlanningScene | None = None,
    fast_clearance: float | None = None,
    clearance_step_m: float = 0.02,
    n_profile: int = 25,
) -> PathMetrics:
    """All metrics of a path; the exact clearance when `exact` is given, else the fast
    scene's lower bound `fast_clearance`."""
    if exact is not None:
        chk = exact_path_clearance(exact, path, R, clearance_step_m)
        clearance, source = chk.min_clearance_m, "exact"
    else:
        clearance = float("nan") if fast_clearance is None else float(fast_clearance)
        source = "fast-lower-bound"
    w, c = manipulability_profile(robot, path, R, n_profile)
    return PathMetrics(
        tcp_path_length(robot, densify(path, R, PATH_LENGTH_STEP_M)),
        joint_length(path),
        float(duration_s),
        clearance,
        source,
        w,
        c,
    )
