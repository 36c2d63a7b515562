"""The runtime seam, in the spirit of ros2_control's hardware interfaces.

The executor sees a cell only through these: one `RobotInterface` per arm (read the joint
state, write this cycle's command), one `GripperInterface` per arm (open, close, and whether
it holds a part), the `CameraInterface` of each fixed camera (a frame, or None for an
outage), and the `Runtime` that owns the clock and advances it one control cycle at a
time. The simulated cell implements all of them (`takeapart.sim.runtime`); a real UR
driver, gripper and depth camera can implement them later. Nothing here imports a simulator.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from takeapart.runtime.intrinsics import CameraIntrinsics


@dataclass(frozen=True)
class JointState:
    """What an arm reports: joint positions (6,), and when (runtime clock, s)."""

    q: np.ndarray
    stamp: float


@dataclass(frozen=True)
class JointCommand:
    """This cycle's target: joint positions (6,) (a position-controlled interface)."""

    q: np.ndarray


@dataclass(frozen=True)
class Frame:
    """One camera image: RGB (H,W,3) uint8, depth in metres (H,W) (0 where nothing is seen
    within range), segmentation (H,W) int32 body index into `labels` (-1 background)."""

    camera: str
    rgb: np.ndarray
    depth: np.ndarray
    segmentation: np.ndarray
    labels: tuple[str, ...]
    T_world_camera: np.ndarray
    intrinsics: CameraIntrinsics


class RobotInterface(Protocol):
    name: str

    def read(self) -> JointState: ...

    def write(self, cmd: JointCommand) -> None: ...


class GripperInterface(Protocol):
    """A tool as its driver offers it: commands and the object-detection signal (a finger
    position past the part, a vacuum switch). It does not say *which* part it holds, or
    where in the tool: the caller knows what it meant to take, from perception."""

    def open(self) -> None:
        """Open the fingers (suction off): let go of what is held; ready to close."""
        ...

    def close(self) -> bool:
        """Close on what is under the tool; whether the tool now holds a part."""
        ...

    def holding(self) -> bool:
        """Whether the tool holds a part now (False once it has lost it)."""
        ...


class CameraInterface(Protocol):
    name: str
    rate_hz: float

    def capture(self) -> Frame | None:
        """The latest frame; None is an outage, never "nothing there". The same object
        again means the same image (nothing it sees has moved since)."""
        ...


class Runtime(Protocol):
    """Owns the clock: `step` applies the commands written this cycle, advances the clock
    by `dt` and returns the new time."""

    robots: Mapping[str, RobotInterface]
    grippers: Mapping[str, GripperInterface]
    cameras: Mapping[str, CameraInterface]
    dt: float  # the control period (s)
    rate_hz: float  # 1 / dt

    @property
    def t(self) -> float: ...

    def step(self) -> float: ...
