"""The compiled clear-ray walk against pyoctomap's own ray insertion."""

import numpy as np
import pyoctomap
import pytest

from takeapart.perception.ray_kernels import clear_ray_ends, crossed_voxels

H = 0.03


def _freed_by_octomap(occ_keys, origin, ends):
    """Which occupied voxels pyoctomap's max-range insertion frees (one miss each)."""
    tree = pyoctomap.OcTree(H)
    tree.setClampingThresMin(0.4)
    tree.setClampingThresMax(0.58)
    centres = (occ_keys + 0.5) * H
    for c in centres:
        tree.updateNode(c, 10.0, True)
    for e in ends:  # each ray alone: a max-range measurement up to its end point
        d = e - origin
        rng = float(np.linalg.norm(d))
        far = origin + d / rng * (rng + H)
        tree.insertPointCloud(far[None, :], origin, rng, True, False)
    out = []
    for c in centres:
        node = tree.search(c)
        out.append(node is not None and node.getLogOdds() < 0.0)
    return np.array(out)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_crossed_voxels_match_octomap_ray_insertion(seed):
    rng = np.random.default_rng(seed)
    occ = np.unique(rng.integers(-15, 15, size=(400, 3)), axis=0).astype(np.int64)
    # a camera outside the occupied box (the fixed camera's case) and one inside it
    for origin in (np.array([0.1, -2.0, 1.6]), np.array([0.013, 0.021, 0.037])):
        targets = rng.uniform(-0.6, 0.6, size=(300, 3))
        lengths = np.floor(rng.uniform(0.2, 3.0, 300) / H) * H
        ends = clear_ray_ends(origin, targets, lengths)
        ours = crossed_voxels(origin, ends, occ, H)
        theirs = _freed_by_octomap(occ, origin, ends)
        assert ours.sum() > 10  # the rays do cross the occupied block
        np.testing.assert_array_equal(ours, theirs)


def test_no_occupied_voxels_and_degenerate_rays():
    o = np.zeros(3)
    assert crossed_voxels(o, np.ones((3, 3)), np.zeros((0, 3), np.int64), H).shape == (0,)
    occ = np.array([[0, 0, 0], [5, 0, 0]], dtype=np.int64)
    # a zero-length ray and a ray ending inside the origin voxel cross nothing
    ends = np.array([[0.0, 0.0, 0.0], [0.01, 0.01, 0.01]])
    assert not crossed_voxels(o + 0.001, ends, occ, H).any()
    # a ray along +x through voxel 5 (end beyond it) crosses both; ending in 5 excludes it
    through = crossed_voxels(o + 0.001, np.array([[0.2, 0.001, 0.001]]), occ, H)
    ending = crossed_voxels(o + 0.001, np.array([[0.16, 0.001, 0.001]]), occ, H)
    assert through.tolist() == [True, True]
    assert ending.tolist() == [True, False]
