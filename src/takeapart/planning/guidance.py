"""The learned guidance of a query: the TP-GMM of (robot, stage), reproduced for the query's
task frames, and its region Q.

Frames (`takeapart.learning.frames.task_frames`): the start and goal TCP poses and the
obstacle, the other robot's TCP position (with several other robots, the one nearest the
segment from start to goal), all in the planning robot's base frame.

Models come from a `ModelStore` (by default the search path: `--models` folders, then the
packaged store), looked up by the robot's name, then by `<arm model>.<tool>`
(`takeapart.learning.store`): the shipped UR10e models serve every UR10e of any cell that
carries the same tool. A model file that is there but unusable is always an error; a missing
one too, unless the fallback is allowed (`--allow-fallback-model`): then `fallback_model`
trains a small TP-GMM on synthetic demonstrations of the cell's own queries (seeded, about
50 ms, cached per process by the cell's content): from near the robot's observation TCP to
poses over the cell's own pack and drop-off areas, with a lift of 8-14 cm half way and a
sideways push of a few centimetres away from another robot's TCP.
It is a stand-in with the structure of the real ones, and every result says which model it
used (`ModelChoice.source`). Loaded models are cached per file version (path and modification
time), so a query does not parse JSON.
"""

from __future__ import annotations

import functools
import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from takeapart.errors import UserError
from takeapart.learning.demos import Demonstration
from takeapart.learning.frames import task_frames
from takeapart.learning.region import DEFAULT_QUANTILE, RegionQ
from takeapart.learning.store import (
    ModelFileError,
    ModelStore,
    find_model,
    lookup_keys,
    model_stores,
)
from takeapart.learning.synthetic import min_jerk
from takeapart.learning.tpgmm import TPGMM
from takeapart.learning.train import train_tpgmm
from takeapart.world.cell import Cell, CellRobot


@dataclass(frozen=True, eq=False)
class ModelChoice:
    model: TPGMM
    source: str  # a path, or "synthetic-corridor (...)"
    goal_q: np.ndarray | None = None  # the demonstrations' final configurations (learned_goal)


def to_base(robot: CellRobot, T_world: np.ndarray) -> np.ndarray:
    return np.linalg.inv(robot.T_world_base) @ np.asarray(T_world, dtype=float)


def obstacle_position_world(
    cell: Cell, robot: str, others: dict[str, np.ndarray], p_start: np.ndarray, p_goal: np.ndarray
) -> np.ndarray:
    """The other robot's TCP (world) nearest the start-goal segment."""
    best, best_d = None, np.inf
    for r in cell.robots:
        if r.name == robot or r.name not in others:
            continue
        p = r.kinematics.fk(others[r.name])[:3, 3]
        d = p_goal - p_start
        s = np.clip((p - p_start) @ d / max(float(d @ d), 1e-12), 0.0, 1.0)
        dist = float(np.linalg.norm(p - (p_start + s * d)))
        if dist < best_d:
            best, best_d = p, dist
    if best is None:  # alone in the cell: an obstacle far above the base
        return cell.robot(robot).T_world_base[:3, 3] + np.array([0.0, 0.0, 3.0])
    return best


def query_frames(
    cell: Cell,
    robot: str,
    T_world_start: np.ndarray,
    T_world_goal: np.ndarray,
    others: dict[str, np.ndarray],
) -> np.ndarray:
    """(3, 4, 4) task frames in the base frame of `robot`."""
    r = cell.robot(robot)
    p_obs = obstacle_position_world(cell, robot, others, T_world_start[:3, 3], T_world_goal[:3, 3])
    p_obs_base = (np.linalg.inv(r.T_world_base) @ np.append(p_obs, 1.0))[:3]
    return task_frames(to_base(r, T_world_start), to_base(r, T_world_goal), p_obs_base)


def region_for(model: TPGMM, frames: np.ndarray, quantile: float = DEFAULT_QUANTILE) -> RegionQ:
    return RegionQ.from_gmm(model.reproduce_poses(frames), quantile)


# -- the synthetic stand-in ---------------------------------------------------------------------


