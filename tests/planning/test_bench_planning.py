"""The planning benchmark's fixed query set (the benchmark itself runs in `takeapart bench`)."""

from takeapart.bench.planning import benchmark_queries
from takeapart.world.cell import Cell


def test_query_set_is_fixed_and_large_enough():
    cell = Cell.load()
    a, dropped = benchmark_queries(cell)
    b, _ = benchmark_queries(cell)
    assert len(a) >= 30
    assert [q.name for q in a] == [q.name for q in b]
    assert {q.stage for q in a} == {"pick", "place"}
    assert {q.robot for q in a} == {"r1", "r2"}
    assert all(len(q.others) == 1 for q in a)
    assert len(a) + len(dropped) == 36
