"""The learning benchmark figures exist, are positive and carry their baselines."""

from __future__ import annotations

from takeapart.bench.learning import figures


def test_learning_figures() -> None:
    figs = {f.name: f for f in figures(quick=True)}
    assert set(figs) == {"tpgmm_reproduce_ms", "q_samples_per_s"}
    r = figs["tpgmm_reproduce_ms"]
    assert r.unit == "ms" and 0 < r.value < 50 and r.baseline_value and r.baseline_value > 0
    q = figs["q_samples_per_s"]
    assert q.unit == "1/s" and q.value > 1e4 and q.ratio is not None
