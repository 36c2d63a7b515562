"""Static int8 quantisation of the detector (the optional `[quant]` extra: the `onnx` package).

Why int8, and what stays in float
---------------------------------
On the CPUs these runs use (AVX-512 VNNI, AVX-VNNI), onnxruntime's int8 convolutions (u8
activations, s8 weights) run in a fraction of the float time; YOLOv8n-seg's cost is almost all
convolution. The quantisation is onnxruntime's own (`quantize_static`, QDQ format, weights
per channel, activations per tensor from a percentile calibration); what is written here is
only the choice of what to leave in float, and the calibration data.

The detection head's *decoding* must stay in float: it concatenates box coordinates in input
pixels (0..640) with class probabilities (0..1) into one tensor, and one 8-bit scale for both
rounds every probability to 0 (quantised whole, the model found nothing). `float_tail` finds
those nodes from the graph alone, not from layer names: the convolution fed by a softmax (the
distribution-focal-loss integral, a fixed 0..15 ramp over box-edge probabilities), and every
node after which no other convolution follows (the reshapes, concatenations, softmax, sigmoid
and box decoding). The head's convolutions themselves, and the mask prototypes, are quantised.

Calibration: images rendered by the simulated cell as the test images are
(`perception.evaluate.generate_test_images`), from a seed of their own, preprocessed by the
detector's own letterbox at its input size. The seed and count go into the written model's
metadata (``precision``, ``quantization``), which `YoloSegDetector.precision` reads.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

from takeapart.errors import UserError

__all__ = ["require_quant_extra", "float_tail", "quantize_detector", "CALIBRATION_SEED"]

CALIBRATION_SEED = 777  # not a test seed (12345, 4242) nor the training set's (7)
# activations' ranges: the 99.999th percentile of each histogram, not the extremes (on the
# held-out seed-4242 set with D435 noise: mask mAP50 0.871 against 0.856 with MinMax, box
# 0.808 against 0.799; the float model's 0.876, 0.808)
CALIBRATION_PERCENTILE = 99.999
CONV_OPS = frozenset({"Conv", "ConvTranspose"})


def require_quant_extra() -> None:
    """Raise a `UserError` naming the extra when the `onnx` package is missing."""
    try:
        import onnx  # noqa: F401
        import onnxruntime.quantization  # noqa: F401
    except ImportError as exc:
        raise UserError(
            f"detector quantize needs the onnx package ({exc.name or exc}), which the default "
            "install leaves out: `.venv/bin/pip install -e '.[quant]'` (see docs/perception.md)"
        ) from None


def float_tail(graph) -> list[str]:
    """Names of the nodes of an ONNX ``graph`` to keep in float (module docstring): any
    convolution fed by a softmax, and every node after which no other convolution follows."""
    producer = {y: n for n in graph.node for y in n.output}
    float_convs = {
        n.name
        for n in graph.node
        if n.op_type in CONV_OPS
        and n.input[0] in producer
        and producer[n.input[0]].op_type == "Softmax"
    }
    consumers: dict[str, list] = {}
    for n in graph.node:
        for x in n.input:
            consumers.setdefault(x, []).append(n)
    reaches: dict[str, bool] = {}  # node name -> a quantised convolution follows it
    for n in reversed(_topological(graph.node, producer)):
        nexts = [c for y in n.output for c in consumers.get(y, [])]
        reaches[n.name] = any(
            (c.op_type in CONV_OPS and c.name not in float_convs) or reaches[c.name]
            for c in nexts
        )
    return [
        n.name
        for n in graph.node
        if n.name in float_convs or (n.op_type not in CONV_OPS and not reaches[n.name])
    ]


def _topological(nodes, producer: dict) -> list:
    """The nodes in an order where each comes after the producers of its inputs."""
    order, seen = [], set()
    for root in nodes:
        stack = [(root, False)]
        while stack:
            n, expanded = stack.pop()
            if n.name in seen:
                continue
            if expanded:
                seen.add(n.name)
                order.append(n)
                continue
            stack.append((n, True))
            stack.extend((producer[x], False) for x in n.input if x in producer)
    return order


def quantize_detector(
    model: str | Path | None,
    out: str | Path,
    calib_count: int = 64,
    calib_seed: int = CALIBRATION_SEED,
    imgsz: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Write an int8 copy of the detector ``model`` (default: the shipped one) to ``out``.

    The file appears only when it is whole (written beside, then renamed). Returns a summary:
    the paths, sizes, how many nodes stayed in float, and the calibration set."""
    if calib_count < 1:
        raise UserError(f"detector quantize: --calib-count {calib_count}: expected at least 1")
    out = Path(out)
    if out.suffix != ".onnx":
        raise UserError(f"detector quantize: --out {out}: expected a file name ending in .onnx")
    if not out.parent.is_dir():
        raise UserError(f"detector quantize: --out {out}: no folder {out.parent}")
    from takeapart.perception.detector import YoloSegDetector

    det = YoloSegDetector(model, imgsz=imgsz)
    if det.precision != "float32":
        raise UserError(f"detector quantize: {det.path} is already {det.precision}")
    require_quant_extra()
    import onnx
    from onnxruntime.quantization import (
        CalibrationDataReader,
        CalibrationMethod,
        QuantFormat,
        QuantType,
        quantize_static,
    )
    from onnxruntime.quantization.shape_inference import quant_pre_process

    from takeapart.perception.evaluate import generate_test_images

    say = progress or (lambda _msg: None)
    say(f"rendering {calib_count} calibration images (seed {calib_seed}) ...")
    # on the cell's own pack pose, no distractors: the shipped int8 copy was calibrated so,
    # before the data set turned the pack, and `quantize` reproduces it
    images = generate_test_images(calib_count, calib_seed, pack_yaw_deg=0.0, pack_shift_m=0.0,
                                  max_distractors=0)  # fmt: skip
    inputs = [det.preprocess(g.rgb)[0] for g in images]

    class _Images(CalibrationDataReader):
        def __init__(self) -> None:
            self._it = iter(inputs)

        def get_next(self) -> dict | None:
            x = next(self._it, None)
            return None if x is None else {det.input_name: x}

    with tempfile.TemporaryDirectory(dir=out.parent) as tmp:
        pre = Path(tmp) / "pre.onnx"
        # onnxruntime's symbolic shape inference cannot follow the dynamic H, W; ONNX's own
        # shape inference and the graph optimisation are enough for the QDQ pass
        quant_pre_process(str(det.path), str(pre), skip_symbolic_shape=True)
        graph = onnx.load(str(pre)).graph
        keep = float_tail(graph)
        say(f"quantising ({len(graph.node)} nodes, {len(keep)} kept in float) ...")
        q = Path(tmp) / "int8.onnx"
        quantize_static(
            str(pre),
            str(q),
            _Images(),
            quant_format=QuantFormat.QDQ,
            per_channel=True,
            activation_type=QuantType.QUInt8,
            weight_type=QuantType.QInt8,
            calibrate_method=CalibrationMethod.Percentile,
            extra_options={"CalibPercentile": CALIBRATION_PERCENTILE},
            nodes_to_exclude=keep,
        )
        m = onnx.load(str(q))
        info = {"calibration_images": calib_count, "calibration_seed": calib_seed,
                "imgsz": det.imgsz, "format": "QDQ u8s8 per-channel",
                "calibration": f"percentile {CALIBRATION_PERCENTILE}",
                "float_nodes": len(keep), "source": det.path.name}  # fmt: skip
        meta = {p.key: p.value for p in m.metadata_props}
        meta.update({"precision": "int8", "quantization": json.dumps(info, sort_keys=True)})
        del m.metadata_props[:]
        for k, v in meta.items():
            m.metadata_props.add(key=k, value=v)
        part = Path(tmp) / "out.onnx"
        onnx.save(m, str(part))
        os.replace(part, out)
    return {
        "model": str(det.path),
        "out": str(out),
        "bytes_in": det.path.stat().st_size,
        "bytes_out": out.stat().st_size,
        "nodes": len(graph.node),
        **info,
    }

