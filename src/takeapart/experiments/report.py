"""The HTML reports of a run and of a planner comparison: one `report.html` (plain HTML with
inline CSS, no scripts, no external address) and its PNG figures next to it, referenced by
relative path. Every string that comes from the data is escaped.

The output folder is checked before anything is written (a file in its place, or above it,
is a `UserError` and nothing is made); each figure and the page are written atomically, the
page last, so a report is either complete or has no `report.html`.

The pieces: `report_html` (style, escaping, page), this module (the run's report) and
`report_compare` (the comparison's, re-exported here).
"""

from __future__ import annotations

import os
from pathlib import Path

from takeapart.experiments import plots
from takeapart.experiments.report_compare import write_compare_report as write_compare_report
from takeapart.experiments.report_html import (
    _by_robot,
    _count,
    _dl,
    _e,
    _figure,
    _page,
    _robot_name,
)
from takeapart.experiments.tables import (
    PLANNER_LABELS,
    check_out_dir,
    finite,
    fmt_num,
    fmt_seconds,
)
from takeapart.fileio import atomic_write_text


def _speedup(results: dict) -> float | None:
    s = results.get("speedup")
    if finite(s):
        return float(s)
    m, w = results.get("makespan_s"), results.get("wall_s")
    if finite(m) and finite(w) and float(w) > 0:
        return float(m) / float(w)
    return None


def _run_header(results: dict) -> list[str]:
    items = [
        ("planner", _e(PLANNER_LABELS.get(results.get("planner"), results.get("planner", "?")))),
        ("seed", _e(results.get("seed", "?"))),
        ("makespan (simulated)", _e(fmt_seconds(results.get("makespan_s")))),
    ]
    sp = _speedup(results)
    wall = _e(fmt_seconds(results.get("wall_s")))
    if sp is not None:
        wall += f" (speed-up {_e(f'{sp:.1f}')}× simulated over wall)"
    items.append(("wall time", wall))
    if "count_planning_time" in results:
        items.append(
            (
                "planning time",
                "charged to the simulated clock"
                if results["count_planning_time"]
                else "not charged (reproducible run; times exclude planning)",
            )
        )
    if finite(results.get("path_length_m")):
        items.append(
            ("TCP path length (all done objects)", _e(fmt_num(results["path_length_m"], 2, "m")))
        )
    col = results.get("collisions")
    cls = "ok" if col == 0 else "bad"
    items.append(("collisions (real contacts)", f'<span class="{cls}">{_e(col)}</span>'))
    if finite(results.get("min_separation_m")):
        items.append(("minimum separation", _e(fmt_num(results["min_separation_m"], 3, "m"))))
    sv = results.get("swept_volume_m3") or {}
    if sv:
        vols = ", ".join(f"{r}: {fmt_num(v, 3, 'm³')}" for r, v in sorted(sv.items()))
        items.append(("swept volume", _e(vols)))
    if finite(results.get("overlap_m3")):
        items.append(("swept-volume overlap", _e(fmt_num(results["overlap_m3"], 3, "m³"))))
    completed = results.get("completed") or []
    failed = results.get("failed") or []
    items.append(
        ("completed", f"{len(completed)}: " + _e(", ".join(map(str, completed)) or "none"))
    )
    if failed:
        lis = "".join(
            f"<li><b>{_e(f.get('id', '?'))}</b>: {_e(f.get('reason', ''))}</li>" for f in failed
        )
        items.append(("failed", f'<span class="bad">{len(failed)}</span><ul>{lis}</ul>'))
    else:
        items.append(("failed", '<span class="ok">0</span>'))
    return [_dl(items)]


def _run_object_table(results: dict) -> str:
    objs = results.get("objects") or []
    head = (
        "<table><thead><tr><th>Robot</th><th>Object</th><th>Time (s)</th>"
        "<th>Path length (m)</th><th>Replans</th><th>Near-collisions</th><th>Status</th>"
        "</tr></thead><tbody>"
    )
    rows = []
    for nr, (robot, group) in enumerate(_by_robot(objs, lambda o: o.get("robot", ""))):
        for k, o in enumerate(group):
            cell = f'<td rowspan="{len(group)}">{_e(_robot_name(robot, nr))}</td>' if k == 0 else ""
            status = _e(o.get("status", ""))
            if o.get("reason"):
                status += f": {_e(o['reason'])}"
            cls = "ok" if o.get("status") in ("done", "completed") else "bad"
            label = o.get("label")
            name = _e(o.get("id", "?")) + (
                f' <span class="howto">({_e(label)})</span>' if label else ""
            )
            rows.append(
                f"<tr>{cell}<td>{name}</td>"
                f'<td class="num">{_e(fmt_num(o.get("time_s"), 1, "s"))}</td>'
                f'<td class="num">{_e(fmt_num(o.get("path_length_m"), 2, "m"))}</td>'
                f'<td class="num">{_e(_count(o.get("replans")))}</td>'
                f'<td class="num">{_e(_count(o.get("near_collisions")))}</td>'
                f'<td class="{cls}">{status}</td></tr>'
            )
    rows.append(
        '<tr class="total"><td></td><td>Disassembly time (makespan)</td>'
        f'<td class="num">{_e(fmt_seconds(results.get("makespan_s")))}</td>'
        "<td></td><td></td><td></td><td></td></tr>"
    )
    rows.append(
        '<tr class="total"><td></td><td>Path length</td><td></td>'
        f'<td class="num">{_e(fmt_num(results.get("path_length_m"), 2, "m"))}</td>'
        "<td></td><td></td><td></td></tr>"
    )
    if not objs:
        rows.insert(0, '<tr><td colspan="7">no objects</td></tr>')
    return head + "".join(rows) + "</tbody></table>"


