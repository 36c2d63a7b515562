"""The HTML replay page: self-contained, safe to inline any recording, and it plays in headless
Chromium with WebGL (SwiftShader) without a console error.

The browser tests skip when Debian's chromium / chromium-driver are missing, unless
TAKEAPART_REQUIRE_BROWSER=1 (CI), where they fail instead.
"""

from __future__ import annotations

import copy
import json
import os
import re
import time
from html.parser import HTMLParser

import numpy as np
import pytest

from takeapart.experiments.browser import browser_missing, headless_chromium
from takeapart.experiments.replay_html import replay_html_string, write_replay_html

INJECTION = "</script><script>window.pwned = 1</script><!-- x"
# the only URLs in the page: an XML namespace name and a warning text, both in three.min.js
ALLOWED_URLS = {"http://www.w3.org/1999/xhtml", "https://github.com/mrdoob/three.js/pull/23228"}


# -- a real recording: both robots on crossing paths, a ball thrown in, ~3 s simulated -----------
@pytest.fixture(scope="module")
def recording():
    from takeapart.execution.executor import ReactiveExecutor
    from takeapart.execution.replanner import make_planner
    from takeapart.planning.queries import pick_goal
    from takeapart.recording import Recorder
    from takeapart.sim.runtime import SimRuntime
    from takeapart.world.cell import Box, Cell
    from takeapart.world.obstacles import ScriptedObstacle
    from takeapart.world.transforms import pose

    cell = Cell.load()
    sim = SimRuntime(cell)
    for r in cell.robots:
        sim.sim.set_joint_positions(r.name, r.observation)
    # the replan's budget is wall time: 2 s found no path on a loaded 2-core machine (the
    # fixture then had no near collision to show); 10 s finds it whatever the load
    ex = ReactiveExecutor(
        cell, sim, make_planner(cell, "default", seed=1, time_limit_s=10.0),
        count_planning_time=False,
    )  # fmt: skip
    ex.set_known_objects([c.as_box() for c in cell.components])
    ball = Box("ball", pose((0.0, 0.6, 0.6)), np.array([0.1, 0.1, 0.1]), (0.8, 0.1, 0.1, 1))
    sim.add_obstacle(
        ScriptedObstacle(ball, np.array([0.0, 4.0]), np.array([[0.0, 0.6, 0.6], [0.0, 0.2, 0.5]]))
    )
    ex.scan()
    rec = Recorder(ex, world=sim, meta={"planner": "default", "seed": 1, "case": "test"})

    def pregrasp(robot, cid):
        r = cell.robot(robot)
        return r.ik.solve_nearest(pick_goal(cell.component(cid)), r.observation)

    for robot, cid in (("r1", "service_plug_1"), ("r2", "leaf_cell_1")):
        rec.event(robot, "task_start", cid)
        ex.move(robot, pregrasp(robot, cid), cid)
    ex.run(max_time=3.0)
    sim.close()
    # an event whose detail tries to close the JSON's <script> element
    rec.event("r2", "task_end", INJECTION)
    d = rec.to_dict()
    assert len(d["t"]) > 20 and len(d["robots"]) == 2 and d["obstacles"]
    assert any(e["kind"] == "near_collision" and e.get("pairs") for e in d["events"])
    return d


class _Scripts(HTMLParser):
    """The page's <script> elements: (attributes, text)."""

    def __init__(self):
        super().__init__(convert_charrefs=False)
        self.scripts: list[tuple[dict, str]] = []
        self._open: dict | None = None
        self._text: list[str] = []
        self.refs: list[str] = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.refs += [v for k, v in attrs if k in ("src", "href") and v is not None]
        if tag == "script":
            self._open, self._text = a, []

    def handle_data(self, data):
        if self._open is not None:
            self._text.append(data)

    def handle_endtag(self, tag):
        if tag == "script" and self._open is not None:
            self.scripts.append((self._open, "".join(self._text)))
            self._open = None


def _parse(html: str) -> _Scripts:
    p = _Scripts()
    p.feed(html)
    p.close()
    return p


