"""Forward kinematics, Jacobians and manipulability of one arm, with Pinocchio.

`RobotKinematics` follows Pinocchio's Model/Data split: the `pin.Model` is built once from
the URDF the project writes (`takeapart.robots.urdf`), and the instance owns one `pin.Data`
workspace (not thread-safe: give each thread its own instance via `copy()`).

Poses are in the world frame: `T_world_base` places the arm in the cell. The Jacobian is the
TCP's spatial Jacobian in world-aligned axes, rows (v, omega).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from takeapart.robots.batch_fk import BatchFK
from takeapart.robots.tools import TOOL_LINK, Tool
from takeapart.robots.ur_params import JOINT_NAMES, LINK_NAMES, URParameters
from takeapart.robots.urdf import CAMERA_LINK, FLANGE_LINK, TCP_LINK, write_urdf


@dataclass(frozen=True)
class Manipulability:
    """Yoshikawa's w = sqrt(det(J J^T)) and the condition number lambda_max / lambda_min of
    J J^T (the paper's w_lambda, "Comparison Metrics")."""

    yoshikawa: float
    condition_number: float


def manipulability_of(J: np.ndarray) -> Manipulability:
    """Both measures from the singular values sigma_i of J: w = prod(sigma_i) and
    lambda_max / lambda_min = (sigma_max / sigma_min)^2, since the eigenvalues of J J^T are
    the sigma_i^2.

    Why not det(J J^T) and eigvalsh(J J^T): forming J J^T squares the condition number, and
    the determinant's rounding error is about eps * sigma_max^12, whose square root (~1e-8
    relative) swamps w near a singularity. The SVD of J is backward stable: each sigma_i is
    exact to about eps * sigma_max, so w and the condition number stay accurate right up to
    the singularity (where sigma_min is rounding-level and the condition number is huge or
    infinite, never a spurious small value).
    """
    s = np.linalg.svd(np.asarray(J, float), compute_uv=False)
    s_max = float(s[0]) if len(s) else 0.0
    s_min = float(s[-1]) if len(s) else 0.0
    w = float(np.prod(s))
    if s_min > 0.0 and s_max / s_min < 1e150:
        cond = (s_max / s_min) ** 2
    else:
        cond = float("inf")
    return Manipulability(yoshikawa=w, condition_number=cond)


class RobotKinematics:
    """FK, Jacobian and manipulability of one UR arm with its tool, placed in the world."""

    def __init__(
        self,
        params: URParameters,
        tool: Tool,
        T_world_base: np.ndarray | None = None,
        T_flange_camera: np.ndarray | None = None,
    ):
        self.params = params
        self.tool = tool
        self.T_world_base = np.eye(4) if T_world_base is None else np.array(T_world_base, float)
        self.T_flange_camera = None if T_flange_camera is None else np.array(T_flange_camera)
        self.model = pin.buildModelFromXML(
            write_urdf(params, tool, T_flange_camera=self.T_flange_camera, collision=False)
        )
        self.data = self.model.createData()
        self._frame = {
            name: self.model.getFrameId(name)
            for name in (*LINK_NAMES, FLANGE_LINK, TOOL_LINK, TCP_LINK)
        }
        if self.T_flange_camera is not None:
            self._frame[CAMERA_LINK] = self.model.getFrameId(CAMERA_LINK)
        # link i's frame = joint i's frame (Pinocchio puts the child link on the joint)
        self._link_joint = [0] + [self.model.getJointId(n) for n in JOINT_NAMES]
        self._R = self.T_world_base[:3, :3].copy()
        self._base_identity = bool(np.allclose(self.T_world_base, np.eye(4), atol=0.0))
        self._batch = BatchFK(params, self.T_world_base)

    def copy(self) -> RobotKinematics:
        return RobotKinematics(self.params, self.tool, self.T_world_base, self.T_flange_camera)

    @property
    def lower(self) -> np.ndarray:
        return self.params.lower

    @property
    def upper(self) -> np.ndarray:
        return self.params.upper

    def _to_world(self, M: pin.SE3) -> np.ndarray:
        T = M.homogeneous
        if self._base_identity:
            return T
        return self.T_world_base @ T

    def frame_pose(self, q: np.ndarray, frame: str = TCP_LINK) -> np.ndarray:
        """T_world_<frame> at configuration q."""
        fid = self._frame[frame]
        pin.forwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return self._to_world(pin.updateFramePlacement(self.model, self.data, fid))

    def fk(self, q: np.ndarray) -> np.ndarray:
        """T_world_tcp."""
        return self.frame_pose(q, TCP_LINK)

    def tcp_position(self, q: np.ndarray) -> np.ndarray:
        return self.fk(q)[:3, 3]

    def link_poses(self, q: np.ndarray) -> np.ndarray:
        """World poses (8, 4, 4) of base_link, the six moving links and the tool link (the
        batched numpy FK, tested against Pinocchio's)."""
        return self._batch.link_poses(np.asarray(q, dtype=float)[None])[0]

    def link_poses_pinocchio(self, q: np.ndarray) -> np.ndarray:
        """The same poses from Pinocchio (the reference for `link_poses`)."""
        pin.forwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        out = np.empty((8, 4, 4))
        for i, j in enumerate(self._link_joint):
            out[i] = self._to_world(self.data.oMi[j])
        out[7] = self._to_world(
            pin.updateFramePlacement(self.model, self.data, self._frame[TOOL_LINK])
        )
        return out

    def jacobian(self, q: np.ndarray, frame: str = TCP_LINK) -> np.ndarray:
        """6x6 Jacobian of `frame`'s origin, world-aligned axes, rows (v, omega)."""
        return self.fk_and_jacobian(q, frame)[1]

    def fk_and_jacobian(
        self, q: np.ndarray, frame: str = TCP_LINK
    ) -> tuple[np.ndarray, np.ndarray]:
        """(T_world_<frame>, its 6x6 world-aligned Jacobian) from one Pinocchio pass."""
        fid = self._frame[frame]
        J = pin.computeFrameJacobian(
            self.model, self.data, np.asarray(q, dtype=float), fid, pin.LOCAL_WORLD_ALIGNED
        )
        T = self._to_world(self.data.oMf[fid])
        if not self._base_identity:
            J = np.vstack([self._R @ J[:3], self._R @ J[3:]])
        return T, J

    def manipulability(self, q: np.ndarray) -> Manipulability:
        return manipulability_of(self.jacobian(q))

    def within_limits(self, q: np.ndarray, tol: float = 0.0) -> bool:
        q = np.asarray(q, dtype=float)
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol))
