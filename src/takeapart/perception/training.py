"""Training and ONNX export of the YOLOv8n-seg detector (the optional `[train]` extra).

Why a separate module, imported lazily
--------------------------------------
torch and ultralytics are several gigabytes; the default install runs the exported ONNX
model with onnxruntime (`takeapart.perception.detector`) and must not need them. Everything
here imports them inside the functions and turns their absence into a `UserError` that says
how to install the extra.

Offline by construction: the network is built from ultralytics' own `yolov8n-seg.yaml`
(`pretrained=False`, no weights downloaded), plots are off (they would fetch a font), and
``YOLO_CONFIG_DIR`` points into the run folder so nothing is written to the user's home.

Export: ONNX with **dynamic height and width** (batch 1), opset 17 (onnxruntime >= 1.17 runs
it), so that one shipped file runs at 320 and at 640 px; the input size the model was trained
at is kept in the file's metadata (`imgsz`) and is what `YoloSegDetector` uses by default.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import sys
import time
from pathlib import Path

from takeapart.errors import UserError
from takeapart.fileio import atomic_write_json

__all__ = ["require_train_extra", "train_detector", "export_onnx", "DEFAULT_OPSET"]

DEFAULT_OPSET = 17
MODEL_YAML = "yolov8n-seg.yaml"


def require_train_extra() -> None:
    """Raise a `UserError` naming the extra when torch or ultralytics is missing."""
    missing = []
    for mod in ("torch", "ultralytics"):
        try:
            __import__(mod)
        except ImportError:
            missing.append(mod)
    if missing:
        raise UserError(
            f"detector training needs {' and '.join(missing)}, which the default install "
            "leaves out: install the optional extra into its own virtual environment, e.g. "
            "`python3 -m venv .venv-train && .venv-train/bin/pip install -e '.[train]'` "
            "(see docs/perception.md)"
        )


def _offline_env(run_dir: Path) -> None:
    cfg = run_dir / ".ultralytics"
    cfg.mkdir(parents=True, exist_ok=True)
    os.environ.setdefault("YOLO_CONFIG_DIR", str(cfg))
    os.environ.setdefault("YOLO_OFFLINE", "1")


def train_detector(
    data_yaml: str | Path,
    out: str | Path,
    epochs: int = 30,
    imgsz: int = 320,
    seed: int = 0,
    batch: int = 16,
    workers: int = 2,
    patience: int = 100,
) -> dict:
    """Train YOLOv8n-seg from its yaml on ``data_yaml`` (CPU) into ``out/train``.

    Returns (and writes to ``out/train_summary.json``) the run's figures: wall time, the
    final validation mAPs and the path of the best weights.
    """
    data_yaml = Path(data_yaml)
    out = Path(out)
    if not data_yaml.is_file():
        raise UserError(f"detector train: --data {data_yaml}: no such file")
    if epochs < 1:
        raise UserError(f"detector train: --epochs {epochs}: expected a positive integer")
    if imgsz % 32 or imgsz < 64:
        raise UserError(f"detector train: --imgsz {imgsz}: expected a multiple of 32, >= 64")
    out.mkdir(parents=True, exist_ok=True)
    _offline_env(out)
    t0 = time.perf_counter()
    # ultralytics logs on stdout; --json owns stdout, so everything it prints goes to stderr
    # (its logger binds the stream current at import time, hence the import in here)
    with contextlib.redirect_stdout(sys.stderr):
        require_train_extra()
        from ultralytics import YOLO

        model = YOLO(MODEL_YAML)
        model.train(
            data=str(data_yaml.resolve()),
            epochs=int(epochs),
            imgsz=int(imgsz),
            seed=int(seed),
            deterministic=True,
            device="cpu",
            pretrained=False,
            batch=int(batch),
            workers=int(workers),
            project=str(out.resolve()),
            name="train",
            exist_ok=True,
            plots=False,
            amp=False,
            patience=int(patience),
            verbose=False,
        )
    wall = time.perf_counter() - t0
    run = out / "train"
    best = run / "weights" / "best.pt"
    metrics = _final_metrics(run / "results.csv")
    summary = {
        "data": str(data_yaml),
        "out": str(out),
        "weights": str(best),
        "model": MODEL_YAML,
        "pretrained": False,
        "epochs": int(epochs),
        "imgsz": int(imgsz),
        "seed": int(seed),
        "batch": int(batch),
        "device": "cpu",
        "train_wall_s": round(wall, 1),
        "val": metrics,
    }
    atomic_write_json(out / "train_summary.json", summary)
    return summary


def _final_metrics(results_csv: Path) -> dict:
    """The last epoch's validation mAPs from ultralytics' results.csv."""
    if not results_csv.exists():
        return {}
    import csv

    with results_csv.open() as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        return {}
    last = {k.strip(): v for k, v in rows[-1].items()}
    keys = {
        "box_map50": "metrics/mAP50(B)",
        "box_map50_95": "metrics/mAP50-95(B)",
        "mask_map50": "metrics/mAP50(M)",
        "mask_map50_95": "metrics/mAP50-95(M)",
    }
    return {k: float(last[v]) for k, v in keys.items() if v in last}


def export_onnx(
    weights: str | Path,
    out: str | Path,
    imgsz: int = 320,
    opset: int = DEFAULT_OPSET,
    dynamic: bool = True,
) -> Path:
    """Export ultralytics weights (.pt) to ONNX at ``out`` (a file path)."""
    weights = Path(weights)
    out = Path(out)
    if not weights.is_file():
        raise UserError(f"detector export: --weights {weights}: no such file")
    _offline_env(weights.parent)
    with contextlib.redirect_stdout(sys.stderr):
        require_train_extra()
        from ultralytics import YOLO

        model = YOLO(str(weights))
        produced = model.export(
            format="onnx",
            imgsz=int(imgsz),
            opset=int(opset),
            dynamic=bool(dynamic),
            simplify=True,
            batch=1,
            device="cpu",
        )
    out.parent.mkdir(parents=True, exist_ok=True)
    if Path(produced).resolve() != out.resolve():
        shutil.copyfile(produced, out)
    print(f"exported {weights} -> {out}", file=sys.stderr)
    return out


def load_summary(path: str | Path) -> dict:
    return json.loads(Path(path).read_text())


def reference_predictions(
    weights: str | Path,
    images: list[str | Path],
    out_json: str | Path,
    imgsz: int = 320,
    conf: float = 0.25,
    iou: float = 0.7,
    onnx_model: str | Path | None = None,
) -> dict:
    """ultralytics' own predictions (PyTorch weights) on ``images``, written as the JSON
    fixture that tests the numpy decoder (tests/perception/fixtures/): per image the boxes
    (original pixels, x1y1x2y2), classes, scores and mask polygons (``masks.xy``).

    ``rect=False`` makes ultralytics letterbox to the full square, as the ONNX detector does.
    """
    import hashlib

    _offline_env(Path(weights).parent)
    with contextlib.redirect_stdout(sys.stderr):
        require_train_extra()
        import ultralytics
        from ultralytics import YOLO

        model = YOLO(str(weights))
        out: dict = {
            "ultralytics": ultralytics.__version__,
            "weights": Path(weights).name,
            "imgsz": int(imgsz),
            "conf": float(conf),
            "iou": float(iou),
            "onnx_sha256": None,
            "images": [],
        }
        if onnx_model is not None:
            out["onnx_sha256"] = hashlib.sha256(Path(onnx_model).read_bytes()).hexdigest()
        for p in images:
            r = model.predict(
                source=str(p),
                imgsz=int(imgsz),
                conf=float(conf),
                iou=float(iou),
                rect=False,
                retina_masks=False,
                device="cpu",
                verbose=False,
            )[0]
            boxes = r.boxes
            polys = r.masks.xy if r.masks is not None else []
            preds = []
            for k in range(len(boxes)):
                c = int(boxes.cls[k])
                preds.append(
                    {
                        "class_id": c,
                        "label": r.names[c],
                        "score": round(float(boxes.conf[k]), 5),
                        "box": [round(float(v), 3) for v in boxes.xyxy[k].tolist()],
                        "polygon": [[round(float(x), 2), round(float(y), 2)] for x, y in polys[k]]
                        if k < len(polys)
                        else [],
                    }
                )
            out["images"].append({"file": Path(p).name, "predictions": preds})
    atomic_write_json(out_json, out)
    return out


def write_model_metrics(
    path: str | Path,
    commands: list[str],
    dataset: dict,
    train: dict,
    evaluation: dict,
    onnx_file: str | Path,
) -> dict:
    """The JSON that sits beside the shipped model: how it was made and how well it does."""
    import hashlib

    onnx_file = Path(onnx_file)
    keep_eval = {
        k: v
        for k, v in evaluation.items()
        if k not in ("model",)  # a machine-specific path
    }
    card = {
        "model": onnx_file.name,
        "sha256": hashlib.sha256(onnx_file.read_bytes()).hexdigest(),
        "bytes": onnx_file.stat().st_size,
        "architecture": "YOLOv8n-seg from ultralytics' yolov8n-seg.yaml, no pretrained weights",
        "input": "1x3xHxW float32 RGB in [0, 1], letterboxed; H, W dynamic (multiples of 32)",
        "opset": DEFAULT_OPSET,
        "classes": dataset.get("classes"),
        "commands": commands,
        "dataset": {
            k: dataset.get(k)
            for k in ("count", "seed", "width", "height", "splits", "split_fractions", "instances")
        },
        "training": {
            k: train.get(k)
            for k in ("epochs", "imgsz", "seed", "batch", "device", "train_wall_s", "model")
        },
        "validation_ultralytics": train.get("val"),
        "test": keep_eval,
    }
    atomic_write_json(path, card)
    return card
