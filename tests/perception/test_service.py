"""The detection service: outages are reported as outages, duplicates seen by both cameras
are merged, and the shipped model finds the pack's parts in the observation frames."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from takeapart.perception.detector import InstanceMask, default_model_path
from takeapart.perception.service import DetectionService, check_frame

LABEL_OF = {
    "leaf_cell_1": "leaf_cell",
    "leaf_cell_2": "leaf_cell",
    "leaf_cell_3": "leaf_cell",
    "busbar_1": "busbar",
    "cable_1": "cable",
    "service_plug_1": "service_plug",
}


class TruthDetector:
    """Stands in for the network: the renderer's own masks of the frame it was built with."""

    def __init__(self, frames):
        self.by_id = {id(f.rgb): f for f in frames}

    def detect(self, rgb):
        f = self.by_id[id(rgb)]
        out = []
        for i, name in enumerate(f.labels):
            if name in LABEL_OF:
                m = f.segmentation == i
                if m.sum() > 20:
                    out.append(InstanceMask(LABEL_OF[name], 0, 0.9, np.zeros(4), m))
        return out


@pytest.fixture(scope="module")
def frames():
    from takeapart.world.cell import Cell
    from takeapart.world.sim import SimulatedCell

    cell = Cell.load()
    out = []
    with SimulatedCell(cell) as sim:
        for r in cell.robots:
            sim.set_joint_positions(r.name, r.observation)
            K = r.camera.intrinsics.scaled(320, 240)
            out.append(sim.render(sim.robot_camera_pose(r.name), K, r.camera.name))
    return cell, out


def test_both_cameras_merge_to_one_detection_per_part(frames):
    cell, fr = frames
    service = DetectionService(detector=TruthDetector(fr))
    res = service.query(fr)
    assert res.complete and not res.outages
    assert res.per_camera == {"r1_wrist_camera": 6, "r2_wrist_camera": 6}
    assert len(res.detections) == 6  # each part once, though both cameras saw it
    for d in res.detections:
        assert d.camera == "r1_wrist_camera+r2_wrist_camera"
        truth = [c for c in cell.components if c.label == d.label]
        err = min(np.linalg.norm(d.position - c.T_world_part[:3, 3]) for c in truth)
        assert err < 0.01
    # and in each robot's base frame
    r2 = cell.robot("r2")
    for T_base, d in zip(res.in_frame(r2.T_world_base), res.detections, strict=True):
        np.testing.assert_allclose(r2.T_world_base @ T_base, d.T_world_obj, atol=1e-9)


def test_missing_and_corrupt_frames_are_outages(frames):
    _, fr = frames
    good = fr[0]
    service = DetectionService(detector=TruthDetector(fr))
    bad = {
        "none": None,
        "empty": replace(good, rgb=np.zeros((0, 0, 3), np.uint8), camera="empty"),
        "zero_depth": replace(good, depth=np.zeros_like(good.depth), camera="zero_depth"),
        "nan_depth": replace(good, depth=np.full_like(good.depth, np.nan), camera="nan_depth"),
        "wrong_shape": replace(good, rgb=good.rgb[:, :, 0], camera="wrong_shape"),
        "blank": replace(good, rgb=np.zeros_like(good.rgb), camera="blank"),
        "bad_pose": replace(good, T_world_camera=np.full((4, 4), np.nan), camera="bad_pose"),
        "float_rgb": replace(good, rgb=good.rgb.astype(float), camera="float_rgb"),
    }
    for name, frame in bad.items():
        assert check_frame(frame) is not None, name
        res = service.query({name: frame, good.camera: good})
        assert not res.complete
        assert [o.camera for o in res.outages] == [name]
        assert res.cameras_ok == [good.camera]
        assert len(res.detections) == 6  # the working camera still reports
    # no camera at all: outages, and no claim that the table is empty
    res = service.query([None, None])
    assert [o.camera for o in res.outages] == ["camera_0", "camera_1"]
    assert res.detections == [] and not res.any_camera and not res.complete
    assert res.summary()["complete"] is False


@pytest.mark.skipif(not default_model_path().exists(), reason="no shipped detector model")
def test_shipped_model_finds_the_leaf_cells(frames):
    cell, fr = frames
    res = DetectionService().query(fr)
    assert res.complete
    cells = [d for d in res.detections if d.label == "leaf_cell"]
    assert len(cells) == 3
    for c in cell.components:
        if c.label == "leaf_cell":
            err = min(np.linalg.norm(d.position - c.T_world_part[:3, 3]) for d in cells)
            assert err < 0.02


def _det(label, xy, yaw, extent, camera, score=0.9):
    from takeapart.perception.detection import Detection
    from takeapart.world.transforms import pose

    T = pose((xy[0], xy[1], 0.02), (0.0, 0.0, yaw))
    return Detection(label=label, T_world_obj=T, score=score, camera=camera, extent=extent)


