"""The numpy YOLO-seg decoding: its pieces on hand-made cases, and the whole detector against
ultralytics' own predictions on shipped images.

The reference predictions (tests/perception/fixtures/detector_reference.json) were made by
ultralytics with the PyTorch weights the shipped ONNX model was exported from
(`takeapart.perception.training.reference_predictions`, run by scripts/train_detector.sh in
the training venv), since the default test run has no torch.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from tests.perception.reference_check import REFERENCE, assert_agrees_with_reference, load_reference

from takeapart.perception.detector import (
    LetterboxInfo,
    YoloSegDetector,
    _resize_taps,
    box_iou,
    default_model_path,
    letterbox,
    nms,
    resize_bilinear,
)
from takeapart.perception.metrics import (
    GroundTruth,
    Prediction,
    average_precision,
    evaluate_map,
    match_predictions,
)


def test_letterbox_and_its_inverse():
    img = np.zeros((480, 640, 3), np.uint8)
    out, info = letterbox(img, 320)
    assert out.shape == (320, 320, 3)
    assert info.new_unpad == (320, 240) and info.pad == (0, 40)
    assert (out[:40] == 114).all() and (out[280:] == 114).all() and (out[40:280] == 0).all()
    boxes = np.array([[10.0, 20.0, 300.0, 400.0]])
    np.testing.assert_allclose(info.to_original(info.to_input(boxes)), boxes)
    # odd padding goes as ultralytics puts it: round(d - 0.1) on the top side
    _, info2 = letterbox(np.zeros((100, 321, 3), np.uint8), 64)
    assert info2.new_unpad == (64, 20) and info2.pad == (0, 22)


def test_letterbox_padded_to_the_stride_only():
    img = np.zeros((480, 640, 3), np.uint8)
    out, info = letterbox(img, 320, stride=32)
    assert out.shape == (256, 320, 3)  # 240 rows of image, 8 of grey above and below
    assert info.new_unpad == (320, 240) and info.pad == (0, 8)
    out, info = letterbox(img, 640, stride=32)
    assert out.shape == (480, 640, 3) and info.pad == (0, 0)
    boxes = np.array([[10.0, 20.0, 300.0, 400.0]])
    np.testing.assert_allclose(info.to_original(info.to_input(boxes)), boxes)
    _, info2 = letterbox(np.zeros((100, 321, 3), np.uint8), 64, stride=32)
    assert info2.input_shape == (32, 64) and info2.pad == (0, 6)


def test_resize_bilinear_halves_by_averaging():
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (6, 8, 3)).astype(np.uint8)
    out = resize_bilinear(img, (4, 3))
    blocks = img.reshape(3, 2, 4, 2, 3).astype(float).mean(axis=(1, 3))
    np.testing.assert_array_equal(out, np.floor(blocks + 0.5).astype(np.uint8))


@settings(max_examples=40, deadline=None)
@given(h=st.integers(1, 40), w=st.integers(1, 40), seed=st.integers(0, 2**32 - 1))
def test_halving_fast_path_is_the_taps_exactly(h, w, seed):
    """The 2x2-sum path that `resize_bilinear` takes for an exact half gives the very bytes
    of the general two-pass taps (so the loop's detections do not change by a bit)."""
    img = np.random.default_rng(seed).integers(0, 256, (2 * h, 2 * w, 3)).astype(np.uint8)
    np.testing.assert_array_equal(resize_bilinear(img, (w, h)), _resize_taps(img, (w, h)))


def test_nms_hand_case():
    boxes = np.array([[0, 0, 10, 10], [1, 1, 11, 11], [20, 20, 30, 30], [0, 0, 10, 9]], float)
    scores = np.array([0.9, 0.8, 0.7, 0.95])
    # box 3 (0.95) suppresses 0 (IoU 0.9) and, at IoU 0.5, box 1 (IoU 0.62 with box 3)
    assert nms(boxes, scores, 0.5).tolist() == [3, 2]
    assert nms(boxes, scores, 0.95).tolist() == [3, 0, 1, 2]
    assert box_iou(boxes[:1], boxes[2:3])[0, 0] == 0.0


def test_decode_synthetic_outputs():
    """Hand-made network outputs: two overlapping boxes of class 1 (one suppressed), one of
    class 0 under a low score, one of class 2 over the same place as class 1 (kept: NMS is
    per class); masks from one prototype that is 1 everywhere, cropped to the boxes."""
    det = YoloSegDetector.__new__(YoloSegDetector)
    det.conf, det.iou, det.max_det = 0.25, 0.7, 300
    nc, nm, A = 3, 32, 5
    preds = np.zeros((4 + nc + nm, A), np.float32)
    xywh = [(100, 100, 40, 20), (101, 100, 40, 20), (200, 50, 10, 10), (100, 100, 40, 20)]
    for a, b in enumerate(xywh):
        preds[:4, a] = b
    preds[4 + 1, 0], preds[4 + 1, 1] = 0.9, 0.8
    preds[4 + 0, 2] = 0.1
    preds[4 + 2, 3] = 0.6
    preds[4 + nc, :] = 1.0  # coefficient of prototype 0
    protos = np.zeros((nm, 80, 80), np.float32)
    protos[0] = 1.0
    boxes, scores, classes, coeffs = det.decode(preds, protos)
    assert classes.tolist() == [1, 2]
    np.testing.assert_allclose(boxes[0], [80, 90, 120, 110])
    info = LetterboxInfo((320, 320), (320, 320), (320, 320), (0, 0))
    masks = det.masks(coeffs, protos, info.to_original(boxes), info)
    assert masks.shape == (2, 320, 320)
    assert masks[0].sum() == 40 * 20 and masks[0][95, 100] and not masks[0][95, 130]


def test_average_precision_hand_worked():
    # two objects; predictions by score: hit, miss, hit ->
    # precision 1, 1/2, 2/3 at recall 1/2, 1/2, 1; envelope 1 up to recall 0.5, 2/3 beyond:
    # 51 of the 101 recall points at 1, 50 at 2/3
    assert average_precision(np.array([1, 0, 1], bool), 2) == pytest.approx((51 + 50 * 2 / 3) / 101)
    assert average_precision(np.array([], bool), 3) == 0.0
    assert average_precision(np.array([1, 1], bool), 2) == pytest.approx(1.0)


def test_map_hand_worked():
    gt_a = GroundTruth(0, np.array([0, 0, 10, 10.0]))
    gt_b = GroundTruth(0, np.array([20, 20, 30, 30.0]))
    gt_c = GroundTruth(1, np.array([40, 40, 50, 50.0]))
    preds = [
        Prediction(0, 0.9, np.array([0, 0, 10, 10.0])),  # IoU 1 with a
        Prediction(0, 0.8, np.array([60, 60, 70, 70.0])),  # nothing
        Prediction(0, 0.7, np.array([20, 20, 30, 32.0])),  # IoU 100/120 = 0.833 with b
        Prediction(1, 0.6, np.array([40, 40, 50, 60.0])),  # IoU 0.5 with c
    ]
    r = evaluate_map([(preds, [gt_a, gt_b, gt_c])], "box", ["a", "c"])
    ap_a50 = (51 + 50 * 2 / 3) / 101
    assert r["per_class"]["a"]["ap50"] == pytest.approx(ap_a50)
    assert r["per_class"]["c"]["ap50"] == pytest.approx(1.0)
    # class a: both hits count up to IoU 0.80, only the exact one from 0.85 (AP 1 * 51/101
    # ... with the miss ranked before it: precision 1 at recall 0.5, so 51/101)
    a_t = [ap_a50] * 7 + [51 / 101] * 3
    # class c: IoU exactly 0.5 counts at 0.5 only
    c_t = [1.0] + [0.0] * 9
    assert r["per_class"]["a"]["ap50_95"] == pytest.approx(np.mean(a_t))
    assert r["map50"] == pytest.approx((ap_a50 + 1.0) / 2)
    assert r["map50_95"] == pytest.approx((np.mean(a_t) + np.mean(c_t)) / 2)
    assert match_predictions(np.array([[0.6, 0.9], [0.95, 0.1]]), 0.5).tolist() == [True, True]


def test_mask_map_uses_pixels():
    m = np.zeros((20, 20), bool)
    m[:10, :10] = True
    half = np.zeros((20, 20), bool)
    half[:10, :5] = True
    box = np.array([0, 0, 10, 10.0])
    r = evaluate_map([([Prediction(0, 0.9, box, half)], [GroundTruth(0, box, m)])], "mask")
    assert r["map50"] == pytest.approx(1.0)  # IoU 0.5
    assert r["map50_95"] == pytest.approx(0.1)
    r = evaluate_map([([Prediction(0, 0.9, box, half)], [GroundTruth(0, box, m)])], "box")
    assert r["map50_95"] == pytest.approx(1.0)


needs_reference = pytest.mark.skipif(
    not (REFERENCE.exists() and default_model_path().exists()),
    reason="no shipped model or reference predictions",
)


@pytest.fixture(scope="module")
def reference():
    return load_reference()


@needs_reference
def test_reference_matches_the_shipped_model(reference):
    digest = hashlib.sha256(default_model_path().read_bytes()).hexdigest()
    assert reference["onnx_sha256"] == digest, (
        "the shipped ONNX model changed: regenerate the reference (scripts/train_detector.sh)"
    )


@needs_reference
@pytest.mark.parametrize("rect", [False, True], ids=["square", "rect"])
def test_onnx_decoder_agrees_with_ultralytics(reference, rect):
    """Square: ultralytics' own letterbox for these references. Rect (padded to the stride
    only, 320 x 256 here): the same network on a fifth fewer pixels, held to the same bounds."""
    det = YoloSegDetector(imgsz=reference["imgsz"], conf=reference["conf"], iou=reference["iou"],
                          rect=rect)  # fmt: skip
    assert_agrees_with_reference(det, reference, box_px=2.0, score=0.02, mask_iou=0.8)


def test_inference_path_imports_no_torch():
    import subprocess
    import sys

    code = (
        "import sys\n"
        "import takeapart.perception.service, takeapart.perception.evaluate\n"
        "import takeapart.commands.detector, takeapart.perception.training\n"
        "print('torch' in sys.modules, 'ultralytics' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def test_training_without_the_extra_is_a_user_error(tmp_path):
    import importlib.util

    from takeapart.errors import UserError
    from takeapart.perception.training import require_train_extra, train_detector

    if importlib.util.find_spec("torch") and importlib.util.find_spec("ultralytics"):
        pytest.skip("the [train] extra is installed here")
    with pytest.raises(UserError, match=r"\[train\]"):
        require_train_extra()
    data = tmp_path / "data.yaml"
    data.write_text("path: .\n")
    with pytest.raises(UserError, match="train"):
        train_detector(data, tmp_path / "run", epochs=1)
    with pytest.raises(UserError, match="no such file"):
        train_detector(tmp_path / "missing.yaml", tmp_path / "run")
