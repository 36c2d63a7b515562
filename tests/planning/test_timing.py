"""Time parameterisation: limits hold at every controller sample, the trajectory follows the
path, the fallbacks work."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from takeapart.planning.timing import (
    CONTROLLER_RATE_HZ,
    densify_joint,
    time_parameterise,
)
from takeapart.robots.ur_params import UR10E

V, A = UR10E.velocity_limits, UR10E.acceleration_limits


def _check_limits(tr):
    assert np.all(np.abs(tr.qd) <= V * (1 + 1e-9))
    assert np.all(np.abs(tr.qdd) <= A * (1 + 1e-9))
    dt = np.diff(tr.t)
    assert np.allclose(dt[:-1], 1.0 / CONTROLLER_RATE_HZ)
    assert 0 < dt[-1] <= 1.0 / CONTROLLER_RATE_HZ + 1e-12
    # finite differences agree: the sampled positions do not outrun the limits either
    fd = np.diff(tr.q, axis=0) / dt[:, None]
    assert np.all(np.abs(fd) <= V * (1 + 1e-6))
    np.testing.assert_allclose(tr.qd[0], 0.0, atol=1e-9)
    np.testing.assert_allclose(tr.qd[-1], 0.0, atol=1e-6)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_limits_at_every_sample(seed):
    rng = np.random.default_rng(seed)
    path = np.cumsum(rng.normal(0.0, 0.8, (5, 6)), axis=0)
    tr = time_parameterise(path, V, A)
    _check_limits(tr)
    np.testing.assert_allclose(tr.q[0], path[0], atol=1e-9)
    np.testing.assert_allclose(tr.q[-1], path[-1], atol=1e-6)
    # a joint that must travel d at v_max takes at least d / v_max
    assert tr.duration_s >= np.max(np.abs(np.diff(path, axis=0)).sum(axis=0) / V) - 1e-6


def test_straight_segment_and_single_point():
    path = np.array([[0.0] * 6, [1.0, -0.5, 0.3, 0.0, 0.2, -1.0]])
    tr = time_parameterise(path, V, A)
    _check_limits(tr)
    # a straight joint-space segment stays on the segment
    u = (tr.q - path[0]) @ (path[1] - path[0]) / np.sum((path[1] - path[0]) ** 2)
    np.testing.assert_allclose(tr.q, path[0] + u[:, None] * (path[1] - path[0]), atol=1e-9)
    one = time_parameterise(path[:1], V, A)
    assert one.duration_s == 0.0


def test_fallbacks_when_the_spline_leaves_the_path():
    path = np.array([[0.0] * 6, [1.5, 0, 0, 0, 0, 0], [1.5, 1.5, 0, 0, 0, 0]])

    def on_polyline(q):  # accept only samples within 1 mrad of the two segments
        d1 = np.abs(q[:, 1])  # first segment: joint 2 == 0
        d2 = np.abs(q[:, 0] - 1.5)  # second: joint 1 == 1.5
        return bool(np.all(np.minimum(d1, d2) < 1e-3))

    tr = time_parameterise(path, V, A, check=on_polyline)
    assert tr.geometry in ("spline-densified", "polyline-stops")
    _check_limits(tr)
    # a check that refuses every sample (a state re-check stricter than the planner's edge
    # certificate) still gets the polyline, whose samples lie on the certified segments
    stops = time_parameterise(path, V, A, check=lambda q: False)
    assert stops.geometry == "polyline-stops"
    _check_limits(stops)
    on_first = np.abs(stops.q[:, 1]) < 1e-9
    on_second = np.abs(stops.q[:, 0] - 1.5) < 1e-9
    assert np.all(on_first | on_second)
    assert np.all(stops.q[:, 2:] == 0.0)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(2, 7))
def test_polyline_samples_stay_on_the_segments(seed, n):
    """The last-resort geometry: every controller sample on the polyline (to 1e-7 rad), as
    the planner certified it, whatever the corners."""
    rng = np.random.default_rng(seed)
    path = np.cumsum(rng.normal(0.0, 0.6, (n, 6)), axis=0)
    tr = time_parameterise(path, V, A, check=lambda q: False)
    assert tr.geometry == "polyline-stops"
    _check_limits(tr)
    for x in tr.q:
        rel = x - path[:-1]
        d = np.diff(path, axis=0)
        u = np.clip(np.sum(rel * d, axis=1) / np.sum(d * d, axis=1), 0.0, 1.0)
        assert np.min(np.linalg.norm(rel - u[:, None] * d, axis=1)) < 1e-7


def test_densify_joint():
    path = np.array([[0.0] * 6, [1.0] + [0.0] * 5])
    d = densify_joint(path, 0.3)
    assert len(d) == 5 and np.allclose(np.diff(d[:, 0]), 0.25)


_LAZY_SCRIPT = """
import hashlib, json, os, sys
import numpy as np
if sys.argv[1] == "eager":
    import matplotlib.pyplot  # noqa: F401
if sys.argv[1] == "package":
    import matplotlib  # noqa: F401
from takeapart.planning.timing import time_parameterise
from takeapart.robots.ur_params import UR10E
path = np.array([[0, 0, 0, 0, 0, 0], [0.5, -0.3, 0.4, 0.1, 0.2, -0.1],
                 [1.0, 0.1, 0.2, 0.3, -0.2, 0.4]])
tr = time_parameterise(path, UR10E.velocity_limits, UR10E.acceleration_limits)
loaded = sorted(m for m in ("matplotlib", "matplotlib.pyplot") if m in sys.modules)
import matplotlib.pyplot as plt
import toppra.algorithm.algorithm as talg
fig = plt.figure()
fig.add_subplot().plot([0, 1], [1, 0])
fig.savefig(sys.argv[2])
print(json.dumps({
    "pyplot_loaded_by_timing": loaded,
    "digest": hashlib.sha256(tr.t.tobytes() + tr.q.tobytes() + tr.qd.tobytes()
                             + tr.qdd.tobytes()).hexdigest(),
    "toppra_plt_is_pyplot": talg.plt.figure is plt.figure,
    "pyplot_is_a_real_module": type(sys.modules["matplotlib.pyplot"]).__name__ == "module",
}))
sys.stdout.flush()
os._exit(0)
"""


def test_toppra_is_imported_without_pyplot_and_times_the_same(tmp_path) -> None:
    # toppra's import of matplotlib.pyplot is deferred (planning.timing._toppra): the same
    # trajectory bit for bit as with matplotlib (or pyplot) loaded first, neither loaded until
    # someone uses it, then the real modules for everyone, toppra's plotting helpers included
    import json
    import subprocess
    import sys

    out = {}
    for mode in ("deferred", "package", "eager"):
        png = tmp_path / f"{mode}.png"
        res = subprocess.run([sys.executable, "-c", _LAZY_SCRIPT, mode, str(png)],
                             capture_output=True, text=True, timeout=300, check=True)
        out[mode] = json.loads(res.stdout.strip().splitlines()[-1])
        assert png.stat().st_size > 1000
    assert out["deferred"]["pyplot_loaded_by_timing"] == []
    assert out["package"]["pyplot_loaded_by_timing"] == ["matplotlib"]
    assert out["eager"]["pyplot_loaded_by_timing"] == ["matplotlib", "matplotlib.pyplot"]
    assert out["deferred"]["digest"] == out["package"]["digest"] == out["eager"]["digest"]
    for mode in out:
        assert out[mode]["toppra_plt_is_pyplot"] and out[mode]["pyplot_is_a_real_module"]
