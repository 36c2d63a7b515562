"""Random cells (`takeapart cell --random SEED`): a cell file drawn from a seed that passes
every self-check (`takeapart.cell_checks`), the test of "any cell, not one" (issue 15).

What is drawn (`np.random.default_rng(seed)`, one stream for all the tries, so a seed always
gives the same file):

- two robots facing each other across a table, `gap` 1.4-2.0 m between their bases, each base
  turned within +-45 deg of facing the pack; their tools (one three-finger gripper, one vacuum
  gripper) in a random order; one time in two a third UR10e on a table side, with a random
  known tool; every robot on a pedestal (`mount_for`) with an eye-in-hand camera and no
  observation pose in the file (computed from the pack: `Cell._auto_observation`);
- the pack at a random place on the table, turned by any yaw (+-180 deg), its tray as long as
  its 2-5 leaf-cell modules need; 0-2 busbars (between neighbouring modules), 0-2 cables and
  0-2 service plugs on the terminal strip, at least one of them; screws in random numbers,
  all `enabled: false` as in the built-in cell: the shipped detector has AP 0 on screws
  (issue 19), so a cell whose screws must be taken out cannot pass the detector check;
- one drop-off per class present, sized to hold the class's parts side by side and one more
  (`takeapart.tasks.placement.plan_slots`), on the table outside the pack, at a place where a
  robot with the class's tool reaches every slot;
- the fixed depth camera high over the long side that has no third robot, looking at the
  table's centre, far enough back to see the whole table.

A draw is kept when the cell loads and every self-check passes (the detector's run on the
rendered frames included); else the next draw, at most `max_tries`. No draw passing is a
`UserError` that gives the last reason. The written file holds the numbers rounded to 0.1 mm
(and 1e-4 rad), the cell checked is built from exactly those.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from takeapart.cell_checks import measured_sizes, plan_class_slots
from takeapart.config.schema import KNOWN_TOOLS, parse_cell
from takeapart.errors import ConfigError, UserError
from takeapart.loop_slots import class_gap_m
from takeapart.planning.sphere_scene import set_down_gap_m
from takeapart.tasks.lookup import LookupTable
from takeapart.tasks.placement import AreaFull, footprint_of
from takeapart.world.cell import Cell

TABLE_Y_M = 1.6
TABLE_H_M = 0.8
PEDESTAL_M = 0.30
MODULE_PITCH_M = 0.26  # leaf-cell modules side by side along the tray's x
HOME = [3.14159, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]
COLORS = {  # as the built-in cell: the detector was trained on these
    "leaf_cell": [0.72, 0.74, 0.78],
    "busbar": [0.85, 0.55, 0.20],
    "cable": [0.90, 0.35, 0.05],
    "service_plug": [0.10, 0.45, 0.85],
    "screw": [0.6, 0.6, 0.6],
}
SIZES = {
    "leaf_cell": [0.22, 0.30, 0.035],
    "busbar": [0.14, 0.03, 0.008],
    "cable": [0.30, 0.022, 0.022],
    "service_plug": [0.07, 0.05, 0.06],
    "screw": [0.012, 0.012, 0.008],
}
DROPOFF_EDGE_M = 0.02  # the area's margin around its grid of parts
DROPOFF_SPARE = 1  # places beyond the class's parts in every drop-off (`dropoff_size`)
DROPOFF_CLEAR_M = 0.06  # between a drop-off and the tray, or another drop-off
DROPOFF_STEP_M = 0.05  # candidate centres on the table


@dataclass(frozen=True)
class RandomCell:
    data: dict  # the cell file's contents
    cell: Cell
    checks: list  # the self-checks it passed
    frames: dict
    tries: int


def _wrap(a: float) -> float:
    return float(np.arctan2(np.sin(a), np.cos(a)))


def _rect(center, size, yaw: float) -> np.ndarray:
    """(4, 2) corners of a rectangle."""
    c, s = np.cos(yaw), np.sin(yaw)
    h = np.asarray(size, float)[:2] / 2
    local = np.array([[-h[0], -h[1]], [h[0], -h[1]], [h[0], h[1]], [-h[0], h[1]]])
    return np.asarray(center, float)[:2] + local @ np.array([[c, -s], [s, c]]).T


def _overlap(a: np.ndarray, b: np.ndarray, clear: float) -> bool:
    """Two convex polygons closer than `clear` along every separating axis (SAT)."""
    for poly in (a, b):
        for k in range(len(poly)):
            e = poly[(k + 1) % len(poly)] - poly[k]
            n = np.array([-e[1], e[0]]) / np.linalg.norm(e)
            pa, pb = a @ n, b @ n
            if pa.max() + clear <= pb.min() or pb.max() + clear <= pa.min():
                return False
    return True


def _pack(rng: np.random.Generator) -> tuple[dict, int]:
    """The pack's tray and components in the pack frame (no pose yet)."""
    n = int(rng.integers(2, 6))
    tray_x = MODULE_PITCH_M * n + 0.12
    xs = [(k - (n - 1) / 2) * MODULE_PITCH_M for k in range(n)]
    comps = [
        {"id": f"leaf_cell_{k + 1}", "label": "leaf_cell", "center": [x, 0.12, 0.0275],
         "size": SIZES["leaf_cell"], "color": COLORS["leaf_cell"]}
        for k, x in enumerate(xs)
    ]  # fmt: skip
    counts = {lab: int(rng.integers(0, 3)) for lab in ("busbar", "cable", "service_plug")}
    counts["busbar"] = min(counts["busbar"], n - 1)
    if not any(counts.values()):
        counts[("busbar", "cable", "service_plug")[int(rng.integers(3))]] = 1
    joints = rng.permutation(n - 1)[: counts["busbar"]]
    for k, j in enumerate(sorted(int(j) for j in joints)):
        x = (j + 0.5 - (n - 1) / 2) * MODULE_PITCH_M
        comps.append({"id": f"busbar_{k + 1}", "label": "busbar", "center": [x, -0.085, 0.014],
                      "size": SIZES["busbar"], "color": COLORS["busbar"]})  # fmt: skip
    # cables and plugs side by side along the strip (y = -0.19), random spacing
    items = ["cable"] * counts["cable"] + ["service_plug"] * counts["service_plug"]
    items = [items[int(i)] for i in rng.permutation(len(items))]
    width = {"cable": 0.32, "service_plug": 0.09}
    room = tray_x - 0.08
    while items and sum(width[i] for i in items) + 0.04 * (len(items) - 1) > room:
        items.pop()  # too many for this tray: the last drawn goes
    spare = room - sum(width[i] for i in items) - 0.04 * max(0, len(items) - 1)
    shares = rng.dirichlet(np.ones(len(items) + 1)) * spare if items else []
    x = -room / 2
    seq = {"cable": 0, "service_plug": 0}
    for k, lab in enumerate(items):
        x += shares[k] + (0.04 if k else 0.0)
        seq[lab] += 1
        c = {"id": f"{lab}_{seq[lab]}", "label": lab, "size": SIZES[lab], "color": COLORS[lab]}
        if lab == "cable":
            c |= {
                "center": [x + width[lab] / 2, -0.19, 0.02],
                "yaw": float(rng.uniform(-0.15, 0.15)),
            }
        else:
            c |= {"center": [x + width[lab] / 2, -0.18, 0.04]}
        comps.append(c)
        x += width[lab]
    # screws: two per module, some of them, switched off (issue 19: the detector has AP 0)
    spots = [x + dx for x in xs for dx in (-0.08, 0.08)]
    n_screws = int(rng.integers(0, len(spots) + 1))
    for k, i in enumerate(sorted(int(i) for i in rng.permutation(len(spots))[:n_screws])):
        comps.append({"id": f"screw_{k + 1}", "label": "screw",
                      "center": [spots[i], 0.24, 0.049], "size": SIZES["screw"],
                      "enabled": False, "color": COLORS["screw"]})  # fmt: skip
    tray = {"center": [0.0, 0.0, 0.0], "size": [tray_x, 0.62, 0.10], "wall": 0.02,
            "floor": 0.01, "color": [0.25, 0.27, 0.30]}  # fmt: skip
    return {"name": "random_pack", "tray": tray, "components": comps}, n


