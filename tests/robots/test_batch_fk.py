import numpy as np

from takeapart.robots.batch_fk import BatchFK
from takeapart.robots.kinematics import RobotKinematics
from takeapart.robots.tools import THREE_FINGER_GRIPPER
from takeapart.robots.ur_params import UR10E
from takeapart.world.transforms import pose


def test_batch_fk_matches_pinocchio(rng):
    T = pose((0.85, 0.0, 0.1), (0.0, 0.0, np.pi))
    kin = RobotKinematics(UR10E, THREE_FINGER_GRIPPER, T)
    Q = rng.uniform(kin.lower, kin.upper, (50, 6))
    batch = BatchFK(UR10E, T).link_poses(Q)
    assert batch.shape == (50, 8, 4, 4)
    for i, q in enumerate(Q):
        np.testing.assert_allclose(batch[i], kin.link_poses_pinocchio(q), atol=1e-12)
        np.testing.assert_allclose(kin.link_poses(q), kin.link_poses_pinocchio(q), atol=1e-12)
