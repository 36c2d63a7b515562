"""`takeapart detector eval`: the paper's detection, segmentation and 3-D localisation
figures, for the ONNX model as the system runs it.

* **mAP**: box and mask mAP50 and mAP50-95 (`takeapart.perception.metrics`, COCO's
  definition) of `YoloSegDetector` on the test split. Ground truth is the renderer's own
  instance masks (and their tight boxes), not the label polygons. AP integrates the whole
  precision-recall curve, so the detector runs at ultralytics val's confidence (`EVAL_CONF`,
  0.001; NMS IoU 0.7 and 300 detections as in its predictor) and the screw pass returns its
  weak candidates too (`ScrewPassConfig.weak_candidates`). At the loop's own threshold
  (`OPERATING_CONF`, 0.25) the curve stops where that threshold cuts it; those figures are
  reported beside (`operating_point`). Before the nineteenth session this module computed
  mAP at 0.25 only.
* **3-D localisation**: each ground-truth instance is paired with the same-class prediction
  of highest mask IoU (>= 0.5) among those the loop keeps (score above `OPERATING_CONF`);
  the predicted mask is fused with the depth image (`fuse_mask`) and its centre compared
  with the simulator's true body centre (mm), its orientation with the true one up to the
  box's symmetries (`orientation_error_deg`). The same fusion run on the *true* masks is
  reported beside it, to separate the detector's share of the error from the fusion's.
* **CPU time per frame**: median over ``repeats`` runs (after two warm-up runs) of the whole
  `detect` call (letterbox, network, decoding, masks) on a 640x480 frame, with the input at
  320 and at 640 px; the network alone is reported too. The shipped model has dynamic input
  height and width and was trained at 320 (its ``imgsz`` metadata); 640 is the paper's size.

Without ``--data`` a small test set is rendered in memory from a fixed seed (different
from the training set's).
"""

from __future__ import annotations

import platform
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from takeapart.perception.dataset import (
    CLASS_ID,
    CLASSES,
    DatasetConfig,
    GroundTruthImage,
    SceneRandomizer,
    intrinsics_dict,
    load_split,
)
from takeapart.perception.detector import DEFAULT_CONF, YoloSegDetector
from takeapart.perception.fusion import FusionConfig, fuse_mask, orientation_error_deg
from takeapart.perception.metrics import (
    GroundTruth,
    Prediction,
    evaluate_map,
    mask_iou,
    mask_to_box,
)
from takeapart.perception.screw_pass import ScrewPassConfig, find_screws
from takeapart.sim.depth_noise import DepthNoise

__all__ = ["evaluate_detector", "generate_test_images", "format_report", "time_inference"]

EVAL_CONF = 0.001  # ultralytics val's confidence: the whole precision-recall curve
OPERATING_CONF = DEFAULT_CONF  # the loop's (YoloSegDetector's default)


def generate_test_images(
    count: int, seed: int, **scene: float | int | None
) -> list[GroundTruthImage]:
    """``count`` images rendered in memory (as the data-set writer would draw them); the
    pack's turn and the distractors as `DatasetConfig`'s defaults say, unless `scene` gives
    `pack_yaw_deg`, `pack_shift_m` or `max_distractors` (None: the default)."""
    cfg = DatasetConfig.given(count=max(count, 1), seed=seed, **scene)
    out = []
    with SceneRandomizer(cfg) as scene:
        for i in range(count):
            s = scene.sample(seed, i)
            f = s.frame
            K = f.intrinsics
            meta = {
                "index": i,
                "camera": f.camera,
                "T_world_camera": np.asarray(f.T_world_camera).tolist(),
                "intrinsics": intrinsics_dict(K),
                "instances": [
                    {
                        "body": x.body,
                        "label": x.label,
                        "class_id": x.class_id,
                        "area_px": x.area_px,
                        "T_world_obj": x.T_world_obj.tolist(),
                        "size": list(x.size),
                    }
                    for x in s.instances
                ],
            }
            out.append(GroundTruthImage(f"{i:05d}", Path(), f.rgb, f.depth, s.masks, meta))
    return out


