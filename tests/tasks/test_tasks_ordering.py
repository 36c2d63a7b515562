"""Stage 4: the distance ordering against brute force and hand-worked numbers."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from takeapart.perception.detection import Detection
from takeapart.tasks.lookup import LookupRow, LookupTable
from takeapart.tasks.objects import build_tasks
from takeapart.tasks.ordering import (
    best_order,
    exact_order,
    heuristic_order,
    is_feasible,
    order_tasks,
)

VAC = "vacuum_gripper"


def pose(x: float, y: float, z: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def brute_force(start, pts, before):
    """Independent truth: the shortest feasible open path over all permutations."""
    best, best_len = None, np.inf
    for perm in itertools.permutations(range(len(pts))):
        seen: set[int] = set()
        ok = True
        for i in perm:
            if not before[i] <= seen:
                ok = False
                break
            seen.add(i)
        if not ok:
            continue
        length, prev = 0.0, np.asarray(start, dtype=float)
        for i in perm:
            length += float(np.linalg.norm(pts[i] - prev))
            prev = pts[i]
        if length < best_len:
            best, best_len = perm, length
    return best, best_len


def line(*xs):
    return np.array([[x, 0.0, 0.0] for x in xs])


def test_hand_worked_line():
    """From 0 through 3, 1, 2, -1: going to -1 first costs 1+2+1+1 = 5; the nearest-first
    order 1, 2, 3, -1 costs 1+1+1+4 = 7."""
    pts = line(3, 1, 2, -1)
    order, length = exact_order(np.zeros(3), pts)
    assert order == [3, 1, 2, 0]
    assert length == pytest.approx(5.0)


def test_hand_worked_precedence():
    """b at x=1 must follow a at x=5: 5 + 4 = 9 instead of 1 + 4 = 5."""
    pts = line(5, 1)
    order, length = exact_order(np.zeros(3), pts, [frozenset(), frozenset({0})])
    assert order == [0, 1] and length == pytest.approx(9.0)
    order, length = exact_order(np.zeros(3), pts)
    assert order == [1, 0] and length == pytest.approx(5.0)


def test_empty_and_single():
    assert exact_order(np.zeros(3), np.zeros((0, 3))) == ([], 0.0)
    assert heuristic_order(np.zeros(3), np.zeros((0, 3))) == ([], 0.0)
    assert exact_order(np.zeros(3), line(2))[1] == pytest.approx(2.0)


def test_bad_constraints():
    with pytest.raises(ValueError):
        exact_order(np.zeros(3), line(1, 2), [frozenset({0}), frozenset()])
    with pytest.raises(ValueError, match="cycle"):
        exact_order(np.zeros(3), line(1, 2), [frozenset({1}), frozenset({0})])
    with pytest.raises(ValueError, match="cycle"):
        heuristic_order(np.zeros(3), line(1, 2), [frozenset({1}), frozenset({0})])


@st.composite
def instances(draw, max_n=6):
    n = draw(st.integers(1, max_n))
    coords = draw(
        st.lists(st.floats(-1, 1, allow_nan=False), min_size=3 * n + 3, max_size=3 * n + 3)
    )
    arr = np.array(coords).reshape(-1, 3)
    # precedence: a random DAG (edges from earlier to later in a random permutation)
    perm = draw(st.permutations(list(range(n))))
    before = []
    for i in range(n):
        rank = perm.index(i)
        earlier = [perm[k] for k in range(rank)]
        chosen = draw(st.lists(st.sampled_from(earlier), unique=True)) if earlier else []
        before.append(frozenset(chosen))
    return arr[0], arr[1:], before


@settings(max_examples=80, deadline=None)
@given(instances())
def test_exact_matches_brute_force(inst):
    start, pts, before = inst
    order, length = exact_order(start, pts, before)
    _, truth = brute_force(start, pts, before)
    assert sorted(order) == list(range(len(pts)))
    assert is_feasible(order, before)
    assert length == pytest.approx(truth, abs=1e-9)
    prev, total = start, 0.0
    for i in order:
        total += float(np.linalg.norm(pts[i] - prev))
        prev = pts[i]
    assert total == pytest.approx(length, abs=1e-9)


@settings(max_examples=40, deadline=None)
@given(instances(max_n=7))
def test_heuristic_is_feasible_and_never_beats_the_optimum(inst):
    start, pts, before = inst
    order, length = heuristic_order(start, pts, before)
    _, truth = brute_force(start, pts, before)
    assert sorted(order) == list(range(len(pts)))
    assert is_feasible(order, before)
    assert length >= truth - 1e-9
    assert length <= 1.5 * truth + 1e-9  # loose: 2-opt + relocation on at most 7 points


def test_heuristic_beyond_exact_max_is_optimal_on_a_line():
    xs = [0.7, -0.3, 0.1, 0.5, -0.1, 0.3, 0.9, 1.1, -0.5, 0.2, 0.6, 1.3]
    pts = line(*xs)
    order, length = best_order(np.zeros(3), pts, exact_max=8)  # 12 > 8: heuristic
    # optimal: go left to -0.5 first (visiting -0.1, -0.3 on the way or not), then sweep
    # right: 0.5 + 1.8 = 2.3; going right first costs 1.3 + 1.8 = 3.1
    assert length == pytest.approx(0.5 + 1.8)
    assert xs[order[-1]] == 1.3
    k = [xs[i] for i in order].index(-0.5)
    after = [xs[i] for i in order[k:]]
    assert after == sorted(after)


def test_heuristic_random_large_level_is_close_to_exact(rng):
    for _ in range(3):
        pts = rng.uniform(-1, 1, size=(9, 3))
        start = rng.uniform(-1, 1, size=3)
        _, exact = exact_order(start, pts)
        _, heur = heuristic_order(start, pts)
        assert exact - 1e-9 <= heur <= 1.25 * exact


def test_order_tasks_keeps_levels_and_in_level_precedence():
    table = LookupTable(
        (
            LookupRow("a", 1, VAC),
            LookupRow("b", 1, VAC, after=("a",)),
            LookupRow("c", 2, VAC),
        )
    )
    dets = [
        Detection("c", pose(0.1, 0)),  # nearest, but priority 2
        Detection("b", pose(1.0, 0)),
        Detection("a", pose(5.0, 0)),
    ]
    tasks = build_tasks(dets, table).tasks
    out = order_tasks(tasks, np.zeros(3), table)
    assert [t.label for t, _ in out] == ["a", "b", "c"]
    assert [c for _, c in out] == pytest.approx([5.0, 4.0, 0.9])
