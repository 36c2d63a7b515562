"""What perception hands the task layer: one detected component instance."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Detection:
    """One detected instance of a component class.

    `T_world_obj` is the instance's estimated pose (4x4, world frame); `score` the detector's
    confidence in [0, 1]; `camera` the camera that saw it; `track_id` an optional id from the
    simulator or an upstream tracker (the task layer does its own association by pose and
    never relies on it).
    """

    label: str
    T_world_obj: np.ndarray
    score: float = 1.0
    camera: str = ""
    track_id: str | None = None
    extent: tuple[float, float, float] | None = field(default=None)

    @property
    def position(self) -> np.ndarray:
        return np.asarray(self.T_world_obj, dtype=float)[:3, 3]
