"""The drop-off confirmation under a noisy fixed camera: a camera whose depth noise at a part's
range cannot tell the part's top face from the floor under it gives no verdict (the wrist
camera's frame from above the slot decides instead); without a sensor model every camera
decides."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from takeapart.loop_confirm import LoopConfirmation
from takeapart.perception.placement_check import TopFaceEvidence
from takeapart.runtime.intrinsics import CameraIntrinsics
from takeapart.sim.depth_noise import DepthNoise
from takeapart.world.cell import Box
from takeapart.world.transforms import pose

K = CameraIntrinsics(width=400, height=400, fx=400.0, fy=400.0, cx=199.5, cy=199.5, near=0.1,
                     far=3.0)  # fmt: skip
T_CAM = pose((0.0, 0.0, 2.6), (np.pi, 0.0, 0.0))  # 2.6 m above the floor, looking down
BUSBAR = Box("placed_busbar_1", pose((0.0, 0.0, 0.004)), np.array([0.14, 0.03, 0.008]))
PLUG = Box("placed_service_plug_1", pose((0.3, 0.0, 0.03)), np.array([0.07, 0.05, 0.06]))


def _floor_and(box: Box) -> np.ndarray:
    """The camera's exact depth of the floor at z = 0 with `box` on it."""
    v, u = np.mgrid[0 : K.height, 0 : K.width]
    x, y = (u - K.cx) / K.fx, (v - K.cy) / K.fy  # per unit depth; world x = x d, y = -y d
    depth = np.full(u.shape, 2.6)
    c, h = box.T_world_box[:3, 3], 0.5 * box.size
    top = 2.6 - (c[2] + h[2])
    inside = (np.abs(x * top - c[0]) <= h[0]) & (np.abs(-y * top - c[1]) <= h[1])
    return np.where(inside, top, depth)


class _Loop(LoopConfirmation):
    """The mixin's state that the verdicts read: the fixed camera's frame, the wrist
    camera's release frames, the map's sensor model."""

    def __init__(self, depth: np.ndarray, sigma, release=None):
        frame = SimpleNamespace(depth=depth, intrinsics=K, T_world_camera=T_CAM)
        cam = SimpleNamespace(capture=lambda: frame)
        self.runtime = SimpleNamespace(cameras={"fixed": cam})
        self.ex = SimpleNamespace(wmap=SimpleNamespace(depth_sigma=sigma))
        self.release_frames = release or {}


def test_without_a_sensor_model_the_fixed_camera_decides() -> None:
    loop = _Loop(_floor_and(BUSBAR), None)
    assert loop._resolves(T_CAM, BUSBAR)
    verdict, ev = loop._placement_verdicts({"busbar_1": BUSBAR})["busbar_1"]
    assert verdict == "present" and ev.absent == 0 and ev.present >= 8


def test_a_noisy_far_camera_leaves_a_thin_part_to_the_wrist_camera() -> None:
    """At 2.6 m a D435's RMS is 25 mm: the 8 mm busbar there reads absent on most noisy
    frames (the rule before: the fixed camera decided), so that camera gives no verdict on
    it now and the wrist camera's frame from above the slot decides; the 60 mm plug the
    fixed camera still decides."""
    sigma = DepthNoise.d435().depth_rms_m
    rng = np.random.default_rng(1)
    wrist = SimpleNamespace(depth=_floor_and(BUSBAR), intrinsics=K, T_world_camera=T_CAM)
    old_absent = 0
    for _ in range(20):
        noisy = _floor_and(BUSBAR) + rng.normal(0.0, float(sigma(2.6)), (K.height, K.width))
        loop = _Loop(noisy, sigma)
        assert not loop._resolves(T_CAM, BUSBAR) and not loop._fixed_cameras_see(BUSBAR)
        assert loop._resolves(T_CAM, PLUG)
        # no frame from the wrist camera: unknown, never absent
        assert loop._placement_verdicts({"busbar_1": BUSBAR})["busbar_1"] == ("unknown", None)
        loop.release_frames = {"busbar_1": wrist}
        verdict, ev = loop._placement_verdicts({"busbar_1": BUSBAR})["busbar_1"]
        assert verdict == "present" and isinstance(ev, TopFaceEvidence)
        old = _Loop(noisy, None)  # every camera decides, as before the rule
        old_absent += old._placement_verdicts({"busbar_1": BUSBAR})["busbar_1"][0] == "absent"
    assert old_absent >= 12  # the expected present share is 0.46 against the 0.6 needed


@pytest.mark.parametrize("dist", [1.0, 2.6])
def test_the_range_is_the_part_s_distance_from_the_camera(dist) -> None:
    """A module's 35 mm face: decided at 1 m (RMS 3.8 mm), not at 2.6 m (25 mm; share 0.75)."""
    sigma = DepthNoise.d435().depth_rms_m
    module = Box("m", pose((0.0, 0.0, 0.0175)), np.array([0.3, 0.22, 0.035]))
    cam = pose((0.0, 0.0, 0.035 + dist - 0.0175), (np.pi, 0.0, 0.0))
    loop = _Loop(np.zeros((2, 2)), sigma)
    assert loop._resolves(cam, module) is (dist < 2.0)
