"""The simulator's contact judge: which bodies of the simulated world really touch, and how
near the arms come to each other.

The judge is the simulator's own service. Experiments, tests and the loop's result
reporting read it; the executor's decisions never do (they see cameras and joint states).

`SimulatedCell.contacts` asks PyBullet about every pair of bodies (and every checked pair of
an arm's own links) every time: about 140 `getClosestPoints` calls on the default cell. This
judge gives the same answers while asking PyBullet only about the pairs that can be within
the margin: every link's axis-aligned box comes from PyBullet itself (`getAABB`, which
encloses the link's collision shapes and their collision margin), and the distance between
two such boxes is a lower bound on the distance between what they hold. A pair whose bound
exceeds the margin (plus `safety`) cannot touch, and PyBullet's answer for it would be empty;
every other pair is asked exactly as `SimulatedCell.contacts` asks it, in the same order, so
the contacts found are the same list; a pair neither of whose bodies moved since it was last
asked (parts lying on the table, an arm that waits) gets the answer PyBullet gave then, which
is a function of the two bodies' poses. `prune=False` is the every-pair judge (the baseline).

The arms' minimum separation likewise: a cycle whose bound is at least the smallest
separation seen so far cannot lower it, and PyBullet is asked only otherwise.
"""

from __future__ import annotations

import numpy as np

from takeapart.robots.urdf import chain_links, disabled_collision_pairs
from takeapart.sim.judge_kernels import block_gaps, body_gaps, row_gaps
from takeapart.world.sim import Contact, SimulatedCell, pb


