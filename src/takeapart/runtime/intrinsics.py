"""A depth camera's intrinsics (pinhole model, the D435-like defaults).

They describe the cell's cameras (`world.cell`), travel with every frame a camera interface
returns (`runtime.interfaces.Frame`) and drive the back-projection in perception, so they live
here, below all three: the world must not import perception. `perception.camera` re-exports it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels (see the module docstring for the pixel convention).

    ``near``/``far`` (metres) bound the valid depth range: depth outside it is no return.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    near: float = 0.1
    far: float = 3.0

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"image size must be positive, got {self.width}x{self.height}")
        if not (self.fx > 0 and self.fy > 0):
            raise ValueError(f"focal lengths must be positive, got fx={self.fx}, fy={self.fy}")
        if not (0 < self.near < self.far):
            raise ValueError(f"need 0 < near < far, got near={self.near}, far={self.far}")

    @classmethod
    def d435(cls, width: int = 640, height: int = 480) -> CameraIntrinsics:
        """RealSense D435-like depth intrinsics: fx = fy = 615 px at 640x480 (about 55 x 43
        degrees field of view), scaled with the resolution; centred principal point;
        0.1 to 3.0 m range."""
        return cls(
            width=int(width),
            height=int(height),
            fx=615.0 * width / 640.0,
            fy=615.0 * height / 480.0,
            cx=(width - 1) / 2.0,
            cy=(height - 1) / 2.0,
            near=0.1,
            far=3.0,
        )

    def scaled(self, width: int, height: int) -> CameraIntrinsics:
        """The same camera at another resolution (same field of view)."""
        sx = width / self.width
        sy = height / self.height
        return CameraIntrinsics(
            width=int(width),
            height=int(height),
            fx=self.fx * sx,
            fy=self.fy * sy,
            cx=(self.cx + 0.5) * sx - 0.5,
            cy=(self.cy + 0.5) * sy - 0.5,
            near=self.near,
            far=self.far,
        )

    @property
    def K(self) -> np.ndarray:
        """The 3x3 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def aspect(self) -> float:
        return self.width / self.height

    @property
    def fov_y_deg(self) -> float:
        """Vertical field of view in degrees (what PyBullet's computeProjectionMatrixFOV
        wants, with ``aspect``, ``near`` and ``far``; exact when fx = fy and the principal
        point is centred)."""
        return math.degrees(2.0 * math.atan(self.height / (2.0 * self.fy)))

    @property
    def fov_x_deg(self) -> float:
        return math.degrees(2.0 * math.atan(self.width / (2.0 * self.fx)))

    def projection_matrix_gl(self) -> np.ndarray:
        """4x4 OpenGL projection (row-major math form) matching these intrinsics, including
        an off-centre principal point. For PyBullet pass ``P.T.ravel().tolist()`` (it wants
        column-major), or use ``projection_matrix_gl_list``."""
        n, f = self.near, self.far
        P = np.zeros((4, 4))
        P[0, 0] = 2.0 * self.fx / self.width
        P[0, 2] = 1.0 - 2.0 * (self.cx + 0.5) / self.width
        P[1, 1] = 2.0 * self.fy / self.height
        P[1, 2] = 2.0 * (self.cy + 0.5) / self.height - 1.0
        P[2, 2] = -(f + n) / (f - n)
        P[2, 3] = -2.0 * f * n / (f - n)
        P[3, 2] = -1.0
        return P

    def projection_matrix_gl_list(self) -> list[float]:
        """``projection_matrix_gl`` as 16 floats, column-major (PyBullet's layout)."""
        return [float(x) for x in self.projection_matrix_gl().T.ravel()]

    def depth_from_gl_buffer(self, buffer: np.ndarray) -> np.ndarray:
        """Linear depth in metres from an OpenGL depth buffer in [0, 1] rendered with
        ``projection_matrix_gl``: z = far * near / (far - (far - near) * buffer). Pixels at
        the far plane (buffer >= 1) become 0 (no return)."""
        b = np.asarray(buffer, dtype=np.float64)
        n, f = self.near, self.far
        z = f * n / (f - (f - n) * b)
        return np.where(b >= 1.0, 0.0, z)
