"""`takeapart detector eval` end to end on two generated images: the report's figures hold
together (counts, ranges, the whole-view subset), and its text names them."""

from __future__ import annotations

import pytest

from takeapart.perception.evaluate import evaluate_detector, format_report
from takeapart.sim.depth_noise import DepthNoise


@pytest.fixture(scope="module")
def report():
    return evaluate_detector(count=2, seed=777, repeats=1, depth_noise=DepthNoise.d435())


def test_the_report_holds_together(report):
    r = report
    assert r["images"] == 2 and r["generated"] == 2 and r["seed"] == 777
    assert r["precision"] == "float32" and r["letterbox"] == "square" and r["imgsz"] == 320
    assert sum(v["instances"] for v in r["per_class"].values()) == r["instances"]
    assert r["localised"] + r["not_localised"] == r["instances"]
    assert 0 < r["whole_views"] <= r["localised"]
    for k in ("box_map50", "mask_map50", "box_map50_95", "mask_map50_95"):
        assert 0.0 <= r[k] <= 1.0
    assert r["box_map50_95"] <= r["box_map50"]
    assert 0 < r["centroid_error_mm_median"] <= r["centroid_error_mm_p90"]
    assert 0 < r["centroid_error_mm_median_whole"] <= r["centroid_error_mm_p90_whole"]
    assert r["noisy_centroid_error_mm_p90_whole"] is not None
    assert r["inference_ms_320"] > 0 and r["inference_ms_640"] > 0


def test_the_text_names_the_figures(report):
    text = format_report(report)
    assert "float32" in text and "square letterbox" in text
    assert f"the {report['whole_views']} views not cut off" in text
    assert "d435 depth noise" in text