class ContactJudge:
    """Real contacts and arm-to-arm separation in a `SimulatedCell` (see module docstring)."""

    def __init__(self, sim: SimulatedCell, prune: bool = True, safety: float = 0.01):
        self.sim = sim
        self.prune = prune
        self.safety = float(safety)
        disabled = {frozenset((a, b)) for a, b, _ in disabled_collision_pairs()}
        chain = chain_links()
        # per robot: the checked pairs of its own links, in `SimulatedCell.contacts` order
        self._self_pairs = {
            robot: [
                (la, lb)
                for i, la in enumerate(chain)
                for lb in chain[i + 1 :]
                if frozenset((la, lb)) not in disabled
            ]
            for robot in sim._robot_uid
        }
        self.queries = 0  # getClosestPoints calls made (for the bench)
        self.separation: float = np.inf  # smallest arm-to-arm distance judged so far

    # -- bounds -------------------------------------------------------------------------------
    def _layout(self) -> None:
        """Rows of the link-box table per body (rebuilt when bodies come or go)."""
        sim, c = self.sim, self.sim.client
        uids = sorted(sim._names)
        key = tuple((u, sim._names[u]) for u in uids)
        if key == getattr(self, "_key", None):
            return
        self._key = key
        self._uids = uids
        self._links: dict[int, list[int]] = {}
        starts, n = [], 0
        for u in uids:
            links = [-1]
            if sim._body_kind[sim._names[u]] == "robot":
                links += list(range(pb.getNumJoints(u, physicsClientId=c)))
            self._links[u] = links
            starts.append(n)
            n += len(links)
        self._starts = np.asarray(starts, dtype=np.intp)
        self._row = {u: int(s) for u, s in zip(uids, starts, strict=True)}
        self._lo = np.zeros((n, 3))
        self._hi = np.zeros((n, 3))
        self._seen: dict[int, int] = {}  # uid -> the body's move count its boxes are from
        self._answers: dict[tuple, tuple] = {}  # pair -> (move counts, PyBullet's answer)
        static = np.array([sim._body_kind[sim._names[u]] == "static" for u in uids])
        pair = np.triu(np.ones((len(uids), len(uids)), dtype=bool), 1)
        self._pair_mask = pair & ~(static[:, None] & static[None, :])
        self._self_rows = {}
        for robot, uid in sim._robot_uid.items():
            idx = sim._link_index[robot]
            base = self._row[uid]
            ra = [base + self._links[uid].index(idx[la]) for la, _ in self._self_pairs[robot]]
            rb = [base + self._links[uid].index(idx[lb]) for _, lb in self._self_pairs[robot]]
            self._self_rows[robot] = (np.asarray(ra, np.intp), np.asarray(rb, np.intp))

    def _refresh(self) -> None:
        """Every body's link boxes up to date (a body that has not moved keeps its own)."""
        self._layout()
        sim, c = self.sim, self.sim.client
        for u in self._uids:
            m = sim.moved.get(sim._names[u], 0)
            if self._seen.get(u) == m:
                continue
            r = self._row[u]
            for k, link in enumerate(self._links[u]):
                lo, hi = pb.getAABB(u, link, physicsClientId=c)
                self._lo[r + k] = lo
                self._hi[r + k] = hi
            self._seen[u] = m

    # -- the judge ----------------------------------------------------------------------------
    def contacts(self, margin: float = 0.0) -> list[Contact]:
        """The same list as `SimulatedCell.contacts(margin)`."""
        if not self.prune:
            return self._every_pair(margin)
        sim, c = self.sim, self.sim.client
        self._refresh()
        body = body_gaps(self._lo, self._hi, self._starts, self._lo.shape[0])
        limit = margin + self.safety
        out: list[Contact] = []
        uids = self._uids
        seen = self._seen
        for i, j in zip(*np.nonzero(self._pair_mask & (body <= limit)), strict=True):
            ua, ub = uids[i], uids[j]
            # neither body moved since this pair was asked: PyBullet would answer the same
            key, moves = (ua, ub, margin), (seen[ua], seen[ub])
            hit = self._answers.get(key)
            if hit is None or hit[0] != moves:
                self.queries += 1
                found = [sim._contact(p) for p in
                         pb.getClosestPoints(ua, ub, margin, physicsClientId=c)]  # fmt: skip
                hit = self._answers[key] = (moves, found)
            out += hit[1]
        for robot, uid in sim._robot_uid.items():
            ra, rb = self._self_rows[robot]
            near = np.flatnonzero(row_gaps(self._lo, self._hi, ra, rb) <= limit)
            idx = sim._link_index[robot]
            pairs = self._self_pairs[robot]
            for k in near:
                la, lb = pairs[k]
                key, moves = (uid, la, lb, margin), (seen[uid],)
                hit = self._answers.get(key)
                if hit is None or hit[0] != moves:
                    self.queries += 1
                    found = [sim._contact(p) for p in pb.getClosestPoints(
                        uid, uid, margin, idx[la], idx[lb], physicsClientId=c)]  # fmt: skip
                    hit = self._answers[key] = (moves, found)
                out += hit[1]
        return out

    def _every_pair(self, margin: float) -> list[Contact]:
        sim = self.sim
        n = len(sim._names)
        statics = sum(1 for k in sim._body_kind.values() if k == "static")
        self.queries += n * (n - 1) // 2 - statics * (statics - 1) // 2
        self.queries += sum(len(p) for p in self._self_pairs.values())
        return sim.contacts(margin)

    def collisions(self, margin: float = 0.0) -> list[Contact]:
        """The same list as `SimulatedCell.collisions(margin)`."""
        return self.sim.collisions_among(self.contacts(margin))

    def robot_distance_below(
        self, a: str, b: str, below: float, max_distance: float = 1.0
    ) -> float | None:
        """min(below, `SimulatedCell.min_distance_between_robots(a, b, max_distance)`),
        or None when the link boxes show that the distance cannot be less than `below`.

        Pruned, PyBullet is asked only about the link pairs whose boxes are nearer than
        `below`: the pair that attains a distance below `below` is among them (its boxes
        are nearer still), so the minimum of those pairs' distances is the same answer."""
        if not (self.prune and np.isfinite(below)):
            self.queries += 1
            return min(below, self.sim.min_distance_between_robots(a, b, max_distance))
        sim, c = self.sim, self.sim.client
        self._refresh()
        ua, ub = sim._robot_uid[a], sim._robot_uid[b]
        a0, b0 = self._row[ua], self._row[ub]
        gap = block_gaps(
            self._lo, self._hi, a0, a0 + len(self._links[ua]), b0, b0 + len(self._links[ub])
        )
        near = np.argwhere(gap - self.safety < below)
        if near.size == 0:
            return None
        d = below
        la, lb = self._links[ua], self._links[ub]
        for i, j in near:
            self.queries += 1
            for p in pb.getClosestPoints(ua, ub, max_distance, la[i], lb[j], physicsClientId=c):
                d = min(d, float(p[8]))
        return d

    def judge(self, robots: list[str]) -> list[Contact]:
        """One cycle of judging: the collisions now, and `separation` brought up to date
        with every pair of `robots`."""
        hits = self.collisions()
        for i, a in enumerate(robots):
            for b in robots[i + 1 :]:
                d = self.robot_distance_below(a, b, self.separation)
                if d is not None:
                    self.separation = min(self.separation, d)
        return hits