def time_inference(
    detector: YoloSegDetector, rgb: np.ndarray, imgsz: int, repeats: int
) -> dict[str, float]:
    for _ in range(2):
        detector.detect(rgb, imgsz=imgsz)
    total, net = [], []
    for _ in range(max(repeats, 1)):
        t = time.perf_counter()
        detector.detect(rgb, imgsz=imgsz)
        total.append(1e3 * (time.perf_counter() - t))
        net.append(detector.last_timing["inference_ms"])
    return {"frame_ms": float(np.median(total)), "network_ms": float(np.median(net))}


def touches_border(mask: np.ndarray) -> bool:
    """Whether a mask reaches the image's edge: the part may go on beyond it, and the centre
    of what is seen is then not the part's (the worst centroid errors of a test set are such
    views: 17 of the 23 above the p90 on seed 999's 40 images were modules cut off by the
    edge)."""
    m = np.asarray(mask, dtype=bool)
    return bool(m[0].any() or m[-1].any() or m[:, 0].any() or m[:, -1].any())


def _median(v: list[float]) -> float | None:
    return float(np.median(v)) if v else None


def evaluate_detector(
    data: str | Path | None = None,
    model: str | Path | None = None,
    imgsz: int | None = None,
    rect: bool = False,
    split: str = "test",
    count: int = 20,
    seed: int = 12345,
    repeats: int = 10,
    progress: Callable[[str], None] | None = None,
    depth_noise: DepthNoise | None = None,
    screw_pass: bool = True,
    pack_yaw_deg: float | None = None,
    pack_shift_m: float | None = None,
    max_distractors: int | None = None,
) -> dict:
    """The figures of the module docstring. With `depth_noise` the 3-D localisation is run a
    second time on each image's depth with that noise on (drawn from `seed`), from the same
    masks, and reported beside the exact depth's under `noisy_*`. With `screw_pass` the
    predictions include `screw_pass.find_screws` over the detected modules (on the noisy
    depth where there is one: what the loop's cameras would give it)."""
    say = progress or (lambda _msg: None)
    det = YoloSegDetector(model, imgsz=imgsz, rect=rect, conf=EVAL_CONF)
    weak = ScrewPassConfig(weak_candidates=True)
    if data is not None:
        images = load_split(data, split)
        source = {"data": str(data), "split": split}
    else:
        say(f"rendering {count} test images (seed {seed}) ...")
        scene = {"pack_yaw_deg": pack_yaw_deg, "pack_shift_m": pack_shift_m,
                 "max_distractors": max_distractors}  # fmt: skip
        images = generate_test_images(count, seed, **scene)
        drawn = DatasetConfig.given(**scene)
        source = {"data": None, "generated": count, "seed": seed}
        source.update({k: getattr(drawn, k) for k in scene})
    if not images:
        from takeapart.errors import UserError

        raise UserError(f"detector eval: the '{split}' split has no images")
    say(f"evaluating {det.path.name} at {det.imgsz} px on {len(images)} images ...")
    pairs, pairs_op = [], []  # every prediction; those above the loop's threshold
    cen_err: list[float] = []
    ori_err: list[float] = []
    cen_err_gt: list[float] = []
    cen_err_whole: list[float] = []  # the matched views not cut off by the image's edge
    ori_err_gt: list[float] = []
    per_class_loc: dict[str, list[float]] = {c: [] for c in CLASSES}
    matched = missed = 0
    noisy = _NoisyLocalisation(depth_noise, seed) if depth_noise is not None else None
    for g in images:
        if noisy is not None:
            noisy.frame(g)
        every = det.detect(g.rgb)
        if screw_pass:  # over the modules the loop keeps (the pass needs a host above 0.5)
            seen = noisy.depth if noisy is not None else g.depth
            hosts = [p for p in every if p.score > OPERATING_CONF]
            every = every + find_screws(hosts, seen, g.intrinsics, CLASS_ID["screw"], weak,
                                        rgb=g.rgb)  # fmt: skip
        preds = [p for p in every if p.score > OPERATING_CONF]  # what the loop would see
        gms = g.instance_masks()
        insts = g.meta["instances"]
        gts = [
            GroundTruth(CLASS_ID[i["label"]], mask_to_box(m), m)
            for i, m in zip(insts, gms, strict=True)
        ]
        pairs.append(([Prediction(p.class_id, p.score, p.box, p.mask) for p in every], gts))
        pairs_op.append(([Prediction(p.class_id, p.score, p.box, p.mask) for p in preds], gts))
        # 3-D localisation
        K, T = g.intrinsics, g.T_world_camera
        ious = mask_iou([p.mask for p in preds], gms) if preds and gms else None
        for j, inst in enumerate(insts):
            Tg = np.asarray(inst["T_world_obj"], dtype=float)
            fg = fuse_mask(gms[j], g.depth, K, T)
            if fg is not None:
                cen_err_gt.append(1e3 * float(np.linalg.norm(fg.centroid - Tg[:3, 3])))
                ori_err_gt.append(orientation_error_deg(fg.T_world_obj, Tg, inst["size"]))
            if noisy is not None:
                noisy.add(gms[j], inst, Tg, truth_mask=True)
            if ious is None:
                missed += 1
                continue
            same = np.array([p.label == inst["label"] for p in preds])
            col = np.where(same, ious[:, j], -1.0)
            k = int(np.argmax(col))
            if col[k] < 0.5:
                missed += 1
                continue
            if noisy is not None:
                noisy.add(preds[k].mask, inst, Tg, truth_mask=False)
            f = fuse_mask(preds[k].mask, g.depth, K, T)
            if f is None:
                missed += 1
                continue
            matched += 1
            e = 1e3 * float(np.linalg.norm(f.centroid - Tg[:3, 3]))
            cen_err.append(e)
            if not touches_border(preds[k].mask):
                cen_err_whole.append(e)
            per_class_loc[inst["label"]].append(e)
            ori_err.append(orientation_error_deg(f.T_world_obj, Tg, inst["size"]))
    box = evaluate_map(pairs, "box", CLASSES)
    mask = evaluate_map(pairs, "mask", CLASSES)
    box_op = evaluate_map(pairs_op, "box", CLASSES)
    mask_op = evaluate_map(pairs_op, "mask", CLASSES)
    frame = images[0].rgb
    say(f"timing ({repeats} repeats per size) ...")
    det.conf = OPERATING_CONF  # timed as the loop runs it (fewer boxes to decode and mask)
    t320 = time_inference(det, frame, 320, repeats)
    t640 = time_inference(det, frame, 640, repeats)
    import onnxruntime as ort

    return {
        "model": str(det.path),
        "model_input": "dynamic height and width (batch 1)"
        if det.fixed_size is None
        else f"fixed {det.fixed_size}x{det.fixed_size}",
        "trained_imgsz": det.trained_imgsz,
        "imgsz": det.imgsz,
        "letterbox": "rect" if det.rect else "square",
        "precision": det.precision,
        **source,
        "images": len(images),
        "screw_pass": screw_pass,
        "instances": int(sum(len(g.meta["instances"]) for g in images)),
        "eval_conf": EVAL_CONF,
        "box_map50": box["map50"],
        "box_map50_95": box["map50_95"],
        "mask_map50": mask["map50"],
        "mask_map50_95": mask["map50_95"],
        "per_class": {
            c: {
                "box_ap50": box["per_class"].get(c, {}).get("ap50"),
                "box_ap50_95": box["per_class"].get(c, {}).get("ap50_95"),
                "mask_ap50": mask["per_class"].get(c, {}).get("ap50"),
                "mask_ap50_95": mask["per_class"].get(c, {}).get("ap50_95"),
                "instances": box["per_class"].get(c, {}).get("instances", 0),
                "centroid_error_mm_median": _median(per_class_loc[c]),
            }
            for c in CLASSES
        },
        "operating_point": {
            "conf": OPERATING_CONF,
            "box_map50": box_op["map50"],
            "mask_map50": mask_op["map50"],
            "per_class_mask_ap50": {
                c: mask_op["per_class"].get(c, {}).get("ap50") for c in CLASSES
            },
        },
        "localised": matched,
        "not_localised": missed,
        "centroid_error_mm_median": _median(cen_err),
        "centroid_error_mm_mean": float(np.mean(cen_err)) if cen_err else None,
        "centroid_error_mm_p90": float(np.percentile(cen_err, 90)) if cen_err else None,
        "whole_views": len(cen_err_whole),
        "centroid_error_mm_median_whole": _median(cen_err_whole),
        "centroid_error_mm_p90_whole": (
            float(np.percentile(cen_err_whole, 90)) if cen_err_whole else None
        ),
        "orientation_error_deg_median": _median(ori_err),
        "orientation_error_deg_p90": float(np.percentile(ori_err, 90)) if ori_err else None,
        "true_mask_centroid_error_mm_median": _median(cen_err_gt),
        "true_mask_orientation_error_deg_median": _median(ori_err_gt),
        **(noisy.figures() if noisy is not None else {}),
        "inference_ms_320": t320["frame_ms"],
        "inference_ms_640": t640["frame_ms"],
        "network_ms_320": t320["network_ms"],
        "network_ms_640": t640["network_ms"],
        "timing_frame": f"{frame.shape[1]}x{frame.shape[0]}",
        "timing_repeats": repeats,
        "onnxruntime": ort.__version__,
        "cpu": platform.processor() or platform.machine(),
    }


