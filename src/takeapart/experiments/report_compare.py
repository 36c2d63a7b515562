"""The HTML report of a planner comparison (`takeapart compare`): the paper's tables with mean
+- std, Welch's test and the paper's own figures beside, the per-object table, the failures
and the figures (`takeapart.experiments.report` for the rules every report follows).
"""

from __future__ import annotations

import os
from pathlib import Path

from takeapart.experiments import plots
from takeapart.experiments.report_html import (
    _by_robot,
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
    fmt_mean_std,
    fmt_seconds,
    has_paper,
    metric_rows,
    planners_of,
)
from takeapart.fileio import atomic_write_text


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
    groups = _by_robot(sorted(ids.items()), lambda kv: kv[1].get("robot", ""))
    for nr, (robot, group) in enumerate(groups):
        for k, (i, o) in enumerate(group):
            cell = f'<td rowspan="{len(group)}">{_e(_robot_name(robot, nr))}</td>' if k == 0 else ""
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
    setup = compare.get("setup") or {}
    for p, v in setup.items():
        items.append((
            f"{PLANNER_LABELS.get(p, p)} planner",
            _e(f"sampler {v['sampler']}, goal policy {v['goal_policy']}; the seed varies "
               f"{'; '.join(v['seed_varies'])}"),
        ))  # fmt: skip
    if compare.get("not_varied"):
        items.append(("not varied", _e("; ".join(compare["not_varied"]))))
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
