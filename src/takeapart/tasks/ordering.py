"""Stage 4: cost-based ordering of each robot's list (eqs. 5-6).

The paper defines the cost as a distance, J_j = min sum_i d(x_i, p_j) with p_j the robot's
current end-effector position, and takes the order T_j = argmin of it. Read literally, that
sum is the same for every order, so we read it as the robot's travel: the path that starts at
p_j and visits the targets one after the other, each leg measured from the previous target
(an open travelling-salesman path). Distances are Euclidean between positions (metres); the
target's orientation does not enter.

Priority and precedence stay hard: the list is cut into priority levels (Stage 2) and only the
order inside a level is optimised, the path of each level starting where the previous level
ended. Inside a level an explicit `after` between two classes is a constraint on the order.

- Up to `exact_max` targets in a level (default 8) the order is exact: Held-Karp dynamic
  programming over subsets, restricted to precedence-feasible extensions (O(2^n n^2)).
- Beyond, a heuristic: precedence-feasible nearest neighbour from the start, then improved by
  2-opt segment reversals and or-opt moves (a run of 1-3 targets moved elsewhere, either way
  round) until no move shortens the path, each move kept only when the order still respects
  precedence. Deterministic; no optimality guarantee.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from takeapart.tasks.lookup import LookupTable
from takeapart.tasks.objects import Task
from takeapart.tasks.sorting import priority_levels

DEFAULT_EXACT_MAX = 8
_EPS = 1e-12


def _as_points(points: Sequence[np.ndarray] | np.ndarray) -> np.ndarray:
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return pts


def leg_lengths(start: np.ndarray, points: np.ndarray, order: Sequence[int]) -> list[float]:
    """The length of each leg: start -> points[order[0]] -> points[order[1]] -> ..."""
    pts = _as_points(points)
    prev = np.asarray(start, dtype=np.float64).reshape(3)
    legs = []
    for i in order:
        legs.append(float(np.linalg.norm(pts[i] - prev)))
        prev = pts[i]
    return legs


def path_length(start: np.ndarray, points: np.ndarray, order: Sequence[int]) -> float:
    return float(sum(leg_lengths(start, points, order)))


def is_feasible(order: Sequence[int], before: Sequence[frozenset[int]]) -> bool:
    """True when every index comes after all of `before[index]`."""
    seen: set[int] = set()
    for i in order:
        if not before[i] <= seen:
            return False
        seen.add(i)
    return True


def _normalise_before(n: int, before: Sequence[frozenset[int]] | None) -> list[frozenset[int]]:
    if before is None:
        return [frozenset()] * n
    if len(before) != n:
        raise ValueError(f"before has {len(before)} entries for {n} points")
    out = [frozenset(b) for b in before]
    for i, b in enumerate(out):
        if i in b or any(not 0 <= k < n for k in b):
            raise ValueError(f"before[{i}] = {sorted(b)} is not a set of other indices")
    return out


def exact_order(
    start: np.ndarray, points: np.ndarray, before: Sequence[frozenset[int]] | None = None
) -> tuple[list[int], float]:
    """The shortest precedence-feasible open path from `start` through all `points`
    (Held-Karp). Returns (order, length)."""
    pts = _as_points(points)
    n = len(pts)
    if n == 0:
        return [], 0.0
    bef = _normalise_before(n, before)
    start = np.asarray(start, dtype=np.float64).reshape(3)
    d0 = np.linalg.norm(pts - start, axis=1)
    dm = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=2)
    pred = [sum(1 << k for k in b) for b in bef]
    full = (1 << n) - 1
    dp = np.full((1 << n, n), np.inf)
    parent = np.full((1 << n, n), -1, dtype=np.int64)
    for i in range(n):
        if pred[i] == 0:
            dp[1 << i, i] = d0[i]
    for mask in range(1, full + 1):
        row = dp[mask]
        for last in range(n):
            c = row[last]
            if c == np.inf:
                continue
            for nxt in range(n):
                bit = 1 << nxt
                if mask & bit or pred[nxt] & ~mask:
                    continue
                nm = mask | bit
                v = c + dm[last, nxt]
                if v < dp[nm, nxt] - _EPS:
                    dp[nm, nxt] = v
                    parent[nm, nxt] = last
    last = int(np.argmin(dp[full]))
    best = float(dp[full, last])
    if best == np.inf:
        raise ValueError("precedence constraints admit no order (cycle)")
    order = []
    mask = full
    while last != -1:
        order.append(last)
        prev = int(parent[mask, last])
        mask &= ~(1 << last)
        last = prev
    order.reverse()
    return order, best


def heuristic_order(
    start: np.ndarray,
    points: np.ndarray,
    before: Sequence[frozenset[int]] | None = None,
    max_passes: int = 100,
) -> tuple[list[int], float]:
    """Precedence-feasible nearest neighbour, then 2-opt and or-opt moves (see the module
    docstring). Returns (order, length)."""
    pts = _as_points(points)
    n = len(pts)
    if n == 0:
        return [], 0.0
    bef = _normalise_before(n, before)
    start = np.asarray(start, dtype=np.float64).reshape(3)
    # nearest neighbour
    order: list[int] = []
    done: set[int] = set()
    cur = start
    while len(order) < n:
        avail = [i for i in range(n) if i not in done and bef[i] <= done]
        if not avail:
            raise ValueError("precedence constraints admit no order (cycle)")
        dists = [float(np.linalg.norm(pts[i] - cur)) for i in avail]
        i = avail[int(np.argmin(dists))]
        order.append(i)
        done.add(i)
        cur = pts[i]
    # distances, with the start as node n
    nodes = np.vstack([pts, start[None, :]])
    D = np.linalg.norm(nodes[:, None, :] - nodes[None, :, :], axis=2)

    def cost(o: list[int]) -> float:
        arr = np.asarray(o)
        return float(D[n, arr[0]] + D[arr[:-1], arr[1:]].sum())

    best = cost(order)
    for _ in range(max_passes):
        improved = False
        # 2-opt: reverse order[i..j]; only the two end legs change (distances are symmetric)
        for i in range(n - 1):
            for j in range(i + 1, n):
                prev = n if i == 0 else order[i - 1]
                a, b = order[i], order[j]
                delta = D[prev, b] - D[prev, a]
                if j + 1 < n:
                    nxt = order[j + 1]
                    delta += D[a, nxt] - D[b, nxt]
                if delta < -1e-9:
                    cand = order[:i] + order[i : j + 1][::-1] + order[j + 1 :]
                    if is_feasible(cand, bef):
                        order, best, improved = cand, cost(cand), True
        # or-opt: move a run of 1-3 targets elsewhere, either way round (first improvement)
        while (found := _or_opt_move(order, best, cost, bef)) is not None:
            order, best = found
            improved = True
        if not improved:
            break
    return order, path_length(start, pts, order)


def _or_opt_move(
    order: list[int],
    best: float,
    cost: Callable[[list[int]], float],
    bef: Sequence[frozenset[int]],
) -> tuple[list[int], float] | None:
    """The first or-opt move that shortens the path while keeping precedence, or None."""
    n = len(order)
    for seg_len in (1, 2, 3):
        for i in range(n - seg_len + 1):
            seg = order[i : i + seg_len]
            rest = order[:i] + order[i + seg_len :]
            for piece in (seg,) if seg_len == 1 else (seg, seg[::-1]):
                for j in range(len(rest) + 1):
                    cand = rest[:j] + piece + rest[j:]
                    if cand == order:
                        continue
                    length = cost(cand)
                    if length < best - 1e-9 and is_feasible(cand, bef):
                        return cand, length
    return None


def best_order(
    start: np.ndarray,
    points: np.ndarray,
    before: Sequence[frozenset[int]] | None = None,
    exact_max: int = DEFAULT_EXACT_MAX,
) -> tuple[list[int], float]:
    """Exact up to `exact_max` points, the heuristic beyond."""
    n = len(_as_points(points))
    if n <= exact_max:
        return exact_order(start, points, before)
    return heuristic_order(start, points, before)


def level_constraints(tasks: Sequence[Task], table: LookupTable) -> list[frozenset[int]]:
    """For tasks of one level: before[i] = indices of the tasks whose class task i must follow
    by explicit precedence."""
    out = []
    for t in tasks:
        closure = table.after_closure(t.label) if t.label in table else frozenset()
        out.append(frozenset(k for k, u in enumerate(tasks) if u.label in closure))
    return out


def order_tasks(
    tasks: Sequence[Task],
    start: np.ndarray,
    table: LookupTable,
    exact_max: int = DEFAULT_EXACT_MAX,
) -> tuple[tuple[Task, float], ...]:
    """One robot's list in execution order, each task with the length of its leg (from the
    previous target, or from `start` for the first)."""
    out: list[tuple[Task, float]] = []
    cursor = np.asarray(start, dtype=np.float64).reshape(3)
    for _, level in priority_levels(tasks):
        pts = np.array([t.position for t in level])
        order, _ = best_order(cursor, pts, level_constraints(level, table), exact_max)
        legs = leg_lengths(cursor, pts, order)
        out.extend((level[i], leg) for i, leg in zip(order, legs, strict=True))
        cursor = pts[order[-1]]
    return tuple(out)
