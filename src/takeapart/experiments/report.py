"""The HTML reports of a run and of a planner comparison: one `report.html` (plain HTML with
inline CSS, no scripts, no external address) and its PNG figures next to it, referenced by
relative path. Every string that comes from the data is escaped.

The output folder is checked before anything is written (a file in its place, or above it,
is a `UserError` and nothing is made); each figure and the page are written atomically, the
page last, so a report is either complete or has no `report.html`.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from html import escape
from pathlib import Path

from takeapart.experiments import plots
from takeapart.experiments.tables import (
    NA,
    PLANNER_LABELS,
    check_out_dir,
    finite,
    fmt_mean_std,
    fmt_num,
    fmt_seconds,
    has_paper,
    metric_rows,
    planners_of,
)
from takeapart.fileio import atomic_write_text

CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 2em auto;
       max-width: 1100px; color: #222; line-height: 1.4; padding: 0 1em; }
h1 { font-size: 1.5em; margin-bottom: 0.2em; }
h2 { font-size: 1.2em; margin-top: 1.8em; border-bottom: 1px solid #ddd; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; }
th { background: #f3f3f3; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
td.paper { color: #666; font-style: italic; text-align: right; white-space: nowrap; }
tr.total td { font-weight: bold; background: #fafafa; }
.bad { color: #b00; font-weight: bold; }
.ok { color: #070; }
.default { color: #1f77b4; font-weight: bold; }
.gmm { color: #ff7f0e; font-weight: bold; }
dl.head { display: grid; grid-template-columns: max-content auto; gap: 0.15em 1em; }
dl.head dt { font-weight: bold; }
dl.head dd { margin: 0; }
figure { margin: 1.2em 0; }
figure img { max-width: 100%; border: 1px solid #eee; }
figcaption { font-size: 0.9em; color: #444; }
.howto { color: #555; font-size: 0.88em; }
"""


# -- small HTML pieces -----------------------------------------------------------------------
def _e(x) -> str:
    return escape(str(x), quote=True)


def _page(title: str, body: list[str]) -> str:
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        f"<title>{_e(title)}</title>\n<style>{CSS}</style>\n</head>\n<body>\n"
        + "\n".join(body)
        + "\n</body>\n</html>\n"
    )


def _figure(png: Path, caption: str, howto: str, link: str | None = None) -> str:
    img = f'<img src="{_e(png.name)}" alt="{_e(caption)}">'
    if link:
        img = f'<a href="{_e(link)}">{img}</a>'
    return (
        f"<figure>{img}<figcaption>{_e(caption)}<br>"
        f'<span class="howto">How to read: {_e(howto)}</span></figcaption></figure>'
    )


def _dl(items: Iterable[tuple[str, str]]) -> str:
    """A definition list; values are HTML already (escape them first)."""
    return (
        '<dl class="head">' + "".join(f"<dt>{_e(k)}</dt><dd>{v}</dd>" for k, v in items) + "</dl>"
    )


def _count(x) -> str:
    if isinstance(x, bool) or x is None:
        return NA
    if isinstance(x, int):
        return str(x)
    if finite(x):
        return str(int(x)) if float(x).is_integer() else f"{float(x):.1f}"
    return NA


def _robot_name(r: str) -> str:
    return {"r1": "Robot 1 (r1)", "r2": "Robot 2 (r2)"}.get(r, r)


def _by_robot(items: list, key) -> list[tuple[str, list]]:
    groups: dict[str, list] = {}
    for it in items:
        groups.setdefault(str(key(it)), []).append(it)
    return sorted(groups.items())


