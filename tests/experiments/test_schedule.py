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
    assert [m["t_start"] for m in out["schedule"]["arm_a"]] == [0, 3]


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
