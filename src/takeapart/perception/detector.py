"""YOLOv8-seg inference without torch: onnxruntime plus the decoding in numpy.

Why numpy decoding
------------------
The default install must not pull torch, so the post-processing that ultralytics does in
torch is re-done here, step by step the same way, and tested against ultralytics' own
predictions on shipped images (tests/perception/test_detector.py):

1. **Letterbox** (ultralytics' `LetterBox(auto=False)`): scale by ``r = min(S/h, S/w)``,
   resize bilinearly (OpenCV's INTER_LINEAR sampling: half-pixel centres, no antialiasing),
   pad to S x S with grey 114, centred (``round(d - 0.1)`` on the top/left side). With
   ``rect=True`` (ultralytics' ``auto=True``, what its predictor does for a model of dynamic
   shape) the padding only reaches the next multiple of the stride, 32: a 640 x 480 frame
   goes in as 640 x 480 at S = 640 and 320 x 256 at S = 320, a quarter (a fifth) fewer pixels
   than the square.
2. **Network**: input (1, 3, H, W) float32 RGB in [0, 1]; outputs ``output0`` (1, 4 + nc + 32,
   A) with boxes (cx, cy, w, h in input pixels), per-class scores (already sigmoid) and 32 mask
   coefficients per anchor, and ``output1`` (1, 32, H/4, W/4) mask prototypes.
3. **Decoding**: keep anchors whose best class score exceeds ``conf``; boxes to x1y1x2y2;
   **NMS per class** (greedy, IoU > ``iou`` suppressed; boxes offset by class as ultralytics
   does); at most ``max_det``.
4. **Masks**: coefficients x prototypes give a logit field at 1/4 resolution; it is sampled
   bilinearly (half-pixel centres, as ``F.interpolate(align_corners=False)``) directly at the
   *original* image's pixel centres mapped through the inverse letterbox, thresholded at 0
   (sigmoid 0.5) and cropped to the box. This is ultralytics' upsample-then-crop at full
   resolution in one step (its "retina" masks), so the masks line up with the depth image.
5. **Inverse letterbox** of the boxes: subtract the padding, divide by the per-axis gain,
   clip to the image.

Pixel coordinates of boxes are continuous with the origin at the image's top-left corner
(pixel (u, v) spans [u, u+1] x [v, v+1]).

The model's input size: the shipped file has dynamic height and width; it was trained at the
size in its metadata (``imgsz``), which is the default here. Any multiple of 32 works.
"""

from __future__ import annotations

import ast
import time
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from takeapart.errors import UserError

__all__ = [
    "DEFAULT_MODEL",
    "InstanceMask",
    "LetterboxInfo",
    "YoloSegDetector",
    "letterbox",
    "resize_bilinear",
    "nms",
    "box_iou",
    "default_model_path",
    "shipped_model_path",
]

DEFAULT_MODEL = "yolov8n_seg.onnx"
SHIPPED = {"float32": DEFAULT_MODEL, "int8": "yolov8n_seg.int8.onnx"}  # precision -> file
PAD_VALUE = 114
STRIDE = 32  # YOLOv8's largest feature stride: any input side must be a multiple of it


def default_model_path() -> Path:
    """The ONNX model shipped in the package (src/takeapart/data/detector/)."""
    return Path(str(resources.files("takeapart") / "data" / "detector" / DEFAULT_MODEL))


def shipped_model_path(precision: str = "float32") -> Path:
    """The shipped model of that precision: "float32" (the default) or "int8" (its copy made
    by `takeapart detector quantize`, docs/perception.md)."""
    if precision not in SHIPPED:
        raise UserError(f"--precision {precision!r}: expected one of {', '.join(SHIPPED)}")
    return default_model_path().with_name(SHIPPED[precision])


@dataclass(frozen=True)
class InstanceMask:
    """One detected instance in one image (original image coordinates)."""

    label: str
    class_id: int
    score: float
    box: np.ndarray  # (4,) x1, y1, x2, y2, corner-origin pixels
    mask: np.ndarray  # (H, W) bool

    @property
    def area(self) -> int:
        return int(self.mask.sum())


