"""Synthetic demonstrations in moving frames, for tests and benchmarks of the learning layer.

Not the expert-demonstration generator of the simulated cell (that one checks collisions and
joint limits against the cell's robots); this is a small geometric stand-in with the same
structure: a smooth start-to-goal motion that passes a clearance via-point defined in the
obstacle frame, so the start, goal and obstacle frames each explain part of the motion.

Path: x(s) = p_s + (p_g - p_s) m(s) + 16 s^2 (1 - s)^2 (v - (p_s + p_g) / 2), with the
minimum-jerk profile m(s) = 10 s^3 - 15 s^4 + 6 s^5 and the via-point
v = T_base_obstacle * clearance (so x(1/2) = v and the velocity is zero at both ends). The
robot rests at the start and at the goal for a fraction `dwell` of the time (the recorded
approach and settle), which densely samples both ends. Human-like variation: a random
duration, a jittered via-point and small position noise.
"""

from __future__ import annotations

import numpy as np

from takeapart.learning.demos import Demonstration


def _pose(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def random_frames(rng: np.random.Generator) -> np.ndarray:
    """Random start, goal and obstacle frames (3, 4, 4) in a 1 m workspace in front of a
    robot base: start on one side, goal on the other, the obstacle between them."""
    p_s = rng.uniform([0.35, -0.45, 0.15], [0.65, -0.20, 0.45])
    p_g = rng.uniform([0.35, 0.20, 0.05], [0.65, 0.45, 0.30])
    p_o = 0.5 * (p_s + p_g) + rng.uniform([-0.08, -0.08, -0.05], [0.08, 0.08, 0.05])
    from scipy.spatial.transform import Rotation  # scipy.spatial: ~0.4 s, only when used

    def rot() -> np.ndarray:
        yaw = rng.uniform(-np.pi, np.pi)
        tilt = rng.uniform(-0.3, 0.3, size=2)
        return Rotation.from_euler("zyx", [yaw, tilt[0], tilt[1]]).as_matrix()

    return np.stack([_pose(rot(), p_s), _pose(rot(), p_g), _pose(rot(), p_o)])


def min_jerk(s: np.ndarray) -> np.ndarray:
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def synthetic_demo(
    frames: np.ndarray,
    rng: np.random.Generator,
    *,
    robot: str = "robot1",
    stage: str = "pick",
    n_samples: int = 120,
    dwell: float = 0.12,
    clearance: tuple[float, float, float] = (0.0, 0.0, 0.15),
    via_jitter_m: float = 0.01,
    noise_m: float = 3e-4,
    name: str = "",
) -> Demonstration:
    """One demonstration for the frames (3, 4, 4) = start, goal, obstacle."""
    T_s, T_g, T_o = (np.asarray(f, dtype=np.float64) for f in frames)
    duration = rng.uniform(2.0, 4.0)
    u = np.linspace(0.0, 1.0, n_samples)
    t = u * duration
    s = np.clip((u - dwell) / (1.0 - 2.0 * dwell), 0.0, 1.0)
    p_s, p_g = T_s[:3, 3], T_g[:3, 3]
    via = T_o[:3, :3] @ np.asarray(clearance) + T_o[:3, 3]
    via = via + rng.normal(0.0, via_jitter_m, 3)
    bump = 16 * s**2 * (1 - s) ** 2
    x = p_s + np.outer(min_jerk(s), p_g - p_s) + np.outer(bump, via - 0.5 * (p_s + p_g))
    x = x + rng.normal(0.0, noise_m, x.shape)
    from scipy.spatial.transform import Rotation, Slerp  # ~0.4 s to import, only when used

    slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([T_s[:3, :3], T_g[:3, :3]])))
    R = slerp(min_jerk(s)).as_matrix()
    T = np.tile(np.eye(4), (n_samples, 1, 1))
    T[:, :3, :3] = R
    T[:, :3, 3] = x
    return Demonstration(robot, stage, t, T, T_s, T_g, T_o, name)


def synthetic_demos(
    n: int,
    rng: np.random.Generator,
    *,
    robot: str = "robot1",
    stage: str = "pick",
    **kwargs: object,
) -> list[Demonstration]:
    """n demonstrations, each for its own random frames."""
    return [
        synthetic_demo(random_frames(rng), rng, robot=robot, stage=stage,
                       name=f"{robot}-{stage}-{i:03d}", **kwargs)  # type: ignore[arg-type]
        for i in range(n)
    ]
