"""A part that slipped in the tool is set down where it belongs: the set-down's TCP pose makes
up for the refitted held pose (`LoopMotions._held_corrected`), and changes nothing while the
part sits where it was grasped."""

from types import SimpleNamespace

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from takeapart.execution.held_refit import refit_held_pose
from takeapart.loop_motion import LoopMotions
from takeapart.world.transforms import pose


def _loop_holding(T_tcp_part):
    ex = SimpleNamespace(held=lambda robot: None if T_tcp_part is None else
                         ("leaf_cell_1", np.array([0.3, 0.22, 0.04]), T_tcp_part))
    return SimpleNamespace(ex=ex)


def _down(x, y, z, yaw):
    return pose((x, y, z), (np.pi, 0.0, yaw))  # a tool pointing down, turned by yaw


@settings(max_examples=40, deadline=None)
@given(st.floats(-0.05, 0.05), st.floats(-0.05, 0.05), st.floats(-0.24, 0.24),
       st.floats(-np.pi, np.pi))
def test_the_part_lands_where_it_would_have_without_the_slip(dx, dy, turn, slot_yaw):
    T0 = pose((0.0, 0.0, -0.03), (0.0, 0.0, np.pi / 2))  # part below the TCP, turned
    c, s = np.cos(turn), np.sin(turn)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    T1 = np.eye(4)  # the refit's form: a turn about the TCP's z axis, then an in-plane shift
    T1[:3, :3], T1[:3, 3] = Rz @ T0[:3, :3], Rz @ T0[:3, 3] + [dx, dy, 0.0]
    T_place = _down(0.4, -0.2, 0.1, slot_yaw)
    T_new = LoopMotions._held_corrected(_loop_holding(T1), "r2", T_place, T0)
    np.testing.assert_allclose(T_new @ T1, T_place @ T0, atol=1e-12)  # the part's pose
    np.testing.assert_allclose(T_new[:3, 2], [0.0, 0.0, -1.0], atol=1e-12)  # still down
    assert abs(T_new[2, 3] - T_place[2, 3]) < 1e-12  # at the same height
    assert np.hypot(*(T_new[:2, 3] - T_place[:2, 3])) <= np.hypot(dx, dy) + 0.03 * abs(turn) + 1e-9


def test_no_slip_no_change_and_the_refit_is_undone():
    T0 = pose((0.0, 0.0, -0.03), (0.0, 0.0, 0.0))
    T_place = _down(0.4, -0.2, 0.1, 0.3)
    # the part where it was grasped (or nothing held): the very same pose
    assert LoopMotions._held_corrected(_loop_holding(T0.copy()), "r2", T_place, T0) is T_place
    assert LoopMotions._held_corrected(_loop_holding(None), "r2", T_place, T0) is T_place
    # a module 2.6 cm off along the tool's y axis, as the map sees it (voxel centres on its
    # faces, in the TCP frame): the refit finds the shift, the correction takes it back
    size = np.array([0.30, 0.22, 0.04])
    shifted = np.array([0.0, 0.026, -0.03])
    g = np.stack(np.meshgrid(*[np.linspace(-h, h, 7) for h in size / 2], indexing="ij"), -1)
    voxels = g.reshape(-1, 3) + shifted
    T1 = refit_held_pose(voxels, size, T0, slack=0.002)
    assert T1 is not None and abs(T1[1, 3] - 0.026) <= 0.0021
    T_new = LoopMotions._held_corrected(_loop_holding(T1), "r2", T_place, T0)
    np.testing.assert_allclose((T_new @ T1)[:3, 3], (T_place @ T0)[:3, 3], atol=1e-12)
