"""`takeapart bench --only sweep`: trials per minute through both backends in one run."""

from __future__ import annotations

import importlib.util
import math

from takeapart.bench.sweep import figures, probe_trial


def test_probe_trial_is_pure():
    assert probe_trial(3) == probe_trial(3)
    assert probe_trial(3)["solved"] > 0


def test_sweep_figures_local_and_ray():
    figs = {f.name: f for f in figures(quick=True)}
    local = figs["sweep_trials_per_min_local"]
    assert local.unit == "trials/min" and math.isfinite(local.value) and local.value > 0
    if importlib.util.find_spec("ray") is None:
        assert set(figs) == {"sweep_trials_per_min_local"}
        return
    ray = figs["sweep_trials_per_min_ray"]
    assert ray.value > 0 and ray.baseline_value == local.value
    assert ray.ratio == ray.value / local.value
