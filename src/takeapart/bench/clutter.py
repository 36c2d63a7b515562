"""The cluttered planning queries: scenes where the straight joint path is blocked.

Five kinds, generated in turn from one seeded Generator on the built-in cell (the benchmark is
an experiment on that cell, so it may name its components and robots):

- `shelf`: a plate (0.25-0.45 m square, 2 cm thick) and one or two bars over the pack,
  across the straight joint path's TCP at a random phase;
- `box`: a box (0.12-0.28 m) at the TCP of the straight joint path's midpoint (random phase
  0.3-0.7, offset a few cm), between start and goal;
- `parked`: the other robot parked with its TCP (tool down, random yaw) at the straight
  path's mid TCP, raised 5-25 cm: its arm is in the way;
- `passage`: the other robot parked on one side of the straight path's mid TCP and a pillar
  (0.08-0.12 m square, 0.7 m high) on the other side, a gap of 0.30-0.45 m between them,
  and a bar over the mid TCP: the way through is between the two arms;
- `wrist`: a box (0.10-0.16 m) around the wrist 1 - wrist 2 housings (half of the queries)
  or the elbow of the goal's nearest IK branch (the configuration the straight path ends at),
  so the goal needs another branch (a wrist flip, or elbow/shoulder), and a smaller box
  (0.10-0.18 m) at the straight path's mid TCP.

Every query is a pick (observation configuration -> pre-grasp above a component) or a place
(lifted grasp over the pack -> above the component's drop-off slot), robot and component at
random. A candidate is kept only when (1) its start is valid, (2) its goal has a valid IK
branch, (3) the straight joint path from the start to every valid goal branch is invalid
(`FastValidity.check_edge`, the planners' own certified edge check), and (4) a long
reference search solves it: RRTConnect, uniform sampling, MoveIt's goal states, up to
`REFERENCE_TIME_S` (10 s). The reference path (simplified, densely re-checked) is stored
with the query, so solvability is re-shown by re-checking that path, without a search.

The set is generated once (`python -m takeapart.bench.clutter --write`, about ten minutes on
one core) and ships as `takeapart/data/bench/clutter_queries.json`; `load_queries` reads it.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from takeapart.world.cell import Box, Cell

KINDS = ("shelf", "box", "parked", "passage", "wrist")
REFERENCE_TIME_S = 10.0
DATA_PATH = Path(__file__).resolve().parents[1] / "data" / "bench" / "clutter_queries.json"
FORMAT = "takeapart-clutter-queries/1"
ALLOCATION = {  # the components each robot's tool takes (case study III)
    "r1": ("cable_1", "busbar_1", "service_plug_1"),
    "r2": ("leaf_cell_1", "leaf_cell_2", "leaf_cell_3"),
}


@dataclass(frozen=True, eq=False)
class ClutterQuery:
    name: str
    kind: str
    robot: str
    stage: str
    target: str
    q_start: np.ndarray
    T_goal: np.ndarray
    others: dict[str, np.ndarray]
    boxes: tuple[Box, ...]
    reference_path: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    reference_s: float = float("nan")

    def to_dict(self) -> dict:
        return {
            "name": self.name, "kind": self.kind, "robot": self.robot, "stage": self.stage,
            "target": self.target, "q_start": self.q_start.tolist(),
            "T_goal": self.T_goal.tolist(),
            "others": {k: np.asarray(v).tolist() for k, v in self.others.items()},
            "boxes": [{"name": b.name, "T_world_box": b.T_world_box.tolist(),
                       "size": np.asarray(b.size).tolist()} for b in self.boxes],
            "reference_path": np.round(self.reference_path, 12).tolist(),
            "reference_s": self.reference_s,
        }  # fmt: skip

    @classmethod
    def from_dict(cls, d: dict) -> ClutterQuery:
        return cls(
            d["name"], d["kind"], d["robot"], d["stage"], d["target"],
            np.asarray(d["q_start"], float), np.asarray(d["T_goal"], float),
            {k: np.asarray(v, float) for k, v in d["others"].items()},
            tuple(Box(b["name"], np.asarray(b["T_world_box"], float), np.asarray(b["size"], float))
                  for b in d["boxes"]),
            np.asarray(d["reference_path"], float).reshape(-1, 6), float(d["reference_s"]),
        )  # fmt: skip


def scenes_for(cell: Cell, q: ClutterQuery):
    """The exact and the fast scene of a query: the cell's scene for the stage (components
    as boxes, the target excluded for a pick; no attached part), the other robot where the
    query parks it, and the query's boxes."""
    from takeapart.planning.queries import build_scenes

    sc = build_scenes(cell, q.robot, q.others, target=cell.component(q.target), stage="pick")
    for b in q.boxes:
        sc.exact.add_box(b)
        sc.fast.add_box(b)
    return sc


