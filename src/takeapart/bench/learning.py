"""Benchmarks of the learning layer: TP-GMM reproduction and sampling in the region Q.

* `tpgmm_reproduce_ms`: one reproduction (eq. 7) of a K = 5, P = 3, D = 4 TP-GMM for new
  frames given as poses, median over repeats; the baseline is the straightforward
  per-component, per-frame loop (`tpgmm.reproduce_reference`) measured in the same run. The
  paper's planner was slowed by this step (the authors' later study: about 8 ms); the goal
  is under 1 ms.
* `q_samples_per_s`: points drawn in Q per second in batches (component by weight, exact
  truncated Gaussian); the baseline is rejection sampling from the bounding box of Q with
  the same membership test, in the same batch size.

The model is trained on synthetic demonstrations (`learning.synthetic`) with a fixed seed.
"""

from __future__ import annotations

import numpy as np

from takeapart.bench import Figure, median_time_s
from takeapart.learning.region import RegionQ
from takeapart.learning.synthetic import random_frames, synthetic_demos
from takeapart.learning.tpgmm import frames_from_poses, reproduce_reference
from takeapart.learning.train import train_tpgmm


def _rejection_bbox(Q: RegionQ, n: int, rng: np.random.Generator) -> np.ndarray:
    """n points in Q by uniform draws in Q's bounding box, kept when in Q."""
    lo, hi = Q.bounds()
    out = np.empty((n, 3))
    have = 0
    while have < n:
        pts = rng.uniform(lo, hi, size=(n, 3))
        pts = pts[Q.contains(pts)]
        take = min(n - have, pts.shape[0])
        out[have : have + take] = pts[:take]
        have += take
    return out


def figures(quick: bool) -> list[Figure]:
    rng = np.random.default_rng(20240611)
    demos = synthetic_demos(6 if quick else 10, rng, n_samples=80)
    model, _ = train_tpgmm(demos, components=5, rng=rng)
    frames = random_frames(rng)
    A, b = frames_from_poses(frames)
    repeats = 7 if quick else 25
    inner = 50 if quick else 200

    t_fast = median_time_s(lambda: model.reproduce_poses(frames), repeats, inner)
    t_loop = median_time_s(
        lambda: reproduce_reference(model, *frames_from_poses(frames)), repeats, inner
    )
    gmm = model.reproduce(A, b)
    Q = RegionQ.from_gmm(gmm)
    t_region = median_time_s(
        lambda: RegionQ.from_gmm(model.reproduce_poses(frames)), repeats, inner
    )

    batch = 20_000 if quick else 100_000
    q_repeats = 5 if quick else 15
    t_q = median_time_s(lambda: Q.sample(batch, rng), q_repeats)
    t_rej = median_time_s(lambda: _rejection_bbox(Q, batch, rng), max(3, q_repeats // 3))
    return [
        Figure(
            "tpgmm_reproduce_ms",
            t_fast * 1e3,
            "ms",
            baseline="per-component loop reproduction (same model and frames)",
            baseline_value=t_loop * 1e3,
            note=f"K=5, P=3, D=4; reproduction plus building Q: {t_region * 1e3:.3f} ms",
        ),
        Figure(
            "q_samples_per_s",
            batch / t_q,
            "1/s",
            baseline="rejection sampling from the bounding box of Q",
            baseline_value=batch / t_rej,
            note=f"batches of {batch}; bound chi2.ppf(0.95, 3) = {Q.bound_sq:.3f}",
        ),
    ]