def test_two_views_of_one_long_part_merge_and_two_parts_side_by_side_do_not():
    svc = DetectionService.__new__(DetectionService)
    svc.merge_distance = 0.04
    # one cable along x: the full view's centre, a partial view's centre 6 cm along it
    full = _det("cable", (0.0, 0.0), 0.0, (0.30, 0.022, 0.022), "a")
    part = _det("cable", (0.06, 0.004), 0.0, (0.17, 0.022, 0.022), "b")
    merged, _ = svc._merge([(full, None), (part, None)])
    assert len(merged) == 1 and merged[0].camera == "a+b"
    # the partial view's centroid does not move the part: the full view's centre is kept
    assert np.allclose(merged[0].position[:2], [0.0, 0.0], atol=1e-9)
    # two whole views of one part: the score-weighted mean of their centres
    near = _det("cable", (0.02, 0.0), 0.0, (0.29, 0.022, 0.022), "b")
    merged, _ = svc._merge([(full, None), (near, None)])
    assert len(merged) == 1 and np.allclose(merged[0].position[:2], [0.01, 0.0], atol=1e-9)
    # each view cut off along another side (0.30 x 0.10 and 0.22 x 0.20 m of one module): the
    # centre of the one that saw the larger part of it
    a = _det("leaf_cell", (0.0, 0.0), 0.0, (0.30, 0.10, 0.035), "a")
    b = _det("leaf_cell", (0.02, 0.01), 0.0, (0.22, 0.20, 0.035), "b")
    merged, _ = svc._merge([(a, None), (b, None)])
    assert len(merged) == 1 and np.allclose(merged[0].position[:2], [0.02, 0.01], atol=1e-9)
    # two cables side by side, 5 cm apart, and two modules 26 cm apart: never one
    other = _det("cable", (0.0, 0.05), 0.0, (0.30, 0.022, 0.022), "b")
    assert len(svc._merge([(full, None), (other, None)])[0]) == 2
    m1 = _det("leaf_cell", (0.0, 0.0), 0.0, (0.36, 0.29, 0.035), "a")
    m2 = _det("leaf_cell", (0.26, 0.0), 0.0, (0.36, 0.29, 0.035), "b")
    assert len(svc._merge([(m1, None), (m2, None)])[0]) == 2


def _fused(det, view_cos):
    from takeapart.perception.fusion import FusedObject

    T = np.asarray(det.T_world_obj, dtype=float)
    return FusedObject(T_world_obj=T, surface_centroid=T[:3, 3], face_center=T[:3, 3],
                       extent=det.extent, n_points=500, elongated=False, view_cos=view_cos)


def test_a_grazing_view_does_not_outvote_a_square_one():
    """The service plug under D435 noise (trial 28 of the noisy stress run): one wrist camera
    saw it edge-on and fused 131 x 82 mm 27 mm off, the other squarely (76 x 59 mm, within
    2 mm). The square view gives the centre, the extent and the axes, whatever the scores."""
    svc = DetectionService.__new__(DetectionService)
    svc.merge_distance = 0.04
    edge_on = _det("service_plug", (0.023, 0.017), 0.4, (0.131, 0.082, 0.042), "r1", 0.97)
    square = _det("service_plug", (0.0, 0.0), 0.0, (0.076, 0.059, 0.060), "r2", 0.95)
    found = [(edge_on, _fused(edge_on, 0.07)), (square, _fused(square, 0.98))]
    merged, fused = svc._merge(found)
    assert len(merged) == 1 and merged[0].camera == "r1+r2"
    assert np.allclose(merged[0].position, square.position, atol=1e-12)
    assert np.allclose(merged[0].extent, square.extent)
    assert np.allclose(np.asarray(merged[0].T_world_obj)[:3, :3],
                       np.asarray(square.T_world_obj)[:3, :3])
    assert fused[0].view_cos == 0.98
    # a grazing view that agrees with the square one still counts (the score-weighted mean)
    agreeing = _det("service_plug", (0.01, 0.0), 0.0, (0.080, 0.060, 0.060), "r1")
    merged, _ = svc._merge([(agreeing, _fused(agreeing, 0.1)), (square, _fused(square, 0.98))])
    assert np.allclose(merged[0].position[:2], [0.01 * 0.9 / (0.9 + 0.95), 0.0], atol=1e-12)
    # with no square view the longest-footprint rule stands: the grazing views decide alone
    a = _det("service_plug", (0.0, 0.0), 0.0, (0.131, 0.082, 0.042), "r1")
    b = _det("service_plug", (0.02, 0.0), 0.0, (0.076, 0.059, 0.060), "r2")
    merged, _ = svc._merge([(a, _fused(a, 0.1)), (b, _fused(b, 0.2))])
    assert np.allclose(merged[0].position, a.position, atol=1e-12)