def corridor_demo(
    robot: str,
    stage: str,
    p_start: np.ndarray,
    p_goal: np.ndarray,
    p_obstacle: np.ndarray,
    rng: np.random.Generator,
    n_samples: int = 80,
    name: str = "",
) -> Demonstration:
    """One demonstration in the base frame: min-jerk from start to goal, lifted half way and
    pushed away from the obstacle, resting briefly at both ends."""
    u = np.linspace(0.0, 1.0, n_samples)
    dwell = 0.1
    s = np.clip((u - dwell) / (1.0 - 2 * dwell), 0.0, 1.0)
    mid = 0.5 * (p_start + p_goal)
    away = mid - p_obstacle
    away[2] = 0.0
    away = away / max(float(np.linalg.norm(away)), 1e-9)
    via = mid + np.array([0.0, 0.0, rng.uniform(0.08, 0.14)]) + rng.uniform(0.0, 0.05) * away
    bump = 16 * s**2 * (1 - s) ** 2
    x = p_start + np.outer(min_jerk(s), p_goal - p_start) + np.outer(bump, via - mid)
    x = x + rng.normal(0.0, 0.003, x.shape)
    t = u * rng.uniform(2.0, 4.0)
    frames = task_frames(
        np.block([[np.eye(3), p_start[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]]),
        np.block([[np.eye(3), p_goal[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]]),
        p_obstacle,
    )
    return Demonstration.from_positions(robot, stage, t, x, *frames, name=name)


def cell_digest(cell: Cell) -> str:
    """A digest of the cell's content (its validated spec), so that two cells with the same
    name but another layout never share a cached stand-in."""
    text = cell.spec.model_dump_json()
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _pack_region(cell: Cell) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) world corners of the region above the cell's own pack: the enabled parts'
    footprints, 10-22 cm above their tops."""
    pts = []
    for c in cell.components:
        T = c.T_world_part
        corners = np.array([[sx, sy, 0.5] for sx in (-0.5, 0.5) for sy in (-0.5, 0.5)])
        pts += list((T[:3, :3] @ (corners * c.size).T).T + T[:3, 3])
    if not pts:  # no parts: over the tray
        pts = [b.center for b in cell.static if b.name.startswith("tray")]
    pts = np.array(pts)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return np.array([lo[0], lo[1], hi[2] + 0.10]), np.array([hi[0], hi[1], hi[2] + 0.22])


def _train_fallback(cell: Cell, robot: str, stage: str, seed: int) -> TPGMM:
    r = cell.robot(robot)
    rng = np.random.default_rng(seed)
    T_base_world = np.linalg.inv(r.T_world_base)

    def rest(o: CellRobot) -> np.ndarray:
        q = o.observation if o.observation is not None else o.home
        return (T_base_world @ o.kinematics.fk(q))[:3, 3]

    p_obs_tcp = rest(r)
    o_tcp = [rest(o) for o in cell.robots if o.name != robot] or [np.array([0.0, 0.0, 3.0])]
    pack_lo, pack_hi = _pack_region(cell)
    # goals over the pack (pick) or the drop-off areas (place), in the world
    if stage == "pick":
        lo, hi = pack_lo, pack_hi
    else:
        pts = np.array([d.center for d in cell.dropoffs.values()])
        lo, hi = pts.min(axis=0) - [0.1, 0.1, -0.08], pts.max(axis=0) + [0.1, 0.1, 0.2]
    demos = []
    for i in range(24):
        g_world = rng.uniform(lo, hi)
        p_goal = (T_base_world @ np.append(g_world, 1.0))[:3]
        if stage == "pick":
            p_start = p_obs_tcp + rng.normal(0.0, 0.04, 3)
        else:  # from a lifted grasp over the pack
            s_world = rng.uniform(pack_lo, pack_hi)
            p_start = (T_base_world @ np.append(s_world, 1.0))[:3]
        p_o = o_tcp[i % len(o_tcp)] + rng.normal(0.0, 0.05, 3)
        demos.append(corridor_demo(robot, stage, p_start, p_goal, p_o, rng, name=f"c{i:03d}"))
    model, _ = train_tpgmm(demos, rng=np.random.default_rng(seed), components=5)
    return model


_FALLBACKS: dict[tuple[str, str, str, int], TPGMM] = {}


FALLBACK_ENV = "TAKEAPART_ALLOW_FALLBACK_MODEL"
FALLBACK_SOURCE = "synthetic-corridor"


def fallback_allowed() -> bool:
    """Whether the synthetic stand-in may replace a missing model: the command line's
    `--allow-fallback-model` sets TAKEAPART_ALLOW_FALLBACK_MODEL=1 for its process and the
    trial processes it starts."""
    return os.environ.get(FALLBACK_ENV, "") == "1"


def fallback_model(cell: Cell, robot: str, stage: str, seed: int = 0) -> TPGMM:
    """The synthetic-corridor stand-in model of (robot, stage) for this cell: goals over the
    cell's own pack and drop-off areas, starts at the robot's own observation (or home)
    TCP, trained in its base frame (cached per process by the cell's content)."""
    cell.robot(robot)  # a KeyError naming the cell's robots, before any training
    key = (cell_digest(cell), robot, stage, seed)
    if key not in _FALLBACKS:
        if len(_FALLBACKS) >= 16:
            _FALLBACKS.pop(next(iter(_FALLBACKS)))
        _FALLBACKS[key] = _train_fallback(cell, robot, stage, seed)
    return _FALLBACKS[key]


def robot_keys(cell: Cell, robot: str) -> list[str]:
    """The store keys of a cell's robot, most specific first (`store.lookup_keys`)."""
    r = cell.robot(robot)
    return lookup_keys(r.name, r.params.model, r.tool.name)


def _missing(stores: list[ModelStore], keys: list[str], robot: str, stage: str) -> UserError:
    where = ", ".join(str(s.root) for s in stores)
    return ModelFileError(
        stores[0].path_for(keys[0], stage), "file",
        f"no model for robot '{robot}', stage '{stage}' (looked up as "
        f"{' then '.join(f'{k}.{stage}' for k in keys)} in {where}); train one for this robot "
        "with `takeapart demos --config CELL --robot ROBOT --stage STAGE` and `takeapart learn`"
        " and pass its folder with --models DIR, or pass --allow-fallback-model to plan with "
        "a synthetic stand-in",
    )  # fmt: skip


def choose_model(
    cell: Cell,
    robot: str,
    stage: str,
    store: ModelStore | None = None,
    allow_fallback: bool | None = None,
) -> ModelChoice:
    """The model for (robot, stage): looked up by the robot's name, then by its arm model and
    tool (`robot_keys`), in `store`, or by default along the search path (`model_stores()`:
    the folders of --models, then the packaged models). A file that is there but unusable
    (truncated, NaN, asymmetric or not positive definite covariances, wrong shapes) is always
    an error (`ModelFileError`, status 2). A missing model is an error too, unless the
    fallback is allowed (`allow_fallback`, default: `fallback_allowed()`): then the synthetic
    stand-in, whose source says so."""
    stores = [store] if store is not None else model_stores()
    allow = fallback_allowed() if allow_fallback is None else allow_fallback
    keys = robot_keys(cell, robot)
    found = find_model(stores, keys, stage)
    if found is not None:
        st, key, path = found
        return _load(str(st.root), key, stage, path.stat().st_mtime_ns)
    if not allow:
        raise _missing(stores, keys, robot, stage)
    model = fallback_model(cell, robot, stage)
    return ModelChoice(model, f"{FALLBACK_SOURCE} (fallback: no trained model for {robot})")


def check_models(
    cell: Cell,
    store: ModelStore | None = None,
    robots: list[str] | None = None,
    stages: tuple[str, ...] = ("pick", "place"),
    allow_fallback: bool | None = None,
) -> dict[str, str]:
    """Before any work starts: load and validate the model of every (robot, stage) a run
    will ask for, so that a corrupt or missing model stops the command at once with status 2
    instead of minutes into a run. Returns "robot/stage" -> the model's source."""
    robots = [r.name for r in cell.robots] if robots is None else robots
    return {
        f"{robot}/{stage}": choose_model(cell, robot, stage, store, allow_fallback).source
        for robot in robots
        for stage in stages
    }


def fallbacks(sources: dict[str, str]) -> list[str]:
    """The "robot/stage" keys of `check_models`'s answer that use the synthetic stand-in."""
    return sorted(k for k, v in sources.items() if v.startswith(FALLBACK_SOURCE))


@functools.lru_cache(maxsize=32)
def _load(root: str, robot: str, stage: str, mtime: int | None) -> ModelChoice:
    """A store's model, cached per file version (the file's modification time is part of
    the key, so a retrained model is picked up)."""
    stored = ModelStore(Path(root)).get(robot, stage)
    return ModelChoice(stored.model, str(stored.path), stored.goal_q)
