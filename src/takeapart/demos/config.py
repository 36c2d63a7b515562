"""What the demonstration generator is asked for and what it returns: its configuration, a
part class, one generated demonstration, a batch's result, and the errors (see
`takeapart.demos` for the method).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from takeapart.demos.motion import _path_length
from takeapart.errors import UserError
from takeapart.learning.demos import Demonstration
from takeapart.world.cell import Cell


class GenerationError(RuntimeError):
    """No valid demonstration within the allowed number of attempts."""


@dataclass(frozen=True)
class GeneratorConfig:
    """The generator's settings (SI units). Ranges (lo, hi) are drawn uniformly."""

    rate_hz: float = 30.0
    margin_m: float = 0.02
    contact_margin_m: float = 0.004
    approach_zone_m: float = 0.09
    approach_height_m: tuple[float, float] = (0.04, 0.07)
    approach_time_s: tuple[float, float] = (0.6, 1.0)
    clearance_m: tuple[float, float] = (0.12, 0.22)
    via_fraction: tuple[float, float] = (0.35, 0.65)
    via_jitter_m: float = 0.025
    push_radius_m: float = 0.40
    push_gain: tuple[float, float] = (0.6, 1.0)
    speed_mps: tuple[float, float] = (0.25, 0.40)
    turn_rate_rad_s: float = 0.9
    min_transfer_s: float = 1.2
    start_jitter_m: float = 0.03
    start_jitter_rad: float = np.deg2rad(4.0)
    previous_place_prob: float = 0.3
    lift_m: tuple[float, float] = (0.12, 0.18)
    release_m: tuple[float, float] = (0.03, 0.05)
    slot_jitter_m: float = 0.02
    place_yaw_jitter_rad: float = np.deg2rad(5.0)
    part_wall_gap_m: float = 0.01
    joint_speed_fraction: float = 0.8
    other_speed_fraction: tuple[float, float] = (0.15, 0.30)
    other_height_m: tuple[float, float] = (0.25, 0.60)
    other_tilt_rad: float = 0.25
    other_yaw_rad: float = 0.6
    other_max_step_rad: float = 2.0
    horizon_s: float = 15.0
    max_bisection_depth: int = 6
    max_attempts: int = 200
    check_simulator: bool = True

    def __post_init__(self) -> None:
        if not self.rate_hz > 0:
            raise UserError(f"generator: rate_hz {self.rate_hz!r}: expected > 0")
        if self.margin_m < 0 or self.contact_margin_m < 0:
            raise UserError("generator: margins must be >= 0")
        if self.max_attempts < 1:
            raise UserError(f"generator: max_attempts {self.max_attempts!r}: expected >= 1")


@dataclass(frozen=True, eq=False)
class PartClass:
    """A component class as the generator uses it: its label, box size and the height of its
    bottom face when it lies in the pack (taken from the cell's instances of the class)."""

    label: str
    size: np.ndarray
    rest_z: float


@dataclass(frozen=True, eq=False)
class GeneratedDemo:
    """One accepted demonstration with what a re-check needs: the expert's joint states `q`
    (N, 6) at the samples, the other robot's `q_other` (N, 6), the part (label, size, its
    world pose at the start: lying in the tray for a pick, held for a place) and, for a
    place, the held part's pose in the TCP frame."""

    demo: Demonstration
    q: np.ndarray
    other: str
    q_other: np.ndarray
    part_label: str
    part_size: np.ndarray
    T_world_part: np.ndarray
    T_tcp_part: np.ndarray | None
    attempts: int
    min_clearance_m: float
    bisections: int = 0


@dataclass(frozen=True)
class GenerationResult:
    """The demonstrations of one (robot, stage) and how many attempts were rejected, by
    reason."""

    robot: str
    stage: str
    records: tuple[GeneratedDemo, ...]
    rejected: dict[str, int] = field(default_factory=dict)
    wall_s: float = 0.0

    @property
    def demos(self) -> list[Demonstration]:
        return [r.demo for r in self.records]

    @property
    def n_rejected(self) -> int:
        return int(sum(self.rejected.values()))

    def summary(self) -> dict[str, Any]:
        d = self.demos
        lengths = [_path_length(x.positions) for x in d]
        return {
            "count": len(d),
            "robot": self.robot,
            "stage": self.stage,
            "rejected": self.n_rejected,
            "rejected_by_reason": dict(sorted(self.rejected.items())),
            "attempts": len(d) + self.n_rejected,
            "mean_duration_s": float(np.mean([x.duration_s for x in d])) if d else 0.0,
            "mean_path_length_m": float(np.mean(lengths)) if d else 0.0,
            "samples": int(sum(x.n_samples for x in d)),
            "min_clearance_m": float(min(r.min_clearance_m for r in self.records))
            if d
            else 0.0,
            "wall_s": float(self.wall_s),
            "wall_s_per_demo": float(self.wall_s / len(d)) if d else 0.0,
        }


class _Reject(Exception):
    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


def part_classes(cell: Cell, labels: list[str]) -> list[PartClass]:
    """The classes of `labels` that the cell has instances of (enabled or not), with the size
    of the first instance and the lowest bottom-face height of all instances."""
    out = []
    for label in labels:
        inst = [c for c in cell.all_components if c.label == label]
        if not inst:
            continue
        size = np.array(inst[0].size, dtype=float)
        rest = min(float(c.T_world_part[2, 3] - c.size[2] / 2) for c in inst)
        out.append(PartClass(label, size, rest))
    return out


@dataclass(frozen=True)
class _Task:
    T_world_start: np.ndarray
    q_start: np.ndarray
    T_world_goal: np.ndarray
    part: PartClass
    T_world_part: np.ndarray  # the part at the start (lying, or held)
    T_tcp_part: np.ndarray | None  # held part (place)
    low_start: bool
