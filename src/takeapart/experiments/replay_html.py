"""A recorded run (`takeapart.recording`) as one self-contained HTML page that replays
it in 3-D in any browser with WebGL: open the file, no server, no internet.

The page draws the cell (table, pedestals, tray: semi-transparent grey), both arms as their
collision capsules in the robots' colours, the parts and scripted obstacles as boxes, the
occupancy map as voxels, each robot's planned TCP paths (dashed, the plan in force) and the
executed TCP path (solid, drawn up to the current time), and the near-collision pairs as red
points joined by a red line (as in the paper's Fig. 4). A HUD gives the time, play/pause, a time
slider, the playback speed, map/path toggles and the event list; a click on an event jumps to
it. `docs/replay.md` tells how to use it.

Why three.js, vendored: the field's WebGL library (orbit camera, instanced meshes, capsules)
rather than a renderer of our own, and vendored (r147: a plain-script build with a global
`THREE`, and the last release that ships the non-module OrbitControls, `examples/js`; MIT,
`takeapart/data/replay/THREE_LICENSE`) so that the page carries everything inline and works
offline and from `file://`, years later.
"""

from __future__ import annotations

import html
import os
import re
from importlib import resources
from pathlib import Path

from takeapart.fileio import atomic_write_text, to_json

ASSETS = ("three.min.js", "OrbitControls.js", "viewer.js")
DEFAULT_TITLE = "takeapart replay"
_CLOSE_SCRIPT = re.compile(r"</script", re.IGNORECASE)


def _asset(name: str) -> str:
    return (resources.files("takeapart.data") / "replay" / name).read_text(encoding="utf-8")


def _inline_script(code: str, name: str) -> str:
    # inline code must not end its own <script> element early, nor open an HTML comment in it
    if _CLOSE_SCRIPT.search(code) or "<!--" in code:
        raise ValueError(f"{name} cannot be inlined: it contains '</script' or '<!--'")
    return f"<script>/* {name} */\n{code}\n</script>"


def recording_json(recording: dict) -> str:
    """The recording as JSON text safe inside a <script> element: `</` is written `<\\/` and `<!--`
    `\\u003c!--` (both mean the same to a JSON parser), so the data cannot close the element."""
    text = to_json(recording, indent=None)
    return text.replace("</", "<\\/").replace("<!--", "\\u003c!--")


def replay_html_string(recording: dict, title: str = DEFAULT_TITLE) -> str:
    """The replay page of `recording` (see the module docstring) as HTML text."""
    if not isinstance(recording, dict):
        raise TypeError(f"a recording is a dict, not {type(recording).__name__}")
    css = _asset("viewer.css")
    if re.search(r"</style", css, re.IGNORECASE):
        raise ValueError("viewer.css cannot be inlined: it contains '</style'")
    scripts = "\n".join(_inline_script(_asset(name), name) for name in ASSETS)
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        '<meta name="generator" content="takeapart.experiments.replay_html">\n'
        f"<title>{html.escape(title)}</title>\n"
        '<link rel="icon" href="data:,">\n'
        f"<style>\n{css}\n</style>\n</head>\n<body>\n"
        "<noscript>This replay needs JavaScript.</noscript>\n"
        f'<script type="application/json" id="recording">{recording_json(recording)}</script>\n'
        f"{scripts}\n</body>\n</html>\n"
    )


def write_replay_html(
    path: str | os.PathLike[str], recording: dict, title: str = DEFAULT_TITLE
) -> Path:
    """Write the replay page of `recording` to `path`, atomically; returns the path."""
    return atomic_write_text(path, replay_html_string(recording, title))
