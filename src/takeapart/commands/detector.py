"""`takeapart detector dataset|train|export|eval`: the perception model's life cycle.

    takeapart detector dataset --out DIR --count N [--seed N] [--width W --height H]
                               [--pack-yaw-deg D] [--pack-shift-m M] [--distractors N]
                               [--jobs J] [--json]
    takeapart detector train   --data DIR/data.yaml --out DIR [--epochs E] [--imgsz 320|640]
                               [--seed N] [--batch B] [--json]          (needs the [train] extra)
    takeapart detector export  --weights best.pt --out model.onnx [--imgsz 320] [--opset 17]
                               [--static]                               (needs the [train] extra)
    takeapart detector quantize --out model.int8.onnx [--model FILE] [--calib-count N]
                               [--calib-seed N] [--json]                (needs the [quant] extra)
    takeapart detector eval    [--data DIR | --count N --seed N [--pack-yaw-deg D]
                               [--pack-shift-m M] [--distractors N]]
                               [--model FILE | --precision float32|int8]
                               [--imgsz N] [--rect] [--json]

The data set, training and export are in `takeapart.perception.dataset` and
`takeapart.perception.training`; the int8 copy in `takeapart.perception.quantize`; the
evaluation in `takeapart.perception.evaluate`. With --json stdout holds one JSON object and
nothing else; progress goes to stderr.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from takeapart.errors import UserError
from takeapart.fileio import to_json

detector_app = typer.Typer(
    name="detector",
    help="The perception model: synthetic data set, training, ONNX export, evaluation.",
    no_args_is_help=True,
    add_completion=False,
)


def _emit(obj: dict, as_json: bool, human: str) -> None:
    if as_json:
        print(to_json(obj))
    else:
        print(human)


PackYaw = Annotated[
    float | None,
    typer.Option("--pack-yaw-deg", help="The whole pack turned per image by a yaw from +-this "
                 "(deg, 0 to 180; default 180: any yaw; 0 with --pack-shift-m 0: the cell "
                 "file's own pose, as the shipped detector's data set)"),
]
PackShift = Annotated[
    float | None,
    typer.Option("--pack-shift-m", help="... and shifted by up to +-this in x and y (m, 0 to "
                 "0.3; default 0.1)"),
]

Distractors = Annotated[
    int | None,
    typer.Option("--distractors", help="Up to this many unlabelled boxes on and around the "
                 "pack per image (0 to 6; default 3; 0: none, as the shipped detector's data "
                 "set)"),
]


@detector_app.command("dataset")
def dataset(
    out: Annotated[Path | None, typer.Option("--out", help="Folder to write into.")] = None,
    count: Annotated[int, typer.Option("--count", help="Number of images.")] = 400,
    seed: Annotated[int, typer.Option("--seed", min=0, help="Random seed.")] = 0,
    width: Annotated[int, typer.Option("--width", help="Image width (px).")] = 640,
    height: Annotated[int, typer.Option("--height", help="Image height (px).")] = 480,
    jobs: Annotated[int, typer.Option("--jobs", help="Worker processes.")] = 1,
    pack_yaw_deg: PackYaw = None,
    pack_shift_m: PackShift = None,
    distractors: Distractors = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Render a synthetic YOLO-seg data set (train/val/test) from the simulated cell."""
    from takeapart.perception.dataset import DatasetConfig, _stderr_progress, write_dataset

    if out is None:
        raise UserError("detector dataset: give the output folder with --out DIR")
    if jobs < 1:
        raise UserError(f"detector dataset: --jobs {jobs}: expected a positive integer")
    cfg = DatasetConfig.given(count=count, seed=seed, width=width, height=height,
                              pack_yaw_deg=pack_yaw_deg, pack_shift_m=pack_shift_m,
                              max_distractors=distractors)  # fmt: skip
    summary = write_dataset(out, cfg, jobs=jobs, progress=_stderr_progress)
    s = summary["splits"]
    _emit(
        summary,
        as_json,
        f"wrote {count} images to {out} (train {s['train']}, val {s['val']}, "
        f"test {s['test']}); data file {summary['data_yaml']}",
    )


