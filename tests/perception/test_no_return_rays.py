"""The per-pixel table of no-return rays picks what the map computes from the rays."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from takeapart.perception.camera import CameraIntrinsics, look_at_optical
from takeapart.perception.no_return_rays import PixelRays
from takeapart.perception.occupancy import OccupancyMap

K = CameraIntrinsics.d435(80, 60)


def _from_the_rays(occ: OccupancyMap, T: np.ndarray, none: np.ndarray):
    """The map's own computation (`integrate` with `free_rays`), written out."""
    vs, us = np.nonzero(none)
    d = np.empty((vs.size, 3))
    d[:, 0] = (us - K.cx) * (K.far / K.fx)
    d[:, 1] = (vs - K.cy) * (K.far / K.fy)
    d[:, 2] = K.far
    F = d @ T[:3, :3].T + T[:3, 3]
    o = T[:3, 3]
    rel = F - o
    ln = np.minimum(np.linalg.norm(rel, axis=1), occ.max_range)
    ends = o + rel * (ln / np.linalg.norm(rel, axis=1))[:, None]
    _, first = np.unique(occ._pack(occ._voxel_index(ends)), return_index=True)
    return ends[first], ln[first]


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 10_000), share=st.floats(0.0, 1.0), max_range=st.sampled_from([1.5, 3.0])
)
def test_selected_rays_are_the_rays_the_map_works_out(seed, share, max_range):
    rng = np.random.default_rng(seed)
    T = look_at_optical(rng.uniform(-1, 1, 3) + [0, 0, 2.0], rng.uniform(-0.3, 0.3, 3))
    occ = OccupancyMap(resolution=0.03, max_range=max_range)
    none = rng.random((K.height, K.width)) < share
    table = PixelRays.build(occ, T, K, 1)
    ends, lengths = table.select(none)
    ref_ends, ref_lengths = _from_the_rays(occ, T, none)
    np.testing.assert_allclose(ends, ref_ends, rtol=0, atol=1e-12)
    np.testing.assert_allclose(lengths, ref_lengths, rtol=0, atol=1e-12)
    # one ray per end voxel
    keys = occ._pack(occ._voxel_index(ends))
    assert np.unique(keys).size == keys.size
