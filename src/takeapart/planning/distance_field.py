"""Moved: the workspace map's signed distance field is `takeapart.perception.distance_field`.

It is built from the occupancy map and the static cell, so it belongs to perception (planning
reads it; perception no longer needs planning). This re-export keeps
`takeapart.perception.workspace` working until it imports the perception module itself.
"""

from __future__ import annotations

from takeapart.perception.distance_field import DistanceField, box_signed_distance

__all__ = ["DistanceField", "box_signed_distance"]
