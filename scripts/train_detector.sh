#!/usr/bin/env bash
# Regenerate the detector shipped in the package (docs/perception.md):
#   synthetic data set (takeapart detector dataset, fixed seed)
#   -> YOLOv8n-seg from its yaml, no pretrained weights (takeapart detector train, CPU)
#   -> ONNX, dynamic H and W, opset 17 (takeapart detector export)
#   -> test-split figures (takeapart detector eval, onnxruntime, no torch)
#   -> src/takeapart/data/detector/yolov8n_seg.onnx and yolov8n_seg.metrics.json
#   -> ultralytics' own predictions on three test images, the fixture of
#      tests/perception/test_detector.py (tests/perception/fixtures/)
#
# Training needs the [train] extra (torch, ultralytics; about 5.5 GB) in its own venv, never
# in .venv:   python3 -m venv .venv-train && .venv-train/bin/pip install -e '.[train]' onnxslim
# On 2 CPU cores it takes about an hour (400 images rendered in ~8 min; 30 epochs at 320 px).
#
#   scripts/train_detector.sh
#   TAKEAPART="python my_cli.py" scripts/train_detector.sh
#
# Data set, run folder and logs go to out/detector/ (git-ignored).
set -euo pipefail
cd "$(dirname "$0")/.."

TRAIN_VENV=${TRAIN_VENV:-.venv-train}
TAKEAPART=${TAKEAPART:-$TRAIN_VENV/bin/takeapart}
OUT=${OUT:-out/detector}
MODEL_DIR=src/takeapart/data/detector
FIXTURES=tests/perception/fixtures
COUNT=400      # images: 320 train / 40 val / 40 test
DATA_SEED=7
EPOCHS=30
IMGSZ=320
TRAIN_SEED=0

if [ ! -x "$TRAIN_VENV/bin/python" ]; then
  python3 -m venv "$TRAIN_VENV"
  "$TRAIN_VENV/bin/pip" install -e '.[train]' onnxslim
fi
mkdir -p "$OUT" "$MODEL_DIR" "$FIXTURES"
export YOLO_CONFIG_DIR="$PWD/$OUT/.ultralytics"

# the shipped network's data set: every image on the cell file's own pack pose, no distractors
# (drawn before the data set turned the pack and added them; drop the three flags to train on
# turned and shifted packs among distractors)
DATASET_CMD="takeapart detector dataset --out $OUT/data --count $COUNT --seed $DATA_SEED --pack-yaw-deg 0 --pack-shift-m 0 --distractors 0"
TRAIN_CMD="takeapart detector train --data $OUT/data/data.yaml --out $OUT/run --epochs $EPOCHS --imgsz $IMGSZ --seed $TRAIN_SEED"
EXPORT_CMD="takeapart detector export --weights $OUT/run/train/weights/best.pt --out $MODEL_DIR/yolov8n_seg.onnx --imgsz $IMGSZ"
EVAL_CMD="takeapart detector eval --data $OUT/data --json"

[ -f "$OUT/data/dataset.json" ] || $TAKEAPART ${DATASET_CMD#takeapart } --json > "$OUT/dataset.json"
cp "$OUT/data/dataset.json" "$OUT/dataset.json"
$TAKEAPART ${TRAIN_CMD#takeapart } --json > "$OUT/train.json"
$TAKEAPART ${EXPORT_CMD#takeapart } --json > "$OUT/export.json"
$TAKEAPART ${EVAL_CMD#takeapart } > "$OUT/eval.json"

# ultralytics' own predictions (PyTorch weights) on three test images: the decoder's fixture
IMAGES=$(ls "$OUT/data/images/test"/*.png | head -3)
for f in $IMAGES; do cp "$f" "$FIXTURES/detector_$(basename "$f")"; done
"$TRAIN_VENV/bin/python" - "$OUT" "$MODEL_DIR" "$FIXTURES" "$IMGSZ" \
    "$DATASET_CMD" "$TRAIN_CMD" "$EXPORT_CMD" "$EVAL_CMD" <<'PY'
import json, sys
from pathlib import Path
from takeapart.perception.training import reference_predictions, write_model_metrics

out, model_dir, fixtures, imgsz = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3]), int(sys.argv[4])
commands = sys.argv[5:]
onnx = model_dir / "yolov8n_seg.onnx"
images = sorted(fixtures.glob("detector_*.png"))
reference_predictions(out / "run/train/weights/best.pt", images, fixtures / "detector_reference.json",
                      imgsz=imgsz, onnx_model=onnx)
load = lambda p: json.loads((out / p).read_text())
write_model_metrics(model_dir / "yolov8n_seg.metrics.json", commands, load("dataset.json"),
                    load("train.json"), load("eval.json"), onnx)
print(f"wrote {onnx} and its metrics; fixtures in {fixtures}", file=sys.stderr)
PY
