"""Switches for the closed loop's fast paths. Each gives the same answer as the work it
skips (proven by tests/runtime/test_exactness.py); all off is the baseline the `loop` bench
measures beside them in the same run."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class FastPaths:
    # the fixed camera renders again only when something it can see has moved since its
    # last frame (otherwise the image is the same: the same frame is returned), and then
    # draws again only the moving bodies over the still ones (world/layered_render.py)
    camera: bool = True
    # the workspace map skips a frame identical to the last one integrated with the same
    # self-filter bodies (the map's last-observation-wins update is idempotent), and takes
    # the no-return rays from a per-pixel table of the fixed camera's rays
    # (perception/no_return_rays.py) instead of working them out every frame
    map: bool = True
    # the self filter computes exact point-to-body distances only for the bodies that a
    # bounding-sphere test puts within reach of a voxel (the others cannot filter it), in
    # compiled code (perception/exclusion_kernels.py)
    filter: bool = True
    # the contact judge asks PyBullet only about the pairs whose link boxes are within the
    # margin, and about the arms' separation only when it can fall below the least so far
    judge: bool = True

    @classmethod
    def off(cls) -> FastPaths:
        return cls(camera=False, map=False, filter=False, judge=False)