@detector_app.command("train")
def train(
    data: Annotated[Path | None, typer.Option("--data", help="ultralytics data.yaml.")] = None,
    out: Annotated[Path | None, typer.Option("--out", help="Run folder.")] = None,
    epochs: Annotated[int, typer.Option("--epochs", help="Training epochs.")] = 30,
    imgsz: Annotated[int, typer.Option("--imgsz", help="Input size (320 or 640).")] = 320,
    seed: Annotated[int, typer.Option("--seed", min=0, help="Random seed.")] = 0,
    batch: Annotated[int, typer.Option("--batch", help="Batch size.")] = 16,
    workers: Annotated[int, typer.Option("--workers", help="Data-loader workers.")] = 2,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Train YOLOv8n-seg from its yaml (no pretrained weights) on the CPU."""
    from takeapart.perception.training import train_detector

    if data is None or out is None:
        raise UserError("detector train: give --data DIR/data.yaml and --out DIR")
    summary = train_detector(
        data, out, epochs=epochs, imgsz=imgsz, seed=seed, batch=batch, workers=workers
    )
    _emit(
        summary,
        as_json,
        f"trained {epochs} epochs in {summary['train_wall_s']} s; weights {summary['weights']}",
    )


@detector_app.command("export")
def export(
    weights: Annotated[Path | None, typer.Option("--weights", help="Trained .pt file.")] = None,
    out: Annotated[Path | None, typer.Option("--out", help="ONNX file to write.")] = None,
    imgsz: Annotated[int, typer.Option("--imgsz", help="Export input size.")] = 320,
    opset: Annotated[int, typer.Option("--opset", help="ONNX opset.")] = 17,
    static: Annotated[
        bool, typer.Option("--static", help="Fixed input size instead of dynamic H, W.")
    ] = False,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Export trained weights to ONNX (dynamic height and width unless --static)."""
    from takeapart.perception.training import export_onnx

    if weights is None or out is None:
        raise UserError("detector export: give --weights FILE.pt and --out FILE.onnx")
    path = export_onnx(weights, out, imgsz=imgsz, opset=opset, dynamic=not static)
    size = path.stat().st_size
    _emit(
        {"onnx": str(path), "bytes": size, "opset": opset, "dynamic": not static},
        as_json,
        f"wrote {path} ({size / 1e6:.1f} MB, opset {opset})",
    )


@detector_app.command("quantize")
def quantize(
    out: Annotated[Path | None, typer.Option("--out", help="int8 ONNX file to write.")] = None,
    model: Annotated[
        Path | None, typer.Option("--model", help="float ONNX model (default: the shipped one).")
    ] = None,
    calib_count: Annotated[
        int, typer.Option("--calib-count", help="Rendered calibration images.")
    ] = 64,
    calib_seed: Annotated[
        int, typer.Option("--calib-seed", min=0, help="Seed of the calibration images.")
    ] = 777,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Static int8 copy of the detector (onnxruntime's QDQ), calibrated on rendered images."""
    from takeapart.perception.quantize import quantize_detector

    if out is None:
        raise UserError("detector quantize: give the file to write with --out FILE.onnx")
    summary = quantize_detector(
        model, out, calib_count=calib_count, calib_seed=calib_seed,
        progress=lambda msg: print(msg, file=sys.stderr, flush=True),
    )  # fmt: skip
    _emit(
        summary,
        as_json,
        f"wrote {summary['out']} ({summary['bytes_out'] / 1e6:.1f} MB; "
        f"{summary['float_nodes']} of {summary['nodes']} nodes kept in float)",
    )


@detector_app.command("eval")
def evaluate(
    data: Annotated[
        Path | None, typer.Option("--data", help="Data set folder (or its data.yaml).")
    ] = None,
    model: Annotated[
        Path | None, typer.Option("--model", help="ONNX model (default: the shipped one).")
    ] = None,
    imgsz: Annotated[
        int | None, typer.Option("--imgsz", help="Input size (default: the model's).")
    ] = None,
    precision: Annotated[
        str | None, typer.Option("--precision", help="float32 or int8: which shipped model "
                                 "(instead of --model)")
    ] = None,
    rect: Annotated[
        bool, typer.Option("--rect", help="Pad the letterbox only to the stride (32), not to "
                           "a square: 320x256 instead of 320x320 for a 640x480 frame")
    ] = False,
    split: Annotated[str, typer.Option("--split", help="Which split to score.")] = "test",
    count: Annotated[
        int, typer.Option("--count", help="Images generated when --data is not given.")
    ] = 20,
    seed: Annotated[
        int, typer.Option("--seed", min=0, help="Seed of the generated test set.")
    ] = 12345,
    repeats: Annotated[int, typer.Option("--repeats", help="Timing repeats per size.")] = 10,
    depth_noise: Annotated[
        str,
        typer.Option("--depth-noise", help="off, or d435: the 3-D localisation again on the "
                     "depth with a RealSense D435's noise on, reported beside (noisy_*)"),
    ] = "off",
    screw_pass: Annotated[
        bool,
        typer.Option("--screw-pass/--no-screw-pass", help="the second pass over each detected "
                     "module that finds its screws from colour and depth (on the noisy depth "
                     "with --depth-noise)"),
    ] = True,
    pack_yaw_deg: PackYaw = None,
    pack_shift_m: PackShift = None,
    distractors: Distractors = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """mAP (box, mask), 3-D localisation error and CPU inference time on a test split."""
    from takeapart.commands.options import check_depth_noise

    check_depth_noise(depth_noise)
    if precision is not None:
        from takeapart.perception.detector import shipped_model_path

        if model is not None:
            raise UserError("detector eval: give --model FILE or --precision, not both")
        model = shipped_model_path(precision)
    from takeapart.perception.evaluate import evaluate_detector, format_report
    from takeapart.sim.depth_noise import make

    report = evaluate_detector(
        data=data,
        model=model,
        imgsz=imgsz,
        rect=rect,
        split=split,
        count=count,
        seed=seed,
        repeats=repeats,
        progress=lambda msg: print(msg, file=sys.stderr, flush=True),
        depth_noise=make(depth_noise),
        screw_pass=screw_pass,
        pack_yaw_deg=pack_yaw_deg,
        pack_shift_m=pack_shift_m,
        max_distractors=distractors,
    )
    _emit(report, as_json, format_report(report))


def register(app: typer.Typer) -> None:
    app.add_typer(detector_app, name="detector")
