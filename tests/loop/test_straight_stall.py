"""A straight motion held and resumed over and over at one place ends like one held at a
stretch (`LoopMotions._held_too_long`), on a hand-made clock."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from takeapart.loop_motion import STALL_RAD, STALL_S, STRAIGHT_HOLD_S, LoopMotions


def _loop(q):
    rt = SimpleNamespace(state="executing", avoid_since=0.0, controller=SimpleNamespace(q=q))
    lp = LoopMotions()
    lp.ex = SimpleNamespace(t=0.0, robots={"a": rt})
    return lp, rt


def test_held_at_a_stretch_or_stalled_but_not_while_it_closes_in():
    end = np.zeros(6)
    lp, rt = _loop(np.full(6, 0.5))
    progress = {"end": end, "d": np.inf, "t": 0.0}
    # moving towards the end: never held, however long it takes
    for k in range(200):
        lp.ex.t = 0.1 * k
        rt.controller.q = np.full(6, 0.5 - 0.002 * k)
        assert not lp._held_too_long("a", progress)
    # held and resumed every second, a few millimetres each way: stalled after STALL_S
    t0, q0 = lp.ex.t, rt.controller.q.copy()
    stalled = None
    for k in range(1, 200):
        lp.ex.t = t0 + 0.1 * k
        rt.state = "holding" if k % 10 < 5 else "executing"
        rt.avoid_since = t0 + 0.1 * (k - k % 10)
        rt.controller.q = q0 + (0.3 * STALL_RAD if k % 2 else -0.3 * STALL_RAD)
        if lp._held_too_long("a", progress):
            stalled = lp.ex.t - t0
            break
    assert stalled is not None and STALL_S - 0.2 <= stalled <= STALL_S + 0.2
    # held at a stretch: after STRAIGHT_HOLD_S, whatever the progress
    lp2, rt2 = _loop(np.full(6, 0.5))
    p2 = {"end": end, "d": np.inf, "t": 0.0}
    rt2.state, rt2.avoid_since = "holding", 0.0
    lp2.ex.t = STRAIGHT_HOLD_S - 0.01
    assert not lp2._held_too_long("a", p2)
    lp2.ex.t = STRAIGHT_HOLD_S + 0.01
    assert lp2._held_too_long("a", p2)
