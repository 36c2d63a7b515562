"""The occupancy map's self filter (step 3 of `OccupancyMap.integrate`): which raw points lie
within the padding of an excluded body, and which voxels are left with no point.

Exact per raw point, but cheap: a voxel whose centre lies deeper than half a voxel diagonal
inside a padded body is dropped whole, one farther than that outside is kept whole, and only
the shell in between tests its raw points (distances are 1-Lipschitz). `prune` is the fast
path (compiled distances, exact only where they can decide); without it every voxel is
measured against every body (the baseline). With `still` verdicts per point (the still
bodies', kept per pixel by `still_filter`) only the moving bodies are measured here.
"""

from __future__ import annotations

import numpy as np

from takeapart.perception.exclusion import ExcludedBodies
from takeapart.perception.exclusion_kernels import least_distance_near
from takeapart.perception.voxel_sets import member


def self_filter(
    P: np.ndarray,
    lin: np.ndarray,
    vox_lin: np.ndarray,
    dims: np.ndarray,
    dense: bool,
    centres: np.ndarray,
    exclude: ExcludedBodies | None,
    half_diag: float,
    prune: bool,
    still: np.ndarray | None = None,
) -> tuple[int, np.ndarray]:
    """(points dropped, the voxels left with no point) for the raw points `P` (3,N), their
    voxel codes `lin`, the distinct voxels `vox_lin` (sorted) with their `centres`, within
    the code box `dims` (`dense`: flag arrays fit). `still` (N,) bool: points the still
    bodies drop already."""
    model = np.zeros(vox_lin.shape[0], dtype=bool)
    if vox_lin.shape[0] == 0:
        return 0, model
    if still is not None:
        return _with_still(P, lin, vox_lin, dims, dense, centres, exclude, half_diag, still)
    if exclude is None:
        return 0, model
    pad, hd = exclude.padding, half_diag
    if prune:  # compiled, exact only where it can decide (the cutoff)
        dist = None
        dv = least_distance_near(exclude, centres, pad + hd) - pad
    else:
        dist = exclude.body_distances(centres)  # (voxels, bodies)
        dv = dist.min(axis=1) - pad
    whole = dv <= -hd
    shell = ~whole & (dv <= hd)
    model = whole.copy()
    n_filtered = int(member(lin, vox_lin[whole], dims, dense).sum())
    if shell.any():
        shell_idx = np.flatnonzero(shell)
        shell_lin = vox_lin[shell_idx]
        raw = np.flatnonzero(member(lin, shell_lin, dims, dense))
        pr = P[:, raw].T
        if dist is None:
            # every raw point of the shell against the bodies within the padding
            drop = least_distance_near(exclude, pr, pad) <= pad
        else:
            # each raw point tested only against the bodies that come within padding + hd
            # of its voxel's centre (1-Lipschitz distances)
            which = np.searchsorted(shell_lin, lin[raw])  # shell voxel of each raw point
            near = dist[shell_idx] <= pad + hd  # (shell voxels, bodies)
            drop = np.zeros(raw.size, dtype=bool)
            for j in np.flatnonzero(near.any(axis=0)):
                sel = np.flatnonzero(near[which, j])
                drop[sel] |= exclude.body_distance(pr[sel], j) <= pad
        n_filtered += int(drop.sum())
        surviving = np.unique(lin[raw[~drop]])
        model[shell_idx[~np.isin(shell_lin, surviving)]] = True
    return n_filtered, model


def _with_still(P, lin, vox_lin, dims, dense, centres, moving, half_diag, still):
    """The filter given the still bodies' verdict per point: each point is also tested
    against the moving bodies (whole voxels deep inside one dropped, the shell's points one
    by one)."""
    drop = np.asarray(still, dtype=bool).copy()
    if moving is not None and not moving.empty:
        pad, hd = moving.padding, half_diag
        dv = least_distance_near(moving, centres, pad + hd) - pad
        whole = dv <= -hd
        drop |= member(lin, vox_lin[whole], dims, dense)
        shell = ~whole & (dv <= hd)
        if shell.any():
            raw = np.flatnonzero(member(lin, vox_lin[shell], dims, dense) & ~drop)
            if raw.size:
                pts = np.ascontiguousarray(P[:, raw].T)
                drop[raw] = least_distance_near(moving, pts, pad) <= pad
    surviving = np.unique(lin[~drop])
    return int(drop.sum()), ~np.isin(vox_lin, surviving)
