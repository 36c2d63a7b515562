"""A detector's predictions against ultralytics' own on the shipped test images
(fixtures/detector_reference.json: ultralytics with the PyTorch weights that the shipped ONNX
model was exported from), within given bounds."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from PIL import Image

from takeapart.perception.dataset import rasterize_polygon
from takeapart.perception.detector import box_iou

FIXTURES = Path(__file__).parent / "fixtures"
REFERENCE = FIXTURES / "detector_reference.json"


def load_reference() -> dict:
    return json.loads(REFERENCE.read_text())


def assert_agrees_with_reference(det, reference: dict, box_px: float, score: float,
                                 mask_iou: float) -> None:  # fmt: skip
    """Every image: as many detections as ultralytics'; each of theirs matched (best box IoU)
    by one of the same class, its box corners within `box_px`, its score within `score`, its
    mask's IoU with their polygon above `mask_iou`; ten of theirs at least in all."""
    total = 0
    for item in reference["images"]:
        with Image.open(FIXTURES / item["file"]) as im:
            rgb = np.asarray(im.convert("RGB"))
        H, W = rgb.shape[:2]
        mine = det.detect(rgb)
        theirs = item["predictions"]
        assert len(mine) == len(theirs), item["file"]
        boxes = np.stack([m.box for m in mine]) if mine else np.zeros((0, 4))
        for t in theirs:
            m = mine[int(np.argmax(box_iou(np.array([t["box"]]), boxes)[0]))]
            assert m.class_id == t["class_id"] and m.label == t["label"], (t, m.box)
            assert np.max(np.abs(m.box - np.array(t["box"]))) <= box_px, (t, m.box)
            assert abs(m.score - t["score"]) < score, (t, m.score)
            if len(t["polygon"]) >= 3:
                ref = rasterize_polygon(np.array(t["polygon"]), W, H)
                iou = (ref & m.mask).sum() / max((ref | m.mask).sum(), 1)
                assert iou > mask_iou, (t["label"], iou)
            total += 1
    assert total >= 10