def _draw_layout(rng: np.random.Generator) -> dict | None:
    """Robots, table, pack pose and camera: a cell file without drop-offs (None: the pack does
    not fit on the table at the drawn pose)."""
    gap = float(rng.uniform(1.4, 2.0))
    table_x = gap - PEDESTAL_M
    pack, _ = _pack(rng)
    tray_size = pack["tray"]["size"]
    lim = np.array([table_x / 2, TABLE_Y_M / 2]) - 0.03
    for _ in range(20):  # a yaw at which the tray fits on the table, then a place for it
        yaw = float(rng.uniform(-np.pi, np.pi))
        c, s = abs(np.cos(yaw)), abs(np.sin(yaw))
        ext = np.array([c * tray_size[0] + s * tray_size[1], s * tray_size[0] + c * tray_size[1]])
        room = lim - ext / 2
        if np.all(room > 0):
            break
    else:
        return None
    xy = rng.uniform(-room, room)
    pack["pose"] = {"xyz": [xy[0], xy[1], 0.0], "yaw": yaw}
    tools = list(KNOWN_TOOLS)
    if rng.random() < 0.5:
        tools.reverse()
    bases = [np.array([-gap / 2, 0.0]), np.array([gap / 2, 0.0])]
    side = 0
    if rng.random() < 0.5:
        side = 1 if rng.random() < 0.5 else -1
        bases.append(np.array([rng.uniform(-0.25, 0.25), side * (TABLE_Y_M / 2 + 0.15)]))
        tools.append(KNOWN_TOOLS[int(rng.integers(len(KNOWN_TOOLS)))])
    robots, static = [], [
        {"name": "table", "center": [0.0, 0.0, -TABLE_H_M / 2],
         "size": [table_x, TABLE_Y_M, TABLE_H_M], "color": [0.55, 0.45, 0.35]},
    ]  # fmt: skip
    for k, (b, tool) in enumerate(zip(bases, tools, strict=True)):
        name = f"r{k + 1}"
        facing = float(np.arctan2(xy[1] - b[1], xy[0] - b[0]))
        base_yaw = _wrap(facing + rng.uniform(-np.pi / 4, np.pi / 4))
        robots.append({
            "name": name, "model": "ur10e", "tool": tool,
            "base": {"xyz": [b[0], b[1], 0.0], "rpy": [0.0, 0.0, base_yaw]},
            "home": HOME,
            "camera": {"name": f"{name}_wrist_camera",
                       "mount": {"xyz": [0.0, -0.11, 0.10], "rpy": [0.0, 0.0, 0.0]},
                       "width": 640, "height": 480},
        })  # fmt: skip
        static.append({"name": f"pedestal_{name}", "center": [b[0], b[1], -TABLE_H_M / 2],
                       "size": [PEDESTAL_M, PEDESTAL_M, TABLE_H_M], "color": [0.3, 0.3, 0.32],
                       "mount_for": [name]})  # fmt: skip
    span = max(gap, TABLE_Y_M) + 1.0
    static.append({"name": "floor", "center": [0.0, 0.0, -TABLE_H_M - 0.025],
                   "size": [span + 1.0, span + 1.0, 0.05],
                   "color": [0.75, 0.75, 0.75]})  # fmt: skip
    cam_side = -1.0 if side >= 0 else 1.0  # the long side without a third robot
    cam_y = cam_side * (TABLE_Y_M / 2 + 1.4)
    camera = {"name": "fixed_depth_camera", "position": [0.0, cam_y, 1.8],
              "look_at": [0.0, 0.0, 0.35], "up": [0.0, 0.0, 1.0], "width": 320, "height": 240,
              "rate_hz": 10.0}  # fmt: skip
    return {"name": "random_cell", "static": static, "robots": robots, "cameras": [camera],
            "pack": pack, "dropoffs": []}  # fmt: skip


