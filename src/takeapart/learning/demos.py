"""Recorded demonstrations and their file formats (NPZ and CSV).

A demonstration is what the paper recorded in its teleoperation sessions: the demonstrating
robot's end-effector path from a start pose to a pick or place goal while avoiding an
obstacle (the other robot), together with the task frames the TP-GMM learns in.

One demonstration (`Demonstration`, a frozen dataclass):

* `robot`  the demonstrating robot's name (letters, digits, '_' and '-'; it names a model
  file in the store),
* `stage`  'pick' or 'place',
* `t`  (N,) time stamps in seconds, strictly increasing, N >= 2,
* `T_base_ee`  (N, 4, 4) end-effector poses in the robot's base frame (metres),
* `T_base_start`, `T_base_goal`, `T_base_obstacle`  (4, 4) task frames in the same base frame,
* `name`  an identifier (default 'demo<i>' on writing),
* `q`  optional (N, 6) joint configurations of the demonstrating arm at each sample (rad):
  the branch the demonstrator's arm was on (elbow up or down, wrist flipped or not, shoulder
  left or right), which a TCP path alone does not tell. The model keeps the final ones
  (`takeapart.learning.train`) and the GMM-informed planner's "learned" goal policy chooses its
  goal branch by them (`takeapart.planning.learned_goal`). A file carries them for every
  demonstration or for none.

Every pose is a homogeneous matrix whose rotation block is orthonormal with determinant +1
(tolerance 1e-6) and whose last row is [0, 0, 0, 1].

NPZ (`.npz`, one file, many demonstrations; read with allow_pickle=False)
  `format`  'takeapart.demonstrations'      `version`  1
  `names`, `robots`, `stages`  (M,) unicode strings
  `offsets`  (M + 1,) int64: the samples of demonstration i are rows offsets[i]:offsets[i+1]
  `t`  (S,) float64 seconds       `T_base_ee`  (S, 4, 4) float64
  `T_base_start`, `T_base_goal`, `T_base_obstacle`  (M, 4, 4) float64
  `q`  optional (S, 6) float64 joint configurations, rad (rows as `t`)

CSV (`.csv`, one file, many demonstrations, UTF-8): comment lines starting with '#' carry the
format line and the task frames, then a plain table with one row per sample:

    # takeapart-demonstrations,1
    # demo,robot,stage,frame,x,y,z,qx,qy,qz,qw
    # d000,ur10e_1,pick,start,0.40,-0.30,0.35,0,0,0,1
    # d000,ur10e_1,pick,goal,0.55,0.20,0.10,0,0,0.7071067811865476,0.7071067811865476
    # d000,ur10e_1,pick,obstacle,0.50,0.00,0.30,0,0,0,1
    demo,t,x,y,z,qx,qy,qz,qw
    d000,0.0,0.40,-0.30,0.35,0,0,0,1
    ...

Quaternions are unit, scalar last (x, y, z, w: ROS and scipy's convention); a norm further
than 1e-3 from 1 is an error (a typo, not round-off), otherwise they are normalised. Each
demonstration has exactly one row per frame (start, goal, obstacle) in the frame block and
its samples in the table (in any order between demonstrations, in increasing time within
one). Columns may come in any order; extra sample columns are ignored, except the joint
columns `q1`..`q6` (rad): all six or none, and when they are there every sample row has them.
Positions are metres, times seconds. Pandas reads the sample table with `comment='#'`.

Orientation is recorded (and kept) but the current TP-GMM models [t, x, y, z] only.
Every reading error is a `DemoFormatError` (a `UserError`) that names the file, the line or
field, and what was expected. An MCAP/ROS-bag reader is not provided yet.

This module is the public face: `Demonstration` and its checks live in `demo_record`, the
formats in `demo_npz` and `demo_csv`; every name is importable from here.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from takeapart.errors import UserError
from takeapart.learning.demo_csv import load_csv, save_csv
from takeapart.learning.demo_npz import load_npz, save_npz
from takeapart.learning.demo_record import (
    CSV_MAGIC,
    DEMO_NAME_PATTERN,
    FORMAT,
    FORMAT_VERSION,
    FRAME_COLUMNS,
    FRAME_NAMES,
    JOINT_COLUMNS,
    NAME_PATTERN,
    SAMPLE_COLUMNS,
    STAGES,
    DemoFormatError,
    Demonstration,
)

__all__ = [
    "CSV_MAGIC",
    "DEMO_NAME_PATTERN",
    "FORMAT",
    "FORMAT_VERSION",
    "FRAME_COLUMNS",
    "FRAME_NAMES",
    "JOINT_COLUMNS",
    "NAME_PATTERN",
    "SAMPLE_COLUMNS",
    "STAGES",
    "DemoFormatError",
    "Demonstration",
    "load_csv",
    "load_demonstrations",
    "load_npz",
    "save_csv",
    "save_demonstrations",
    "save_npz",
]


def load_demonstrations(path: str | os.PathLike[str]) -> list[Demonstration]:
    """Read a demonstration file by its suffix: .npz or .csv."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".npz":
        return load_npz(path)
    if suffix == ".csv":
        return load_csv(path)
    raise DemoFormatError(str(path), "file name", f"suffix {path.suffix!r}: expected .npz or .csv")


def save_demonstrations(path: str | os.PathLike[str], demos: Sequence[Demonstration]) -> Path:
    """Write a demonstration file by its suffix: .npz or .csv."""
    suffix = Path(path).suffix.lower()
    if suffix == ".npz":
        return save_npz(path, demos)
    if suffix == ".csv":
        return save_csv(path, demos)
    raise UserError(f"{path}: file name suffix {Path(path).suffix!r}: expected .npz or .csv")
