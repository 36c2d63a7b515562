"""End-of-arm tools: geometry, TCP and what each can grasp.

The paper's R1 carries a three-finger gripper (Robotiq 3F-like: a 0.14 m body and fingers
reaching 0.22 m from the flange), R2 a vacuum gripper (a 0.1 m tube ending in a 50 mm cup).
Each tool's collision capsules are in the flange frame (DH frame 6, z out of the flange) and
belong to the robot model, so every query (self, other robot, environment) includes them.
The TCP sits at the grasp point: between the finger tips, or at the face of the suction cup.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from takeapart.robots.ur_params import Capsule

TOOL_LINK = "tool_link"


def translation(x: float, y: float, z: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


@dataclass(frozen=True)
class Tool:
    """A tool fixed to the flange."""

    name: str
    tcp_offset: tuple[float, float, float]  # TCP in the flange frame (no rotation)
    capsules: tuple[Capsule, ...]
    mass: float
    grasp: str  # "fingers" or "suction"

    @property
    def T_flange_tcp(self) -> np.ndarray:
        return translation(*self.tcp_offset)


THREE_FINGER_GRIPPER = Tool(
    name="three_finger_gripper",
    tcp_offset=(0.0, 0.0, 0.22),
    capsules=(
        Capsule(TOOL_LINK, (0.0, 0.0, 0.03), (0.0, 0.0, 0.11), 0.07, "gripper_body"),
        Capsule(TOOL_LINK, (0.0, 0.035, 0.13), (0.0, 0.035, 0.20), 0.022, "finger_a"),
        Capsule(TOOL_LINK, (0.03, -0.03, 0.13), (0.03, -0.03, 0.20), 0.022, "finger_b"),
        Capsule(TOOL_LINK, (-0.03, -0.03, 0.13), (-0.03, -0.03, 0.20), 0.022, "finger_c"),
    ),
    mass=2.3,
    grasp="fingers",
)

VACUUM_GRIPPER = Tool(
    name="vacuum_gripper",
    tcp_offset=(0.0, 0.0, 0.16),
    capsules=(
        Capsule(TOOL_LINK, (0.0, 0.0, 0.02), (0.0, 0.0, 0.08), 0.045, "vacuum_body"),
        Capsule(TOOL_LINK, (0.0, 0.0, 0.08), (0.0, 0.0, 0.135), 0.025, "vacuum_cup"),
    ),
    mass=1.2,
    grasp="suction",
)

TOOLS: dict[str, Tool] = {t.name: t for t in (THREE_FINGER_GRIPPER, VACUUM_GRIPPER)}


def tool_by_name(name: str) -> Tool:
    try:
        return TOOLS[name]
    except KeyError:
        raise KeyError(f"unknown tool '{name}' (known: {', '.join(sorted(TOOLS))})") from None


def with_camera_housing(tool: Tool, T_flange_camera: np.ndarray) -> Tool:
    """The tool with an eye-in-hand camera's housing (D435-like, 90 x 25 x 25 mm) added to its
    collision capsules, so that planning and monitoring see the camera too."""
    from dataclasses import replace

    T = np.asarray(T_flange_camera, dtype=float)
    R, p = T[:3, :3], T[:3, 3]
    centre = p - 0.0125 * R[:, 2]  # behind the lens
    a = centre - 0.0275 * R[:, 0]
    b = centre + 0.0275 * R[:, 0]
    housing = Capsule(TOOL_LINK, tuple(a), tuple(b), 0.0175, "camera_housing")
    return replace(tool, capsules=(*tool.capsules, housing))