@dataclass(frozen=True)
class LetterboxInfo:
    """How an image of ``orig_shape`` (h, w) was placed into the ``input_shape`` (h, w)."""

    orig_shape: tuple[int, int]
    input_shape: tuple[int, int]
    new_unpad: tuple[int, int]  # (w, h) after the resize
    pad: tuple[int, int]  # (left, top)

    @property
    def gain(self) -> tuple[float, float]:
        """(gain_x, gain_y): input pixels per original pixel along each axis."""
        return (
            self.new_unpad[0] / self.orig_shape[1],
            self.new_unpad[1] / self.orig_shape[0],
        )

    def to_original(self, boxes: np.ndarray) -> np.ndarray:
        """Boxes (N,4) x1y1x2y2 from input to original coordinates, clipped."""
        b = np.array(boxes, dtype=np.float64, copy=True).reshape(-1, 4)
        gx, gy = self.gain
        b[:, [0, 2]] = (b[:, [0, 2]] - self.pad[0]) / gx
        b[:, [1, 3]] = (b[:, [1, 3]] - self.pad[1]) / gy
        h, w = self.orig_shape
        b[:, [0, 2]] = b[:, [0, 2]].clip(0, w)
        b[:, [1, 3]] = b[:, [1, 3]].clip(0, h)
        return b

    def to_input(self, boxes: np.ndarray) -> np.ndarray:
        b = np.array(boxes, dtype=np.float64, copy=True).reshape(-1, 4)
        gx, gy = self.gain
        b[:, [0, 2]] = b[:, [0, 2]] * gx + self.pad[0]
        b[:, [1, 3]] = b[:, [1, 3]] * gy + self.pad[1]
        return b


