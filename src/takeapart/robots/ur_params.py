"""UR-family arm parameters: the standard DH table, joint limits and collision capsules.

The DH frames are the ones Universal Robots publish (and `ur-analytic-ik` uses): frame 0 is the
base (z up, at the mounting flange), frame 6 the tool flange (z out of the flange). Our URDF
(`takeapart.robots.urdf`) reproduces exactly these frames, so analytic IK, Pinocchio and
PyBullet agree on every pose.

Collision geometry is one or two capsules per link with the real link lengths and housing
radii of a UR10e (joint sizes 4/4/3/2/2/2: housing diameters of about 150, 120 and 90 mm; the
upper arm sits 176 mm off the base axis, the forearm 39 mm, the wrist 1 housing at d4). Each
capsule is given in the frame of the link it belongs to, where link i's frame is DH frame i-1
turned by joint i (origin on joint i's axis, z along it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Capsule:
    """A capsule: the points within `radius` of the segment a-b (metres, in `link`'s frame)."""

    link: str
    a: tuple[float, float, float]
    b: tuple[float, float, float]
    radius: float
    name: str = ""

    @property
    def length(self) -> float:
        return float(np.linalg.norm(np.subtract(self.b, self.a)))


@dataclass(frozen=True)
class URParameters:
    """Kinematic and dynamic limits of one UR arm model."""

    model: str
    d: tuple[float, ...]  # DH d_i (m)
    a: tuple[float, ...]  # DH a_i (m)
    alpha: tuple[float, ...]  # DH alpha_i (rad)
    q_lower: tuple[float, ...]
    q_upper: tuple[float, ...]
    v_max: tuple[float, ...]  # rad/s
    a_max: tuple[float, ...]  # rad/s^2: UR publishes none; see UR10E's note
    link_masses: tuple[float, ...]
    capsules: tuple[Capsule, ...]

    @property
    def lower(self) -> np.ndarray:
        return np.asarray(self.q_lower, dtype=float)

    @property
    def upper(self) -> np.ndarray:
        return np.asarray(self.q_upper, dtype=float)

    @property
    def velocity_limits(self) -> np.ndarray:
        return np.asarray(self.v_max, dtype=float)

    @property
    def acceleration_limits(self) -> np.ndarray:
        return np.asarray(self.a_max, dtype=float)


LINK_NAMES = (
    "base_link",
    "shoulder_link",
    "upper_arm_link",
    "forearm_link",
    "wrist_1_link",
    "wrist_2_link",
    "wrist_3_link",
)
JOINT_NAMES = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)

_TWO_PI = 2.0 * np.pi
_D1, _A2, _A3, _D4, _D5, _D6 = 0.1807, -0.6127, -0.57155, 0.17415, 0.11985, 0.11655
_SHOULDER_OFFSET = 0.176  # upper-arm tube off the base axis, along joint 2's axis
_FOREARM_OFFSET = 0.039  # forearm tube: shoulder offset minus the 137 mm elbow offset

UR10E = URParameters(
    model="ur10e",
    d=(_D1, 0.0, 0.0, _D4, _D5, _D6),
    a=(0.0, _A2, _A3, 0.0, 0.0, 0.0),
    alpha=(np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0),
    # +-2 pi on every joint but the elbow, +-pi as in the official description
    q_lower=(-_TWO_PI, -_TWO_PI, -np.pi, -_TWO_PI, -_TWO_PI, -_TWO_PI),
    q_upper=(_TWO_PI, _TWO_PI, np.pi, _TWO_PI, _TWO_PI, _TWO_PI),
    # 120 deg/s (base, shoulder), 180 deg/s (elbow, wrists)
    v_max=tuple(np.deg2rad([120.0, 120.0, 180.0, 180.0, 180.0, 180.0])),
    # Our choice (UR publishes none): 3 rad/s^2 on the big joints, 6 rad/s^2 on the wrists, about
    # what the UR controller's default joint moves use and well inside what the drives give.
    a_max=(3.0, 3.0, 3.0, 6.0, 6.0, 6.0),
    link_masses=(4.0, 7.369, 13.051, 3.989, 2.1, 1.98, 0.615),
    capsules=(
        Capsule("base_link", (0.0, 0.0, 0.045), (0.0, 0.0, 0.05), 0.09, "base"),
        Capsule("shoulder_link", (0.0, 0.0, 0.11), (0.0, 0.0, _D1), 0.075, "shoulder_column"),
        Capsule("shoulder_link", (0.0, 0.06, _D1), (0.0, -0.10, _D1), 0.075, "shoulder_motor"),
        Capsule(
            "upper_arm_link",
            (-0.05, 0.0, _SHOULDER_OFFSET),
            (_A2 + 0.05, 0.0, _SHOULDER_OFFSET),
            0.065,
            "upper_arm_tube",
        ),
        Capsule(
            "upper_arm_link",
            (_A2, 0.0, _SHOULDER_OFFSET),
            (_A2, 0.0, _FOREARM_OFFSET),
            0.06,
            "elbow_housing",
        ),
        Capsule(
            "forearm_link",
            (-0.05, 0.0, _FOREARM_OFFSET),
            (_A3 + 0.04, 0.0, _FOREARM_OFFSET),
            0.05,
            "forearm_tube",
        ),
        Capsule("wrist_1_link", (0.0, 0.0, 0.06), (0.0, 0.0, _D4), 0.046, "wrist_1"),
        Capsule("wrist_2_link", (0.0, 0.0, -0.01), (0.0, 0.0, _D5), 0.046, "wrist_2"),
        Capsule("wrist_3_link", (0.0, 0.0, 0.0), (0.0, 0.0, _D6 - 0.03), 0.046, "wrist_3"),
    ),
)


def dh_transform(d: float, a: float, alpha: float, theta: float) -> np.ndarray:
    """Standard DH: Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def dh_forward_kinematics(params: URParameters, q: np.ndarray) -> np.ndarray:
    """T_base_flange by the DH product: an independent reference for tests."""
    T = np.eye(4)
    for i in range(6):
        T = T @ dh_transform(params.d[i], params.a[i], params.alpha[i], float(q[i]))
    return T
