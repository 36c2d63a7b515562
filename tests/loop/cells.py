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
