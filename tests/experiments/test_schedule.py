"""The schedule metrics against hand-computed interval arithmetic."""

from __future__ import annotations

from dataclasses import dataclass

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from takeapart.experiments.schedule import schedule_metrics


@dataclass
class M:
    robot: str
    t_start: float
    t_end: float | None
    label: str = "m"
    stage: str = "pick"
    status: str = "done"


def test_idle_and_concurrent_by_hand() -> None:
    recs = [M("arm_a", 0, 4), M("arm_a", 3, 6), M("arm_b", 5, 9), M("third", 1, None)]
    out = schedule_metrics(recs, ["arm_a", "arm_b", "third"], 10.0)
    assert out["idle_s"] == pytest.approx({"arm_a": 4.0, "arm_b": 6.0, "third": 1.0})
    # >= 2 moving: [1, 6] (a and third) and [5, 9] (b and third) -> [1, 9]
    assert out["concurrent_motion_s"] == pytest.approx(8.0)
    assert [m["t_start"] for m in out["timeline"]["arm_a"]] == [0, 3]


@settings(max_examples=80, deadline=None)
@given(st.lists(st.tuples(st.sampled_from("ab"), st.integers(0, 40), st.integers(0, 10)),
                max_size=12))  # fmt: skip
def test_against_a_fine_grid(raw) -> None:
    recs = [M(r, float(a), float(a + d)) for r, a, d in raw]
    out = schedule_metrics(recs, ["a", "b"], 60.0)
    busy = {r: set() for r in "ab"}
    for m in recs:
        busy[m.robot] |= {k for k in range(int(m.t_start * 4), int(m.t_end * 4))}
    for r in "ab":
        assert out["idle_s"][r] == pytest.approx(60.0 - len(busy[r]) / 4)
    assert out["concurrent_motion_s"] == pytest.approx(len(busy["a"] & busy["b"]) / 4)


@dataclass
class P(M):
    q_path: list | None = None
    t_path: list | None = None


def test_a_motion_that_stands_still_is_not_motion() -> None:
    """Joints that stand still (planning, yielding) between t = 1 and 3 of a motion from 0 to 4
    at 1 s cycles: the robot moved 0-1 and 3-4; the other moved 0-4 throughout."""
    still = P("a", 0.0, 4.0, q_path=[[0.0], [0.1], [0.1], [0.1], [0.2]],
              t_path=[0.0, 1.0, 2.0, 3.0, 4.0])  # fmt: skip
    out = schedule_metrics([still, M("b", 0.0, 4.0)], ["a", "b"], 4.0)
    assert out["idle_s"] == pytest.approx({"a": 2.0, "b": 0.0})
    assert out["concurrent_motion_s"] == pytest.approx(2.0)
