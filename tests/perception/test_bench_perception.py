"""`takeapart bench --only perception`: one figure per way of running the detector, each
against float32 square at the same input size from the same run."""

from __future__ import annotations

import pytest

from takeapart.bench.perception import OPTIONS, figures
from takeapart.perception.detector import shipped_model_path


@pytest.mark.skipif(not shipped_model_path("int8").exists(), reason="no shipped int8 model")
def test_every_option_is_timed_against_the_float_square_of_its_size():
    figs = {f.name: f for f in figures(quick=True)}
    assert len(figs) == 2 * len(OPTIONS) == 16
    for kind in ("detect", "network"):
        for size in (320, 640):
            base = figs[f"{kind}_ms_float32_square_{size}"]
            assert base.baseline is None and base.value > 0
            for name in (f"float32_rect_{size}", f"int8_square_{size}", f"int8_rect_{size}"):
                f = figs[f"{kind}_ms_{name}"]
                assert f.baseline == base.name and f.baseline_value == base.value
                assert f.value > 0 and f.ratio == f.value / base.value
    # the whole detect call includes the network call it times
    for name, f in figs.items():
        if name.startswith("detect_"):
            assert f.value >= figs[name.replace("detect_", "network_")].value
