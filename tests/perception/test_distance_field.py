"""The conservative distance field against exact point-to-box distances computed here
(voxels are axis-aligned cubes; oriented boxes in their own frame), and coal as a second,
independent truth for the oriented-box formula."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from takeapart.perception.camera import Box
from takeapart.perception.distance_field import DistanceField, box_signed_distance

H = 0.03
LO, HI = np.array([-0.3, -0.24, -0.18]), np.array([0.3, 0.24, 0.21])


def rotation(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def random_box(rng):
    T = np.eye(4)
    T[:3, :3] = rotation(rng)
    T[:3, 3] = rng.uniform(LO, HI)
    return Box(T, rng.uniform(0.005, 0.12, 3))


def exact_distance(p, voxel_keys, boxes):
    """Exact Euclidean distance from points to the union of voxel cubes (keys k span
    [k h, (k + 1) h]) and oriented boxes; 0 inside."""
    d = np.full(p.shape[0], np.inf)
    if len(voxel_keys):
        lo = np.asarray(voxel_keys) * H
        hi = lo + H
        for s in range(0, p.shape[0], 500):
            blk = p[s : s + 500, None, :]
            q = np.maximum(np.maximum(lo[None] - blk, 0.0), blk - hi[None])
            d[s : s + 500] = np.sqrt((q * q).sum(-1)).min(1)
    for b in boxes:
        local = (p - b.T_world_box[:3, 3]) @ b.T_world_box[:3, :3]
        q = np.maximum(np.abs(local) - b.half_extents, 0.0)
        d = np.minimum(d, np.linalg.norm(q, axis=1))
    return d


def random_voxels(rng, n):
    klo = np.floor(LO / H).astype(int)
    khi = np.ceil(HI / H).astype(int)
    return np.unique(rng.integers(klo, khi, (n, 3)), axis=0)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 1_000_000),
    n_vox=st.integers(0, 60),
    n_box=st.integers(0, 3),
    k=st.sampled_from([1, 2]),
)
def test_never_over_estimates_and_within_the_bound(seed, n_vox, n_box, k):
    rng = np.random.default_rng(seed)
    vox = random_voxels(rng, n_vox) if n_vox else np.zeros((0, 3), dtype=int)
    boxes = [random_box(rng) for _ in range(n_box)]
    f = DistanceField((LO, HI), voxel_size=H, cell_size=H / k, boxes=boxes, max_distance=0.25)
    f.update((vox + 0.5) * H)
    # points in the grid, near the surfaces, and outside the grid
    p = np.vstack(
        [
            rng.uniform(f.lo, f.hi, (600, 3)),
            (vox[rng.integers(0, len(vox), 200)] + rng.uniform(-1, 2, (200, 3))) * H
            if len(vox)
            else np.zeros((0, 3)),
            rng.uniform(f.lo - 0.2, f.hi + 0.2, (200, 3)),
        ]
    )
    truth = exact_distance(p, vox, boxes)
    d = f.distance(p)
    assert np.all(d <= truth + 1e-9)  # the safe side, everywhere
    inside_grid = np.all((p >= f.lo) & (p <= f.hi), axis=1)
    free = inside_grid & (truth > 0)
    capped = np.minimum(truth, f.max_distance)
    assert np.all(capped[free] - d[free] <= f.error_bound + 1e-9)
    assert np.all(d[truth == 0] <= 1e-12)  # inside an obstacle: not positive
    # spheres: min over (distance - radius) agrees with brute force and stays safe
    r = rng.uniform(0.0, 0.1, p.shape[0])
    dmin, i = f.spheres_min_distance(p, r)
    brute = d - r
    assert i == int(np.argmin(brute)) and dmin == pytest.approx(brute.min(), abs=1e-12)
    assert dmin <= (truth - r).min() + 1e-9


def test_node_values_are_exact():
    rng = np.random.default_rng(5)
    vox = random_voxels(rng, 40)
    boxes = [random_box(rng)]
    for k in (1, 3):
        f = DistanceField((LO, HI), voxel_size=H, cell_size=H / k, boxes=boxes, max_distance=0.3)
        f.update((vox + 0.5) * H)
        g = f.node_positions().reshape(-1, 3)
        truth = np.minimum(exact_distance(g, vox, boxes), f.max_distance)
        v = f.values.ravel()
        out = truth > 0
        np.testing.assert_allclose(v[out], truth[out], atol=1e-12)
        assert np.all(v[~out] <= 0.0)


def test_inside_a_voxel_block_values_are_minus_the_depth():
    """A solid 5x5x5 block of voxels is the box [0, 5h]^3: inside, the nodes hold minus the
    distance to its nearest face, and the gradient points out."""
    keys = np.array([[i, j, k] for i in range(5) for j in range(5) for k in range(5)])
    for sub in (1, 2):
        f = DistanceField((LO, HI), voxel_size=H, cell_size=H / sub, max_distance=0.2)
        f.update((keys + 0.5) * H)
        g = f.node_positions().reshape(-1, 3)
        inside = np.all((g > 1e-9) & (g < 5 * H - 1e-9), axis=1)
        depth = np.minimum(g[inside], 5 * H - g[inside]).min(axis=1)
        np.testing.assert_allclose(f.values.ravel()[inside], -depth, atol=1e-12)
        p = np.array([[0.02, 0.07, 0.075], [0.075, 0.075, 0.13]])
        gr = f.gradient(p)
        assert gr[0, 0] < -0.9 and gr[1, 2] > 0.9
        assert np.all(f.distance(p) < 0)


def test_error_bound_is_tight_enough_to_matter():
    """The bound is sqrt(3) cells; the typical error is a fraction of a cell."""
    rng = np.random.default_rng(2)
    vox = random_voxels(rng, 30)
    f = DistanceField((LO, HI), voxel_size=H)
    f.update((vox + 0.5) * H)
    assert f.error_bound == pytest.approx(math.sqrt(3) * H)
    p = rng.uniform(f.lo, f.hi, (5000, 3))
    truth = exact_distance(p, vox, [])
    free = (truth > 0) & (truth < f.max_distance - H)
    err = truth[free] - f.distance(p)[free]
    assert err.max() <= f.error_bound
    assert err.mean() < 0.25 * H


def test_box_formula_agrees_with_coal():
    coal = pytest.importorskip("coal")
    rng = np.random.default_rng(7)
    for _ in range(5):
        b = random_box(rng)
        shape = coal.Box(*(2 * b.half_extents))
        tf = coal.Transform3s(b.T_world_box[:3, :3], b.T_world_box[:3, 3])
        p = rng.uniform(-0.6, 0.6, (40, 3))
        ours = box_signed_distance(p, b)
        ball = coal.Sphere(1e-6)
        req, res = coal.DistanceRequest(), coal.DistanceResult()
        for q, d in zip(p, ours, strict=True):
            if d <= 0:
                continue
            res.clear()
            ref = coal.distance(shape, tf, ball, coal.Transform3s(np.eye(3), q), req, res)
            assert d == pytest.approx(ref + 1e-6, abs=1e-7)


def test_incremental_update_equals_full_rebuild():
    rng = np.random.default_rng(11)
    lo, hi = np.array([-1.5, -0.3, -0.3]), np.array([1.5, 0.3, 0.3])
    box = Box.aabb((-1.5, -0.3, -0.3), (1.5, 0.3, -0.25))
    inc = DistanceField((lo, hi), boxes=[box], max_distance=0.09, workers=4)
    klo, khi = np.floor(lo / H).astype(int), np.ceil(hi / H).astype(int)
    vox = np.unique(rng.integers(klo, khi, (80, 3)), axis=0)
    stats = inc.update((vox + 0.5) * H)
    assert stats.full and stats.threads > 1  # the slabs in parallel threads
    partial = 0
    base = vox
    for step in range(4):
        # an isolated small cluster appears (even steps) and disappears again (odd steps):
        # every node within max_distance of it must change
        if step % 2 == 0:
            while True:
                c = rng.integers(klo + 2, khi - 2)
                if np.abs(base - c).max(axis=1).min() * H > 0.2:
                    break
            blob = c + np.array([[i, j, 0] for i in range(2) for j in range(2)])
            vox = np.vstack([base, blob])
        else:
            vox = base
        stats = inc.update((vox + 0.5) * H)
        assert stats.changed_voxels > 0
        partial += not stats.full
        ref = DistanceField((lo, hi), boxes=[box], max_distance=0.09, workers=1)
        ref.update((vox + 0.5) * H, full=True)
        np.testing.assert_array_equal(inc.values, ref.values)
    assert partial == 4  # local changes: local rebuilds
    assert inc.update((vox + 0.5) * H).nodes_recomputed == 0  # nothing changed


def test_gradient_points_away_and_nearest_point_is_on_the_obstacle():
    box = Box.aabb((-0.06, -0.06, -0.06), (0.06, 0.06, 0.06))
    f = DistanceField((LO, HI), boxes=[box], max_distance=0.2)
    vox = np.array([[4, 4, 0], [5, 4, 0]])  # a two-voxel bar at x in [0.12, 0.18]
    f.update((vox + 0.5) * H)
    rng = np.random.default_rng(3)
    p = rng.uniform(LO, HI, (3000, 3))
    truth = exact_distance(p, vox, [box])
    sel = (truth > 2 * H) & (truth < 0.1)
    p = p[sel]
    g = f.gradient(p)
    np.testing.assert_allclose(np.linalg.norm(g, axis=1), 1.0)
    step = 0.01
    up = exact_distance(p + step * g, vox, [box]) - exact_distance(p, vox, [box])
    assert np.mean(up > 0.5 * step) > 0.95 and np.all(up > -1e-9)
    q = f.nearest_obstacle_point(p)
    assert np.all(np.isfinite(q))
    on = exact_distance(q, vox, [box])
    assert np.percentile(on, 95) < H and on.max() < 2 * H
    # inside the box the gradient points out of it
    gi = f.gradient(np.array([[0.05, 0.0, 0.0], [0.0, -0.05, 0.0]]))
    assert gi[0, 0] > 0.9 and gi[1, 1] < -0.9
    # far from everything: saturated, no direction, no nearest point
    far = np.array([[-0.28, -0.22, 0.2]])
    assert exact_distance(far, vox, [box])[0] > f.max_distance
    assert f.distance(far)[0] <= f.max_distance
    assert np.all(np.isnan(f.nearest_obstacle_point(far)))


def test_points_outside_the_grid_follow_the_lipschitz_extension():
    f = DistanceField((LO, HI), boxes=[Box.aabb((0.2, 0.1, 0.0), (0.5, 0.5, 0.1))])
    p = np.array([[0.45, 0.4, 0.05], [0.8, 0.0, 0.0], [0.0, 0.0, -1.0]])
    q = np.clip(p, f.lo, f.hi)
    np.testing.assert_allclose(f.distance(p), f.distance(q) - np.linalg.norm(p - q, axis=1))
    truth = exact_distance(p, [], f.boxes)
    assert np.all(f.distance(p) <= truth)  # the box reaches outside the grid: still safe


def test_outside_the_grid_the_projection_bound_when_every_obstacle_is_inside():
    """Voxels only (always inside the grid): outside it the distance grows as the distance
    from the grid's box and the clamped point's combine (Pythagoras at the projection), still
    never above the truth; the Lipschitz bound would put a point 0.25 m out near zero."""
    f = DistanceField((LO, HI), max_distance=0.3)
    vox = np.array([[0, 0, 2]])
    f.update((vox + 0.5) * H)
    assert f.contained
    rng = np.random.default_rng(3)
    p = rng.uniform(f.lo - 0.4, f.hi + 0.4, (2000, 3))
    p = p[~np.all((p >= f.lo) & (p <= f.hi), axis=1)]
    q = np.clip(p, f.lo, f.hi)
    out = np.linalg.norm(p - q, axis=1)
    d, dq = f.distance(p), f.distance(q)
    np.testing.assert_allclose(d, np.sqrt(np.maximum(dq, 0) ** 2 + out**2))
    assert np.all(d <= exact_distance(p, vox, []) + 1e-9)
    assert np.all(d >= out - 1e-12)  # nothing lies outside the grid
    far = np.array([[f.hi[0] + 0.25, 0.0, 0.1]])
    assert f.distance(far)[0] >= 0.25


def test_empty_field_and_bad_arguments():
    f = DistanceField((LO, HI), max_distance=0.3)
    p = np.random.default_rng(0).uniform(f.lo, f.hi, (100, 3))
    d = f.distance(p)
    assert np.all(d <= 0.3) and np.all(d >= 0.3 - f.error_bound)
    assert f.update(np.zeros((0, 3))).nodes_recomputed == 0
    with pytest.raises(ValueError):
        DistanceField((LO, HI), voxel_size=0.03, cell_size=0.02)
    with pytest.raises(ValueError):
        DistanceField((HI, LO))
    with pytest.raises(ValueError):
        DistanceField((LO, HI), max_distance=0.0)
    g = f.copy()
    g.update(np.array([[0.015, 0.015, 0.015]]))
    assert np.all(f.distance(p) == d)  # the copy is independent
