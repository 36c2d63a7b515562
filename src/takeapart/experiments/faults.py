"""Fault injection for `takeapart stress --faults`: the world misbehaves at a random moment of
a random task, and the loop has to recover without a restart.

Each fault is the world's doing, injected through the simulated runtime (never through the
loop): the loop meets it only as its interfaces report it (a gripper that no longer holds, a
camera that returns nothing). A trial's fault is drawn from the trial seed, so a failing trial
reproduces from its seed.

Built here:

- `none`: nothing happens (the baseline of `extra_time_s`);
- `drop`: during the carry of the k-th part (k drawn among the first three carries, or fewer
  where the cell has fewer parts), 0.05 to 0.6 s after its transfer starts, the gripper loses
  the part: it falls straight down onto what lies under it (the pack, mostly, or the table);
- `slip`: at the same kind of moment, the part shifts in the tool by 1 to 3 cm (a random
  direction in the tool's plane) and turns by up to 10 degrees: it is then set down off where
  the loop believes it;
- `outage`: the fixed cameras return nothing for 1 to 10 s, starting 5 to 60 s into the run.

The others the reliability issue names (`occlusion`, `singular-start`, `deadlock`, `blocker`)
are known names that are refused with that reason: they are not built yet.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

BUILT = ("none", "drop", "slip", "outage")
NOT_BUILT = ("occlusion", "singular-start", "deadlock", "blocker")
SLIP_SHIFT_M = (0.01, 0.03)
SLIP_YAW_RAD = np.radians(10.0)
DROP_DELAY_S = (0.05, 0.6)
OUTAGE_START_S = (5.0, 60.0)
OUTAGE_LENGTH_S = (1.0, 10.0)


@dataclass
class FaultPlan:
    """One trial's fault: what, when, and whether it happened (`injected`)."""

    name: str
    carry: int | None = None  # drop: which carry (0: the first)
    delay_s: float | None = None  # drop: into that carry's transfer
    t_start: float | None = None  # outage
    duration_s: float | None = None  # outage
    shift: list | None = None  # slip: (m, m) in the tool's plane
    yaw: float | None = None  # slip: rad
    injected: bool = False
    detail: str = ""
    events: list = field(default_factory=list)

    def as_dict(self) -> dict:
        return asdict(self)


def parse_faults(text: str) -> list[str]:
    """The --faults list: names separated by commas, each known and built."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise ValueError("expected one or more of " + ", ".join(BUILT))
    for n in names:
        if n in NOT_BUILT:
            raise ValueError(f"'{n}' is not built yet (built: {', '.join(BUILT)})")
        if n not in BUILT:
            raise ValueError(f"unknown fault '{n}' (expected one of {', '.join(BUILT)})")
    if len(set(names)) != len(names):
        raise ValueError(f"a fault is named twice in '{text}'")
    return names


def plan_fault(name: str, seed: int, n_parts: int) -> FaultPlan:
    rng = np.random.default_rng([seed, 18])
    if name in ("drop", "slip"):
        k = int(rng.integers(0, max(1, min(3, n_parts))))
        plan = FaultPlan(name, carry=k, delay_s=float(rng.uniform(*DROP_DELAY_S)))
        if name == "slip":
            a = rng.uniform(-np.pi, np.pi)
            r = rng.uniform(*SLIP_SHIFT_M)
            plan.shift = [float(r * np.cos(a)), float(r * np.sin(a))]
            plan.yaw = float(rng.uniform(-SLIP_YAW_RAD, SLIP_YAW_RAD))
        return plan
    if name == "outage":
        return FaultPlan(
            name,
            t_start=float(rng.uniform(*OUTAGE_START_S)),
            duration_s=float(rng.uniform(*OUTAGE_LENGTH_S)),
        )
    return FaultPlan(name, injected=name == "none")


def install(loop, plan: FaultPlan) -> None:
    """Arm the fault on the loop's runtime (a step hook or a camera's failure switch)."""
    runtime = loop.runtime
    if plan.name == "outage":
        t0, t1 = plan.t_start, plan.t_start + plan.duration_s

        def out() -> bool:
            now = runtime.t
            if t0 <= now < t1 and not plan.injected:
                plan.injected = True
                plan.detail = f"fixed cameras out from {t0:.1f} s for {plan.duration_s:.1f} s"
            return t0 <= now < t1

        for cam in runtime.cameras.values():
            cam.fail = out
        return
    if plan.name not in ("drop", "slip"):
        return
    state = {"carries": 0, "seen": set(), "at": None, "robot": None}

    def hook(ex) -> None:
        if plan.injected:
            return
        for name, rt in ex.robots.items():
            m = rt.motion
            if m is None or m.status != "running" or not m.label.endswith("to drop-off"):
                continue
            if id(m) in state["seen"]:
                continue
            state["seen"].add(id(m))
            if state["carries"] == plan.carry:
                state["at"], state["robot"] = ex.t + plan.delay_s, name
            state["carries"] += 1
        if state["at"] is not None and ex.t >= state["at"]:
            g = runtime.grippers[state["robot"]]
            if plan.name == "drop":
                part = g.drop()
                what = f"dropped {part}"
            else:
                part = g.slip(np.array(plan.shift), plan.yaw)
                cm, deg = np.hypot(*plan.shift) * 100, np.degrees(plan.yaw)
                what = f"let {part} slip {cm:.1f} cm, {deg:.0f} deg"
            plan.injected = part is not None
            plan.detail = f"{state['robot']} {what} at {ex.t:.1f} s"
            state["at"] = None

    loop.ex.step_hooks.append(hook)
