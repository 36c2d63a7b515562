"""The concurrent schedule's work-volume reservations (`loop_schedule`): the spheres that
cover a carried part, when two volumes meet, and two robots sent to neighbouring places on a
hand-made clock: the second waits for the first, none waits for ever."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from takeapart.grasping import top_down_grasp
from takeapart.loop_schedule import RESERVE_GAP_M, LoopSchedule, Reservation, box_spheres
from takeapart.loop_workers import CooperativeTasks
from takeapart.planning.queries import lifted
from takeapart.world.cell import Cell


def _rot(yaw: float, pitch: float) -> np.ndarray:
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    return Rz @ Ry


@settings(max_examples=60, deadline=None)
@given(
    st.tuples(*[st.floats(0.005, 0.4)] * 3),
    st.floats(-np.pi, np.pi),
    st.floats(-1.5, 1.5),
    st.integers(0, 2**31 - 1),
)
def test_the_spheres_cover_the_whole_box(size, yaw, pitch, seed):
    T = np.eye(4)
    T[:3, :3] = _rot(yaw, pitch)
    T[:3, 3] = [0.3, -0.2, 0.1]
    centres, radii = box_spheres(T, size)
    rng = np.random.default_rng(seed)
    local = (rng.random((400, 3)) - 0.5) * np.asarray(size)
    corners = np.array(np.meshgrid(*[[-0.5, 0.5]] * 3)).reshape(3, -1).T * np.asarray(size)
    pts = np.vstack([local, corners]) @ T[:3, :3].T + T[:3, 3]
    d = np.linalg.norm(pts[:, None, :] - centres[None], axis=2) - radii[None]
    assert np.all(d.min(axis=1) <= 1e-9)


def test_a_cable_is_covered_by_small_spheres_not_one_large_one():
    centres, radii = box_spheres(np.eye(4), [0.3, 0.022, 0.022])
    assert len(centres) >= 10
    assert radii.max() == pytest.approx(0.5 * np.sqrt(3) * 0.022)
    assert centres[:, 0].min() == pytest.approx(-0.139)
    assert centres[:, 0].max() == pytest.approx(0.139)


def test_two_volumes_meet_within_the_gap_by_hand():
    a = Reservation("a", "pick", np.array([[0.0, 0.0, 0.0]]), np.array([0.1]))
    near = Reservation("b", "pick", np.array([[0.1 + 0.1 + RESERVE_GAP_M - 0.01, 0, 0]]),
                       np.array([0.1]))  # fmt: skip
    far = Reservation("b", "pick", np.array([[0.1 + 0.1 + RESERVE_GAP_M + 0.01, 0, 0]]),
                      np.array([0.1]))  # fmt: skip
    assert a.meets(near) and near.meets(a)
    assert not a.meets(far) and not far.meets(a)


class HandLoop(LoopSchedule):
    """Just what the reservations need: the cell's robots (IK, spheres), a clock, events."""

    def __init__(self, cell: Cell):
        self.cell = cell
        self.t = 0.0
        self.workers = CooperativeTasks(self._step, lambda: self.t)
        self.reservations = {}
        self.events: list[tuple[float, str, str, str]] = []
        self.ex = self  # `_reserve` reads the executor's clock as `ex.t`, `ex.held`

    def _step(self) -> None:
        self.t = round(self.t + 0.5, 9)

    def _event(self, robot: str, kind: str, detail: str) -> None:
        self.events.append((self.t, robot, kind, detail))


def _pick(cell: Cell, part_id: str) -> list[np.ndarray]:
    c = next(c for c in cell.components if c.id == part_id)
    T = top_down_grasp(c.T_world_part, c.size)
    return [lifted(T, 0.10), T]


def test_two_robots_sent_to_neighbouring_places_take_turns():
    """r1 works at leaf_cell_3, r2 at the service plug beside it (0.3 m apart, the arms meet
    there); r1 holds its place for 4 s. r2 waits until r1 lets go, then has its place; a third
    task far away (r1 at leaf_cell_1) never waited for anything."""
    cell = Cell.load()
    a, b = cell.robots[0].name, cell.robots[1].name
    loop = HandLoop(cell)
    here, beside = _pick(cell, "leaf_cell_3"), _pick(cell, "service_plug_1")
    assert loop._work_volume(a, "x", here).meets(loop._work_volume(b, "y", beside))
    got: dict[str, float] = {}

    def first():
        loop._reserve(a, [("pick leaf_cell_3", here)])
        got["a"] = loop.t
        loop._run(lambda: False, 4.0)
        loop._release_regions(a)

    def second():
        loop._reserve(b, [("pick service_plug_1", beside)])
        got["b"] = loop.t
        loop._release_regions(b)

    loop.workers.start(a, first)
    loop.workers.start(b, second)
    while loop.workers.active:
        loop.workers.advance()
    assert got == {"a": 0.0, "b": 4.0}
    kinds = [(r, k) for _, r, k, _ in loop.events]
    assert kinds == [(b, "region_wait"), (b, "region_free")]
    far = _pick(cell, "leaf_cell_1")
    assert not loop._work_volume(a, "x", far).meets(loop._work_volume(b, "y", beside))


