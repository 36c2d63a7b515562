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


def test_map_runs_over_the_whole_curve_and_the_loops_threshold_is_reported_beside():
    """Exact depth: the `operating_point` figures equal those of the detector and the screw
    pass run as the loop runs them (conf 0.25, no weak candidates), computed here on their
    own; the whole curve's AP (conf 0.001, weak screws ranked) is never below them."""
    from takeapart.perception.dataset import CLASS_ID, CLASSES
    from takeapart.perception.detector import YoloSegDetector
    from takeapart.perception.evaluate import EVAL_CONF, OPERATING_CONF, generate_test_images
    from takeapart.perception.metrics import GroundTruth, Prediction, evaluate_map, mask_to_box
    from takeapart.perception.screw_pass import find_screws

    r = evaluate_detector(count=2, seed=778, repeats=1)
    assert r["eval_conf"] == EVAL_CONF < OPERATING_CONF == r["operating_point"]["conf"]
    det = YoloSegDetector()
    assert det.conf == OPERATING_CONF
    pairs = []
    for g in generate_test_images(2, 778):
        preds = det.detect(g.rgb)
        preds = preds + find_screws(preds, g.depth, g.intrinsics, CLASS_ID["screw"], rgb=g.rgb)
        gts = [GroundTruth(CLASS_ID[i["label"]], mask_to_box(m), m)
               for i, m in zip(g.meta["instances"], g.instance_masks(), strict=True)]  # fmt: skip
        pairs.append(([Prediction(p.class_id, p.score, p.box, p.mask) for p in preds], gts))
    alone = evaluate_map(pairs, "mask", CLASSES)
    assert r["operating_point"]["mask_map50"] == pytest.approx(alone["map50"], abs=1e-12)
    for c in CLASSES:
        op = r["operating_point"]["per_class_mask_ap50"][c]
        assert op == pytest.approx(alone["per_class"].get(c, {}).get("ap50"), abs=1e-12)
        if op is not None:
            assert r["per_class"][c]["mask_ap50"] >= op - 1e-12
    assert r["mask_map50"] >= r["operating_point"]["mask_map50"] - 1e-12
