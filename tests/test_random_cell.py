"""Random cells (issue 15): the draw stays in the ranges the issue names, a seed always gives
the same file, and the file written passes every self-check when loaded back."""

from __future__ import annotations

import numpy as np
import pytest

from takeapart import random_cell as rc
from takeapart.cell_checks import check_cell
from takeapart.config.schema import KNOWN_TOOLS
from takeapart.perception.service import DetectionService
from takeapart.world.cell import Cell


@pytest.fixture(scope="module")
def service():
    return DetectionService()


def _wrap(a):
    return np.arctan2(np.sin(a), np.cos(a))


def _assert_in_ranges(data: dict) -> None:
    robots = data["robots"]
    assert 2 <= len(robots) <= 3
    b1, b2 = (np.array(r["base"]["xyz"]) for r in robots[:2])
    assert 1.4 <= np.linalg.norm(b1 - b2) <= 2.0
    pack_xy = np.array(data["pack"]["pose"]["xyz"][:2])
    assert -np.pi <= data["pack"]["pose"]["yaw"] <= np.pi
    for r in robots:
        b = np.array(r["base"]["xyz"][:2])
        facing = np.arctan2(*(pack_xy - b)[::-1])
        assert abs(_wrap(r["base"]["rpy"][2] - facing)) <= np.pi / 4 + 1e-3
        assert r["tool"] in KNOWN_TOOLS and "observation" not in r and r["camera"]
        assert any(s.get("mount_for") == [r["name"]] for s in data["static"])
    assert {r["tool"] for r in robots[:2]} == set(KNOWN_TOOLS)
    comps = data["pack"]["components"]
    labels = [c["label"] for c in comps]
    assert 2 <= labels.count("leaf_cell") <= 5
    for lab in ("busbar", "cable", "service_plug"):
        assert labels.count(lab) <= 2
    assert any(lab in labels for lab in ("busbar", "cable", "service_plug"))
    assert all(c.get("enabled", True) is False for c in comps if c["label"] == "screw")
    # the tray on the table
    table = next(s for s in data["static"] if s["name"] == "table")
    tray = data["pack"]["tray"]
    corners = rc._rect(pack_xy, tray["size"], data["pack"]["pose"]["yaw"])
    assert np.all(np.abs(corners) <= np.array(table["size"][:2]) / 2)


def test_the_layout_draws_stay_in_the_issues_ranges():
    rng = np.random.default_rng(7)
    kept = 0
    for _ in range(300):
        data = rc._draw_layout(rng)
        if data is None:
            continue
        kept += 1
        _assert_in_ranges(data)
    assert kept > 100  # most draws fit the table


def test_dropoff_size_holds_its_parts_side_by_side_and_a_spare():
    """Each area holds its class's parts as the self-check plans them (measured sizes, the
    set-down's gap) and one place more, so that one blocked place does not make it full."""
    from takeapart.cell_checks import plan_class_slots

    assert rc.DROPOFF_SPARE >= 1
    for label, n in (("leaf_cell", 5), ("leaf_cell", 2), ("cable", 2), ("busbar", 1)):
        sizes = [np.array(rc.SIZES[label])] * n
        size = rc.dropoff_size(sizes)
        plan = plan_class_slots(label, np.zeros(3), np.array(size), 0.0, sizes)
        assert len(plan) >= n + rc.DROPOFF_SPARE, (label, n, size)


@pytest.mark.parametrize("seed", [0, 2])
def test_a_random_cell_passes_the_checks_from_its_file_and_repeats(seed, service, tmp_path):
    out = rc.generate(seed, service=service)
    assert all(c.passed for c in out.checks)
    _assert_in_ranges(out.data)
    f = tmp_path / "cell.yaml"
    f.write_text(rc.to_yaml(out.data, seed))
    loaded = Cell.load(f)
    checks, _ = check_cell(loaded, service=service)
    assert {c.name: c.detail for c in checks if not c.passed} == {}
    assert len(checks) == len(out.checks)
    # every class present has a drop-off
    assert {c.label for c in loaded.all_components} <= set(loaded.dropoffs)
    again = rc.generate(seed, service=service)
    assert again.data == out.data and again.tries == out.tries
    assert rc.to_yaml(again.data, seed) == f.read_text()


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 3, 4, 5, 6, 7, 8, 9])
def test_more_random_cells_pass(seed, service):
    out = rc.generate(seed, service=service)
    assert all(c.passed for c in out.checks)
    _assert_in_ranges(out.data)


def test_no_passing_draw_is_a_user_error(service, monkeypatch):
    from takeapart.errors import UserError

    monkeypatch.setattr(rc, "_draw_layout", lambda rng: None)
    with pytest.raises(UserError, match="--random 3: no cell passed the self-checks in 5 draws"):
        rc.generate(3, max_tries=5, service=service)
