"""The self filter's pruned distances equal the exact ones wherever they can decide."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from takeapart.perception.exclusion import ExcludedBodies
from takeapart.world.transforms import pose


def _bodies(rng: np.random.Generator) -> ExcludedBodies:
    a = rng.uniform(-0.5, 0.5, (4, 3))
    b = a + rng.normal(0, 0.2, (4, 3))
    T = np.array([pose(rng.uniform(-0.5, 0.5, 3), tuple(rng.uniform(-3, 3, 3))) for _ in range(3)])
    return ExcludedBodies(
        capsule_a=a,
        capsule_b=b,
        capsule_radius=rng.uniform(0.02, 0.1, 4),
        sphere_center=rng.uniform(-0.5, 0.5, (2, 3)),
        sphere_radius=rng.uniform(0.02, 0.1, 2),
        box_T_world_box=T,
        box_half_extents=rng.uniform(0.01, 0.2, (3, 3)),
        padding=0.0,
    )


@settings(max_examples=30, deadline=None)
# a cutoff from 2 cm: at 0 no point lies within it, and the last check (both paths taken)
# cannot hold (hypothesis found cutoff=0.0)
@given(seed=st.integers(0, 2**31 - 1), cutoff=st.floats(0.02, 0.2), sort=st.booleans())
def test_pruned_distances_are_exact_within_the_cutoff(seed, cutoff, sort):
    rng = np.random.default_rng(seed)
    ex = _bodies(rng)
    p = rng.uniform(-0.8, 0.8, (600, 3))
    if sort:  # voxel centres come sorted by x: the slab path
        p = p[np.argsort(p[:, 0], kind="stable")]
    full = ex.body_distances(p)
    near = ex.body_distances_near(p, cutoff)
    within = full <= cutoff
    # the same values, but for the last bit (1e-17 m) of a box's distance: the matrix
    # product of a subset of rows can take another BLAS kernel than that of the whole set
    # (the baseline's own values vary so with the number of voxels in the frame)
    np.testing.assert_allclose(near[within], full[within], rtol=0.0, atol=1e-13)
    # elsewhere: +inf, or the exact value (never something smaller that could decide)
    rest = ~within
    finite = rest & np.isfinite(near)
    np.testing.assert_allclose(near[finite], full[finite], rtol=0.0, atol=1e-13)
    assert np.all(near[rest] >= cutoff - 1e-12)
    assert within.any() and (near == np.inf).any()
