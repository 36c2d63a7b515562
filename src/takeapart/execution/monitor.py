"""The collision monitor of one robot (the paper's Algorithm 2).

Every cycle: update the planning scene from the sensors (the other robots' joint states every
cycle; the occupancy map's distance field whenever the fixed camera delivers a frame), query
the collision state and the minimum distance, and decide:

    contact (d_total <= contact_margin, 1 cm: brake before touching)  -> stop
    d_min <= epsilon (0.15 m)            -> avoid_collision, then replan
    otherwise                            -> clear

The decision uses the fast conservative scene (`SphereScene`: its distances never exceed the
exact ones, so it can only warn early, never late). Only when a near-collision is flagged does
the monitor ask the exact coal scene for the contact pairs (the paper's FCL contact points,
drawn as red spheres in its Fig. 4): each pair within epsilon gives a vector c_n from the robot
towards the obstacle, weighted by its proximity (epsilon - d) / epsilon so that the nearest
obstacle dominates the sum c that the steering turns away from.

What counts as a near-collision: the other robots and the occupancy map (what moves, and what
only the camera knows). The static cell (table, pedestals, tray) enters the contact test only:
the planner keeps every path d_min clear of it, and the arms work within 0.15 m of the table
all the time. Self distances, likewise, enter only the contact test (the arm's own links are
always within epsilon of each other at the joints). While a robot works at its target, the
map inside the target's approach volume is ignored (`set_allowed_region`), as MoveIt allows
the gripper to touch the object it picks. Map voxels count `map_margin` (5 cm) nearer than they
are: one fixed camera sees only the faces of a moving obstacle that point at it, and the arm
may meet the others first.

That margin is for what moves, so it applies to the voxels that the current trajectory's plan
did not know (`remember_map`, called when a trajectory is planned or a straight motion given,
as `ArmState.plan_others` keeps the other robots): a voxel that was in the map then was in
the plan's scene, counts at its own distance, and is no threat to avoid (`Decision.map_new`
is False), just as a robot standing where the plan saw it is not. (A random cell's descent to
a busbar was held for good 6 cm from the never-moving end of a cable: the margin put it at
1 cm, a predicted contact.) Without a remembered map every voxel counts as new.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from takeapart.planning.scene import NearestPair, PlanningScene
from takeapart.planning.sphere_scene import SphereScene

CLEAR, NEAR, CONTACT = "clear", "near", "contact"


@dataclass(frozen=True)
class MonitorEvent:
    """What the monitor publishes each flagged cycle (for reports and replays)."""

    t: float
    robot: str
    kind: str  # "near" or "contact"
    d_min: float
    pairs: tuple[tuple[str, str, float, tuple, tuple], ...] = ()


@dataclass(frozen=True)
class Decision:
    kind: str
    d_min: float  # min(d_env, d_robot) (the near-collision distance)
    d_self: float
    vectors: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    pairs: tuple[NearestPair, ...] = ()
    # the map near the arm holds voxels the plan did not know (the module docstring)
    map_new: bool = True


class CollisionMonitor:
    def __init__(
        self,
        robot: str,
        fast: SphereScene,
        exact: PlanningScene,
        epsilon: float = 0.15,
        contact_margin: float = 0.01,
        map_margin: float = 0.05,
    ):
        self.robot = robot
        self.fast = fast
        self.exact = exact
        self.epsilon = epsilon
        self.contact_margin = contact_margin
        self._pending: dict[str, np.ndarray] = {}
        self.map_margin = map_margin
        self.last_distances = None  # the fast scene's distances at the last `check`
        self._centers: np.ndarray | None = None  # the map's occupied voxel centres
        self._resolution = 0.0
        self._known: np.ndarray | None = None  # voxel keys the plan knew (sorted), or None
        self._new: np.ndarray | None = None  # occupied centres not among them (None: not yet)
        self._route_due = False  # the map changed since the last look along the route

    def update_joint_states(self, joint_states: dict[str, np.ndarray]) -> None:
        """The other robots' joint states into the replicas (the exact scene's lazily: it is
        only queried when something is near)."""
        for name, q in joint_states.items():
            if name != self.robot:
                self.fast.set_joint_state(name, q)
                self._pending[name] = q

    def _exact(self):
        for name, q in self._pending.items():
            self.exact.set_joint_state(name, q)
        self._pending.clear()
        return self.exact

    def update_map(self, field, occupied_centers: np.ndarray | None, resolution: float) -> None:
        self.fast.set_field(field)
        self._centers, self._resolution = occupied_centers, float(resolution)
        if occupied_centers is not None:
            self.exact.set_occupancy(occupied_centers, resolution)
        self._new = None  # found when something is near (`_unknown_centers`)
        self._route_due = True

    def remember_map(self) -> None:
        """The map as it stands now is what the current trajectory's plan knew."""
        c = self._centers
        self._known = None if c is None else np.sort(self._keys(c))
        self._new = None

    def _keys(self, centers: np.ndarray) -> np.ndarray:
        k = np.floor(np.asarray(centers, float) / self._resolution).astype(np.int64) + (1 << 20)
        return (k[:, 0] << 42) | (k[:, 1] << 21) | k[:, 2]

    def _unknown_centers(self) -> np.ndarray:
        """The occupied centres the plan did not know, once per map update."""
        if self._new is None:
            c = self._centers
            if c is None or len(c) == 0:
                self._new = np.zeros((0, 3))
            elif self._known is None:
                self._new = c
            else:
                self._new = c[~np.isin(self._keys(c), self._known)]
        return self._new

    def _new_voxels_distance(self, q: np.ndarray) -> float:
        """A lower bound of the distance from the arm (and what it holds) to the voxels the
        plan did not know, spheres in the allowed region left out (as the field's query)."""
        return float(self._new_voxels_distances(np.atleast_2d(q))[0])

    def _new_voxels_distances(self, Q: np.ndarray) -> np.ndarray:
        """`_new_voxels_distance` for each row of `Q`."""
        Q = np.atleast_2d(Q)
        if self._known is None:
            return np.full(len(Q), -np.inf)  # nothing remembered: the field stands for them
        new = self._unknown_centers()
        if len(new) == 0:
            return np.full(len(Q), np.inf)
        x = self.fast.own.geometry(Q)
        S = np.concatenate([x["s"], x["h"]], axis=1) if x["h"].shape[1] else x["s"]
        R = np.concatenate([x["sr"], x["hr"]]) if x["h"].shape[1] else x["sr"]
        half_diag = 0.5 * np.sqrt(3.0) * self._resolution
        out = np.full(len(Q), np.inf)
        allow = self.fast._allow
        for k in range(len(Q)):
            Sk, Rk = S[k], R
            if allow is not None:
                keep = ~np.all((Sk >= allow[0]) & (Sk <= allow[1]), axis=1)
                Sk, Rk = Sk[keep], Rk[keep]
            if len(Sk):
                d = np.linalg.norm(new[:, None, :] - Sk[None], axis=2) - Rk[None] - half_diag
                out[k] = d.min()
        return out

    def route_check_due(self) -> bool:
        """Whether the map changed since the last look along the route (`route_contact`):
        once per map update, since nothing new can appear in between."""
        due, self._route_due = self._route_due, False
        return due

    def route_contact(self, Q_ahead: np.ndarray) -> int | None:
        """The first row of `Q_ahead` (where the arm will be along its trajectory) that meets
        the voxels the plan did not know, counted `map_margin` nearer (the unseen faces of
        what moves), within the contact margin; None where none does. The check at the arm's
        own configuration stops it 1 cm before touching, which is too late for an arm closing
        in on something parked on its route at speed (a box parked 0.5 m ahead of a carry at
        1.6 m/s was met 0.1 s after it came within epsilon)."""
        d = self._new_voxels_distances(Q_ahead) - self.map_margin
        hit = np.flatnonzero(d <= self.contact_margin)
        return int(hit[0]) if len(hit) else None

    def set_allowed_region(self, lo: np.ndarray | None, hi: np.ndarray | None = None) -> None:
        self.fast.set_allowed_region(lo, hi)
        self.exact.set_allowed_region(lo, hi)

    def check(self, q: np.ndarray) -> Decision:
        d = self.fast.distances_batch(q)
        self.last_distances = d
        d_raw = float(d.d_map[0])
        m, map_new = self.map_margin, True
        d_map = d_raw - m
        d_new = self._new_voxels_distance(q) if d_map <= self.epsilon else -np.inf
        if d_new > -np.inf:
            # the margin for the voxels the plan did not know, their distance for the rest
            map_new = d_new - m <= self.epsilon
            d_map = min(d_raw, d_new - m)
            m = m if map_new else 0.0
        d_near = min(d_map, float(d.d_robot[0]))
        d_self = float(d.d_self[0])
        d_tot = min(float(d.d_static[0]), d_map, float(d.d_robot[0]), d_self)
        if d_tot <= self.contact_margin:
            # confirm in the exact scene before stopping (the fast one errs early); the map's
            # margin stands for the faces of an obstacle the camera cannot see
            e = self._exact().distances(q)
            if e.d_total <= self.contact_margin or d_map <= self.contact_margin:
                pairs = (e.nearest,) if e.nearest is not None else ()
                return Decision(CONTACT, min(e.d_env, e.d_robot, d_map), e.d_self, pairs=pairs,
                                map_new=map_new)  # fmt: skip
            d_self = e.d_self
        if d_near <= self.epsilon:
            # the trigger ignores the static cell, the steering does not: turning away from
            # the other robot must not turn the tool into the tray
            pairs = self._exact().pairs_within(q, self.epsilon + m, include_static=True)
            pairs = tuple(
                p
                for p in pairs
                if (p.distance - (m if p.b == "octomap" else 0.0)) < self.epsilon
            )
            if not any(p.kind == "robot" or p.b == "octomap" for p in pairs):
                return Decision(CLEAR, d_near, d_self)
            vec, dists = [], []
            for p in pairs:
                u = p.point_b - p.point_a
                n = np.linalg.norm(u)
                dist = p.distance - (m if p.b == "octomap" else 0.0)
                dists.append(dist)
                if n < 1e-9:
                    continue
                vec.append(u / n * max(self.epsilon - dist, 0.0) / self.epsilon)
            return Decision(NEAR, min(dists), d_self, np.array(vec).reshape(-1, 3), pairs,
                            map_new=map_new)  # fmt: skip
        return Decision(CLEAR, d_near, d_self)