class _NoisyLocalisation:
    """The 3-D localisation again, on each image's depth with the noise model on: the same
    masks, the same truth; errors of the true masks and of the matched predictions."""

    def __init__(self, model: DepthNoise, seed: int):
        self.model = model
        # the fusion told the sensor's data-sheet RMS, as the loop's (`FusionConfig`)
        self.fusion = FusionConfig(depth_sigma=model.depth_rms_m)
        self.rng = np.random.default_rng([seed, 29])
        self.cen: dict[bool, list[float]] = {True: [], False: []}
        self.cen_whole: list[float] = []
        self.ori: dict[bool, list[float]] = {True: [], False: []}
        self.lost = {True: 0, False: 0}
        self._g: GroundTruthImage | None = None
        self._depth: np.ndarray | None = None

    def frame(self, g: GroundTruthImage) -> None:
        self._g = g
        self._depth = self.model.apply(g.depth, self.rng, g.rgb, g.intrinsics)

    @property
    def depth(self) -> np.ndarray:
        assert self._depth is not None
        return self._depth

    def add(self, mask: np.ndarray, inst: dict, Tg: np.ndarray, truth_mask: bool) -> None:
        g = self._g
        f = fuse_mask(mask, self._depth, g.intrinsics, g.T_world_camera, self.fusion)
        if f is None:
            self.lost[truth_mask] += 1
            return
        e = 1e3 * float(np.linalg.norm(f.centroid - Tg[:3, 3]))
        self.cen[truth_mask].append(e)
        if not truth_mask and not touches_border(mask):
            self.cen_whole.append(e)
        self.ori[truth_mask].append(orientation_error_deg(f.T_world_obj, Tg, inst["size"]))

    def figures(self) -> dict:
        c, o = self.cen[False], self.ori[False]
        return {
            "depth_noise": self.model.to_dict(),
            "noisy_centroid_error_mm_median": _median(c),
            "noisy_centroid_error_mm_p90": float(np.percentile(c, 90)) if c else None,
            "noisy_centroid_error_mm_p90_whole": (
                float(np.percentile(self.cen_whole, 90)) if self.cen_whole else None
            ),
            "noisy_orientation_error_deg_median": _median(o),
            "noisy_not_fused": self.lost[False],
            "noisy_true_mask_centroid_error_mm_median": _median(self.cen[True]),
            "noisy_true_mask_centroid_error_mm_p90": (
                float(np.percentile(self.cen[True], 90)) if self.cen[True] else None
            ),
            "noisy_true_mask_orientation_error_deg_median": _median(self.ori[True]),
            "noisy_true_mask_not_fused": self.lost[True],
        }


