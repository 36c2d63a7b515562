"""The second pass that finds screws on the detected modules (`perception.screw_pass`): every
screw of the default pack, turned by 0, 90, 180 and 270 deg, from the wrist cameras'
observation poses, with the shipped detector finding the modules; exact depth and D435 noise.
The simulator's poses are the judge here, never an input of the pass."""

from __future__ import annotations

import numpy as np
import pytest

from takeapart.config.schema import CellSpec
from takeapart.perception.camera import depth_to_points
from takeapart.perception.screw_pass import ScrewPassConfig, find_screws
from takeapart.world.cell import Cell


def _pack_with_screws(yaw_deg: float) -> Cell:
    spec = Cell.load().spec.model_dump()
    spec["pack"]["pose"] = {"xyz": [0.0, 0.0, 0.0], "yaw": float(np.radians(yaw_deg))}
    for c in spec["pack"]["components"]:
        c["enabled"] = True
    return Cell(CellSpec.model_validate(spec))


@pytest.fixture(scope="module")
def detector():
    from takeapart.perception.detector import YoloSegDetector

    return YoloSegDetector()


def _views(cell: Cell):
    from takeapart.world.sim import SimulatedCell

    with SimulatedCell(cell) as sim:
        for r in cell.robots:
            sim.set_joint_positions(r.name, r.observation)
        truth = np.array([sim.body_pose(c.id)[:3, 3] for c in cell.components
                          if c.label == "screw"])  # fmt: skip
        views = []
        for r in cell.robots:
            T = sim.robot_camera_pose(r.name)
            views.append((sim.render(T, r.camera.intrinsics, "cam"), r.camera.intrinsics, T))
    return truth, views


@pytest.mark.parametrize("noise", ["off", "d435"])
@pytest.mark.parametrize("yaw_deg", [0, 90, 180, 270])
def test_every_screw_on_every_module_and_nothing_else(detector, yaw_deg, noise):
    from takeapart.sim.depth_noise import make

    model = make(noise)
    rng = np.random.default_rng(yaw_deg)
    truth, views = _views(_pack_with_screws(yaw_deg))
    assert len(truth) == 6
    hit = np.zeros(len(truth), dtype=bool)
    for frame, K, T in views:
        rgb, depth = np.asarray(frame.rgb), np.asarray(frame.depth)
        if model is not None:
            depth = model.apply(depth, rng, rgb, K)
        hosts = detector.detect(rgb)
        screws = find_screws(hosts, depth, K, class_id=4, rgb=rgb)
        for s in screws:
            assert s.label == "screw" and s.box[2] > s.box[0] and 0.5 <= s.score <= 0.99
            p = depth_to_points(np.asarray(frame.depth), K, mask=s.mask, T=np.asarray(T))
            d = np.linalg.norm(truth - p.mean(axis=0), axis=1)
            assert d.min() < 0.008, (yaw_deg, noise, d.min())  # a screw, not a false blob
            hit[int(d.argmin())] = True
    assert hit.all(), (yaw_deg, noise, np.flatnonzero(~hit))


def test_no_screw_on_a_pack_without_screws(detector):
    """The built-in cell has its screws switched off: the pass finds none (no phantom task)."""
    cell = Cell.load()
    _, views = _views(cell)
    for frame, K, _ in views:
        rgb = np.asarray(frame.rgb)
        assert find_screws(detector.detect(rgb), np.asarray(frame.depth), K, 4, rgb=rgb) == []


def _face_scene():
    from takeapart.runtime.intrinsics import CameraIntrinsics

    K = CameraIntrinsics(640, 480, 615.0, 615.0, 319.5, 239.5, 0.1, 3.0)
    z = np.full((480, 640), 0.6)
    u, v = np.meshgrid(np.arange(640), np.arange(480))
    x, y = (u - K.cx) * 0.6 / K.fx, (v - K.cy) * 0.6 / K.fy
    face = (np.abs(x) < 0.15) & (np.abs(y) < 0.10)
    z[~face] = 0.7  # the floor 10 cm below
    rgb = np.full((480, 640, 3), 60, np.uint8)
    rgb[face] = 185
    mark = (np.abs(x + 0.08) < 0.006) & (np.abs(y) < 0.006)
    bump = (np.abs(x - 0.08) < 0.006) & (np.abs(y) < 0.006)
    rgb[mark | bump] = 140
    z[bump] = 0.592
    return K, z, rgb, face, mark, bump


