"""The compiled kernels agree with their numpy references."""

import numpy as np
import pytest

from takeapart.perception.camera import Box
from takeapart.perception.distance_field import DistanceField
from takeapart.planning import kernels
from takeapart.planning.segments import point_segment_distance, segment_segment_distance
from takeapart.robots.batch_fk import BatchFK
from takeapart.world.cell import Cell


@pytest.mark.parametrize("box_beyond", [False, True])
def test_field_kernel_matches_distance_field(rng, box_beyond):
    """Both extensions outside the grid: the projection bound (voxels only) and the Lipschitz
    one (a box that reaches beyond the grid)."""
    boxes = [Box.aabb((0.3, -0.2, 0.0), (0.9, 0.2, 0.2))] if box_beyond else []
    field = DistanceField(((-0.5, -0.5, -0.2), (0.5, 0.5, 0.6)), voxel_size=0.03,
                          cell_size=0.015, boxes=boxes)  # fmt: skip
    assert field.contained is not box_beyond
    field.update(rng.uniform(-0.3, 0.3, (80, 3)))
    pts = rng.uniform(-0.8, 0.9, (500, 3))  # inside and outside the grid
    ref = field.distance(pts)
    values, lo, inv_c, cell, shape, contained = field.kernel_arrays()
    got = np.array(
        [kernels.field_distance(*p, values, lo, inv_c, cell, shape, contained) for p in pts]
    )
    np.testing.assert_allclose(got, ref, atol=1e-9)


def test_segment_kernels_match_numpy(rng):
    A1, B1 = rng.uniform(-1, 1, (1, 7, 3)), rng.uniform(-1, 1, (1, 7, 3))
    A2, B2 = rng.uniform(-1, 1, (1, 5, 3)), rng.uniform(-1, 1, (1, 5, 3))
    B2[0, 0] = A2[0, 0]  # a degenerate capsule (a sphere)
    R1, R2 = rng.uniform(0, 0.1, 7), rng.uniform(0, 0.1, 5)
    out = np.full(1, np.inf)
    kernels.capsules_min(A1, B1, R1, A2, B2, R2, out)
    ref = segment_segment_distance(A1[0][:, None], B1[0][:, None], A2[0][None], B2[0][None])
    assert out[0] == np.float64((ref - R1[:, None] - R2[None]).min())
    S, SR = rng.uniform(-1, 1, (1, 9, 3)), rng.uniform(0, 0.05, 9)
    out = np.full(1, np.inf)
    kernels.spheres_capsules_min(S, SR, A2, B2, R2, np.arange(5), out)
    ref = point_segment_distance(S[0][:, None], A2[0][None], B2[0][None]) - SR[:, None] - R2[None]
    np.testing.assert_allclose(out[0], ref.min(), atol=1e-12)


def test_arm_geometry_kernel_matches_batch_fk(rng):
    cell = Cell.load()
    r = cell.robot("r2")
    g = r.geometry
    Q = rng.uniform(-np.pi, np.pi, (20, 6))
    n, C, S = len(Q), len(g.radii), len(g.spheres.radii)
    a, b, s, h = np.empty((n, C, 3)), np.empty((n, C, 3)), np.empty((n, S, 3)), np.empty((n, 1, 3))
    held = np.array([[0.0, 0.0, 0.2]])
    p = r.params
    kernels.arm_geometry(
        Q,
        r.T_world_base,
        np.array(p.d),
        np.array(p.a),
        np.array(p.alpha),
        g.link_index,
        g.a_local,
        g.b_local,
        g.spheres.link_index,
        g.spheres.centers_local,
        held,
        a,
        b,
        s,
        h,
    )
    poses = BatchFK(p, r.T_world_base).link_poses(Q)
    for k in range(n):
        ra, rb, _ = g.capsules_world(poses[k])
        np.testing.assert_allclose(a[k], ra, atol=1e-12)
        np.testing.assert_allclose(b[k], rb, atol=1e-12)
        np.testing.assert_allclose(
            h[k, 0], poses[k, 7, :3, :3] @ held[0] + poses[k, 7, :3, 3], atol=1e-12
        )
    sp = poses[:, g.spheres.link_index]
    c_ref = np.einsum("nsij,sj->nsi", sp[..., :3, :3], g.spheres.centers_local)
    c_ref += sp[..., :3, 3]
    np.testing.assert_allclose(s, c_ref, atol=1e-12)
