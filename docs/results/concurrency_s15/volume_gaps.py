"""Log region reservations, waits, and the full pick/place conflict matrix at the first choice."""
import sys, json, numpy as np
from takeapart.world.cell import Cell
from takeapart.experiments.case3 import run_case3
from takeapart import loop_schedule as ls

seed = int(sys.argv[1]) if len(sys.argv) > 1 else 1
log = []
orig_event = None
def setup(loop):
    orig = loop._event
    def ev(robot, kind, detail):
        log.append((round(loop.ex.t, 2), robot, kind, detail))
        orig(robot, kind, detail)
    loop._event = ev
    orig_next = loop._next_task
    state = {"done": False}
    def nt(attempts, busy=frozenset()):
        if not state["done"] and loop.workers is not None:
            state["done"] = True
            vols = {}
            for o in loop.book.objects:
                for r in loop.cell.robots:
                    if o.label not in [l for l in loop.cell.dropoffs]: pass
                T_pre, T_grasp = None, None
            # per robot, its capable tasks from the plan
            from takeapart.tasks.planner import plan_tasks
            plan = plan_tasks(loop.book, loop._capabilities(), loop.table, policy=loop.policy)
            for robot, tasks in plan.plan.items():
                for t in tasks:
                    T_pre, T_grasp = loop._pick_poses(t.id, robot)
                    obj = loop.book.get(t.id)
                    size = loop.extents.get(t.id, np.full(3, 0.05))
                    free = loop.slots.free(obj.label)
                    part = (np.linalg.inv(T_grasp) @ np.asarray(obj.T_world_obj, float), size)
                    vols[(robot, t.id, "pick")] = loop._work_volume(robot, "pick", [T_pre, T_grasp], part)
                    for k, sl in enumerate(free[:3]):
                        vols[(robot, t.id, f"place{k}")] = loop._work_volume(robot, "place", loop._slot_poses(T_grasp, sl, size), part)
                    print(robot, t.id, [d for d in t.depends_on], file=sys.stderr)
            keys = list(vols)
            for a in keys:
                for b in keys:
                    if b[0] != a[0] and a < b and vols[a] is not None and vols[b] is not None:
                        A, B = vols[a], vols[b]
                        d = np.linalg.norm(A.centers[:, None, :] - B.centers[None, :, :], axis=2)
                        g = (d - A.radii[:, None] - B.radii[None, :]).min()
                        print("GAP %.3f" % g, a[1], a[2], b[1], b[2], file=sys.stderr)
        return orig_next(attempts, busy)
    loop._next_task = nt

cell = Cell.load(None)
import takeapart.loop_schedule as L
orig_run = L.LoopSchedule._run_tasks
def stop_after(self, max_tasks):
    self.workers = None
    self.reservations = {}
    from takeapart.loop_workers import CooperativeTasks
    self.workers = CooperativeTasks(self.ex.step, lambda: self.ex.t)
    self._next_task({}, set())
    raise SystemExit
L.LoopSchedule._run_tasks = stop_after
try:
    res, rec, swept = run_case3(cell, "gmm", seed, setup=setup, schedule="concurrent")
except SystemExit:
    pass
raise SystemExit
for e in log:
    if e[2] in ("region_wait", "region_free", "task_start", "task_end", "region_step_back"):
        print(*e, file=sys.stderr)
print("makespan", res["makespan_s"], "completed", res["completed"], file=sys.stderr)