def _event_counts(recording: dict) -> str:
    counts: dict[tuple[str, str], int] = {}
    for e in recording.get("events", []):
        k = (str(e.get("robot", "")), str(e.get("kind", "")))
        counts[k] = counts.get(k, 0) + 1
    if not counts:
        return ""
    kinds = sorted({k for _, k in counts})
    robots = sorted({r for r, _ in counts})
    head = "<tr><th>robot</th>" + "".join(f"<th>{_e(k)}</th>" for k in kinds) + "</tr>"
    body = "".join(
        f"<tr><td>{_e(r)}</td>"
        + "".join(f'<td class="num">{counts.get((r, k), 0)}</td>' for k in kinds)
        + "</tr>"
        for r in robots
    )
    return f"<h2>Events in the recording</h2><table>{head}{body}</table>"


def write_run_report(
    out_dir: str | os.PathLike[str],
    results: dict,
    recording: dict | None = None,
    swept: dict | None = None,
    replay: str | None = "replay.html",
    mcap: str | None = "run.mcap",
) -> Path:
    """`out_dir/report.html` of one run (results.json of `takeapart run`), with its figures.

    `recording` (recording.py's format) adds the TCP paths and a still of the replay; `swept`
    (robot -> (M, 3) voxel centres, 0.03 m) adds the swept-volume view. `replay` and `mcap`
    are linked by relative path when not None (a note says when the file is not there yet).
    """
    out = check_out_dir(out_dir)
    planner = str(results.get("planner", "?"))
    title = f"takeapart run: {planner}, seed {results.get('seed', '?')}"
    body = [f"<h1>{_e(title)}</h1>"]
    body.append(
        '<p class="howto">Case study III in the simulated cell: closed-loop dual-arm '
        "disassembly. Times are simulated seconds; path lengths are cumulative TCP distance.</p>"
    )
    body += _run_header(results)
    links = []
    for name, what in (
        (replay, "interactive replay (HTML)"),
        (mcap, "recording for Foxglove (MCAP)"),
    ):
        if name is None:
            continue
        note = "" if (out / name).exists() else " (not written yet)"
        links.append(f'<li><a href="{_e(name)}">{_e(what)}: {_e(name)}</a>{_e(note)}</li>')
    if links:
        body.append("<ul>" + "".join(links) + "</ul>")

    body.append("<h2>Per object (the paper's Table II layout)</h2>")
    body.append(_run_object_table(results))

    body.append("<h2>Figures</h2>")
    png = plots.object_bars(results, out / "run_objects.png", recording)
    body.append(
        _figure(
            png,
            "Time and TCP path length per object, grouped and coloured by robot.",
            "each bar is one object of this run; hatched bars did not finish; the numbers "
            "on the bars are seconds (left) and metres (right).",
        )
    )
    if recording is not None:
        t = plots.interesting_time(recording)
        png = plots.replay_still(recording, t, out / "run_replay_still.png")
        body.append(
            _figure(
                png,
                f"A still of the replay at t = {t:.1f} s"
                + (f" (click for the replay, {replay})" if replay else "")
                + ".",
                "arms are drawn as their collision capsules in robot colours, the table "
                "and tray as grey wireframes, parts as filled boxes, obstacles in translucent "
                "red, occupied voxels as grey dots; thin lines are the TCP trails so far, "
                "dashed lines the current plans, red segments near pairs at this instant.",
                link=replay,
            )
        )
        png = plots.tcp_paths(recording, out / "run_tcp_paths.png")
        body.append(
            _figure(
                png,
                "Executed TCP paths per robot, top view (x-y) and side view (x-z).",
                "one line per motion (pick and place), coloured by robot; circles mark "
                "starts, squares ends; grey rectangles are the table, pedestals and tray. "
                "Compact, direct lines mean short paths; loops are replanned detours.",
            )
        )
    if swept:
        png = plots.swept_volume(swept, out / "run_swept_volume.png", recording, title=planner)
        body.append(
            _figure(
                png,
                "Swept volume per robot on the 0.03 m voxel grid; voxels of both robots in red.",
                "each dot is an occupied 3 cm voxel (V = N·h³); a smaller cloud is a smaller "
                "spatial footprint, and fewer red voxels mean less shared workspace.",
            )
        )
    if recording is not None:
        body.append(_event_counts(recording))
    return atomic_write_text(out / "report.html", _page(title, body))


# -- the comparison report -------------------------------------------------------------------
