"""Small hand-made cells for the loop's tests: the built-in cell's file, changed the way a
user with another cell would change a copy of it (few parts, so that each run is short)."""

from __future__ import annotations

from pathlib import Path

import yaml

from takeapart.config.schema import DEFAULT_CELL
from takeapart.world.cell import Cell


def cell_with(tmp_path: Path, keep: dict[str, dict] | None = None, extra: list[dict] = (),
              tray: dict | None = None, dropoffs: dict[str, dict] | None = None) -> Cell:
    """The built-in cell with only the components in `keep` (id -> changed fields, {} for
    none) enabled, `extra` components added, the tray and drop-offs changed as given."""
    spec = yaml.safe_load(Path(DEFAULT_CELL).read_text())
    comps = []
    for c in spec["pack"]["components"]:
        if keep is not None and c["id"] not in keep:
            c["enabled"] = False
        elif keep is not None:
            c.update(keep[c["id"]])
        comps.append(c)
    spec["pack"]["components"] = comps + list(extra)
    if tray:
        spec["pack"]["tray"].update(tray)
    for d in spec["dropoffs"]:
        d.update((dropoffs or {}).get(d["label"], {}))
    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return Cell.load(path)


def run_sealed(cell: Cell, seed: int, schedule: str = "concurrent") -> tuple[dict, list, object]:
    """The GMM loop on `cell` with its world sealed (the loop sees it only through cameras
    and joint states), planning time not charged: (results, the events with their times, the
    loop, closed)."""
    from takeapart.loop import DisassemblyLoop
    from takeapart.sim.runtime import SimRuntime

    rt = SimRuntime(cell, q0={r.name: r.observation for r in cell.robots})
    loop = DisassemblyLoop(cell, "gmm", seed, count_planning_time=False, runtime=rt,
                           schedule=schedule, record=False)  # fmt: skip
    events: list[dict] = []
    loop._event = lambda robot, kind, detail: events.append(
        {"t": loop.ex.t, "robot": robot, "kind": kind, "detail": detail}
    )
    try:
        rt.seal()
        res = loop.run()
        rt._sealed = False
    finally:
        loop.close()
    return res, events, loop