def test_regions_taken_all_at_once_never_deadlock():
    """Each robot needs two places, and each one's second place is the other's first: taken
    one after the other (hold and wait) both would wait for ever; taken at once, one goes
    first and the other follows."""
    cell = Cell.load()
    a, b = cell.robots[0].name, cell.robots[1].name
    loop = HandLoop(cell)
    p, q = _pick(cell, "leaf_cell_3"), _pick(cell, "service_plug_1")
    ends: dict[str, float] = {}

    def work(robot, regions):
        def body():
            loop._reserve(robot, regions)
            loop._run(lambda: False, 3.0)
            loop._release_regions(robot)
            ends[robot] = loop.t

        return body

    loop.workers.start(a, work(a, [("p", p), ("q", q)]))
    loop.workers.start(b, work(b, [("q", q), ("p", p)]))
    while loop.workers.active:
        loop.workers.advance()
    assert ends == {a: 3.0, b: 6.0}


class HeldLoop(HandLoop):
    """And what `_reserve_place` needs: what the tool holds, and motions (recorded)."""

    def __init__(self, cell: Cell):
        super().__init__(cell)
        self.moves: list[tuple[float, str, str]] = []

    def held(self, robot: str):
        return None

    def _move(self, robot, q_goal, label, stage, rec) -> None:
        self.moves.append((self.t, robot, label))
        self._run(lambda: False, 1.0)


def test_a_robot_whose_slot_is_taken_steps_back_holding_no_region():
    """r2 has lifted its part at the service plug (its pick region held) and needs a slot at
    leaf_cell_1, where r1 works (their volumes meet there); r1 will then need r2's pick
    region. Were r2 to wait where it stands, holding its region, both would wait for ever. r2
    steps back to its observation pose, lets its region go, and waits; r1 takes the region,
    finishes, and r2 goes on."""
    cell = Cell.load()
    a, b = cell.robots[0].name, cell.robots[1].name
    loop = HeldLoop(cell)
    plug, leaf1 = _pick(cell, "service_plug_1"), _pick(cell, "leaf_cell_1")
    assert not loop._work_volume(a, "", leaf1).meets(loop._work_volume(b, "", plug))
    assert loop._work_volume(a, "", leaf1).meets(loop._work_volume(b, "", leaf1))
    order: list[str] = []

    def r2_task():
        loop._reserve(b, [("pick service_plug_1", plug)])
        loop._run(lambda: False, 1.0)  # r1 starts meanwhile
        loop._reserve_place(b, "service_plug_1", leaf1, None)
        order.append(f"{b} placed at {loop.t}")
        loop._release_regions(b)

    def r1_task():
        loop._reserve(a, [("work at leaf_cell_1", leaf1)])
        loop._run(lambda: False, 2.0)
        loop._reserve(a, [("pick service_plug_1", plug)])  # r2's region: free by now
        order.append(f"{a} took the plug's region at {loop.t}")
        loop._run(lambda: False, 2.0)
        loop._release_regions(a)

    loop.workers.start(b, r2_task)
    loop.workers.start(a, r1_task)
    while loop.workers.active:
        loop.workers.advance()
    assert loop.moves == [(1.0, b, "service_plug_1: step back")]
    assert order == [f"{a} took the plug's region at 2.0", f"{b} placed at 4.0"]
    assert [k for _, r, k, _ in loop.events if r == b] == [
        "region_step_back", "region_wait", "region_free"]


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 100_000), spread=st.floats(0.0, 2.0))
def test_meets_with_the_bounding_sphere_shortcut_is_every_pair_tested(seed, spread):
    """The shortcut (two volumes whose bounding spheres are RESERVE_GAP_M apart cannot
    meet) answers as every pair of spheres does."""
    rng = np.random.default_rng(seed)
    a = Reservation("r1", "pick a", rng.uniform(-0.5, 0.5, (6, 3)), rng.uniform(0.02, 0.2, 6))
    off = rng.normal(size=3) * spread
    b = Reservation("r2", "pick b", rng.uniform(-0.5, 0.5, (4, 3)) + off, rng.uniform(0.02, 0.2, 4))
    d = np.linalg.norm(a.centers[:, None] - b.centers[None], axis=2)
    every_pair = bool((d - a.radii[:, None] - b.radii[None]).min() < RESERVE_GAP_M)
    assert a.meets(b) == every_pair == b.meets(a)
