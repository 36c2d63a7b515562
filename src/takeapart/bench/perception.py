"""Detector time per 640 x 480 frame, for each way of running the shipped model.

* `detect_ms_{precision}_{letterbox}_{size}`: the whole `YoloSegDetector.detect` (letterbox,
  network, decoding, masks at full resolution) on one rendered frame of the held-out test
  seed (4242), median over repeats. Precision: the shipped float32 model or its int8 copy
  (`perception.quantize`); letterbox: square (S x S, as the model was trained and as the
  loop runs it) or rect (padded only to the stride: 320 x 256, 640 x 480); size: the model's
  input side S, 320 (the trained size, the loop's) or 640.
* The baseline of each is float32, square, at the same S, timed in the same run: the repeats
  of all options are interleaved, so a change of the machine's load falls on all of them.
* `network_ms_...`: the onnxruntime call alone, same baseline.

Accuracy beside each option is `takeapart detector eval --precision P [--rect] [--imgsz S]`
(docs/perception.md has the table); speed alone is measured here.
"""

from __future__ import annotations

import time

import numpy as np

from takeapart.bench import Figure
from takeapart.perception.detector import YoloSegDetector, shipped_model_path

OPTIONS = [(p, rect, s) for s in (320, 640) for p in ("float32", "int8") for rect in (False, True)]


def _name(precision: str, rect: bool, size: int) -> str:
    return f"{precision}_{'rect' if rect else 'square'}_{size}"


def figures(quick: bool) -> list[Figure]:
    from takeapart.perception.evaluate import generate_test_images

    rgb = generate_test_images(1, 4242)[0].rgb
    dets = {(p, r): YoloSegDetector(shipped_model_path(p), rect=r)
            for p in ("float32", "int8") for r in (False, True)}  # fmt: skip
    repeats = 5 if quick else 20
    total: dict[tuple, list[float]] = {o: [] for o in OPTIONS}
    net: dict[tuple, list[float]] = {o: [] for o in OPTIONS}
    for o in OPTIONS:  # warm-up: onnxruntime plans each input shape on its first run
        dets[o[:2]].detect(rgb, imgsz=o[2])
    for _ in range(repeats):
        for o in OPTIONS:
            det = dets[o[:2]]
            t = time.perf_counter()
            det.detect(rgb, imgsz=o[2])
            total[o].append(1e3 * (time.perf_counter() - t))
            net[o].append(det.last_timing["inference_ms"])
    out = []
    for kind, samples in (("detect", total), ("network", net)):
        for o in OPTIONS:
            base = ("float32", False, o[2])
            v, b = float(np.median(samples[o])), float(np.median(samples[base]))
            out.append(Figure(
                f"{kind}_ms_{_name(*o)}", v, "ms",
                None if o == base else f"{kind}_ms_{_name(*base)}",
                None if o == base else b,
                f"one 640x480 frame, median of {repeats}",
            ))  # fmt: skip
    return out
