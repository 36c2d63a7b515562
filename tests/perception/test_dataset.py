"""The synthetic data set: its label polygons match the renderer's segmentation, it is
deterministic from the seed, and it is written in the layout ultralytics reads."""

from __future__ import annotations

import numpy as np
import pytest

from takeapart.perception.dataset import (
    CLASSES,
    DatasetConfig,
    SceneRandomizer,
    load_split,
    mask_to_polygon,
    rasterize_polygon,
    split_assignment,
    write_dataset,
)


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


@pytest.fixture(scope="module")
def samples():
    # on the cell's own pack pose, no distractors (the draws these tests were written on):
    # turned, seed 11 draws a service plug cut to a 26 x 7 px sliver by the image's top edge,
    # whose simplified polygon (0.7 px tolerance on a 7 px height) has IoU 0.78; turned packs
    # are in test_dataset_turned_pack.py
    cfg = DatasetConfig(count=4, seed=11, width=320, height=240, pack_yaw_deg=0.0,
                        pack_shift_m=0.0, max_distractors=0)  # fmt: skip
    with SceneRandomizer(cfg) as scene:
        out = [scene.sample(11, i) for i in range(3)]
        again = scene.sample(11, 1)
    return cfg, out, again


def test_rotated_rectangle_polygon_round_trip():
    H, W = 60, 80
    vv, uu = np.mgrid[0:H, 0:W] + 0.5
    c, s = np.cos(0.4), np.sin(0.4)
    x = (uu - 40) * c + (vv - 30) * s
    y = -(uu - 40) * s + (vv - 30) * c
    mask = (np.abs(x) < 20) & (np.abs(y) < 8)
    poly = mask_to_polygon(mask, tolerance_px=0.7)
    assert poly is not None and len(poly) < 40  # simplified, not one vertex per pixel
    assert _iou(rasterize_polygon(poly, W, H), mask) > 0.95
    # the comparison can fail: a polygon moved by 3 px no longer matches
    assert _iou(rasterize_polygon(poly + [3.0, 0.0], W, H), mask) < 0.9


def test_two_fragments_make_one_polygon_and_specks_are_dropped():
    mask = np.zeros((40, 60), dtype=bool)
    mask[5:15, 5:25] = True
    mask[25:35, 30:55] = True  # the same instance cut in two by an occluder
    mask[2, 58] = True  # a one-pixel speck
    poly = mask_to_polygon(mask, min_fragment_px=6, tolerance_px=0.5)
    r = rasterize_polygon(poly, 60, 40)
    assert r[10, 15] and r[30, 40]
    assert not r[2, 58]
    assert _iou(r, mask) > 0.95


def test_labels_match_the_segmentation(samples):
    cfg, out, _ = samples
    checked = 0
    for s in out:
        seg = s.frame.segmentation
        for k, inst in enumerate(s.instances):
            # the instance mask is exactly the renderer's pixels of that body
            idx = s.frame.labels.index(inst.body)
            mask = seg == idx
            assert np.array_equal(s.masks == k + 1, mask)
            assert inst.label in CLASSES and CLASSES[inst.class_id] == inst.label
            r = rasterize_polygon(inst.polygon * [cfg.width, cfg.height], cfg.width, cfg.height)
            if inst.area_px >= 60:
                assert _iou(r, mask) > 0.9, (inst.body, _iou(r, mask))
                checked += 1
    assert checked >= 5


def test_samples_are_deterministic_and_varied(samples):
    _, out, again = samples
    assert np.array_equal(out[1].frame.rgb, again.frame.rgb)
    assert [i.body for i in out[1].instances] == [i.body for i in again.instances]
    assert not np.array_equal(out[0].frame.rgb, out[1].frame.rgb)
    # the camera pose is really varied around the observation pose
    poses = [s.frame.T_world_camera[:3, 3] for s in out]
    assert max(np.linalg.norm(p - poses[0]) for p in poses) > 0.01


def test_split_assignment():
    sp = split_assignment(100, 0, (0.8, 0.1, 0.1))
    assert (sp.count("train"), sp.count("val"), sp.count("test")) == (80, 10, 10)
    assert sp == split_assignment(100, 0, (0.8, 0.1, 0.1))
    assert sp != split_assignment(100, 1, (0.8, 0.1, 0.1))


def test_write_dataset_layout(tmp_path):
    cfg = DatasetConfig(count=3, seed=5, width=160, height=120)
    summary = write_dataset(tmp_path / "ds", cfg)
    root = tmp_path / "ds"
    assert summary["splits"] == {"train": 1, "val": 1, "test": 1}
    yaml_text = (root / "data.yaml").read_text()
    assert "train: images/train" in yaml_text and "4: screw" in yaml_text
    labels = list((root / "labels").glob("*/*.txt"))
    assert len(labels) == 3
    for p in labels:
        for line in p.read_text().splitlines():
            parts = line.split()
            assert 0 <= int(parts[0]) < len(CLASSES)
            coords = np.array(parts[1:], dtype=float)
            assert len(coords) >= 6 and len(coords) % 2 == 0
            assert coords.min() >= 0.0 and coords.max() <= 1.0
    test = load_split(root, "test")
    assert len(test) == 1
    g = test[0]
    assert g.depth.shape == (120, 160) and g.rgb.shape == (120, 160, 3)
    assert g.masks.max() == len(g.meta["instances"])
    with pytest.raises(Exception, match="holds a data set"):
        write_dataset(root, cfg)
