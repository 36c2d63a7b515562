"""URDF and SRDF text for one UR arm with its tool, written from `URParameters`.

Joint i's origin is DH's fixed part of link i-1 (Tz(d) Tx(a) Rx(alpha)), so every link frame
is a DH frame turned by its joint and `flange` is exactly DH frame 6: analytic IK, Pinocchio
and PyBullet share one set of frames. Collision geometry is written as capsules (PyBullet reads
`<capsule>`); the planner builds its coal capsules from the same `Capsule` table, not from this
text, so the two cannot drift apart.

The SRDF lists the disabled collision pairs (MoveIt's allowed-collision matrix): adjacent
links, and pairs that the arm's structure keeps apart or together whatever the joints do.
"""

from __future__ import annotations

from collections.abc import Iterable
from xml.sax.saxutils import escape

import numpy as np

from takeapart.robots.tools import TOOL_LINK, Tool
from takeapart.robots.ur_params import JOINT_NAMES, LINK_NAMES, Capsule, URParameters

FLANGE_LINK = "flange"
TCP_LINK = "tcp"
CAMERA_LINK = "camera_link"
# links that stand on the robot's mount and cannot move relative to it (base, pan-only shoulder):
# contact with the mount is by design, as in MoveIt's ACM for a robot on its table
MOUNT_LINKS = ("base_link", "shoulder_link")