# -- no browser ---------------------------------------------------------------------------------
def test_page_is_self_contained(recording, tmp_path):
    path = write_replay_html(tmp_path / "replay.html", recording, title="a <test> & run")
    html = path.read_text(encoding="utf-8")
    assert html == replay_html_string(recording, title="a <test> & run")
    assert "<title>a &lt;test&gt; &amp; run</title>" in html
    page = _parse(html)
    assert all(not re.match(r"\s*(https?:)?//", ref, re.I) for ref in page.refs), page.refs
    assert not re.search(r"""(src|href)\s*=\s*["']?\s*(https?:)?//""", html, re.I)
    assert not re.search(r"@import|url\(\s*['\"]?\s*(https?:)?//", html, re.I)
    assert set(re.findall(r"https?://[^\s\"'<>)]+", html)) <= ALLOWED_URLS
    # the JSON recording, then three.js, OrbitControls and the viewer, all inline
    kinds = [(a.get("type"), a.get("id"), "src" in a) for a, _ in page.scripts]
    assert kinds == [("application/json", "recording", False)] + [(None, None, False)] * 3
    code = [text for _, text in page.scripts[1:]]
    assert "three.min.js" in code[0] and "OrbitControls" in code[1] and "window.replay" in code[2]
    assert not list(tmp_path.glob(".*.tmp"))  # written through a temporary file and a rename


def test_recording_json_round_trips_and_cannot_close_its_script(recording, tmp_path):
    html = write_replay_html(tmp_path / "replay.html", recording).read_text(encoding="utf-8")
    assert INJECTION not in html and "window.pwned" in html  # there, but escaped
    page = _parse(html)
    assert len(page.scripts) == 4  # the injected </script><script> made no element
    attrs, text = page.scripts[0]
    assert attrs["id"] == "recording"
    back = json.loads(text)
    assert back["format"] == recording["format"]
    assert back["t"] == recording["t"]
    assert [r["name"] for r in back["robots"]] == ["r1", "r2"]
    assert back["robots"][1]["poses"] == recording["robots"][1]["poses"]
    assert back["obstacles"][0]["name"] == "ball"
    assert back["events"] == recording["events"]
    assert any(e["detail"] == INJECTION for e in back["events"])


# -- headless Chromium ----------------------------------------------------------------------------
def _need_browser() -> None:
    why = browser_missing()
    if why is None:
        return
    if os.environ.get("TAKEAPART_REQUIRE_BROWSER") == "1":
        pytest.fail(f"TAKEAPART_REQUIRE_BROWSER=1 but no headless browser: {why}")
    pytest.skip(f"no headless browser: {why}")


@pytest.fixture(scope="module")  # module scope, so that it comes before the recording fixture
def need_browser():
    _need_browser()  # (a skip costs no simulation)


@pytest.fixture(scope="module")
def driver(tmp_path_factory):
    _need_browser()
    d = headless_chromium(tmp_path_factory.mktemp("chromium-profile"))
    yield d
    d.quit()


def _wait(driver, js: str, timeout_s: float = 30.0):
    t_end = time.monotonic() + timeout_s
    while True:
        value = driver.execute_script(js)
        if value:
            return value
        if time.monotonic() > t_end:
            logs = driver.get_log("browser")
            raise AssertionError(f"timed out waiting for {js!r}; console: {logs}")
        time.sleep(0.05)


def _open(driver, path) -> None:
    driver.get_log("browser")  # drop what earlier pages logged
    driver.get(path.resolve().as_uri())
    _wait(driver, "return !!(window.replay && window.replay.ready)")


def _severe(driver) -> list[dict]:
    return [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]