@pytest.mark.parametrize("colour", [True, False])
def test_a_flat_mark_is_not_a_screw_and_a_bump_is(colour):
    """Analytic: a 0.3 x 0.2 m face 0.6 m under a camera looking straight down, with a dark
    12 mm square printed on it (level with the face: no screw) and another standing 8 mm
    proud (a screw). With colour both are candidates and depth rejects the mark; depth alone
    never sees the mark."""
    from takeapart.perception.detector import InstanceMask

    K, z, rgb, face, mark, bump = _face_scene()
    host = InstanceMask("leaf_cell", 2, 0.9, np.array([0, 0, 640, 480], float), face)
    screws = find_screws([host], z, K, class_id=4, rgb=rgb if colour else None)
    assert len(screws) == 1
    s = screws[0]
    assert (s.mask & bump).sum() >= 0.9 * bump.sum() and not (s.mask & mark).any()
    assert s.score == pytest.approx(0.95, abs=0.02)  # 8 mm proud
    # the host's class and score gate the pass; a taller bump (the tray wall) is no screw
    weak = InstanceMask("leaf_cell", 2, 0.3, host.box, face)
    other = InstanceMask("busbar", 1, 0.9, host.box, face)
    assert find_screws([weak, other], z, K, 4, rgb=rgb if colour else None) == []
    z_tall = z.copy()
    z_tall[bump] = 0.6 - 0.03
    assert find_screws([host], z_tall, K, 4, rgb=rgb if colour else None) == []
    # the footprint bound holds: with a bound under the 12 mm head, no screw
    big = ScrewPassConfig(footprint_max_m=0.01)
    assert find_screws([host], z, K, 4, big, rgb=rgb if colour else None) == []


def test_the_detection_service_reports_the_screws_with_the_pass_on(detector):
    """`DetectionService(screw_pass=...)`: each screw once, merged over both wrist cameras,
    at its place (within 8 mm of the simulator's); without the pass, no screw and the same
    other detections; on the built-in cell (screws off), the pass changes nothing."""
    from takeapart.perception.service import DetectionService
    from takeapart.world.sim import SimulatedCell

    def frames(cell):
        with SimulatedCell(cell) as sim:
            for r in cell.robots:
                sim.set_joint_positions(r.name, r.observation)
            truth = np.array([sim.body_pose(c.id)[:3, 3] for c in cell.components
                              if c.label == "screw"])  # fmt: skip
            return truth, {r.camera.name: sim.render_robot_camera(r.name) for r in cell.robots}

    on = DetectionService(detector=detector, screw_pass=ScrewPassConfig())
    off = DetectionService(detector=detector)
    truth, views = frames(_pack_with_screws(0))
    with_pass, without = on.query(views), off.query(views)
    screws = [d for d in with_pass.detections if d.label == "screw"]
    assert len(screws) == len(truth) == 6
    d = np.linalg.norm(np.stack([s.position for s in screws])[:, None] - truth[None], axis=2)
    assert d.min(axis=1).max() < 0.008 and len(set(d.argmin(axis=1))) == 6
    assert not any(x.label == "screw" for x in without.detections)
    rest = [x for x in with_pass.detections if x.label != "screw"]
    assert [x.label for x in rest] == [x.label for x in without.detections]
    _, views = frames(Cell.load())
    a, b = on.query(views), off.query(views)
    assert [(x.label, x.position.tolist()) for x in a.detections] == [
        (x.label, x.position.tolist()) for x in b.detections
    ]


def test_weak_candidates_rank_what_fails_the_height_test_below_the_services_threshold():
    """The mark raised 1.5 mm (half the 3 mm a screw needs): without `weak_candidates` it is
    no screw; with them it comes back scored 0.2 x 1.5 / 3 = 0.1, under the detection
    service's `min_score`, and the screw beside it is returned exactly as before."""
    from takeapart.perception.detector import InstanceMask
    from takeapart.perception.screw_pass import WEAK_SCORE
    from takeapart.perception.service import DetectionService

    K, z, rgb, face, mark, bump = _face_scene()
    z[mark] = 0.6 - 0.0015
    host = InstanceMask("leaf_cell", 2, 0.9, np.array([0, 0, 640, 480], float), face)
    plain = find_screws([host], z, K, 4, rgb=rgb)
    assert len(plain) == 1 and (plain[0].mask & bump).any()
    both = find_screws([host], z, K, 4, ScrewPassConfig(weak_candidates=True), rgb=rgb)
    strong = [s for s in both if s.score >= WEAK_SCORE]
    weak = [s for s in both if s.score < WEAK_SCORE]
    assert len(strong) == 1 and strong[0].score == plain[0].score
    assert np.array_equal(strong[0].mask, plain[0].mask)
    assert len(weak) == 1 and (weak[0].mask & mark).sum() >= 0.9 * mark.sum()
    assert weak[0].score == pytest.approx(0.1, abs=0.01)
    import inspect

    assert WEAK_SCORE < inspect.signature(DetectionService).parameters["min_score"].default


def test_a_module_the_network_is_unsure_of_gives_weak_candidates_only():
    """A host under `min_host_score` (0.3 < 0.5): nothing by default; with weak candidates,
    its screw scored 0.2 x 0.3 / 0.5 = 0.12, under the service's threshold."""
    from takeapart.perception.detector import InstanceMask

    K, z, rgb, face, mark, bump = _face_scene()
    unsure = InstanceMask("leaf_cell", 2, 0.3, np.array([0, 0, 640, 480], float), face)
    assert find_screws([unsure], z, K, 4, rgb=rgb) == []
    found = find_screws([unsure], z, K, 4, ScrewPassConfig(weak_candidates=True), rgb=rgb)
    assert len(found) == 1 and (found[0].mask & bump).sum() >= 0.9 * bump.sum()
    assert found[0].score == pytest.approx(0.12)
