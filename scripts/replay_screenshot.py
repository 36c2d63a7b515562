#!/usr/bin/env python3
"""Screenshot of a replay page in headless Chromium (1280 x 800).

    .venv/bin/python scripts/replay_screenshot.py RECORDING.json OUT.png [--t SECONDS]
    .venv/bin/python scripts/replay_screenshot.py replay.html OUT.png [--t SECONDS]

A recording (.json) is first written as a replay page into a temporary folder. --t seeks to that
simulated time before the shot (default: the first frame). The browser's console is printed;
the script fails on a console error or when the page has no WebGL. Needs Debian's chromium and
chromium-driver (see takeapart.experiments.browser).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from takeapart.experiments.browser import browser_missing, headless_chromium
from takeapart.experiments.replay_html import write_replay_html


def wait_ready(driver, timeout_s: float = 60.0) -> None:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if driver.execute_script("return !!(window.replay && window.replay.ready)"):
            return
        time.sleep(0.1)
    console = "\n".join(f"  {e['level']}: {e['message']}" for e in driver.get_log("browser"))
    raise TimeoutError(
        f"the replay page was not ready after {timeout_s:.0f} s; console:\n{console}"
    )


def screenshot(page: Path, out: Path, t: float | None = None) -> list[dict]:
    """Open `page`, seek to `t`, save a PNG to `out`; returns the browser console entries."""
    with tempfile.TemporaryDirectory(prefix="replay-chromium-") as profile:
        driver = headless_chromium(profile)
        try:
            driver.get(page.resolve().as_uri())
            wait_ready(driver)
            if t is not None:
                driver.execute_script("window.replay.seek(arguments[0])", float(t))
            # two animation frames, so that the seek is rendered and composited
            driver.execute_async_script(
                "const done = arguments[arguments.length - 1];"
                "requestAnimationFrame(() => requestAnimationFrame(() => done(true)));"
            )
            webgl = driver.execute_script("return window.replay.webgl")
            out.parent.mkdir(parents=True, exist_ok=True)
            if not driver.save_screenshot(str(out)):
                raise RuntimeError(f"could not save {out}")
            logs = driver.get_log("browser")
        finally:
            driver.quit()
    if not webgl:
        logs.append({"level": "SEVERE", "message": "the page has no WebGL"})
    return logs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("source", type=Path, help="a recording (.json) or a replay page (.html)")
    ap.add_argument("out", type=Path, help="the PNG to write")
    ap.add_argument("--t", type=float, default=None, help="simulated time to show, s")
    args = ap.parse_args(argv)
    why = browser_missing()
    if why:
        print(f"cannot take a screenshot: {why}", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="replay-page-") as tmp:
        page = args.source
        if page.suffix.lower() == ".json":
            recording = json.loads(page.read_text(encoding="utf-8"))
            page = write_replay_html(
                Path(tmp) / "replay.html", recording, title=f"takeapart replay: {page.stem}"
            )
        logs = screenshot(page, args.out, args.t)
    for e in logs:
        print(f"console {e['level']}: {e['message']}", file=sys.stderr)
    print(args.out)
    return 1 if any(e["level"] == "SEVERE" for e in logs) else 0


if __name__ == "__main__":
    sys.exit(main())
