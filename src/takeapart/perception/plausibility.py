"""Whether a detection can be a part of the pack the cell describes.

The detector also fires on what is no part (measured on random cells: a "leaf cell" of
0.71 x 0.48 m on the floor beside the table, its centre 0.8 m below the table top, score 0.36).
Such a detection becomes a task that no drop-off area holds, and the area's plan then gives
up the real parts of its class ("holds 0 parts of 0.709 x 0.476 m"). Two tests, each against
what the cell's model says (the user's description of the pack, not the simulator's truth):

- **on the pack's support**: a part of the pack lies on the pack or beside it on the surface
  the pack stands on, not more than `BELOW_SUPPORT_M` below the pack's base plane (a part
  dropped onto the table is still found there);
- **the class's size**: the measured top face (its sides sorted) is at most `SIZE_FACTOR`
  times the largest part of that class in the cell model, side by side. A partial view is
  smaller, never larger, so only the upper bound is tested; a class that the model does not
  know is not tested.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from takeapart.perception.detection import Detection

__all__ = ["class_sides", "implausible"]

BELOW_SUPPORT_M = 0.05
SIZE_FACTOR = 1.5


def class_sides(components: Iterable) -> dict[str, np.ndarray]:
    """The largest top-face sides (long, short) of each class among `components` (anything
    with `label` and `size`)."""
    sides: dict[str, np.ndarray] = {}
    for c in components:
        s = np.sort(np.asarray(c.size, float)[:2])[::-1]
        sides[c.label] = np.maximum(sides.get(c.label, s), s)
    return sides


def implausible(d: Detection, sides: dict[str, np.ndarray], base_z: float) -> str | None:
    """Why `d` cannot be a part of the pack, or None when it can."""
    z = float(d.position[2])
    if z < base_z - BELOW_SUPPORT_M:
        return f"{d.label} at z = {z:.3f} m, below the pack's support (z = {base_z:.3f} m)"
    known = sides.get(d.label)
    if known is not None and d.extent is not None:
        seen = np.sort(np.asarray(d.extent, float)[:2])[::-1]
        if np.any(seen > SIZE_FACTOR * known):
            return (
                f"{d.label} measured {seen[0]:.3f} x {seen[1]:.3f} m, over {SIZE_FACTOR} times "
                f"the largest of its class in the cell ({known[0]:.3f} x {known[1]:.3f} m)"
            )
    return None