def _box(name: str, centre, size, yaw: float = 0.0) -> Box:
    T = np.eye(4)
    c, s = np.cos(yaw), np.sin(yaw)
    T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = centre
    return Box(name, T, np.asarray(size, dtype=float), (0.8, 0.4, 0.2, 1.0))


def _tool_down(p, yaw: float) -> np.ndarray:
    T = np.eye(4)
    c, s = np.cos(yaw), np.sin(yaw)
    T[:3, :3] = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = p
    return T


class Generator:
    """Candidate queries of each kind and the checks that keep them (module docstring)."""

    def __init__(self, cell: Cell, rng: np.random.Generator, reference_time_s: float):
        self.cell = cell
        self.rng = rng
        self.reference_time_s = reference_time_s
        self.tried = {k: 0 for k in KINDS}

    # -- the parts of a candidate -----------------------------------------------------------
    def _base(self):
        from takeapart.planning.queries import (
            build_scenes,
            pick_goal,
            place_goal,
            start_configuration,
        )
        from takeapart.planning.validity import FastValidity

        robot = str(self.rng.choice(list(ALLOCATION)))
        target = str(self.rng.choice(ALLOCATION[robot]))
        stage = str(self.rng.choice(["pick", "place"]))
        comp = self.cell.component(target)
        sc = build_scenes(self.cell, robot, None, target=comp, stage="pick")
        qs = start_configuration(self.cell, robot, stage, comp, FastValidity(sc.fast))
        T = pick_goal(comp) if stage == "pick" else place_goal(self.cell, comp)
        T = T.copy()
        T[2, 3] += float(self.rng.uniform(0.0, 0.08))
        return robot, target, stage, qs, T

    def _straight(self, robot: str, qs: np.ndarray, T: np.ndarray):
        r = self.cell.robot(robot)
        qg = r.ik.solve_nearest(T, qs)
        return qg

    def candidate(self, kind: str, i: int) -> ClutterQuery | None:
        rng = self.rng
        robot, target, stage, qs, T = self._base()
        r = self.cell.robot(robot)
        other = next(o for o in self.cell.robots if o.name != robot)
        qg = self._straight(robot, qs, T)
        if qg is None:
            return None
        s = float(rng.uniform(0.3, 0.7))
        q_mid = qs + s * (qg - qs)
        p_mid = r.kinematics.fk(q_mid)[:3, 3]
        others = {other.name: np.array(other.observation, dtype=float)}
        boxes: list[Box] = []
        if kind == "shelf":
            w = rng.uniform(0.25, 0.45, 2)
            boxes.append(_box("shelf", p_mid + [*rng.uniform(-0.05, 0.05, 2), 0.0],
                              [w[0], w[1], 0.02], float(rng.uniform(0, np.pi))))  # fmt: skip
            for k in range(int(rng.integers(1, 3))):
                z = p_mid[2] + float(rng.uniform(0.08, 0.25))
                boxes.append(_box(f"bar{k}", [p_mid[0], p_mid[1], z], [0.9, 0.03, 0.03],
                                  float(rng.uniform(0, np.pi))))  # fmt: skip
        elif kind == "box":
            c = p_mid + rng.uniform(-0.04, 0.04, 3)
            boxes.append(_box("box", c, rng.uniform(0.12, 0.28, 3), float(rng.uniform(0, np.pi))))
        elif kind in ("parked", "passage"):
            if kind == "parked":
                p = p_mid + [0.0, 0.0, float(rng.uniform(0.05, 0.25))]
            else:
                d = other.T_world_base[:3, 3] - r.T_world_base[:3, 3]
                d[2] = 0.0
                d /= np.linalg.norm(d)
                gap = float(rng.uniform(0.30, 0.45))
                p = p_mid + (0.5 * gap) * d + [0.0, 0.0, 0.1]
                side = p_mid - (0.5 * gap + 0.05) * d
                pw = float(rng.uniform(0.08, 0.12))
                boxes.append(_box("pillar", [side[0], side[1], 0.35], [pw, pw, 0.7]))
                boxes.append(_box("bar", [p_mid[0], p_mid[1], p_mid[2] + 0.22],
                                  [0.9, 0.03, 0.03], float(rng.uniform(0, np.pi))))  # fmt: skip
            q_o = other.ik.solve_nearest(_tool_down(p, float(rng.uniform(-np.pi, np.pi))),
                                         other.observation)  # fmt: skip
            if q_o is None:
                return None
            others = {other.name: q_o}
        elif kind == "wrist":
            P = r.kinematics.link_poses(qg)[:, :3, 3]
            # the wrist 1 - wrist 2 housings (moved by a wrist flip) or the elbow
            c = (0.5 * (P[4] + P[5]) if rng.random() < 0.5 else P[3]) + rng.uniform(-0.02, 0.02, 3)
            boxes.append(_box("wrist_block", c, rng.uniform(0.10, 0.16, 3),
                              float(rng.uniform(0, np.pi))))  # fmt: skip
            # and a small box on the straight path to the other branches' side
            c = p_mid + rng.uniform(-0.04, 0.04, 3)
            boxes.append(_box("box", c, rng.uniform(0.10, 0.18, 3), float(rng.uniform(0, np.pi))))
        return ClutterQuery(f"{kind}-{i:03d}-{robot}-{stage}-{target}", kind, robot, stage,
                            target, qs, T, others, tuple(boxes))  # fmt: skip

    def check(self, q: ClutterQuery) -> ClutterQuery | None:
        """The query with its reference path when it passes the checks (1)-(4), else None."""
        from takeapart.planning import goals
        from takeapart.planning.planner import plan_motion
        from takeapart.planning.validity import FastValidity

        sc = scenes_for(self.cell, q)
        v = FastValidity(sc.fast)
        r = self.cell.robot(q.robot)
        if not v.is_valid(q.q_start):
            return None
        b = goals.branches(r, v, q.T_goal, q.q_start)
        if not b.valid.any():
            return None
        if any(v.check_edge(q.q_start, g) for g in b.q[b.valid]):
            return None  # the straight joint path to some valid branch is free
        t0 = time.perf_counter()
        seed = int(self.rng.integers(1, 2**31 - 2))
        res = plan_motion(self.cell, sc, q.robot, q.q_start, stage=q.stage, T_goal=q.T_goal,
                          planner="default", goal_policy="moveit", seed=seed,
                          time_limit_s=self.reference_time_s, exact_check=False,
                          time_parameterise_path=False)  # fmt: skip
        dt = time.perf_counter() - t0
        if not res.success or not v.check_path(res.path)[0]:
            return None
        return ClutterQuery(q.name, q.kind, q.robot, q.stage, q.target, q.q_start, q.T_goal,
                            q.others, q.boxes, np.asarray(res.path), dt)  # fmt: skip


