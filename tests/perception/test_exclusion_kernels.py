"""The compiled self-filter distances against numpy's per-body distances (computed by
`ExcludedBodies.body_distance`, and for the simplest bodies by hand)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from takeapart.perception.exclusion import ExcludedBodies
from takeapart.perception.exclusion_kernels import least_distance_near
from takeapart.world.transforms import pose


def _bodies(rng: np.random.Generator) -> ExcludedBodies:
    nc, ns, nb = rng.integers(0, 5, 3)
    boxes = [pose(rng.uniform(-0.5, 0.5, 3), rng.uniform(-np.pi, np.pi, 3)) for _ in range(nb)]
    return ExcludedBodies(
        capsule_a=rng.uniform(-0.5, 0.5, (nc, 3)),
        capsule_b=rng.uniform(-0.5, 0.5, (nc, 3)),
        capsule_radius=rng.uniform(0.0, 0.1, nc),
        sphere_center=rng.uniform(-0.5, 0.5, (ns, 3)),
        sphere_radius=rng.uniform(0.0, 0.1, ns),
        box_T_world_box=np.array(boxes).reshape(-1, 4, 4),
        box_half_extents=rng.uniform(0.01, 0.2, (nb, 3)),
        padding=0.0,
    )


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 100_000), cutoff=st.floats(0.0, 0.3), sort=st.booleans())
def test_least_distance_is_the_least_body_distance_wherever_it_can_be_within_the_cutoff(
    seed, cutoff, sort
):
    rng = np.random.default_rng(seed)
    bodies = _bodies(rng)
    p = rng.uniform(-0.8, 0.8, (300, 3))
    if sort:  # voxel centres come sorted by x: the body-by-body path
        p = p[np.argsort(p[:, 0])]
    got = least_distance_near(bodies, p, cutoff)
    if bodies.n_bodies == 0:
        assert np.all(np.isinf(got))
        return
    ref = bodies.body_distances(p).min(axis=1)
    near = ref <= cutoff
    np.testing.assert_allclose(got[near], ref[near], rtol=0, atol=1e-12)
    # never below the true least distance, and +inf only where nothing is within the cutoff
    finite = np.isfinite(got)
    assert np.all(got[finite] >= ref[finite] - 1e-12)
    assert np.all(ref[~finite] > cutoff)


def test_hand_worked_distances():
    bodies = ExcludedBodies(
        capsule_a=[[0.0, 0.0, 0.0]],
        capsule_b=[[1.0, 0.0, 0.0]],
        capsule_radius=[0.1],
        box_T_world_box=[pose((0.0, 2.0, 0.0))],
        box_half_extents=[[0.5, 0.5, 0.5]],
        padding=0.0,
    )
    p = np.array([[0.5, 0.3, 0.0], [-0.4, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 1.2, 0.0]])
    got = least_distance_near(bodies, p, 1.0)
    # beside the segment; beyond its end; the box's centre (0.5 deep); 0.3 outside its face
    np.testing.assert_allclose(got, [0.2, 0.3, -0.5, 0.3], atol=1e-12)
    assert np.all(np.isinf(least_distance_near(bodies, np.array([[5.0, 5.0, 5.0]]), 0.5)))
