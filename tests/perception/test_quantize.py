"""The int8 detector: which nodes stay in float (a hand-made graph), the extra's absence as a
user error, and the shipped int8 copy against ultralytics' own float predictions.

The reference predictions are the ones `test_detector.py` checks the float model against
(ultralytics with the PyTorch weights). The int8 copy is held to looser bounds, set from what
it gave when it was made: the same detections and classes, box corners within 5 px (3.9 at
most), scores within 0.05 (0.03), mask IoU >= 0.8 (0.83 at least). A copy quantised whole
finds nothing; one calibrated on the extremes (MinMax) moved a box side by 21 px.
"""

from __future__ import annotations

import importlib.util
import json
from types import SimpleNamespace

import pytest
from tests.cli.helpers import takeapart
from tests.perception.reference_check import REFERENCE, assert_agrees_with_reference, load_reference

from takeapart.errors import UserError
from takeapart.perception.detector import YoloSegDetector, shipped_model_path
from takeapart.perception.quantize import float_tail, require_quant_extra

HAS_ONNX = importlib.util.find_spec("onnx") is not None


def _node(name: str, op: str, inputs: list[str], outputs: list[str] | None = None):
    return SimpleNamespace(name=name, op_type=op, input=inputs, output=outputs or [name])


def _head_graph():
    """A YOLO-like tail: a backbone conv with its SiLU, a class branch (conv, sigmoid), a box
    branch (conv, reshape, softmax, the DFL conv, a scale), their concatenation as the output,
    and a mask-prototype branch (conv, SiLU) as a second output."""
    nodes = [
        _node("stem", "Conv", ["x", "w0"]),
        _node("stem_sig", "Sigmoid", ["stem"]),
        _node("stem_act", "Mul", ["stem", "stem_sig"]),
        _node("cls", "Conv", ["stem_act", "w1"]),
        _node("cls_p", "Sigmoid", ["cls"]),
        _node("box", "Conv", ["stem_act", "w2"]),
        _node("box_r", "Reshape", ["box", "shape"]),
        _node("box_sm", "Softmax", ["box_r"]),
        _node("dfl", "Conv", ["box_sm", "ramp"]),
        _node("box_px", "Mul", ["dfl", "stride"]),
        _node("out0", "Concat", ["box_px", "cls_p"]),
        _node("proto", "Conv", ["stem_act", "w3"]),
        _node("proto_sig", "Sigmoid", ["proto"]),
        _node("out1", "Mul", ["proto", "proto_sig"]),
    ]
    return SimpleNamespace(node=nodes[::-1])  # any order: the search sorts them itself


def test_float_tail_keeps_the_decoding_and_the_dfl_in_float():
    tail = set(float_tail(_head_graph()))
    assert tail == {"cls_p", "box_r", "box_sm", "dfl", "box_px", "out0", "proto_sig", "out1"}
    # the backbone's activation feeds convolutions: quantised, as every other convolution
    assert not tail & {"stem", "stem_sig", "stem_act", "cls", "box", "proto"}


def test_float_tail_of_a_chain_of_convs_is_empty():
    nodes = [_node("a", "Conv", ["x"]), _node("r", "Relu", ["a"]), _node("b", "Conv", ["r"])]
    assert float_tail(SimpleNamespace(node=nodes)) == []


@pytest.mark.skipif(HAS_ONNX, reason="the [quant] extra is installed here")
def test_quantize_without_the_extra_is_one_error_line(tmp_path):
    with pytest.raises(UserError, match=r"\[quant\]"):
        require_quant_extra()
    r = takeapart("detector", "quantize", "--out", str(tmp_path / "m.onnx"), cwd=tmp_path)
    assert r.rc == 2 and len(r.err_lines) == 1 and "[quant]" in r.err_lines[0], r.err
    assert list(tmp_path.iterdir()) == []


int8_shipped = pytest.mark.skipif(
    not (REFERENCE.exists() and shipped_model_path("int8").exists()),
    reason="no shipped int8 model or reference predictions",
)


@int8_shipped
def test_shipped_int8_model_says_what_it_is():
    det = YoloSegDetector(shipped_model_path("int8"))
    assert det.precision == "int8"
    assert YoloSegDetector().precision == "float32"
    info = json.loads(det.session.get_modelmeta().custom_metadata_map["quantization"])
    assert info["source"] == "yolov8n_seg.onnx" and info["calibration_images"] >= 32
    assert det.names == YoloSegDetector().names and det.trained_imgsz == 320


@int8_shipped
@pytest.mark.parametrize("rect", [False, True], ids=["square", "rect"])
def test_int8_model_agrees_with_ultralytics_float(rect):
    ref = load_reference()
    det = YoloSegDetector(shipped_model_path("int8"), imgsz=ref["imgsz"], conf=ref["conf"],
                          iou=ref["iou"], rect=rect)  # fmt: skip
    assert_agrees_with_reference(det, ref, box_px=5.0, score=0.05, mask_iou=0.8)