def dropoff_size(sizes: list, gap: float | None = None) -> list[float]:
    """An area that holds parts of `sizes` side by side and `DROPOFF_SPARE` more: one row
    along y, two when that row would be longer than 0.8 m; `DROPOFF_EDGE_M` round the grid.
    The gap is the given one (the class's, `loop_slots.class_gap_m`) or the set-down's
    (`set_down_gap_m`), the footprint as the self-check measures it (`measured_sizes`). The
    spare place is the slack the run needs: a set-down the monitor stops blocks its slot and
    goes on in another; an area sized exactly for its parts was full after one blocked place
    (`drop-off 'busbar' ... holds 1 parts, 1 of them occupied`)."""
    gap = set_down_gap_m(sizes) if gap is None else gap
    fp = footprint_of(measured_sizes(sizes))
    n = len(sizes) + DROPOFF_SPARE
    rows = 1 if n * fp[1] + (n - 1) * gap <= 0.8 else 2
    per = int(np.ceil(n / rows))
    return [
        rows * fp[0] + (rows - 1) * gap + 2 * DROPOFF_EDGE_M,
        per * fp[1] + (per - 1) * gap + 2 * DROPOFF_EDGE_M,
    ]


def _place_dropoffs(rng: np.random.Generator, data: dict, source: str) -> dict | None:
    """Drop-offs for every class in the pack, each where a robot with the class's tool reaches
    all its slots (None: a class found no such place)."""
    from takeapart.reach_checks import slot_reachable

    cell = Cell(parse_cell(data, source), source)
    table = LookupTable.default(known_tools={r.tool.name for r in cell.robots})
    tbl = next(s for s in data["static"] if s["name"] == "table")
    half = np.array(tbl["size"][:2]) / 2
    tray = data["pack"]["tray"]
    tray_poly = _rect(cell.pack_center, tray["size"], data["pack"]["pose"]["yaw"])
    taken = [tray_poly]
    by_class: dict[str, list] = {}
    for c in cell.all_components:
        by_class.setdefault(c.label, []).append(c)
    out = []
    scenes: dict = {}
    gx = np.arange(-half[0], half[0] + 1e-9, DROPOFF_STEP_M)
    gy = np.arange(-half[1], half[1] + 1e-9, DROPOFF_STEP_M)
    grid = np.array([(x, y) for x in gx for y in gy])
    order = sorted(
        by_class, key=lambda lab: -np.prod(dropoff_size([p.size for p in by_class[lab]]))
    )
    for label in order:
        parts = by_class[label]
        sizes = [p.size for p in parts]
        gap = class_gap_m(cell, label, sizes, table=table)  # once a class, not a place
        size = dropoff_size(sizes, gap)
        robots = [r for r in cell.robots if r.tool.name == table.tool(label)]
        enabled = [p for p in parts if p.enabled]
        height = max(float(s[2]) for s in sizes)
        placed = False
        for i in rng.permutation(len(grid)):
            xy = grid[i]
            yaw = float(rng.choice([0.0, np.pi / 2]))
            poly = _rect(xy, size, yaw)
            if np.any(np.abs(poly) > half - 0.02):
                continue
            if any(_overlap(poly, t, DROPOFF_CLEAR_M) for t in taken):
                continue
            center = np.array([xy[0], xy[1], 0.0])
            try:
                plan = plan_class_slots(label, center, np.array(size), yaw, sizes, cell, gap)
            except AreaFull:
                continue
            if len(plan) < len(sizes) + DROPOFF_SPARE:  # the spare lost near a base
                continue
            if enabled and not any(
                all(slot_reachable(cell, r, s, height, scenes) is None for s in plan.slots)
                for r in robots
            ):
                continue
            out.append({"label": label, "center": [xy[0], xy[1], 0.0], "size": size, "yaw": yaw})
            taken.append(poly)
            placed = True
            break
        if not placed:
            return None
    data = dict(data)
    data["dropoffs"] = out
    return data


