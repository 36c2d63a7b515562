"""Training entry point: demonstrations -> TP-GMM with K chosen by BIC.

Time normalisation. Each demonstration's time is mapped to the phase
s = (t - t_0) / (t_end - t_0) in [0, 1]. Demonstrations differ in duration (a human teaches
at varying speed) but share the order of events: start, clearance, goal. On the phase the
components line up across demonstrations, so a component means "this part of the motion",
and the time dimension has the same scale (about 1) as the positions in metres, so no
dimension dominates k-means or the covariance floor. The mean duration is kept in the
training summary to turn phases back into seconds.

The data point is [s, x, y, z] in the robot base frame, seen in each task frame (start,
goal, obstacle) by A_p^{-1} (xi - b_p). One EM per K in `k_range` (time-based initialisation
by default: deterministic and ordered in time), BIC = -2 log L + n_params log N with the
TP-GMM's parameter count, the lowest BIC wins; `components` fixes K instead.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from takeapart.errors import UserError
from takeapart.learning.demos import Demonstration
from takeapart.learning.gmm import (
    DEFAULT_MAX_ITER,
    DEFAULT_TOL,
    REG_COVAR,
    BicTable,
    EMTrace,
    bic_search,
)
from takeapart.learning.tpgmm import (
    DIM_NAMES,
    FRAME_NAMES,
    TPGMM,
    fit_tpgmm,
    frames_from_poses,
    to_frame_local,
)

DEFAULT_K_RANGE = range(2, 9)


@dataclass(frozen=True)
class TrainingSummary:
    """What a model was trained on and how (stored with the model)."""

    n_demos: int
    n_samples: int
    duration_s_mean: float
    duration_s_min: float
    duration_s_max: float
    init: str
    reg_covar: float
    time: str = "phase: (t - t0) / (t_end - t0) per demonstration"
    seed: int | None = None
    sources: tuple[str, ...] = ()

    def to_dict(self) -> dict:
        d = asdict(self)
        d["sources"] = list(self.sources)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> TrainingSummary:
        d = dict(d)
        d["sources"] = tuple(d.get("sources", ()))
        return cls(**d)


def world_data(demo: Demonstration) -> np.ndarray:
    """The model's data points [s, x, y, z] (N, 4) of one demonstration."""
    return np.column_stack([demo.phase, demo.positions])


def tpgmm_dataset(demos: Sequence[Demonstration]) -> np.ndarray:
    """Frame-local training data (N, P, D) of all demonstrations, stacked."""
    parts = []
    for d in demos:
        A, b = frames_from_poses(d.frames)
        parts.append(to_frame_local(world_data(d), A, b))
    return np.concatenate(parts, axis=0)


def goal_configurations(demos: Sequence[Demonstration]) -> np.ndarray | None:
    """Each demonstration's final joint configuration (n, 6), the branch its arm ended on,
    where every demonstration carries joint configurations; None otherwise. Stored with the
    model for the planner's learned goal branch (`takeapart.planning.learned_goal`)."""
    if not demos or any(d.q is None for d in demos):
        return None
    return np.stack([np.asarray(d.q[-1], dtype=float) for d in demos])


def summarise(
    demos: Sequence[Demonstration],
    *,
    init: str = "time",
    reg_covar: float = REG_COVAR,
    seed: int | None = None,
    sources: Iterable[str] = (),
) -> TrainingSummary:
    durations = np.array([d.duration_s for d in demos])
    return TrainingSummary(
        n_demos=len(demos),
        n_samples=int(sum(d.n_samples for d in demos)),
        duration_s_mean=float(durations.mean()),
        duration_s_min=float(durations.min()),
        duration_s_max=float(durations.max()),
        init=init,
        reg_covar=float(reg_covar),
        seed=seed,
        sources=tuple(str(s) for s in sources),
    )


def train_tpgmm(
    demos: Sequence[Demonstration],
    k_range: Iterable[int] = DEFAULT_K_RANGE,
    *,
    rng: np.random.Generator,
    components: int | None = None,
    init: str = "time",
    reg_covar: float = REG_COVAR,
    tol: float = DEFAULT_TOL,
    max_iter: int = DEFAULT_MAX_ITER,
    n_init: int = 1,
) -> tuple[TPGMM, BicTable]:
    """Train a TP-GMM on demonstrations of one (robot, stage).

    K is the lowest-BIC value of `k_range`, or `components` when given (the table then has
    that one row). Returns the model and the BIC table. Raises `UserError` for unusable
    input (no demonstrations, mixed robots or stages, more components than data)."""
    demos = list(demos)
    if not demos:
        raise UserError("no demonstrations to train on")
    keys = sorted({(d.robot, d.stage) for d in demos})
    if len(keys) > 1:
        raise UserError(
            f"train_tpgmm needs demonstrations of one (robot, stage), got {keys}; "
            "group them first"
        )
    X = tpgmm_dataset(demos)
    n = X.shape[0]
    if components is not None:
        ks = [int(components)]
    else:
        ks = sorted({int(k) for k in k_range})
    if not ks:
        raise UserError("the range of K to try is empty")
    bad = [k for k in ks if not 1 <= k <= n]
    if bad:
        raise UserError(
            f"number of components {bad} out of range: expected 1..{n} "
            f"(the {n} samples of {len(demos)} demonstrations)"
        )

    def fit(k: int) -> tuple[TPGMM, EMTrace, int, float]:
        f = fit_tpgmm(
            X, k, rng, init=init, reg_covar=reg_covar, tol=tol, max_iter=max_iter,
            n_init=n_init, frame_names=FRAME_NAMES, dim_names=DIM_NAMES,
        )
        return f.model, f.trace, f.model.n_parameters(), f.model.bic(X)

    table, models = bic_search(fit, ks, n)
    return models[table.chosen], table