def _linear_taps(n_out: int, n_in: int, scale: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """OpenCV/PyTorch half-pixel bilinear taps: for each output index, the lower source index,
    the upper one and the weight of the upper one (edges clamped)."""
    src = (np.arange(n_out, dtype=np.float64) + 0.5) * scale - 0.5
    src = np.maximum(src, 0.0)
    i0 = np.floor(src).astype(np.int64)
    frac = src - i0
    i0 = np.minimum(i0, n_in - 1)
    i1 = np.minimum(i0 + 1, n_in - 1)
    frac = np.where(i0 >= n_in - 1, 0.0, frac)
    return i0, i1, frac


def resize_bilinear(img: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Resize an (H,W,C) uint8 image to ``size`` = (w, h) as ``cv2.resize(INTER_LINEAR)``
    samples it (half-pixel centres, no antialiasing; rounding half up)."""
    h0, w0 = img.shape[:2]
    w1, h1 = size
    if (w1, h1) == (w0, h0):
        return img.copy()
    if (w0, h0) == (2 * w1, 2 * h1):
        # exactly half: every tap is 0.5 (source 2i + 0.5), so the two passes give the 2 x 2
        # block's mean exactly; floor(sum / 4 + 0.5) in integers is the same number, faster
        a = img.astype(np.uint16)
        s = a[0::2, 0::2] + a[0::2, 1::2] + a[1::2, 0::2] + a[1::2, 1::2] + 2
        return (s >> 2).astype(np.uint8)
    return _resize_taps(img, (w1, h1))


def _resize_taps(img: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """`resize_bilinear` by its taps, for any sizes."""
    h0, w0 = img.shape[:2]
    w1, h1 = size
    x0, x1, fx = _linear_taps(w1, w0, w0 / w1)
    y0, y1, fy = _linear_taps(h1, h0, h0 / h1)
    a = img.astype(np.float32)
    fxc = fx.astype(np.float32)[None, :, None]
    rows = a[:, x0] * (1.0 - fxc) + a[:, x1] * fxc
    fyc = fy.astype(np.float32)[:, None, None]
    out = rows[y0] * (1.0 - fyc) + rows[y1] * fyc
    return np.floor(out + 0.5).clip(0, 255).astype(np.uint8)


def letterbox(
    img: np.ndarray, new_shape: int | tuple[int, int], stride: int | None = None
) -> tuple[np.ndarray, LetterboxInfo]:
    """Ultralytics' LetterBox(auto=False, center=True): resize keeping the aspect ratio, then
    pad to ``new_shape`` (h, w) with grey 114. With ``stride`` (its ``auto=True``) the pad
    only reaches the next multiple of ``stride`` on each axis."""
    if isinstance(new_shape, int):
        new_shape = (new_shape, new_shape)
    h, w = img.shape[:2]
    r = min(new_shape[0] / h, new_shape[1] / w)
    new_unpad = (max(round(w * r), 1), max(round(h * r), 1))
    if stride is not None:
        new_shape = (-(-new_unpad[1] // stride) * stride, -(-new_unpad[0] // stride) * stride)
    dw = (new_shape[1] - new_unpad[0]) / 2
    dh = (new_shape[0] - new_unpad[1]) / 2
    resized = resize_bilinear(img, new_unpad)
    top, left = round(dh - 0.1), round(dw - 0.1)
    out = np.full((new_shape[0], new_shape[1], img.shape[2]), PAD_VALUE, dtype=np.uint8)
    out[top : top + new_unpad[1], left : left + new_unpad[0]] = resized
    info = LetterboxInfo((h, w), (int(new_shape[0]), int(new_shape[1])), new_unpad, (left, top))
    return out, info


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU matrix (N, M) of boxes x1y1x2y2."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    area_a = (a[:, 2] - a[:, 0]).clip(0) * (a[:, 3] - a[:, 1]).clip(0)
    area_b = (b[:, 2] - b[:, 0]).clip(0) * (b[:, 3] - b[:, 1]).clip(0)
    lt = np.maximum(a[:, None, :2], b[None, :, :2])
    rb = np.minimum(a[:, None, 2:], b[None, :, 2:])
    wh = (rb - lt).clip(0)
    inter = wh[..., 0] * wh[..., 1]
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


def nms(boxes: np.ndarray, scores: np.ndarray, iou_threshold: float) -> np.ndarray:
    """Greedy non-maximum suppression (torchvision.ops.nms semantics): indices kept, by
    decreasing score; a box is dropped when its IoU with a kept one exceeds the threshold."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    order = np.argsort(-np.asarray(scores), kind="stable")
    keep: list[int] = []
    while order.size:
        i = int(order[0])
        keep.append(i)
        if order.size == 1:
            break
        ious = box_iou(boxes[i : i + 1], boxes[order[1:]])[0]
        order = order[1:][ious <= iou_threshold]
    return np.asarray(keep, dtype=np.int64)


def _parse_meta(meta: dict[str, str]) -> tuple[dict[int, str] | None, int | None]:
    names = None
    imgsz = None
    if "names" in meta:
        try:
            names = {int(k): str(v) for k, v in ast.literal_eval(meta["names"]).items()}
        except (ValueError, SyntaxError):
            names = None
    if "imgsz" in meta:
        try:
            v = ast.literal_eval(meta["imgsz"])
            imgsz = int(v[0] if isinstance(v, (list, tuple)) else v)
        except (ValueError, SyntaxError, TypeError):
            imgsz = None
    return names, imgsz


DEFAULT_CONF = 0.25  # ultralytics predict's confidence; the loop runs the detector at it


class YoloSegDetector:
    """A YOLOv8-seg ONNX model run by onnxruntime on the CPU.

    ``detect(rgb)`` takes an (H,W,3) uint8 RGB image and returns `InstanceMask`s at its
    resolution. ``imgsz`` (a multiple of 32) defaults to the size the model was trained at.
    ``rect`` pads the letterbox only to the stride (module docstring, step 1); it needs a
    model of dynamic shape. ``precision`` is what the model's metadata says of its weights
    ("float32" unless `takeapart.perception.quantize` wrote it).
    """

    def __init__(
        self,
        model_path: str | Path | None = None,
        imgsz: int | None = None,
        conf: float = DEFAULT_CONF,
        iou: float = 0.7,
        max_det: int = 300,
        threads: int | None = None,
        class_names: Sequence[str] | None = None,
        rect: bool = False,
    ):
        import onnxruntime as ort

        path = Path(model_path) if model_path is not None else default_model_path()
        if not path.is_file():
            raise UserError(f"detector model {path}: no such file")
        opts = ort.SessionOptions()
        if threads is not None:
            opts.intra_op_num_threads = int(threads)
            opts.inter_op_num_threads = 1
        opts.log_severity_level = 3
        # no spin-waiting after a run: on 2 shared cores onnxruntime's idle threads otherwise
        # take the CPU from whatever runs next, numpy or another session (a 300 x 300 matmul
        # after a run: 24 ms with spinning, 19 without; the network itself was not slower)
        opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
        try:
            self.session = ort.InferenceSession(
                str(path), sess_options=opts, providers=["CPUExecutionProvider"]
            )
        except Exception as exc:  # onnxruntime raises its own types for bad files
            raise UserError(f"detector model {path}: onnxruntime cannot load it: {exc}") from None
        self.path = path
        meta = self.session.get_modelmeta().custom_metadata_map
        names, trained = _parse_meta(meta)
        inp = self.session.get_inputs()[0]
        self.input_name = inp.name
        shape = inp.shape
        self.fixed_size: int | None = shape[2] if isinstance(shape[2], int) else None
        self.trained_imgsz = trained or self.fixed_size or 640
        if imgsz is None:
            imgsz = self.fixed_size or self.trained_imgsz
        if self.fixed_size is not None and imgsz != self.fixed_size:
            raise UserError(f"{path}: the model's input is fixed at {self.fixed_size} px")
        if rect and self.fixed_size is not None:
            raise UserError(
                f"{path}: the model's input is fixed at {self.fixed_size} px square, so it "
                "cannot take the stride-padded (rect) letterbox"
            )
        self.rect = bool(rect)
        self.precision = meta.get("precision", "float32")
        if imgsz % STRIDE:
            raise UserError(f"detector input size {imgsz}: expected a multiple of 32")
        self.imgsz = int(imgsz)
        if class_names is not None:
            self.names = list(class_names)
        elif names is not None:
            self.names = [names[i] for i in sorted(names)]
        else:
            from takeapart.perception.dataset import CLASSES

            self.names = list(CLASSES)
        self.conf = float(conf)
        self.iou = float(iou)
        self.max_det = int(max_det)
        self.last_timing: dict[str, float] = {}

    # -- the steps ---------------------------------------------------------------------------
    def preprocess(
        self, rgb: np.ndarray, imgsz: int | None = None
    ) -> tuple[np.ndarray, LetterboxInfo]:
        img = np.asarray(rgb)
        if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
            raise ValueError(f"expected an (H,W,3) uint8 RGB image, got {img.shape} {img.dtype}")
        boxed, info = letterbox(img, imgsz or self.imgsz, STRIDE if self.rect else None)
        x = np.ascontiguousarray(boxed.transpose(2, 0, 1)[None], dtype=np.float32)
        x /= 255.0
        return x, info

    def forward(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        out = self.session.run(None, {self.input_name: x})
        preds, protos = out[0], out[1]
        if preds.ndim != 3 or protos.ndim != 4:
            raise UserError(
                f"{self.path}: not a YOLO-seg model (outputs {preds.shape}, {protos.shape})"
            )
        return preds[0], protos[0]

    def decode(
        self, preds: np.ndarray, protos: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Boxes (N,4) in input pixels, scores (N,), classes (N,), mask coefficients (N,32)
        after the confidence filter and per-class NMS."""
        nm = protos.shape[0]
        nc = preds.shape[0] - 4 - nm
        p = preds.T  # (A, 4 + nc + nm)
        cls_scores = p[:, 4 : 4 + nc]
        cls = np.argmax(cls_scores, axis=1)
        score = cls_scores[np.arange(len(cls)), cls]
        keep = score > self.conf
        p, cls, score = p[keep], cls[keep], score[keep]
        xywh = p[:, :4].astype(np.float64)
        boxes = np.empty_like(xywh)
        boxes[:, 0] = xywh[:, 0] - xywh[:, 2] / 2
        boxes[:, 1] = xywh[:, 1] - xywh[:, 3] / 2
        boxes[:, 2] = xywh[:, 0] + xywh[:, 2] / 2
        boxes[:, 3] = xywh[:, 1] + xywh[:, 3] / 2
        offset = cls[:, None].astype(np.float64) * 7680.0  # ultralytics' max_wh
        k = nms(boxes + offset, score, self.iou)[: self.max_det]
        return boxes[k], score[k].astype(np.float64), cls[k], p[k, 4 + nc :].astype(np.float32)

    def masks(
        self,
        coeffs: np.ndarray,
        protos: np.ndarray,
        boxes_orig: np.ndarray,
        info: LetterboxInfo,
    ) -> np.ndarray:
        """(N, H, W) bool masks at the original resolution (see the module docstring)."""
        n = len(coeffs)
        H, W = info.orig_shape
        out = np.zeros((n, H, W), dtype=bool)
        if n == 0:
            return out
        nm, mh, mw = protos.shape
        sh, sw = info.input_shape
        gx, gy = info.gain
        # original pixel centres -> input coordinates -> prototype index coordinates
        ux = ((np.arange(W) + 0.5) * gx + info.pad[0]) * (mw / sw) - 0.5
        vy = ((np.arange(H) + 0.5) * gy + info.pad[1]) * (mh / sh) - 0.5
        fields = (coeffs @ protos.reshape(nm, -1)).reshape(n, mh, mw)
        for i in range(n):
            x1, y1, x2, y2 = boxes_orig[i]
            c0 = max(int(np.floor(x1 - 0.5)) + 1, 0)
            c1 = min(int(np.ceil(x2 - 0.5)), W)
            r0 = max(int(np.floor(y1 - 0.5)) + 1, 0)
            r1 = min(int(np.ceil(y2 - 0.5)), H)
            if c1 <= c0 or r1 <= r0:
                continue
            xs = ux[c0:c1]
            ys = vy[r0:r1]
            out[i, r0:r1, c0:c1] = _sample_bilinear(fields[i], ys, xs) > 0.0
        return out

    # -- the whole thing ---------------------------------------------------------------------
    def detect(self, rgb: np.ndarray, imgsz: int | None = None) -> list[InstanceMask]:
        t0 = time.perf_counter()
        x, info = self.preprocess(rgb, imgsz)
        t1 = time.perf_counter()
        preds, protos = self.forward(x)
        t2 = time.perf_counter()
        boxes, scores, classes, coeffs = self.decode(preds, protos)
        boxes_orig = info.to_original(boxes)
        masks = self.masks(coeffs, protos, boxes_orig, info)
        t3 = time.perf_counter()
        self.last_timing = {
            "preprocess_ms": 1e3 * (t1 - t0),
            "inference_ms": 1e3 * (t2 - t1),
            "postprocess_ms": 1e3 * (t3 - t2),
        }
        out = []
        for i in range(len(boxes)):
            if not masks[i].any():  # as ultralytics: only predictions with a mask
                continue
            c = int(classes[i])
            label = self.names[c] if c < len(self.names) else str(c)
            out.append(InstanceMask(label, c, float(scores[i]), boxes_orig[i], masks[i]))
        return out


def _sample_bilinear(field: np.ndarray, ys: np.ndarray, xs: np.ndarray) -> np.ndarray:
    """Bilinear samples of a 2-D field at index coordinates ys x xs (grid), edges clamped as
    PyTorch's align_corners=False interpolation clamps them."""
    h, w = field.shape
    ys = np.clip(ys, 0.0, h - 1)
    xs = np.clip(xs, 0.0, w - 1)
    y0 = np.floor(ys).astype(np.int64)
    x0 = np.floor(xs).astype(np.int64)
    y1 = np.minimum(y0 + 1, h - 1)
    x1 = np.minimum(x0 + 1, w - 1)
    fy = (ys - y0)[:, None]
    fx = (xs - x0)[None, :]
    top = field[y0][:, x0] * (1 - fx) + field[y0][:, x1] * fx
    bot = field[y1][:, x0] * (1 - fx) + field[y1][:, x1] * fx
    return top * (1 - fy) + bot * fy