def generate(
    n: int, seed: int = 17, reference_time_s: float = REFERENCE_TIME_S, progress=None
) -> list[ClutterQuery]:
    """n queries, the kinds in turn; candidates that fail a check are redrawn."""
    cell = Cell.load()
    gen = Generator(cell, np.random.default_rng(seed), reference_time_s)
    out: list[ClutterQuery] = []
    i = 0
    while len(out) < n:
        kind = KINDS[len(out) % len(KINDS)]
        gen.tried[kind] += 1
        i += 1
        cand = gen.candidate(kind, len(out))
        if cand is None:
            continue
        got = gen.check(cand)
        if got is not None:
            out.append(got)
            if progress is not None:
                progress(len(out), n, got, dict(gen.tried))
    return out


def write_queries(queries: list[ClutterQuery], path: Path = DATA_PATH, meta: dict | None = None):
    from takeapart.fileio import atomic_write_json

    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_json(path, {"format": FORMAT, "meta": meta or {},
                             "queries": [q.to_dict() for q in queries]})  # fmt: skip


def load_queries(path: Path = DATA_PATH) -> list[ClutterQuery]:
    d = json.loads(Path(path).read_text())
    if d.get("format") != FORMAT:
        raise ValueError(f"{path}: format {d.get('format')!r}, expected {FORMAT!r}")
    return [ClutterQuery.from_dict(q) for q in d["queries"]]


def quick_subset(queries: list[ClutterQuery], n: int) -> list[ClutterQuery]:
    """The first n queries (the kinds come in turn, so every kind is there)."""
    return queries[:n]


if __name__ == "__main__":  # pragma: no cover - the generator's command line
    import argparse
    import os
    import sys

    ap = argparse.ArgumentParser(description="generate the cluttered planning queries")
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--seed", type=int, default=17)
    ap.add_argument("--out", type=Path, default=DATA_PATH)
    a = ap.parse_args()
    t0 = time.perf_counter()

    def show(k, n, q, tried):
        print(f"{k}/{n} {q.name} ref {q.reference_s:.2f}s tried {tried}", file=sys.stderr,
              flush=True)  # fmt: skip

    qs = generate(a.n, a.seed, progress=show)
    write_queries(qs, a.out, {"seed": a.seed, "n": a.n, "reference_time_s": REFERENCE_TIME_S,
                              "wall_s": time.perf_counter() - t0})  # fmt: skip
    os._exit(0)