def test_replay_plays_in_headless_chromium(driver, recording, tmp_path):
    from PIL import Image, ImageStat
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import Select

    _open(driver, write_replay_html(tmp_path / "replay.html", recording))
    r = driver.execute_script("return window.replay")
    assert r["webgl"] is True
    assert r["nFrames"] == len(recording["t"])
    assert r["frame"] == 0 and r["t"] == pytest.approx(recording["t"][0]) and not r["playing"]
    assert driver.execute_script("return window.pwned") is None
    assert driver.execute_script("return performance.getEntriesByType('resource').length") == 0
    rows = r["events"]
    assert any(row["detail"] == INJECTION for row in rows)  # shown as text, not run
    near = [e for e in recording["events"] if e["kind"] == "near_collision"]
    assert 0 < sum(row["kind"] == "near_collision" for row in rows) <= len(near)

    # play at 1x for ~1.5 s of wall time
    driver.execute_script("window.replay.play()")
    time.sleep(1.5)
    r = driver.execute_script("window.replay.pause(); return window.replay")
    assert not r["playing"]
    assert r["frame"] > 0 and r["t"] > recording["t"][0] + 0.2, r

    # the speed selector
    Select(driver.find_element(By.ID, "speed")).select_by_value("5")
    assert driver.execute_script("return window.replay.speed") == 5

    # seek to a near-collision event: the red markers are up
    t_near = next(row["t"] for row in rows if row["kind"] == "near_collision")
    r = driver.execute_script("window.replay.seek(arguments[0]); return window.replay", t_near)
    assert r["t"] == pytest.approx(t_near, abs=1e-9)
    frames = recording["t"]
    assert r["frame"] == max(i for i, t in enumerate(frames) if t <= t_near + 1e-9)
    assert r["nMarkers"] >= 2
    # a click on the first event row (t = 0) jumps there
    driver.find_element(By.CSS_SELECTOR, ".events .row").click()
    assert driver.execute_script("return window.replay.t") == pytest.approx(rows[0]["t"])
    # the latest map at the end of the run is shown there
    r = driver.execute_script("window.replay.seek(1e9); return window.replay")
    assert r["t"] == pytest.approx(frames[-1]) and r["frame"] == len(frames) - 1
    assert r["nVoxels"] == len(recording["maps"][-1]["centers"])

    driver.execute_script("window.replay.seek(arguments[0])", t_near)
    driver.execute_async_script(
        "const done = arguments[arguments.length - 1];"
        "requestAnimationFrame(() => requestAnimationFrame(() => done(true)));"
    )
    shot = tmp_path / "replay.png"
    assert driver.save_screenshot(str(shot))
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 20_000
    with Image.open(shot) as im:
        assert im.size == (1280, 800)
        view = im.convert("L").crop((20, 180, 880, 730))  # the 3-D view, clear of the panels
        assert ImageStat.Stat(view).stddev[0] > 10.0  # a rendered scene, not a blank canvas
    assert _severe(driver) == []


def test_a_bare_recording_with_one_robot_plays(driver, recording, tmp_path):
    bare = copy.deepcopy(recording)
    bare["robots"] = bare["robots"][:1]
    for key in ("obstacles", "maps", "paths", "events", "detections", "tasks", "parts"):
        bare[key] = []
    _open(driver, write_replay_html(tmp_path / "bare.html", bare))
    r = driver.execute_script("return window.replay")
    assert r["webgl"] and r["nFrames"] == len(bare["t"]) and r["events"] == []
    driver.execute_script("window.replay.setSpeed(10); window.replay.play()")
    _wait(driver, "return window.replay.frame > 0")
    assert _severe(driver) == []


def test_without_webgl_the_page_says_so(need_browser, recording, tmp_path):
    d = headless_chromium(tmp_path / "profile", extra_args=("--disable-3d-apis",))
    try:
        _open(d, write_replay_html(tmp_path / "replay.html", recording))
        r = d.execute_script("return window.replay")
        assert r["webgl"] is False and r["nFrames"] == len(recording["t"])
        banner = d.find_element("css selector", ".banner.warn")
        assert banner.is_displayed() and "WebGL" in banner.text
        d.execute_script("window.replay.seek(1.0)")
        assert d.execute_script("return window.replay.t") == pytest.approx(1.0)
        logs = d.get_log("browser")
        assert any(e["level"] == "WARNING" and "WebGL" in e["message"] for e in logs), logs
        assert [e for e in logs if e["level"] == "SEVERE"] == []
    finally:
        d.quit()
