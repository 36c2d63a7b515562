import sys, json
import takeapart.loop_schedule as L
L.RESERVE_GAP_M = float(sys.argv[2])
from takeapart.world.cell import Cell
from takeapart.experiments.case3 import run_case3
seed = int(sys.argv[1])
res, rec, swept = run_case3(Cell.load(), "gmm", seed, schedule="concurrent")
print("RESULT gap", L.RESERVE_GAP_M, "seed", seed, "makespan %.1f" % res["makespan_s"], "completed", len(res["completed"]), "failed", res["failed"], "collisions", res["collisions"], "min_sep", res.get("min_separation_m"), "conc %.1f" % res["concurrent_motion_s"], "replans", sum(o.get("replans",0) for o in res["objects"]), "near", sum(o.get("near_collisions",0) for o in res["objects"]), file=sys.stderr)
