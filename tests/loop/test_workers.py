"""The cooperative scheduler of the concurrent loop: hand-made workers on a counting clock,
against the semantics of `ReactiveExecutor.run(until, max_time)` worked by hand."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from takeapart.loop_workers import CooperativeTasks


class Clock:
    def __init__(self, dt: float = 1.0):
        self.t, self.dt, self.steps = 0.0, dt, 0

    def step(self) -> None:
        self.t += self.dt
        self.steps += 1


def test_two_workers_interleave_on_one_clock() -> None:
    clock = Clock()
    sched = CooperativeTasks(clock.step, lambda: clock.t)
    log: list[tuple[float, str]] = []

    def worker(name: str, waits: list[float]):
        def body():
            for w in waits:
                log.append((clock.t, f"{name} waits {w}"))
                sched.wait(lambda: False, w)
            log.append((clock.t, f"{name} ends"))
            return name.upper()

        return body

    sched.start("a", worker("a", [3.0, 1.0]))
    sched.start("b", worker("b", [2.0]))
    assert sched.active == ("a", "b")
    assert sched.advance() == [("b", "B")]  # b's 2 s are up first
    assert clock.t == 2.0
    assert sched.advance() == [("a", "A")]  # a: 3 s, then 1 s more
    assert clock.t == 4.0 and clock.steps == 4
    assert log == [(0.0, "a waits 3.0"), (0.0, "b waits 2.0"), (2.0, "b ends"),
                   (3.0, "a waits 1.0"), (4.0, "a ends")]  # fmt: skip
    assert sched.advance() == [] and sched.active == ()


def test_a_wait_ends_before_a_step_once_its_condition_holds() -> None:
    clock = Clock()
    sched = CooperativeTasks(clock.step, lambda: clock.t)
    seen = []

    def body():
        sched.wait(lambda: clock.t >= 5.0, 100.0)
        seen.append(clock.t)
        sched.wait(lambda: True, 100.0)  # holds at once: no step
        seen.append(clock.t)

    sched.start("w", body)
    sched.advance()
    assert seen == [5.0, 5.0] and clock.steps == 5


def test_outside_a_worker_a_wait_steps_the_clock_itself() -> None:
    clock = Clock(0.5)
    sched = CooperativeTasks(clock.step, lambda: clock.t)
    sched.wait(lambda: False, 2.0)
    assert clock.t == 2.0 and clock.steps == 4


def test_a_worker_s_error_is_raised_in_the_scheduler_and_it_goes_on() -> None:
    clock = Clock()
    sched = CooperativeTasks(clock.step, lambda: clock.t)

    def bad():
        sched.wait(lambda: False, 1.0)
        raise ValueError("the worker's own error")

    sched.start("bad", bad)
    with pytest.raises(ValueError, match="the worker's own error"):
        sched.advance()
    assert sched.active == ()
    sched.start("bad", lambda: 7)  # the name is free again
    assert sched.advance() == [("bad", 7)]


def test_a_name_runs_once_at_a_time() -> None:
    clock = Clock()
    sched = CooperativeTasks(clock.step, lambda: clock.t)
    sched.start("r", lambda: sched.wait(lambda: False, 5.0))
    with pytest.raises(RuntimeError, match="still running"):
        sched.start("r", lambda: None)
    sched.advance()


@settings(max_examples=40, deadline=None)
@given(st.lists(st.lists(st.integers(0, 6), min_size=0, max_size=4), min_size=1, max_size=4))
def test_every_worker_ends_when_its_waits_add_up(plans) -> None:
    """Worker i waits plans[i][0], then plans[i][1], ... whole steps: it ends at the sum, and
    only one thread runs at a time (the shared counter is never seen by two at once)."""
    clock = Clock()
    sched = CooperativeTasks(clock.step, lambda: clock.t)
    ended: dict[str, float] = {}
    running = [0]

    def make(name, waits):
        def body():
            for w in waits:
                running[0] += 1
                assert running[0] == 1
                running[0] -= 1
                sched.wait(lambda: False, float(w))
            ended[name] = clock.t

        return body

    for i, waits in enumerate(plans):
        sched.start(f"w{i}", make(f"w{i}", waits))
    while sched.active:
        sched.advance()
    assert ended == {f"w{i}": float(sum(w)) for i, w in enumerate(plans)}
    assert clock.t == max(float(sum(w)) for w in plans)