def generate(seed: int, max_tries: int = 200, service=None) -> RandomCell:
    """The first draw from `seed` whose cell passes every self-check (see the module doc)."""
    from takeapart.cell_checks import check_cell, components_reachable_by_their_tool

    if service is None:
        from takeapart.perception.service import DetectionService

        service = DetectionService()
    rng = np.random.default_rng(seed)
    source = f"<random cell {seed}>"
    last = "no draw"
    for k in range(1, max_tries + 1):
        data = _draw_layout(rng)
        if data is None:
            last = "the pack did not fit on the table"
            continue
        data = _round_all(data)
        try:
            data = _place_dropoffs(rng, data, source)
            if data is None:
                last = "a class found no reachable drop-off place"
                continue
            data = _round_all(data)
            cell = Cell(parse_cell(data, source), source)
        except ConfigError as exc:
            last = str(exc)
            continue
        table = LookupTable.default(known_tools={r.tool.name for r in cell.robots})
        quick = components_reachable_by_their_tool(cell, table)
        if not quick.passed:  # before anything is rendered
            last = f"{quick.name}: {quick.detail}"
            continue
        checks, frames = check_cell(cell, table=table, service=service)
        failed = [c for c in checks if not c.passed]
        if not failed:
            return RandomCell(data, cell, checks, frames, k)
        last = f"{failed[0].name}: {failed[0].detail}"
    raise UserError(
        f"--random {seed}: no cell passed the self-checks in {max_tries} draws; the last: {last}"
    )


def _round_all(obj):
    if isinstance(obj, dict):
        return {k: _round_all(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [_round_all(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return round(float(obj), 4) + 0.0  # + 0.0: no "-0.0" in the file
    return obj


def to_yaml(data: dict, seed: int) -> str:
    import yaml

    head = (
        f"# A random cell: takeapart cell --random {seed} (takeapart.random_cell).\n"
        "# World frame: origin at the centre of the table top, z up. Metres and radians.\n"
    )
    return head + yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100)


def write_random_cell(seed: int, path) -> None:
    """Draw the random cell of `seed` and write its YAML to `path` atomically (the stress
    command's trials call this)."""
    from takeapart.fileio import atomic_write_text

    atomic_write_text(path, to_yaml(generate(seed).data, seed))
