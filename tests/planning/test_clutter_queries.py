"""The cluttered query set: large enough, every kind, and on a handful of queries per kind the
properties it promises: the start valid, the reference path a valid solution (so the query is
solvable), and the straight joint path to every valid goal branch blocked."""

import numpy as np
import pytest

from takeapart.bench.clutter import KINDS, load_queries, quick_subset, scenes_for
from takeapart.bench.clutter_run import QUICK_N
from takeapart.planning import goals
from takeapart.planning.validity import FastValidity
from takeapart.world.cell import Cell


@pytest.fixture(scope="module")
def cell():
    return Cell.load()


@pytest.fixture(scope="module")
def queries():
    return load_queries()


def test_the_set_is_large_and_has_every_kind(queries):
    assert len(queries) >= 200
    assert len({q.name for q in queries}) == len(queries)
    assert {q.kind for q in queries} == set(KINDS)
    quick = quick_subset(queries, QUICK_N)
    assert len(quick) >= 50 and {q.kind for q in quick} == set(KINDS)
    assert {q.robot for q in queries} == {"r1", "r2"}
    assert {q.stage for q in queries} == {"pick", "place"}


def _sample(queries, per_kind=2):
    out = []
    for k in KINDS:
        out += [q for q in queries if q.kind == k][:per_kind]
    return out


def test_queries_are_solvable_and_blocked_for_the_straight_path(cell, queries):
    for q in _sample(queries):
        sc = scenes_for(cell, q)
        v = FastValidity(sc.fast)
        r = cell.robot(q.robot)
        assert v.is_valid(q.q_start), q.name
        # solvable: the stored reference path is a valid path from the start to the goal pose
        path = q.reference_path
        assert len(path) >= 2, q.name
        np.testing.assert_allclose(path[0], q.q_start, atol=1e-9)
        assert v.check_path(path)[0], q.name
        np.testing.assert_allclose(r.kinematics.fk(path[-1]), q.T_goal, atol=1e-4)
        # blocked: the straight joint path to every valid IK branch of the goal is invalid
        b = goals.branches(r, v, q.T_goal, q.q_start)
        assert b.valid.any()
        assert not any(v.check_edge(q.q_start, g) for g in b.q[b.valid]), q.name


def test_the_shipped_set_is_what_the_seeded_generator_makes(queries):
    from takeapart.bench.clutter import generate

    fresh = generate(3, 17)
    for a, b in zip(fresh, queries[:3], strict=True):
        assert a.name == b.name
        np.testing.assert_allclose(a.q_start, b.q_start, atol=1e-12)
        np.testing.assert_allclose(a.T_goal, b.T_goal, atol=1e-12)
        assert [x.name for x in a.boxes] == [x.name for x in b.boxes]
        for x, y in zip(a.boxes, b.boxes, strict=True):
            np.testing.assert_allclose(x.T_world_box, y.T_world_box, atol=1e-12)
            np.testing.assert_allclose(x.size, y.size, atol=1e-12)
