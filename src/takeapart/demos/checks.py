"""The checks every demonstration must pass (`takeapart.demos`, "Checks"): the exact scene at
every sample, the motion bound between samples (bisected where it cannot tell) and the
simulator's contacts. A mixin of `DemoGenerator`: it reads the generator's scenes, capsule
models, reach bounds and configuration (`scene`, `other_spheres`, `_own_caps`,
`_other_caps`, `_L`, `_L_other`, `robot`, `other`, `classes`, `sim`, `config`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np

from takeapart.demos.clearance import _robot_distance, motion_needs, reach_bounds
from takeapart.demos.config import _Reject, _Task


class DemoChecks:
    """The checks of a `DemoGenerator` (see the module docstring)."""

    def _other_terms_batch(self, Qo: np.ndarray) -> np.ndarray:
        """The other robot's own terms (N, 10): env (sphere scene, conservative), no robot
        term (that one is the expert's), self groups (capsules)."""
        env = self.other_spheres.distances_batch(Qo).d_env
        groups = self._other_caps.self_groups(self._other_caps.geometry(Qo))
        return np.column_stack([env, np.full(len(env), np.inf), groups])

    def _other_terms(self, q: np.ndarray, qo: np.ndarray) -> np.ndarray:
        return self._other_terms_batch(qo[None])[0]

    def _other_needs(self, q0: np.ndarray, q1: np.ndarray, qo0: np.ndarray,
                     qo1: np.ndarray) -> np.ndarray:
        return motion_needs(qo1 - qo0, self._L_other)

    # -- checks -----------------------------------------------------------------------------
    def _exact_terms(self, q: np.ndarray, qo: np.ndarray) -> np.ndarray:
        """The expert's terms (10,) at (q, qo): exact env and robot distances (coal), self
        groups (capsules)."""
        self.scene.set_joint_state(self.other.name, qo)
        d = self.scene.distances(q)
        groups = self._own_caps.self_groups(self._own_caps.geometry(q[None]))[0]
        return np.concatenate([[d.d_env, d.d_robot], groups])

    def _expert_needs(self, q0: np.ndarray, q1: np.ndarray, qo0: np.ndarray,
                      qo1: np.ndarray) -> np.ndarray:
        return motion_needs(q1 - q0, self._L, qo1 - qo0, self._L_other)

    def _segment_free(
        self,
        terms: Callable[[np.ndarray, np.ndarray], np.ndarray],
        needs: Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray],
        q0: np.ndarray, q1: np.ndarray, qo0: np.ndarray, qo1: np.ndarray,
        d0: np.ndarray, d1: np.ndarray, depth: int,
    ) -> bool:
        """Whether the joint-space segment (q0, qo0) -> (q1, qo1) is collision-free by the
        motion bound, bisecting where the bound alone cannot tell (module docstring)."""
        if np.all(d0 + d1 > needs(q0, q1, qo0, qo1)):
            return True
        if depth >= self.config.max_bisection_depth or np.any(d0 <= 0) or np.any(d1 <= 0):
            return False
        self.bisections += 1
        qm, qom = 0.5 * (q0 + q1), 0.5 * (qo0 + qo1)
        dm = terms(qm, qom)
        if np.any(dm <= 0):
            return False
        return self._segment_free(
            terms, needs, q0, qm, qo0, qom, d0, dm, depth + 1
        ) and self._segment_free(terms, needs, qm, q1, qom, qo1, dm, d1, depth + 1)

    @contextmanager
    def _holding(self, task: _Task) -> Iterator[np.ndarray]:
        """Attach the held part (place) in the scenes for the duration of the checks; yields
        the expert's reach bounds L (6,)."""
        held = task.T_tcp_part is not None
        if held:
            assert task.T_tcp_part is not None
            size = task.part.size
            self.scene.attach(f"demo_{task.part.label}", size, task.T_tcp_part)
            self._own_caps.attach(size, task.T_tcp_part)
            self._L = reach_bounds(self.robot, size, task.T_tcp_part)
        else:
            self._L = reach_bounds(self.robot)
        try:
            yield self._L
        finally:
            if held:
                self.scene.detach()
                self._own_caps.detach()

    def _check(self, task: _Task, t: np.ndarray, Q: np.ndarray, Qo: np.ndarray) -> float:
        """Every check of the module docstring but the simulator's; returns the smallest
        exact d_total over the samples."""
        cfg = self.config
        x = self._own_caps.geometry(Q)
        p = x["tcp"][:, :3, 3]
        near = (np.linalg.norm(p - task.T_world_goal[:3, 3], axis=1) <= cfg.approach_zone_m) | (
            np.linalg.norm(p - task.T_world_start[:3, 3], axis=1) <= cfg.approach_zone_m
        )
        env_need = np.where(near, cfg.contact_margin_m, cfg.margin_m)
        # screen, batched in numpy: exact capsule distances between the arms and within the
        # arm (the held part by its covering spheres); most rejections happen here
        if float(_robot_distance(x, self._other_caps.geometry(Qo)).min()) < cfg.margin_m:
            raise _Reject("clearance_robot")
        groups = self._own_caps.self_groups(x)
        if float(groups.min()) < cfg.margin_m:
            raise _Reject("clearance_self")
        # confirm: the exact scene at every sample
        D = np.empty((len(t), 10))
        d_self = np.empty(len(t))
        for k in range(len(t)):
            self.scene.set_joint_state(self.other.name, Qo[k])
            d = self.scene.distances(Q[k])
            D[k, 0], D[k, 1], d_self[k] = d.d_env, d.d_robot, d.d_self
        D[:, 2:] = groups
        if np.any(D[:, 0] < env_need):
            raise _Reject("clearance_env")
        if np.any(d_self < cfg.margin_m):
            raise _Reject("clearance_self")
        if np.any(D[:, 1] < cfg.margin_m):
            raise _Reject("clearance_robot")
        # between the samples
        for k in range(len(t) - 1):
            if not self._segment_free(self._exact_terms, self._expert_needs, Q[k], Q[k + 1],
                                      Qo[k], Qo[k + 1], D[k], D[k + 1], 0):
                raise _Reject("between_samples")
        return float(min(D[:, :2].min(), d_self.min()))

    def _check_simulator(self, task: _Task, Q: np.ndarray, Qo: np.ndarray) -> None:
        sim = self.sim
        if sim is None:
            return
        name = self._sim_parts[task.part.label]
        me, other = self.robot.name, self.other.name
        idx = [pc.label for pc in self.classes].index(task.part.label)
        held = task.T_tcp_part is not None
        sim.set_joint_positions(me, Q[0])
        sim.set_joint_positions(other, Qo[0])
        sim.set_body_pose(name, task.T_world_part)
        if held:
            sim.attach(name, me)
        else:
            sim.allow_contact(f"{me}/tool_link", name)
        try:
            for k in range(len(Q)):
                sim.set_joint_positions(me, Q[k])
                sim.set_joint_positions(other, Qo[k])
                if sim.collisions():
                    raise _Reject("simulator")
        finally:
            if held:
                sim.detach(name)
            else:
                sim.allow_contact(f"{me}/tool_link", name, allowed=False)
            sim.set_body_pose(name, self._park(idx))
