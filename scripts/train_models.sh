#!/usr/bin/env bash
# Regenerate the four TP-GMMs shipped in the package (case study III: "four TP-GMM models: two
# for the pick phase (one per robot) and two for the place phase"):
#
#   1. takeapart demos: 40 checked expert demonstrations per (robot, stage), fixed seeds;
#   2. takeapart learn, K by BIC over 2..10: the BIC table of every model;
#   3. takeapart learn --components 5: the shipped models, K = 5 as in the paper (BIC keeps
#      falling up to the top of any range we tried: docs/demonstrations.md says why);
#   4. the K = 5 models are stored with the full BIC table of step 2 (bic.chosen = 5, the
#      fixed K; the table's minimum is still there to read) and the demonstrations' final
#      joint configurations (the learned goal branch) into src/takeapart/data/models/.
#
# Deterministic: the same seeds and the same code give the same files byte for byte. A few
# minutes on one core. The shipped files are the models this script made at 4909885, later
# renamed ur10e.<tool>.<stage> (c0f7963). Since afb2689 (demonstrations drawn in the pack
# frame) it draws other demonstrations and writes them under the robot names r1 and r2. So the
# shipped models are kept as they were, because every figure of the main job rests on them.
# Their goal_configurations (the learned goal branch) come from 4909885's own demonstrations,
# regenerated with the same seeds: the same sample counts and durations, and their training
# gives the shipped parameters to 3e-13 (docs/demonstrations.md).
#
#   scripts/train_models.sh
#   TAKEAPART="python my_cli.py" scripts/train_models.sh     # another way to call the CLI
#
# Demonstrations, intermediate stores and JSON summaries go to build/demos/ (git-ignored).
set -euo pipefail
cd "$(dirname "$0")/.."

TAKEAPART=${TAKEAPART:-.venv/bin/takeapart}
PYTHON=${PYTHON:-.venv/bin/python}
DEMOS=build/demos
MODELS=src/takeapart/data/models
COUNT=40          # demonstrations per model
K_MIN=2
K_MAX=10
K_SHIPPED=5

rm -rf "$DEMOS/bic" "$DEMOS/fixed"
mkdir -p "$DEMOS" "$MODELS"
$TAKEAPART demos --robot r1 --stage pick  --count $COUNT --seed 101 --out "$DEMOS/r1.pick.npz"  --json > "$DEMOS/r1.pick.json"
$TAKEAPART demos --robot r1 --stage place --count $COUNT --seed 102 --out "$DEMOS/r1.place.npz" --json > "$DEMOS/r1.place.json"
$TAKEAPART demos --robot r2 --stage pick  --count $COUNT --seed 201 --out "$DEMOS/r2.pick.npz"  --json > "$DEMOS/r2.pick.json"
$TAKEAPART demos --robot r2 --stage place --count $COUNT --seed 202 --out "$DEMOS/r2.place.npz" --json > "$DEMOS/r2.place.json"

FILES=("$DEMOS/r1.pick.npz" "$DEMOS/r1.place.npz" "$DEMOS/r2.pick.npz" "$DEMOS/r2.place.npz")
$TAKEAPART learn --demos "${FILES[@]}" --out "$DEMOS/bic" --k-min $K_MIN --k-max $K_MAX \
    --seed 0 --json > "$DEMOS/learn_bic.json"
$TAKEAPART learn --demos "${FILES[@]}" --out "$DEMOS/fixed" --components $K_SHIPPED \
    --seed 0 --json > "$DEMOS/learn_fixed.json"

"$PYTHON" - "$DEMOS/bic" "$DEMOS/fixed" "$MODELS" <<'PY'
import sys

from takeapart.learning.gmm import BicTable
from takeapart.learning.store import ModelStore

bic, fixed, out = (ModelStore(p) for p in sys.argv[1:4])
for e in fixed.list():
    m = fixed.get(e.robot, e.stage)
    table = bic.get(e.robot, e.stage).bic
    row = table.row(m.components)  # the same fit: time-based init, same data, same seed
    assert abs(row.log_likelihood - m.bic.row(m.components).log_likelihood) < 1e-6
    path = out.put(e.robot, e.stage, m.model,
                   BicTable(table.rows, table.n_samples, m.components), m.training, m.goal_q)
    print(f"{e.robot}/{e.stage}: K = {m.components} (BIC minimum at K = {table.best_k}) "
          f"-> {path}", file=sys.stderr)
PY
echo "models written to $MODELS (BIC tables in $DEMOS/learn_bic.json)" >&2