def rotation_to_rpy(R: np.ndarray) -> tuple[float, float, float]:
    """URDF roll-pitch-yaw (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    sy = -R[2, 0]
    pitch = float(np.arcsin(np.clip(sy, -1.0, 1.0)))
    if abs(sy) < 1.0 - 1e-9:
        roll = float(np.arctan2(R[2, 1], R[2, 2]))
        yaw = float(np.arctan2(R[1, 0], R[0, 0]))
    else:  # gimbal lock: put everything in yaw
        roll = 0.0
        yaw = float(np.arctan2(-R[0, 1], R[1, 1]))
    return roll, pitch, yaw


def rotation_z_to(direction: np.ndarray) -> np.ndarray:
    """A rotation whose z axis is `direction` (unit)."""
    z = np.asarray(direction, dtype=float)
    z = z / np.linalg.norm(z)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


def _origin(xyz: Iterable[float], rpy: Iterable[float] = (0.0, 0.0, 0.0)) -> str:
    x = " ".join(f"{float(v):.17g}" for v in xyz)
    r = " ".join(f"{float(v):.17g}" for v in rpy)
    return f'<origin xyz="{x}" rpy="{r}"/>'


def _capsule_elements(c: Capsule, rgba: tuple[float, float, float, float] | None) -> str:
    """A `<collision>` (and, with a colour, a matching `<visual>`) for one capsule."""
    a, b = np.asarray(c.a), np.asarray(c.b)
    mid = 0.5 * (a + b)
    length = float(np.linalg.norm(b - a))
    if length < 1e-6:
        geom = f'<sphere radius="{c.radius:.9g}"/>'
        rpy = (0.0, 0.0, 0.0)
    else:
        geom = f'<capsule radius="{c.radius:.9g}" length="{length:.9g}"/>'
        rpy = rotation_to_rpy(rotation_z_to(b - a))
    body = f"{_origin(mid, rpy)}<geometry>{geom}</geometry>"
    out = f'<collision name="{escape(c.name)}">{body}</collision>'
    if rgba is not None:
        color = " ".join(f"{v:.3g}" for v in rgba)
        out += (
            f'<visual name="{escape(c.name)}">{body}'
            f'<material name="{escape(c.name)}_mat"><color rgba="{color}"/></material></visual>'
        )
    return out


def _inertial(mass: float) -> str:
    i = max(mass, 1e-3) * 0.01
    return (
        f'<inertial><mass value="{mass:.6g}"/>{_origin((0, 0, 0))}'
        f'<inertia ixx="{i:.6g}" ixy="0" ixz="0" iyy="{i:.6g}" iyz="0" izz="{i:.6g}"/></inertial>'
    )


def robot_links(params: URParameters, tool: Tool) -> dict[str, list[Capsule]]:
    """Every link with collision geometry, in chain order, and its capsules."""
    out: dict[str, list[Capsule]] = {name: [] for name in LINK_NAMES}
    out[TOOL_LINK] = []
    for c in params.capsules:
        out[c.link].append(c)
    for c in tool.capsules:
        out[TOOL_LINK].append(c)
    return out


def write_urdf(
    params: URParameters,
    tool: Tool,
    prefix: str = "",
    T_flange_camera: np.ndarray | None = None,
    name: str | None = None,
    collision: bool = True,
    rgba: tuple[float, float, float, float] | None = (0.62, 0.66, 0.72, 1.0),
    tool_rgba: tuple[float, float, float, float] = (0.15, 0.15, 0.17, 1.0),
) -> str:
    """The URDF text of one arm with `tool` (link names get `prefix`).

    `collision=False` leaves out the capsules: urdfdom (Pinocchio's parser) does not read
    `<capsule>`, and Pinocchio needs only the kinematic tree from this text.
    """
    p = prefix
    links = robot_links(params, tool)
    parts = [f'<?xml version="1.0"?>\n<robot name="{escape(name or p + params.model)}">']
    masses = dict(zip(LINK_NAMES, params.link_masses, strict=True))
    for link in LINK_NAMES:
        body = "".join(_capsule_elements(c, rgba) for c in links[link]) if collision else ""
        parts.append(f'<link name="{p}{link}">{_inertial(masses[link])}{body}</link>')
    for i, joint in enumerate(JOINT_NAMES):
        parent = LINK_NAMES[i]
        child = LINK_NAMES[i + 1]
        if i == 0:
            origin = _origin((0, 0, 0))
        else:
            origin = _origin((params.a[i - 1], 0.0, params.d[i - 1]), (params.alpha[i - 1], 0, 0))
        parts.append(
            f'<joint name="{p}{joint}" type="revolute"><parent link="{p}{parent}"/>'
            f'<child link="{p}{child}"/>{origin}<axis xyz="0 0 1"/>'
            f'<limit lower="{params.q_lower[i]:.17g}" upper="{params.q_upper[i]:.17g}" '
            f'effort="330" velocity="{params.v_max[i]:.17g}"/></joint>'
        )
    # flange = DH frame 6
    parts.append(f'<link name="{p}{FLANGE_LINK}">{_inertial(0.01)}</link>')
    parts.append(
        f'<joint name="{p}flange_joint" type="fixed"><parent link="{p}{LINK_NAMES[-1]}"/>'
        f'<child link="{p}{FLANGE_LINK}"/>'
        f"{_origin((params.a[5], 0.0, params.d[5]), (params.alpha[5], 0, 0))}</joint>"
    )
    tool_body = (
        "".join(_capsule_elements(c, tool_rgba if rgba else None) for c in links[TOOL_LINK])
        if collision
        else ""
    )
    parts.append(f'<link name="{p}{TOOL_LINK}">{_inertial(tool.mass)}{tool_body}</link>')
    parts.append(
        f'<joint name="{p}tool_joint" type="fixed"><parent link="{p}{FLANGE_LINK}"/>'
        f'<child link="{p}{TOOL_LINK}"/>{_origin((0, 0, 0))}</joint>'
    )
    parts.append(f'<link name="{p}{TCP_LINK}">{_inertial(0.001)}</link>')
    parts.append(
        f'<joint name="{p}tcp_joint" type="fixed"><parent link="{p}{FLANGE_LINK}"/>'
        f'<child link="{p}{TCP_LINK}"/>{_origin(tool.tcp_offset)}</joint>'
    )
    if T_flange_camera is not None:
        T = np.asarray(T_flange_camera, dtype=float)
        parts.append(f'<link name="{p}{CAMERA_LINK}">{_inertial(0.07)}</link>')
        parts.append(
            f'<joint name="{p}camera_joint" type="fixed"><parent link="{p}{FLANGE_LINK}"/>'
            f'<child link="{p}{CAMERA_LINK}"/>{_origin(T[:3, 3], rotation_to_rpy(T[:3, :3]))}'
            "</joint>"
        )
    parts.append("</robot>\n")
    return "\n".join(parts)


def chain_links() -> tuple[str, ...]:
    """Links with collision geometry, base to tool."""
    return (*LINK_NAMES, TOOL_LINK)


def disabled_collision_pairs() -> tuple[tuple[str, str, str], ...]:
    """(link, link, reason): MoveIt's allowed-collision matrix for one arm with its tool.

    Adjacent links touch at their joint by construction. Beyond those, the pairs that the
    structure decides whatever the joints do: the upper arm swings beside the base, 176 mm off
    its axis (tube and base never meet); wrist 1 and wrist 3 sit on two
    perpendicular axes 120 mm apart; wrist 2 and the tool are 147 mm apart along wrist 3's
    axis (more than their radii). Every other pair is checked.
    """
    chain = chain_links()
    pairs = [(chain[i], chain[i + 1], "Adjacent") for i in range(len(chain) - 1)]
    pairs += [
        ("base_link", "upper_arm_link", "Never"),
        ("wrist_1_link", "wrist_3_link", "Never"),
        ("wrist_2_link", TOOL_LINK, "Never"),
    ]
    return tuple(pairs)


def write_srdf(robot_name: str, prefix: str = "") -> str:
    rows = [f'<?xml version="1.0"?>\n<robot name="{escape(robot_name)}">']
    rows.append(
        f'  <group name="{prefix}manipulator"><chain base_link="{prefix}base_link" '
        f'tip_link="{prefix}{TCP_LINK}"/></group>'
    )
    for a, b, reason in disabled_collision_pairs():
        rows.append(
            f'  <disable_collisions link1="{prefix}{a}" link2="{prefix}{b}" reason="{reason}"/>'
        )
    rows.append("</robot>\n")
    return "\n".join(rows)