# -- the run report --------------------------------------------------------------------------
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
    for robot, group in _by_robot(objs, lambda o: o.get("robot", "")):
        for k, o in enumerate(group):
            cell = f'<td rowspan="{len(group)}">{_e(_robot_name(robot))}</td>' if k == 0 else ""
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
def _compare_table(compare: dict) -> str:
    planners = planners_of(compare)
    paper = has_paper(compare)
    head = "<tr><th>metric</th>"
    head += "".join(
        f'<th class="{_e(p)}">{_e(PLANNER_LABELS.get(p, p))}<br>mean ± std</th>' for p in planners
    )
    head += "<th>change</th><th>Welch t</th><th>p</th>"
    if paper:
        head += "".join(f"<th>paper: {_e(PLANNER_LABELS.get(p, p))}</th>" for p in planners)
    head += "</tr>"
    rows = []
    for r in metric_rows(compare):
        label = _e(r["label"]) + (f" ({_e(r['unit'])})" if r["unit"] else "")
        cells = f"<td>{label}</td>"
        cells += "".join(f'<td class="num">{_e(r[f"{p}_text"])}</td>' for p in planners)
        cells += (
            f'<td class="num">{_e(r["change_text"])}</td>'
            f'<td class="num">{_e(r["t_text"])}</td><td class="num">{_e(r["p_text"])}</td>'
        )
        if paper:
            cells += "".join(f'<td class="paper">{_e(r[f"paper_{p}"])}</td>' for p in planners)
        rows.append(f"<tr>{cells}</tr>")
    if not rows:
        rows.append('<tr><td colspan="6">no metrics</td></tr>')
    return f"<table><thead>{head}</thead><tbody>{''.join(rows)}</tbody></table>"


def _compare_objects_table(compare: dict) -> str:
    objs = compare.get("objects") or {}
    planners = [p for p in planners_of(compare) if p in objs]
    paper = compare.get("paper_objects") or {}
    ids: dict[str, dict] = {}
    for p in planners:
        for i, o in objs[p].items():
            ids.setdefault(i, o)
    head1 = '<tr><th rowspan="2">Robot</th><th rowspan="2">Object</th>'
    head2 = "<tr>"
    for p in planners:
        span = 3 if paper.get(p) else 2
        head1 += f'<th colspan="{span}" class="{_e(p)}">{_e(PLANNER_LABELS.get(p, p))}</th>'
        head2 += "<th>Time (s)</th><th>Path length (m)</th>"
        if paper.get(p):
            head2 += "<th>paper</th>"
    head1 += "</tr>"
    head2 += "</tr>"
    rows = []
    for robot, group in _by_robot(sorted(ids.items()), lambda kv: kv[1].get("robot", "")):
        for k, (i, o) in enumerate(group):
            cell = f'<td rowspan="{len(group)}">{_e(_robot_name(robot))}</td>' if k == 0 else ""
            name = _e(i) + (
                f' <span class="howto">({_e(o["label"])})</span>' if o.get("label") else ""
            )
            tds = ""
            for p in planners:
                st = objs[p].get(i) or {}
                ts = st.get("time_s") or {}
                ls = st.get("path_length_m") or {}
                t_txt = fmt_mean_std("time_s", ts.get("mean"), ts.get("std"), "s")
                l_txt = fmt_mean_std("path_length_m", ls.get("mean"), ls.get("std"), "m")
                tds += f'<td class="num">{_e(t_txt)}</td><td class="num">{_e(l_txt)}</td>'
                if paper.get(p):
                    tds += f'<td class="paper">{_e(paper[p].get(i, ""))}</td>'
            rows.append(f"<tr>{cell}<td>{name}</td>{tds}</tr>")
    for key, label in (("makespan_s", "Disassembly time"), ("path_length_m", "Path length")):
        tds = ""
        for p in planners:
            st = compare["planners"][p].get("metrics", {}).get(key) or {}
            txt = fmt_mean_std(key, st.get("mean"), st.get("std")) if st else ""
            a, b = (txt, "") if key == "makespan_s" else ("", txt)
            tds += f'<td class="num">{_e(a)}</td><td class="num">{_e(b)}</td>'
            if paper.get(p):
                given = ((compare.get("paper") or {}).get(key) or {}).get(p, "")
                tds += f'<td class="paper">{_e(given)}</td>'
        rows.append(f'<tr class="total"><td></td><td>{_e(label)}</td>{tds}</tr>')
    return f"<table><thead>{head1}{head2}</thead><tbody>{''.join(rows)}</tbody></table>"


def _failures(compare: dict) -> str:
    failed = compare.get("failed") or {}
    items = [
        f'<li><span class="{_e(p)}">{_e(p)}</span>, trial {_e(f.get("trial", "?"))}: '
        f"<b>{_e(f.get('id', '?'))}</b>: {_e(f.get('reason', ''))}</li>"
        for p in planners_of(compare) + [q for q in failed if q not in compare.get("planners", {})]
        for f in failed.get(p, [])
    ]
    if not items:
        return '<p class="ok">No failures.</p>'
    return f"<ul>{''.join(items)}</ul>"


