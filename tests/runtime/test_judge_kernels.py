"""The judge's compiled box gaps against the closed form, worked in numpy."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from takeapart.sim.judge_kernels import block_gaps, body_gaps, row_gaps


def _gaps(lo_a, hi_a, lo_b, hi_b):
    g = np.maximum(np.maximum(lo_b[None] - hi_a[:, None], lo_a[:, None] - hi_b[None]), 0.0)
    return np.sqrt((g * g).sum(axis=2))


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 100_000), n_bodies=st.integers(1, 6))
def test_box_gaps_match_the_closed_form(seed, n_bodies):
    rng = np.random.default_rng(seed)
    sizes = rng.integers(1, 5, n_bodies)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.intp)
    n = int(sizes.sum())
    lo = rng.uniform(-1, 1, (n, 3))
    hi = lo + rng.uniform(0, 0.5, (n, 3))
    full = _gaps(lo, hi, lo, hi)
    body = body_gaps(lo, hi, starts, n)
    for i in range(n_bodies):
        for j in range(n_bodies):
            if i == j:
                assert body[i, j] == 0.0
                continue
            a = slice(starts[i], starts[i] + sizes[i])
            b = slice(starts[j], starts[j] + sizes[j])
            assert abs(body[i, j] - full[a, b].min()) <= 1e-12
    ra, rb = rng.integers(0, n, 7).astype(np.intp), rng.integers(0, n, 7).astype(np.intp)
    np.testing.assert_allclose(row_gaps(lo, hi, ra, rb), full[ra, rb], atol=1e-12)
    np.testing.assert_allclose(block_gaps(lo, hi, 0, n, 0, n), full, atol=1e-12)


def test_touching_and_apart_boxes_by_hand():
    lo = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 2.0, 0.0]])
    hi = lo + 1.0
    # the first two share a face; the third lies 1 m beyond the second in y (they meet in x)
    np.testing.assert_allclose(row_gaps(lo, hi, np.array([0, 1]), np.array([1, 2])),
                               [0.0, 1.0], atol=0)  # fmt: skip
    np.testing.assert_allclose(block_gaps(lo, hi, 0, 1, 2, 3), [[np.sqrt(2.0)]])
