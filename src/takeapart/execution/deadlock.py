"""Deadlock between two robots: detected and resolved by a rule (issue 18; the paper reports
the failure, "deadlock-like behaviour ... while the other robot waits", and resolves none).

**Detection.** Every cycle each running motion's progress is its joint-space distance to its
goal (max-norm); a motion progresses when that distance falls `progress_rad` below the best
it had, or while it follows its planned trajectory (state `executing`, the arm moving: a joint
may first turn away from its goal, and such an arm waits for nobody). Two robots are in a
deadlock when both have a running motion, neither has progressed for `stall_s`, and they are
within `near_m` of each other (the fast scene's robot distance): each waits, yields, replans
or avoids because of the other (a goal the other stands on, a way the other blocks), and none
of the executor's per-robot rules ends that.

**Resolution (the rule).** The robot listed later in the cell gives way (the same order as
the executor's right of way between moving robots):

1. it backs off along the way it came (its last `backoff_s` of joint positions, driven when
   they were clear, checked again against its fast scene now and cut before the first state
   closer than `d_clear`), at 30 % of its joint speed limits (`deadlock` event);
2. it stands (`giving_way`) until the other's motion has ended (it passed) or `give_way_s`
   has gone by, then replans its own motion (`deadlock_resolved`).

The other robot's failed plans are forgiven at the detection (it was waiting for a reason
the rule now removes), so its own replanning goes on and passes. A deadlock that comes back
is resolved again, at most `max_rounds` times per pair of motions; after that the executor's
give-up rules stay as they are (the last resort).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from takeapart.execution.trajectory import JointTrajectory


@dataclass
class _Progress:
    motion: int = 0  # id of the motion this tracks
    best: float = float("inf")
    since: float = 0.0  # when it last progressed


@dataclass
class DeadlockWatch:
    stall_s: float = 3.0
    near_m: float = 0.3
    progress_rad: float = 0.02
    backoff_s: float = 3.0
    give_way_s: float = 20.0
    d_clear: float = 0.02
    max_rounds: int = 3
    trail_s: float = 6.0
    _progress: dict = field(default_factory=dict)
    _trail: dict = field(default_factory=dict)
    _rounds: dict = field(default_factory=dict)
    partner: dict = field(default_factory=dict)  # yielder -> the robot it gives way to

    def observe(self, ex) -> None:
        """Per cycle: each arm's trail and its motion's progress; then detection."""
        for name, rt in ex.robots.items():
            trail = self._trail.get(name)
            if trail is None:
                trail = self._trail[name] = deque(maxlen=max(2, int(self.trail_s / ex.dt)))
            q = rt.controller.q
            if not trail or np.max(np.abs(trail[-1] - q)) > 1e-4:
                trail.append(q.copy())
            rec = rt.motion
            if rec is None or rec.status != "running":
                self._progress.pop(name, None)
                continue
            p = self._progress.get(name)
            if p is None or p.motion != id(rec):
                p = self._progress[name] = _Progress(id(rec), float("inf"), ex.t)
            d = float(np.max(np.abs(q - rec.q_goal)))
            if d < p.best - self.progress_rad:
                p.best, p.since = d, ex.t
            elif rt.state == "executing" and rt.controller.moving:
                # on its planned way (a joint may first turn away from its goal): not waiting
                p.since = ex.t
        self._detect(ex)

    def _stalled(self, ex, name: str) -> bool:
        p = self._progress.get(name)
        return p is not None and ex.t - p.since >= self.stall_s

    def _detect(self, ex) -> None:
        names = [r.name for r in ex.cell.robots]
        for i, a in enumerate(names):
            for b in names[i + 1 :]:
                if a in self.partner or b in self.partner:
                    continue
                if not (self._stalled(ex, a) and self._stalled(ex, b)):
                    continue
                ra, rb = ex.robots[a], ex.robots[b]
                d_ab = float(ra.fast.distances_batch(ra.controller.q).d_robot[0])
                if d_ab > self.near_m:
                    continue
                key = (id(ra.motion), id(rb.motion))
                if self._rounds.get(key, 0) >= self.max_rounds:
                    continue
                self._rounds[key] = self._rounds.get(key, 0) + 1
                self._resolve(ex, yielder=b, passer=a, d_ab=d_ab)

    def _resolve(self, ex, yielder: str, passer: str, d_ab: float) -> None:
        rt, other = ex.robots[yielder], ex.robots[passer]
        stalled = ex.t - min(self._progress[yielder].since, self._progress[passer].since)
        other.plan_failures = 0
        rt.plan_failures = 0
        back = self._backoff(ex, yielder)
        ctl = rt.controller
        if ctl.moving:
            ctl.stop(ex.give_up_brake)
        detail = f"with {passer}: no progress for {stalled:.1f} s at {d_ab:.2f} m"
        if back is not None and not ctl.moving:
            ctl.follow(back)
            detail += f"; {yielder} backs off {back.duration:.1f} s along its way"
        else:
            detail += f"; {yielder} gives way where it stands"
        rt.state, rt.pending_traj, rt.avoid_since = "backing_off", None, ex.t
        self.partner[yielder] = passer
        ex._note(yielder, "deadlock", detail)
        # the passer goes on at once (its wait was for the robot now giving way)
        if other.state in ("waiting", "yielding") and not other.controller.moving:
            other.busy_until = ex.t

    def _backoff(self, ex, name: str) -> JointTrajectory | None:
        trail = list(self._trail.get(name, ()))
        if len(trail) < 2:
            return None
        rt = ex.robots[name]
        n = max(2, int(self.backoff_s / ex.dt))
        back = np.array(trail[-n:][::-1])
        if np.max(np.abs(back[0] - rt.controller.q)) > 1e-3:
            back = np.vstack([rt.controller.q[None], back])
        d = rt.fast.distances_batch(back[1:]).d_total
        bad = np.flatnonzero(d < self.d_clear)
        if len(bad):
            back = back[: max(1, int(bad[0]) - 5) + 1]  # stop a few samples before it
        if len(back) < 2:
            return None
        step = np.max(np.abs(np.diff(back, axis=0)) / rt.controller.v_max, axis=1)
        t = np.concatenate([[0.0], np.cumsum(np.maximum(step / 0.3, 1e-3))])
        return JointTrajectory.from_positions(t, back)

    def step_yielder(self, ex, rt) -> None:
        """The decision of a robot giving way (states `backing_off`, `giving_way`)."""
        ctl = rt.controller
        if rt.state == "backing_off":
            if not ctl.moving:
                rt.state, rt.avoid_since = "giving_way", ex.t
            return
        passer = self.partner.get(rt.name)
        other = ex.robots.get(passer) if passer else None
        status = "gone" if other is None or other.motion is None else other.motion.status
        passed = status != "running"
        waited = ex.t - rt.avoid_since
        if passed or waited > self.give_way_s:
            self.partner.pop(rt.name, None)
            how = (
                f"{passer} passed" if status == "done"
                else f"{passer}'s motion {status}" if passed
                else f"gave way {waited:.0f} s"
            )  # fmt: skip
            ex._note(rt.name, "deadlock_resolved", f"{how}; replanning")
            rt.plan_failures = 0
            ex._plan(rt, replan=True)
