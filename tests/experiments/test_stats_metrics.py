"""Welch's t-test, the summaries and the trajectory metrics, worked by hand."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from takeapart.experiments.compare import aggregate
from takeapart.experiments.metrics import (
    band,
    condition_numbers,
    deviation_profile,
    resample,
    tcp_path_length,
)
from takeapart.experiments.stats import summary, welch
from takeapart.world.cell import Cell


def test_welch_by_hand():
    a = [48.0, 50.0, 52.0]  # mean 50, var 4
    b = [17.0, 18.0, 19.0]  # mean 18, var 1
    t = (50 - 18) / math.sqrt(4 / 3 + 1 / 3)
    df = (4 / 3 + 1 / 3) ** 2 / ((4 / 3) ** 2 / 2 + (1 / 3) ** 2 / 2)
    w = welch(a, b)
    assert w["t"] == pytest.approx(t)
    assert w["df"] == pytest.approx(df)
    assert 0 < w["p"] < 1e-3
    assert welch(b, a)["t"] == pytest.approx(-t)  # the sign: default minus informed
    # the same as scipy's Welch test
    from scipy import stats

    ref = stats.ttest_ind(a, b, equal_var=False)
    assert w["t"] == pytest.approx(ref.statistic) and w["p"] == pytest.approx(ref.pvalue)


def test_welch_undefined_cases():
    assert welch([1.0], [2.0, 3.0])["t"] is None
    assert welch([1.0, 1.0], [2.0, 2.0])["p"] is None


def test_summary_uses_the_sample_std_and_skips_missing():
    s = summary([1.0, 2.0, None, 3.0, float("nan")])
    assert s["mean"] == 2.0 and s["std"] == pytest.approx(1.0) and s["n"] == 3
    assert summary([])["mean"] is None


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(0, 10), min_size=2, max_size=30), st.floats(0.1, 5))
def test_deviation_of_a_shifted_copy_is_the_shift(times, shift):
    t = np.cumsum(np.asarray(times) + 0.01)
    P = np.stack([np.sin(t), np.cos(t), t], axis=1)
    d = deviation_profile(t, P + [0.0, 0.0, shift], t * 3.0 + 1.0, P)
    # normalised time: the same shape at another pace deviates only by the shift
    np.testing.assert_allclose(d, shift, atol=1e-9)


def test_resample_and_band():
    X = resample(np.array([0.0, 2.0]), np.array([[0.0], [4.0]]), 5)
    np.testing.assert_allclose(X[:, 0], [0, 1, 2, 3, 4])
    b = band([np.zeros(3), np.full(3, 2.0)])
    assert b["mean"] == [1.0, 1.0, 1.0] and b["std"] == [1.0, 1.0, 1.0]


def test_condition_number_and_path_length_on_the_ur10e():
    cell = Cell.load()
    r = cell.robot("r1")
    q = r.observation.copy()
    sing = q.copy()
    sing[4] = 0.0  # wrist 2 at zero: wrists 1 and 3 aligned, a singular configuration
    c = condition_numbers(r, np.array([q, sing]))
    assert c[0] < 1e4 and c[1] > 1e10
    # a pan of joint 1 moves the TCP on a circle about the base axis: length r * angle
    Q = np.linspace(q, q + [0.5, 0, 0, 0, 0, 0], 400)
    tcp = r.kinematics.fk(q)[:3, 3] - r.T_world_base[:3, 3]
    radius = np.linalg.norm(tcp[:2])
    assert tcp_path_length(r, Q) == pytest.approx(0.5 * radius, rel=1e-4)


def test_aggregate_pairs_planners_and_collects_failures():
    trials = []
    for p, base in (("default", 40.0), ("gmm", 20.0)):
        for i in range(3):
            trials.append({
                "planner": p, "trial": i, "makespan_s": base + i, "path_length_m": base / 2,
                "swept_volume_r1_m3": 0.1, "swept_volume_r2_m3": 0.2, "overlap_m3": 0.01,
                "collisions": 0, "min_separation_m": 0.1, "completed": 6,
                "planning_wall_s": 1.0, "wall_s": 10.0,
                "objects": [{"id": "cable_1", "label": "cable", "robot": "r1", "time_s": base,
                             "path_length_m": 1.0, "status": "done"}],
                "failed": [] if i else [{"id": "busbar_1", "reason": "no path"}],
            })
    trials.append({"planner": "gmm", "trial": 3, "error": "RuntimeError: boom"})
    agg = aggregate(3, 4, 0, trials)
    m = agg["planners"]["default"]["metrics"]["makespan_s"]
    assert m["mean"] == 41.0 and m["values"] == [40.0, 41.0, 42.0]
    assert agg["planners"]["default"]["makespan_s"] == m  # DESIGN.md: name -> metric -> stats
    assert agg["welch"]["makespan_s"]["t"] > 0
    assert agg["welch"]["path_length_m"]["t"] is None  # both constant
    assert {"trial": 3, "id": "trial", "reason": "RuntimeError: boom"} in agg["failed"]["gmm"]
    assert {"trial": 0, "id": "busbar_1", "reason": "no path"} in agg["failed"]["default"]
    assert agg["objects"]["gmm"]["cable_1"]["time_s"]["mean"] == 20.0
    assert agg["paper"]["path_length_m"]["default"] == "48.8 ± 2.7"
