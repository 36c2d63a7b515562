import sys, numpy as np, tempfile
from pathlib import Path
from takeapart.experiments.stress import prepare_cell, trial_seed
from takeapart.world.cell import Cell
from takeapart.planning import goals
from takeapart.planning.queries import build_scenes, pick_goal, place_goal, start_configuration
from takeapart.planning.validity import FastValidity
from takeapart.planning.learned_goal import store_scorer
tot = diff = 0; cells = 0
for i in range(int(sys.argv[1])):
    s = trial_seed(1, i)
    with tempfile.TemporaryDirectory() as d:
        try:
            cell = Cell.load(prepare_cell("random", s, Path(d)))
        except Exception as e:
            continue
    cells += 1
    for r in cell.robots:
        for c in cell.components:
            for st in ("pick", "place"):
                try:
                    if st == "place" and c.label not in cell.dropoffs: continue
                    scenes = build_scenes(cell, r.name, target=c, stage=st)
                    v = FastValidity(scenes.fast)
                    T = pick_goal(c) if st == "pick" else place_goal(cell, c)
                    q0 = start_configuration(cell, r.name, st, c, v)
                except Exception:
                    continue
                b = goals.branches(r, v, T, q0)
                if not b.valid.any(): continue
                sc = store_scorer(cell, r.name, st)
                i1 = goals.learned_valid(b, sc(b.q[b.valid])); j = goals.nearest_valid(b)
                tot += 1; diff += i1 != j
                if i1 != j:
                    print(f"cell {s} {r.name} {c.id} {st}: nearest {j} ({np.linalg.norm(b.q[j]-q0):.2f} rad), learned {i1} ({np.linalg.norm(b.q[i1]-q0):.2f} rad)", file=sys.stderr)
print(f"random cells {cells}, queries {tot}, learned != nearest {diff}", file=sys.stderr)