def format_report(r: dict) -> str:
    def f(v: float | None, nd: int = 3) -> str:
        return "-" if v is None or v != v else f"{v:.{nd}f}"

    lines = [
        f"model {r['model']} ({r['precision']}, {r['model_input']}; trained at "
        f"{r['trained_imgsz']} px, run at {r['imgsz']} px, {r['letterbox']} letterbox)",
        f"{r['images']} images, {r['instances']} instances",
        f"box  mAP50 {f(r['box_map50'])}  mAP50-95 {f(r['box_map50_95'])}"
        f"  (conf {r['eval_conf']:g}, as ultralytics val)",
        f"mask mAP50 {f(r['mask_map50'])}  mAP50-95 {f(r['mask_map50_95'])}",
        f"at the loop's conf {r['operating_point']['conf']:g}: box mAP50 "
        f"{f(r['operating_point']['box_map50'])}, mask mAP50 "
        f"{f(r['operating_point']['mask_map50'])}",
        "per class (box AP50 / mask AP50 / centroid error mm):",
    ]
    for c, v in r["per_class"].items():
        lines.append(
            f"  {c:13s} {f(v['box_ap50'])} / {f(v['mask_ap50'])} / "
            f"{f(v['centroid_error_mm_median'], 1)}  ({v['instances']} instances)"
        )
    lines += [
        f"3-D: centroid error median {f(r['centroid_error_mm_median'], 1)} mm, orientation "
        f"error median {f(r['orientation_error_deg_median'], 1)} deg "
        f"({r['localised']} localised, {r['not_localised']} not); with the true masks "
        f"{f(r['true_mask_centroid_error_mm_median'], 1)} mm, "
        f"{f(r['true_mask_orientation_error_deg_median'], 1)} deg",
        f"3-D, the {r['whole_views']} views not cut off by the image's edge: centroid error "
        f"median {f(r['centroid_error_mm_median_whole'], 1)} mm, p90 "
        f"{f(r['centroid_error_mm_p90_whole'], 1)} mm (all: p90 "
        f"{f(r['centroid_error_mm_p90'], 1)} mm)",
    ]
    if "depth_noise" in r:
        lines.append(
            f"3-D with {r['depth_noise']['model']} depth noise: centroid error median "
            f"{f(r['noisy_centroid_error_mm_median'], 1)} mm (p90 "
            f"{f(r['noisy_centroid_error_mm_p90'], 1)}; not cut off "
            f"{f(r['noisy_centroid_error_mm_p90_whole'], 1)}), orientation "
            f"{f(r['noisy_orientation_error_deg_median'], 1)} deg; true masks "
            f"{f(r['noisy_true_mask_centroid_error_mm_median'], 1)} mm; not fused "
            f"{r['noisy_not_fused']} (true masks {r['noisy_true_mask_not_fused']})"
        )
    lines += [
        f"CPU per {r['timing_frame']} frame (median of {r['timing_repeats']}): "
        f"{f(r['inference_ms_320'], 1)} ms at 320, {f(r['inference_ms_640'], 1)} ms at 640 "
        f"(network alone {f(r['network_ms_320'], 1)} / {f(r['network_ms_640'], 1)} ms)",
    ]
    return "\n".join(lines)
