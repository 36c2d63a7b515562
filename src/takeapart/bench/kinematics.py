"""Kinematics figures: FK + Jacobian, analytic IK, batched FK."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from takeapart.bench import Figure, median_time_s
from takeapart.robots.batch_fk import BatchFK
from takeapart.robots.ik import AnalyticIK
from takeapart.robots.kinematics import RobotKinematics
from takeapart.robots.tools import THREE_FINGER_GRIPPER
from takeapart.robots.ur_params import UR10E


def figures(quick: bool) -> list[Figure]:
    rng = np.random.default_rng(0)
    kin = RobotKinematics(UR10E, THREE_FINGER_GRIPPER)
    ik = AnalyticIK(kin)
    qs = rng.uniform(-np.pi, np.pi, (64, 6))
    repeats, inner = (5, 200) if quick else (15, 1000)
    it = iter(range(10**9))

    def ours():
        kin.fk_and_jacobian(qs[next(it) % 64])

    model, data = kin.model, kin.data
    fid = model.getFrameId("tcp")

    def raw():
        q = qs[next(it) % 64]
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)

    t_ours = median_time_s(ours, repeats, inner)
    t_raw = median_time_s(raw, repeats, inner)
    targets = [kin.fk(q) for q in qs]

    def ik_all():
        ik.solve_nearest(targets[next(it) % 64], qs[0])

    t_ik = median_time_s(ik_all, repeats, max(inner // 10, 20))
    bfk = BatchFK(UR10E, np.eye(4))
    Q = rng.uniform(-np.pi, np.pi, (256, 6))
    t_batch = median_time_s(lambda: bfk.link_poses(Q), repeats, max(inner // 100, 5)) / 256

    def loop():
        for q in Q[:32]:
            kin.link_poses(q)

    t_loop = median_time_s(loop, repeats, max(inner // 200, 3)) / 32
    return [
        Figure(
            "fk_jacobian_us",
            t_ours * 1e6,
            "us",
            "raw Pinocchio calls (no world placement, no copy)",
            t_raw * 1e6,
        ),
        Figure("ik_nearest_us", t_ik * 1e6, "us", note="8 analytic branches, FK-verified"),
        Figure(
            "batch_fk_us_per_config",
            t_batch * 1e6,
            "us",
            "Pinocchio link poses, one call per configuration",
            t_loop * 1e6,
        ),
    ]
