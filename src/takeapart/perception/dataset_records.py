"""What one synthetic image holds: the classes, the configuration of a data set, an instance's
label and one rendered sample (`takeapart.perception.dataset` for the method and layout).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from takeapart.errors import UserError

# The paper's four classes, then screws.
CLASSES: tuple[str, ...] = ("cable", "busbar", "leaf_cell", "service_plug", "screw")
CLASS_ID: dict[str, int] = {c: i for i, c in enumerate(CLASSES)}

SPLITS: tuple[str, ...] = ("train", "val", "test")
DEPTH_SCALE = 1e-4  # metres per unit of the 16-bit depth PNG (0.1 mm, up to 6.5 m)
PARKED_Z = -50.0  # where a "removed" body goes: far below the floor, never in view
# the distractors' edge lengths (m): things that are not parts of the pack (a tool case, a
# rag, a cable tie bundle, a cup, a box, a bar), none of a labelled class's size
DISTRACTOR_SIZES = (
    (0.05, 0.05, 0.05),
    (0.12, 0.08, 0.02),
    (0.25, 0.03, 0.03),
    (0.06, 0.06, 0.12),
    (0.10, 0.10, 0.05),
    (0.04, 0.15, 0.04),
)


@dataclass(frozen=True)
class DatasetConfig:
    """What a data set is drawn from. Defaults are the shipped model's data set."""

    count: int = 400
    seed: int = 0
    width: int = 640
    height: int = 480
    split: tuple[float, float, float] = (0.8, 0.1, 0.1)
    min_instance_px: int = 12  # instances with fewer visible pixels get no label
    min_fragment_px: int = 6  # fragments of a mask smaller than this are dropped
    p_screws: float = 0.5  # share of images with screws switched on
    p_complete: float = 0.3  # share of images with the whole pack present
    polygon_tolerance_px: float = 0.7  # Douglas-Peucker tolerance of the label polygons
    # the whole pack (tray, parts, screws) turned about the tray's centre by a yaw drawn from
    # +-pack_yaw_deg and shifted by up to +-pack_shift_m in x and y, per image (issue 19: any
    # yaw); 0 and 0 draw every image on the cell file's own pack pose, as the shipped
    # detector's data set was drawn
    pack_yaw_deg: float = 180.0
    pack_shift_m: float = 0.1
    # up to this many unlabelled boxes (of DISTRACTOR_SIZES) on and around the pack per image,
    # kept off the labelled parts' footprints; 0: none, as the shipped network's data set
    max_distractors: int = 3

    def __post_init__(self) -> None:
        if self.count < 1:
            raise UserError(f"dataset: --count {self.count}: expected a positive integer")
        if self.width < 32 or self.height < 32:
            raise UserError(f"dataset: image size {self.width}x{self.height}: expected >= 32")
        if len(self.split) != 3 or abs(sum(self.split) - 1.0) > 1e-9 or min(self.split) < 0:
            raise UserError(f"dataset: split {self.split}: expected three fractions summing to 1")
        if not 0.0 <= self.pack_yaw_deg <= 180.0:
            raise UserError(f"dataset: --pack-yaw-deg {self.pack_yaw_deg}: expected 0 to 180")
        if not 0.0 <= self.pack_shift_m <= 0.3:
            raise UserError(f"dataset: --pack-shift-m {self.pack_shift_m}: expected 0 to 0.3")
        if not 0 <= self.max_distractors <= len(DISTRACTOR_SIZES):
            raise UserError(f"dataset: --distractors {self.max_distractors}: expected 0 to "
                            f"{len(DISTRACTOR_SIZES)}")  # fmt: skip

    @classmethod
    def given(cls, **fields: object) -> DatasetConfig:
        """A configuration of the fields given, those None left at their defaults (the
        command-line options that were not set)."""
        return cls(**{k: v for k, v in fields.items() if v is not None})

    @property
    def turns_pack(self) -> bool:
        return self.pack_yaw_deg > 0.0 or self.pack_shift_m > 0.0


@dataclass(frozen=True)
class InstanceLabel:
    """One labelled instance in one image."""

    body: str  # component id, e.g. "leaf_cell_2", "screw_5"
    label: str
    class_id: int
    polygon: np.ndarray  # (N, 2) normalised corner-origin coordinates in [0, 1]
    area_px: int  # visible pixels of the mask
    T_world_obj: np.ndarray  # ground-truth pose of the body's centre
    size: tuple[float, float, float]  # ground-truth box size (metres)


@dataclass(frozen=True)
class Sample:
    """One rendered image with its labels and the state it was drawn from."""

    index: int
    robot: str
    frame: object  # takeapart.world.sim.Frame
    instances: list[InstanceLabel]
    masks: np.ndarray  # (H, W) uint8: 0 background, k = instances[k - 1]
    present: tuple[str, ...]  # components in the scene (visible or not)
    light_direction: tuple[float, float, float]
    shadow: bool
    T_world_pack: np.ndarray | None = None  # the pack pose the image was drawn on

    def label_text(self) -> str:
        lines = []
        for inst in self.instances:
            coords = " ".join(f"{v:.6f}" for v in inst.polygon.ravel())
            lines.append(f"{inst.class_id} {coords}")
        return "\n".join(lines) + ("\n" if lines else "")


# -- masks and polygons ---------------------------------------------------------------------
