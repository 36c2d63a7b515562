"""The seen face cleaned of a bleeding mask, and its axes from its outline
(`takeapart.perception.face_outline`), alone and inside `fuse_mask`."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from takeapart.perception.camera import Box, CameraIntrinsics, look_at_optical, raycast_depth
from takeapart.perception.face_outline import connected_face, outline_axes
from takeapart.perception.fusion import fuse_mask, orientation_error_deg
from takeapart.world.transforms import pose

UP = np.array([0.0, 0.0, 1.0])


def _pixels(img: np.ndarray) -> np.ndarray:
    v, u = np.nonzero(np.ones_like(img, dtype=bool))
    return np.stack([u, v], axis=1)


def test_the_larger_of_two_faces_apart_by_a_gap_is_kept():
    img = np.zeros((40, 60), dtype=bool)
    img[5:35, 5:30] = True  # the part's face
    img[5:35, 34:45] = True  # a neighbour's strip, 4 pixels apart
    uv = _pixels(img)
    on = img[uv[:, 1], uv[:, 0]]
    face = connected_face(uv, on, img.shape)
    kept = np.zeros_like(img)
    kept[uv[face, 1], uv[face, 0]] = True
    assert kept[5:35, 5:30].all()
    assert not kept[:, 31:].any()


def test_a_hole_or_a_one_pixel_seam_does_not_split_a_face():
    img = np.zeros((40, 60), dtype=bool)
    img[5:35, 5:45] = True
    img[20, 20] = False  # a depth hole
    img[5:35, 25] = False  # a one-pixel seam (a row of missing returns)
    uv = _pixels(img)
    on = img[uv[:, 1], uv[:, 0]]
    face = connected_face(uv, on, img.shape)
    np.testing.assert_array_equal(face, on)


def _rectangle_points(length, width, yaw, n=4000, seed=0, keep=None):
    rng = np.random.default_rng(seed)
    p = (rng.random((n, 2)) - 0.5) * [length, width]
    if keep is not None:
        p = p[keep(p)]
    c, s = np.cos(yaw), np.sin(yaw)
    xy = p @ np.array([[c, s], [-s, c]])
    return np.column_stack([xy, np.full(len(xy), 0.05)])


def _axis_error_deg(x: np.ndarray, yaw: float) -> float:
    a = abs(np.degrees(np.arctan2(x[1], x[0]) - yaw)) % 180.0
    return min(a, 180.0 - a)


@settings(max_examples=40, deadline=None)
@given(
    yaw=st.floats(-np.pi, np.pi),
    aspect=st.floats(1.1, 6.0),
    hint=st.floats(-np.pi, np.pi),
)
def test_the_long_side_of_any_rectangle_whatever_the_hint(yaw, aspect, hint):
    pts = _rectangle_points(0.1 * aspect, 0.1, yaw)
    x = outline_axes(pts, UP, np.array([np.cos(hint), np.sin(hint), 0.0]))
    assert abs(x @ UP) < 1e-9 and abs(np.linalg.norm(x) - 1.0) < 1e-9
    assert _axis_error_deg(x, yaw) < 2.0  # the trimmed box of 4000 random points


def test_a_face_seen_in_part_keeps_its_sides_where_the_principal_axis_does_not():
    # a 0.30 x 0.22 module seen with one quarter hidden (an arm over a corner): its first
    # principal axis runs diagonally across the L that is seen, 25 degrees off the sides
    yaw = 0.4
    pts = _rectangle_points(0.30, 0.22, yaw, keep=lambda p: (p[:, 0] < 0) | (p[:, 1] < 0))
    rel = pts - pts.mean(axis=0)
    w, V = np.linalg.eigh(rel.T @ rel)
    pca = V[:, -1]
    assert min(_axis_error_deg(pca, yaw), _axis_error_deg(pca, yaw + np.pi / 2)) > 15.0
    x = outline_axes(pts, UP, pca)
    assert min(_axis_error_deg(x, yaw), _axis_error_deg(x, yaw + np.pi / 2)) < 1.0


def test_a_mask_bleeding_onto_the_neighbour_gives_the_part_alone():
    """Two modules 0.30 x 0.22 m side by side, 4 cm apart, turned 37 degrees; the part's
    mask is its true mask plus the image-axis box around it (what a prototype mask cropped
    to its box looks like), which takes in a strip of the neighbour's top face."""
    K = CameraIntrinsics.d435(320, 240)
    T_cam = look_at_optical((0.0, 0.0, 0.9), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    yaw = np.radians(37.0)
    size = np.array([0.22, 0.30, 0.035])
    side = pose((0, 0, 0), (0, 0, yaw))[:3, :3] @ np.array([0.13, 0.0, 0.0])
    T_part = pose(side + [0.0, 0.0, 0.0275], (0, 0, yaw))
    T_next = pose(-side + [0.0, 0.0, 0.0275], (0, 0, yaw))
    part, nxt = Box(T_part, size / 2), Box(T_next, size / 2)
    floor = Box.aabb((-1, -1, -0.01), (1, 1, 0.01))
    depth = raycast_depth(K, T_cam, boxes=[part, nxt, floor])
    alone = raycast_depth(K, T_cam, boxes=[part])
    mask = (alone > 0) & (np.abs(alone - depth) < 1e-9)
    v, u = np.nonzero(mask)
    bled = np.zeros_like(mask)
    bled[v.min() : v.max() + 1, u.min() : u.max() + 1] = True
    assert (bled & ~mask).sum() > 0.3 * mask.sum()  # the box takes in the neighbour
    f = fuse_mask(bled, depth, K, T_cam)
    assert f is not None
    assert np.linalg.norm(f.centroid - T_part[:3, 3]) < 0.006
    assert orientation_error_deg(f.T_world_obj, T_part, size) < 2.0
    np.testing.assert_allclose(f.extent[:2], [0.30, 0.22], atol=0.012)
