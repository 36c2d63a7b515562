"""The arm's collision geometry as arrays: capsules for exact queries, spheres for fast ones.

Capsules come from `URParameters.capsules` and the tool's capsules, each tied to one of the
eight collision links (base, six moving links, tool). `ArmGeometry.capsules_world(link_poses)`
places them all with one einsum.

The sphere set covers every capsule: spheres of radius r' = sqrt(r^2 + (s/2)^2) centred on
the capsule's segment with spacing s <= r contain the whole capsule (any point within r of the
segment is within r' of the nearest centre), so a distance measured from the spheres is never
larger than the distance from the capsules: the fast query errs only on the safe side, by at
most r' - r.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from takeapart.robots.tools import Tool
from takeapart.robots.ur_params import Capsule, URParameters
from takeapart.robots.urdf import chain_links, disabled_collision_pairs


@dataclass(frozen=True)
class SphereSet:
    link_index: np.ndarray  # (S,) which link each sphere rides on
    centers_local: np.ndarray  # (S, 3) in the link frame
    radii: np.ndarray  # (S,)
    capsule_index: np.ndarray  # (S,) which capsule each sphere covers


class ArmGeometry:
    """Capsules and covering spheres of one arm with its tool."""

    def __init__(self, params: URParameters, tool: Tool, sphere_spacing: float | None = None):
        self.links = chain_links()
        index = {name: i for i, name in enumerate(self.links)}
        caps: list[Capsule] = [*params.capsules, *tool.capsules]
        self.capsules = tuple(caps)
        self.link_index = np.array([index[c.link] for c in caps], dtype=int)
        self.a_local = np.array([c.a for c in caps], dtype=float)
        self.b_local = np.array([c.b for c in caps], dtype=float)
        self.radii = np.array([c.radius for c in caps], dtype=float)
        self.spheres = self._cover(sphere_spacing)
        disabled = {frozenset((a, b)) for a, b, _ in disabled_collision_pairs()}
        self.disabled_link_pairs = disabled
        pairs = []
        for i in range(len(caps)):
            for j in range(i + 1, len(caps)):
                li, lj = self.links[self.link_index[i]], self.links[self.link_index[j]]
                if li == lj or frozenset((li, lj)) in disabled:
                    continue
                pairs.append((i, j))
        self.self_pairs = np.array(pairs, dtype=int).reshape(-1, 2)

    def _cover(self, spacing: float | None) -> SphereSet:
        link_idx, centers, radii, cap_idx = [], [], [], []
        for k, (a, b, r) in enumerate(zip(self.a_local, self.b_local, self.radii, strict=True)):
            s = min(spacing if spacing is not None else r, r)
            length = float(np.linalg.norm(b - a))
            n = max(1, int(np.ceil(length / s)) + 1) if length > 1e-9 else 1
            ts = np.linspace(0.0, 1.0, n)
            step = length / (n - 1) if n > 1 else 0.0
            r_cover = float(np.sqrt(r * r + (0.5 * step) ** 2))
            for t in ts:
                centers.append(a + t * (b - a))
                radii.append(r_cover)
                link_idx.append(self.link_index[k])
                cap_idx.append(k)
        return SphereSet(
            link_index=np.array(link_idx),
            centers_local=np.array(centers),
            radii=np.array(radii),
            capsule_index=np.array(cap_idx),
        )

    def capsules_world(self, link_poses: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(a, b, radius) of every capsule in the world, given the links' world poses (8,4,4)."""
        R = link_poses[self.link_index, :3, :3]
        p = link_poses[self.link_index, :3, 3]
        a = np.einsum("nij,nj->ni", R, self.a_local) + p
        b = np.einsum("nij,nj->ni", R, self.b_local) + p
        return a, b, self.radii

    def spheres_world(self, link_poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(centres (S,3), radii (S,)) of the covering spheres in the world."""
        li = self.spheres.link_index
        R = link_poses[li, :3, :3]
        p = link_poses[li, :3, 3]
        c = np.einsum("nij,nj->ni", R, self.spheres.centers_local) + p
        return c, self.spheres.radii