def _has_experiments(compare: dict) -> bool:
    return any(
        "experiment" in t
        for p in planners_of(compare)
        for t in compare["planners"][p].get("trials", [])
    )


def write_compare_report(out_dir: str | os.PathLike[str], compare: dict) -> Path:
    """`out_dir/report.html` of `takeapart compare` (its dict), with its figures."""
    out = check_out_dir(out_dir)
    case = compare.get("case", "?")
    n = compare.get("trials", "?")
    title = f"takeapart compare: case study {case}, {n} trials per planner"
    body = [f"<h1>{_e(title)}</h1>"]
    items = [("case study", _e(case)), ("trials per planner", _e(n))]
    if "seed" in compare:
        items.append(("seed", _e(compare["seed"])))
    if finite(compare.get("wall_s")):
        items.append(("wall time", _e(fmt_seconds(compare["wall_s"]))))
    if "jobs" in compare:
        items.append(("parallel jobs", _e(compare["jobs"])))
    items.append(
        (
            "planners",
            ", ".join(
                f'<span class="{_e(p)}">{_e(PLANNER_LABELS.get(p, p))}</span>'
                for p in planners_of(compare)
            ),
        )
    )
    body.append(_dl(items))

    body.append("<h2>Comparison (the paper's layout)</h2>")
    body.append(_compare_table(compare))
    body.append(
        '<p class="howto">How to read: mean ± standard deviation over the trials; change = '
        "(gmm − default) / default; Welch's two-sided t-test of default against gmm on the "
        "per-trial values (positive t: gmm lower, the paper's sign; n/a when it cannot be "
        "computed, e.g. both constant); the paper's "
        "figures, where given, are in grey italics.</p>"
    )

    body.append("<h2>Figures</h2>")
    png = plots.metric_boxes(compare, out / "compare_metrics.png")
    body.append(
        _figure(
            png,
            "Every metric per planner: box plots of the per-trial values.",
            "boxes span the quartiles with the median line, whiskers 1.5 × IQR, dots are "
            "the individual trials; blue = default, orange = gmm; each title gives Welch's p.",
        )
    )
    profiles = compare.get("profiles") or {}
    if profiles.get("deviation"):
        png = plots.deviation_bands(compare, out / "compare_deviation.png")
        body.append(
            _figure(
                png,
                "TCP deviation from the collision-free reference over normalised time "
                "(the paper's Fig. 7).",
                "solid lines are the mean over trials, shaded bands ± one standard "
                "deviation; the green dashed line is the reference; lower and narrower is "
                "closer to the reference and more consistent.",
            )
        )
    if _has_experiments(compare):
        png = plots.experiment_boxes(compare, out / "compare_experiments.png")
        body.append(
            _figure(
                png,
                "Time and TCP path length per experiment (the paper's Fig. 8).",
                "one pair of boxes per experiment, blue = default, orange = gmm; dots are "
                "the repeats of that experiment.",
            )
        )
    if profiles.get("condition"):
        png = plots.condition_profiles(compare, out / "compare_condition.png")
        body.append(
            _figure(
                png,
                "Condition number λmax/λmin of J Jᵀ over normalised time (the paper's Fig. 9).",
                "log scale; the band is mean ± std over trials, the dashed line one example "
                "trajectory; spikes mean passing near a singular configuration, a flat low "
                "profile means the dexterity is kept.",
            )
        )
    if compare.get("objects"):
        body.append("<h2>Per object (the paper's Table II)</h2>")
        body.append(_compare_objects_table(compare))
        png = plots.object_compare_bars(compare, out / "compare_objects.png")
        body.append(
            _figure(
                png,
                "Per-object time and TCP path length, mean ± std, both planners.",
                "bars are means over the trials, whiskers ± one standard deviation; blue = "
                "default, orange = gmm; objects grouped by robot.",
            )
        )
    body.append("<h2>Failures</h2>")
    body.append(_failures(compare))
    return atomic_write_text(out / "report.html", _page(title, body))
