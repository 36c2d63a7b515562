"""Which detections can be parts of the pack the cell describes, and one class per place.

The detector also fires on what is no part, and calls a part by another class. Measured on
random cells:

- a "leaf cell" of 0.71 x 0.48 m on the floor beside the table, its centre 0.8 m below the
  table top (score 0.36): a task that no drop-off area holds, and the area's plan then gave
  up the real modules ("holds 0 parts of 0.709 x 0.476 m");
- the end of a cable, 0.16 x 0.03 m and as thick as the cable (21 mm), called a busbar, at
  scores from 0.27 up to 0.40, once above the cable's own 0.32: a second task for one part,
  with no drop-off area when the cell has no busbars.

Three tests, each against what the cell's model says (the user's description of the pack,
its classes and their sizes; not the simulator's truth):

- **on the pack's support** (`implausible`): a part of the pack lies on the pack or beside it
  on the surface the pack stands on, not more than `BELOW_SUPPORT_M` below the pack's base
  plane (a part dropped onto the table is still found there);
- **the class's size** (`implausible`): each measured dimension, sorted (a part dropped on its
  side is the same part), is at most `SIZE_FACTOR` times the model's and `SIZE_ALLOWANCE_M`
  more, for some part of the class. A partial view is smaller, never larger, so only the
  upper bound is tested; an unmeasured extent is not. A class of which the cell has no part
  at all is no part of this pack: the cell file describes what the pack holds (the loop also
  reports each modelled part that is never detected), and a part of a class the file leaves
  out would have no drop-off area anyway; it is an event, not a task;
- **one class per place** (`one_class_per_place`): of two detections of different classes
  that are one part's faces (top faces within `SAME_FACE_M` in height, one centre on the
  other's footprint), the higher-scored is kept. A screw on a module stands above the
  module's top face and stays. Asked after the size test, which has taken out the classes
  that the measured part cannot be;
- **one part per place** (`one_part_per_place`): of two detections of one class that are one
  part's face (the same test), the one whose top face is nearer a size of its class is kept:
  a rescan aimed at a module lost on the table's edge saw the cable beside the pack twice,
  whole (0.293 m) and a 0.113 m piece of it, and the piece became a second cable, whose
  box then stopped the real cable's lift for 40 s and whose grasp closed on nothing.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from takeapart.perception.detection import Detection

__all__ = ["class_sizes", "implausible", "one_class_per_place", "one_part_per_place"]

BELOW_SUPPORT_M = 0.05
SIZE_FACTOR = 1.5
SIZE_ALLOWANCE_M = 0.005
SAME_FACE_M = 0.005  # two top faces within this height of each other are one face


def class_sizes(components: Iterable) -> dict[str, list[np.ndarray]]:
    """The sorted dimensions (largest first) of each part of each class among `components`
    (anything with `label` and `size`), one entry per distinct size."""
    sizes: dict[str, list[np.ndarray]] = {}
    for c in components:
        s = np.sort(np.asarray(c.size, float))[::-1]
        known = sizes.setdefault(c.label, [])
        if not any(np.allclose(s, k) for k in known):
            known.append(s)
    return sizes


def implausible(d: Detection, sizes: dict[str, list[np.ndarray]], base_z: float) -> str | None:
    """Why `d` cannot be a part of the pack, or None when it can."""
    z = float(d.position[2])
    if z < base_z - BELOW_SUPPORT_M:
        return f"{d.label} at z = {z:.3f} m, below the pack's support (z = {base_z:.3f} m)"
    known = sizes.get(d.label)
    if not known:
        return f"{d.label}: the cell has no part of this class"
    if d.extent is None:
        return None
    seen = np.sort(np.asarray(d.extent, float))[::-1]
    if float(seen[-1]) <= 0.0:  # height unknown: the top face's two sides only
        seen, known = seen[:2], [np.sort(k)[::-1][:2] for k in known]
    if any(np.all(seen <= SIZE_FACTOR * k + SIZE_ALLOWANCE_M) for k in known):
        return None
    model = " or ".join(" x ".join(f"{v:.3f}" for v in k) for k in known)
    shown = " x ".join(f"{v:.3f}" for v in seen)
    return f"{d.label} measured {shown} m, too large for its class in the cell ({model} m)"


def _top_height(d: Detection) -> float:
    h = 0.0 if d.extent is None else float(d.extent[2])
    return float((np.asarray(d.T_world_obj, float) @ np.array([0.0, 0.0, h / 2, 1.0]))[2])


def _on_footprint(p: np.ndarray, q: Detection) -> bool:
    """Whether the point `p` lies on the top-face footprint of `q` (its oriented extent)."""
    if q.extent is None:
        return False
    T = np.asarray(q.T_world_obj, dtype=float)
    local = T[:3, :3].T @ (np.asarray(p, float) - T[:3, 3])
    return bool(np.all(np.abs(local[:2]) <= np.asarray(q.extent, float)[:2] / 2))


def _one_face(a: Detection, b: Detection) -> bool:
    """Whether two detections are one part's top face: within `SAME_FACE_M` in height, one
    centre on the other's footprint."""
    return abs(_top_height(a) - _top_height(b)) < SAME_FACE_M and (
        _on_footprint(a.position, b) or _on_footprint(b.position, a)
    )


def _first_of_each_face(dets: list[Detection], order: list[int], same_class: bool) -> list:
    """`dets` less each one that is one face with a detection before it in `order` (of its
    own class, or of another, as `same_class` says); the order of the rest kept."""
    kept: list[int] = []
    for i in order:
        d = dets[i]
        if not any((dets[k].label == d.label) == same_class and _one_face(d, dets[k])
                   for k in kept):  # fmt: skip
            kept.append(i)
    return [dets[i] for i in sorted(kept)]


def one_class_per_place(dets: list[Detection]) -> list[Detection]:
    """`dets` less each detection that is another class's part seen again (module
    docstring), best score first; the order of the rest kept."""
    order = sorted(range(len(dets)), key=lambda i: -dets[i].score)
    return _first_of_each_face(dets, order, same_class=False)


def _size_misfit(d: Detection, known: list[np.ndarray]) -> float:
    """How far `d`'s top face (its two larger sides, sorted) is from the nearest size of its
    class (metres, summed); 0 for a detection with no extent (nothing to judge by)."""
    if d.extent is None or not known:
        return 0.0
    seen = np.sort(np.asarray(d.extent, float)[:2])[::-1]
    return float(min(np.abs(seen - np.sort(k[:2])[::-1]).sum() for k in known))


def one_part_per_place(
    dets: list[Detection], sizes: dict[str, list[np.ndarray]]
) -> list[Detection]:
    """`dets` less each detection that is a piece of another of its class seen again (module
    docstring): the one nearer its class's size first, then the higher score; the order of
    the rest kept."""
    order = sorted(
        range(len(dets)),
        key=lambda i: (_size_misfit(dets[i], sizes.get(dets[i].label, [])), -dets[i].score),
    )
    return _first_of_each_face(dets, order, same_class=True)
