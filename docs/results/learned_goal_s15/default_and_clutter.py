import numpy as np
from collections import Counter
from takeapart.world.cell import Cell
from takeapart.planning import goals
from takeapart.planning.queries import build_scenes, pick_goal, place_goal, start_configuration
from takeapart.planning.validity import FastValidity
from takeapart.planning.learned_goal import store_scorer, branches_of, demonstrated_branches
from takeapart.planning.guidance import choose_model
from takeapart.learning.store import packaged_store
from takeapart.robots.singularity import SingularityMeasure
from takeapart.bench.clutter import load_queries, scenes_for
cell = Cell.load()
for r in cell.robots:
    for st in ("pick", "place"):
        gq = choose_model(cell, r.name, st, packaged_store()).goal_q
        print(r.name, st, dict(demonstrated_branches(SingularityMeasure.of(r), gq)))
diff = tot = 0
for r in cell.robots:
    for c in cell.components:
        for st in ("pick", "place"):
            try:
                scenes = build_scenes(cell, r.name, target=c, stage=st)
                v = FastValidity(scenes.fast)
                T = pick_goal(c) if st == "pick" else place_goal(cell, c)
                q0 = start_configuration(cell, r.name, st, c, v)
            except Exception as e:
                continue
            b = goals.branches(r, v, T, q0)
            if not b.valid.any(): continue
            sc = store_scorer(cell, r.name, st)
            i = goals.learned_valid(b, sc(b.q[b.valid])); j = goals.nearest_valid(b)
            tot += 1; diff += i != j
            if i != j: print("differs", r.name, c.id, st, "nearest", j, "learned", i, np.linalg.norm(b.q[i]-q0).round(2), np.linalg.norm(b.q[j]-q0).round(2))
print("default cell queries:", tot, "learned != nearest:", diff)
qs = load_queries(); diff = 0; kinds = Counter(); kd = Counter()
for q in qs:
    scenes = scenes_for(cell, q); r = cell.robot(q.robot)
    v = FastValidity(scenes.fast)
    b = goals.branches(r, v, q.T_goal, q.q_start)
    if not b.valid.any(): continue
    sc = store_scorer(cell, q.robot, q.stage)
    i = goals.learned_valid(b, sc(b.q[b.valid])); j = goals.nearest_valid(b)
    kinds[q.kind] += 1; kd[q.kind] += i != j; diff += i != j
print("clutter queries:", len(qs), "learned != nearest:", diff, dict(kd), dict(kinds))
