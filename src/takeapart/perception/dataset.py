"""The synthetic YOLO-seg data set, rendered from the simulated cell.

Why synthetic, and why like this
--------------------------------
The paper trains YOLOv8-Seg on 226 real photographs of e-NV200 parts (542 after
augmentation). Here the cell is simulated, so the images come from the same renderer the
perception stack sees at run time (PyBullet's TINY renderer) and the labels are exact: one
instance per component body, its polygon traced from the renderer's segmentation.

Each image is one eye-in-hand view "at and around" a robot's observation pose:

* camera pose: the robot's observation camera pose, moved by up to +-0.12 m sideways and
  -0.30..+0.10 m in height, aimed at a point jittered inside the tray and rolled by up to
  +-20 degrees about the optical axis. The pose is then **solved by IK and the arm put there**
  (`CellRobot.solve_camera_pose`), and the image rendered from the camera pose the arm really
  reaches: every image is one the robot could take, its own tool and the other arm occlude
  the scene as they would, and unreachable poses are re-drawn rather than rendered;
* lighting: a random light direction over the upper hemisphere, shadows on or off, then a
  global gain and sensor noise on the RGB image (the TINY renderer has no other light model);
* colours: each component's colour jittered in HSV around its cell-file colour, now and then
  a random one (so the network cannot rely on colour alone), the tray and table jittered too;
* placements: every component moved in x, y and yaw within the tray (small moves for the leaf
  cells that fill it, larger ones for busbar, cable and service plug, re-drawn if footprints
  overlap); screws move with the leaf cell that they hold down;
* partial disassembly: a random subset of components removed (parked out of sight, which for
  the renderer is the same as removed and keeps one simulator for the whole run); screws are
  switched on in about half the images, only on leaf cells still present.

The classes are the paper's four (cable, busbar, leaf_cell, service_plug) plus screw.

Split: 80 / 10 / 10 % (train / val / test) of a seeded permutation. The paper's 474/45/23
(87 / 8 / 4 %) leaves too few test images for a stable mAP; synthetic images are cheap, so
the test split gets as many as validation. Images are independent draws (no augmented copies
of one another), so no near-duplicate crosses the split.

Determinism: image ``i`` is drawn from ``numpy.random.default_rng([seed, i])`` and every body
pose, colour and joint state is set for every image, so the same seed gives the same data set
whatever the number of worker processes.

Layout (what ultralytics reads, plus what the 3-D evaluation needs)::

    DIR/data.yaml                      ultralytics data file (absolute path, names)
    DIR/dataset.json                   count, seed, split sizes, instances per class
    DIR/images/<split>/<stem>.png      RGB
    DIR/labels/<split>/<stem>.txt      YOLO-seg: "class x1 y1 x2 y2 ..." normalised to [0, 1]
    DIR/depth/<split>/<stem>.png       16-bit depth in 0.1 mm (0 = no return)
    DIR/masks/<split>/<stem>.png       8-bit instance index + 1 into the meta instances
    DIR/meta/<split>/<stem>.json       camera pose, intrinsics, instances (ground-truth pose)

Polygon coordinates are continuous image coordinates with the origin at the top-left
*corner* of the image (pixel (u, v) covers [u, u+1] x [v, v+1]), divided by width and height,
which is how ultralytics rasterises them.

The code: `dataset_records` (classes, configuration, samples), `polygons` (mask <-> polygon),
`scene_randomizer` (one randomised view of the simulated cell), `dataset_files` (writing and
reading the data set); every name is importable from here.
"""

from __future__ import annotations

from takeapart.perception.dataset_files import (
    GroundTruthImage,
    _stderr_progress,
    decode_depth_png,
    encode_depth_png,
    intrinsics_dict,
    load_split,
    split_assignment,
    write_data_yaml,
    write_dataset,
    write_sample,
)
from takeapart.perception.dataset_records import (
    CLASS_ID,
    CLASSES,
    DEPTH_SCALE,
    PARKED_Z,
    SPLITS,
    DatasetConfig,
    InstanceLabel,
    Sample,
)
from takeapart.perception.polygons import (
    mask_to_polygon,
    rasterize_polygon,
    simplify_polygon,
)
from takeapart.perception.scene_randomizer import (
    SceneRandomizer,
    set_body_color,
)

__all__ = [
    "CLASSES",
    "CLASS_ID",
    "DEPTH_SCALE",
    "PARKED_Z",
    "SPLITS",
    "DatasetConfig",
    "GroundTruthImage",
    "InstanceLabel",
    "Sample",
    "SceneRandomizer",
    "_stderr_progress",
    "decode_depth_png",
    "encode_depth_png",
    "intrinsics_dict",
    "load_split",
    "mask_to_polygon",
    "rasterize_polygon",
    "set_body_color",
    "simplify_polygon",
    "split_assignment",
    "write_data_yaml",
    "write_dataset",
    "write_sample",
]
