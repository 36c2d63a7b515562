"""The HTML reports, their PNG figures, the CSV files and the terminal tables, from small
synthetic inputs built here."""

from __future__ import annotations

import csv
import io
import math
import re

import numpy as np
import pytest
from PIL import Image
from rich.console import Console

from takeapart.errors import UserError
from takeapart.experiments import plots, tables
from takeapart.experiments.report import write_compare_report, write_run_report

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


# -- synthetic inputs ------------------------------------------------------------------------
def _object(oid, robot, time_s, length, status="done", reason="", replans=0, near=0):
    return {
        "id": oid,
        "label": oid.rsplit("_", 1)[0],
        "robot": robot,
        "time_s": time_s,
        "path_length_m": length,
        "replans": replans,
        "near_collisions": near,
        "status": status,
        "reason": reason,
    }


def _results():
    return {
        "planner": "gmm",
        "seed": 7,
        "completed": ["leaf_cell_1", "cable_1"],
        "failed": [{"id": "busbar_1", "reason": "no plan <script>alert(1)</script>"}],
        "objects": [
            _object("leaf_cell_1", "r2", 67.9, 3.4, replans=2, near=3),
            _object("cable_1", "r1", 86.8, 3.5),
            _object("busbar_1", "r1", None, 1.25, "failed", "no plan <script>alert(1)</script>"),
        ],
        "makespan_s": 154.7,
        "path_length_m": 6.9,
        "swept_volume_m3": {"r1": 0.139, "r2": 0.252},
        "overlap_m3": 0.034,
        "collisions": 0,
        "min_separation_m": 0.061,
        "wall_s": 50.0,
        "count_planning_time": True,
    }


def _robot(name, x0, color, n):
    """A straight 8-link arm standing at x0 that leans over time; one capsule per link."""
    poses = []
    for k in range(n):
        lean = 0.3 * k / max(n - 1, 1)
        links = [
            [x0 + (0.5 if x0 < 0 else -0.5) * lean * j / 7, 0.0, 0.15 * j, 0, 0, 0, 1]
            for j in range(8)
        ]
        poses.append(links)
    shapes = [{"link": j, "a": [0, 0, 0], "b": [0, 0, 0.15], "r": 0.06} for j in range(8)]
    tcp = [p[7][:3] for p in poses]
    return {
        "name": name,
        "tool": "tool",
        "color": color,
        "links": [f"l{j}" for j in range(8)],
        "shapes": shapes,
        "q": [[0.0] * 6] * n,
        "poses": poses,
        "tcp": tcp,
    }


def _recording(n=10):
    t = [0.1 * k for k in range(n)]
    r1 = _robot("r1", -0.8, [0.2, 0.45, 0.85, 1.0], n)
    r2 = _robot("r2", 0.8, [0.9, 0.45, 0.15, 1.0], n)
    path = {
        "robot": "r1",
        "label": "cable_1",
        "stage": "pick",
        "t_start": 0.0,
        "t_end": 0.9,
        "status": "done",
        "reason": "",
        "planned": [r1["tcp"]],
        "executed": r1["tcp"],
    }
    path2 = dict(path, robot="r2", label="leaf_cell_1", planned=[r2["tcp"]], executed=r2["tcp"])
    return {
        "format": "takeapart.recording/1",
        "meta": {
            "planner": "gmm",
            "seed": 7,
            "voxel_m": 0.03,
            "rate_hz": 10.0,
            "makespan_s": t[-1],
            "epsilon_m": 0.15,
        },
        "t": t,
        "robots": [r1, r2],
        "static": [
            {
                "name": "table",
                "size": [1.4, 1.6, 0.8],
                "pose": [0, 0, -0.4, 0, 0, 0, 1],
                "color": [0.5, 0.4, 0.3, 1],
            },
            {
                "name": "floor",
                "size": [4, 4, 0.05],
                "pose": [0, 0, -0.8, 0, 0, 0, 1],
                "color": [0.5, 0.5, 0.5, 1],
            },
        ],
        "parts": [
            {
                "id": "cable_1",
                "label": "cable",
                "size": [0.3, 0.05, 0.05],
                "color": [0.9, 0.35, 0.05, 1],
                "poses": [[0, -0.2, 0.05, 0, 0, 0, 1]] * n,
            }
        ],
        "obstacles": [
            {
                "name": "ball",
                "size": [0.1, 0.1, 0.1],
                "color": [0.8, 0.1, 0.1, 1],
                "poses": [[0.0, 0.3, 0.5 + 0.01 * k, 0, 0, 0, 1] for k in range(n)],
            }
        ],
        "maps": [{"t": 0.0, "centers": [[0.0, 0.3, 0.5], [0.03, 0.3, 0.5], [0.0, 0.33, 0.5]]}],
        "paths": [path, path2],
        "events": [
            {
                "t": 0.5,
                "robot": "r1",
                "kind": "near_collision",
                "detail": "d=0.1",
                "pairs": [
                    {
                        "a": "r1/l7",
                        "b": "r2/l7",
                        "d": 0.1,
                        "pa": [-0.2, 0, 1.0],
                        "pb": [0.2, 0, 1.0],
                    }
                ],
            },
            {"t": 0.9, "robot": "r1", "kind": "done", "detail": "<b>ok</b>"},
        ],
        "detections": [],
        "tasks": [],
    }


def _swept():
    h = 0.03
    g = np.stack(np.meshgrid(np.arange(10), np.arange(10), np.arange(10), indexing="ij"), -1)
    a = (g.reshape(-1, 3) + 0.5) * h  # 1000 voxel centres
    b = (g.reshape(-1, 3) + [8.5, 0.5, 0.5]) * h  # shares x index 8, 9: 200 voxels
    return {"r1": a, "r2": b}


def _stats(mean, std, values):
    return {"mean": mean, "std": std, "values": values}


TRIALS = 3


def _compare(case=3, with_optional=True):
    """By hand: default makespan 470.0 ± 15.8 s, gmm 430.0 ± 37.1 s (change -8.5 %), Welch
    t 2.10, p 0.085; path length 48.80 ± 2.70 m vs 17.90 ± 0.90 m, p 1e-5 (< 0.001); swept
    volume 0.583 ± 0.021 m³ vs 0.139 ± 0.007 m³; collisions 0.0 ± 0.0 (t NaN)."""
    vals = {
        "default": {
            "makespan_s": [455.0, 470.0, 485.0],
            "path_length_m": [46.1, 48.8, 51.5],
            "swept_volume_r1_m3": [0.562, 0.583, 0.604],
            "collisions": [0, 0, 0],
            "custom_score": [1.5, 2.5, 3.5],
        },
        "gmm": {
            "makespan_s": [393.0, 430.0, 467.0],
            "path_length_m": [17.0, 17.9, 18.8],
            "swept_volume_r1_m3": [0.132, 0.139, 0.146],
            "collisions": [0, 0, 0],
            "custom_score": [0.5, 1.0, 1.5],
        },
    }
    sd = {
        "default": {
            "makespan_s": 15.8,
            "path_length_m": 2.7,
            "swept_volume_r1_m3": 0.021,
            "collisions": 0.0,
            "custom_score": 1.0,
        },
        "gmm": {
            "makespan_s": 37.1,
            "path_length_m": 0.9,
            "swept_volume_r1_m3": 0.007,
            "collisions": 0.0,
            "custom_score": 0.5,
        },
    }
    planners = {}
    for p, ms in vals.items():
        trials = []
        for i in range(TRIALS):
            tr = {"trial": i, "seed": 100 + i, **{m: v[i] for m, v in ms.items()}}
            if case == 2:
                tr.update(experiment=i % 2, repeat=i // 2, time_s=10.0 + i, path_length_m=2.0 + i)
            if case == 3:
                tr["objects"] = [_object("cable_1", "r1", 80.0, 7.0)]
            trials.append(tr)
        metrics = {m: _stats(float(np.mean(v)), sd[p][m], list(v)) for m, v in ms.items()}
        if case == 2:
            for m in ("time_s", "path_length_m"):
                vs = [t[m] for t in trials]
                metrics[m] = _stats(float(np.mean(vs)), float(np.std(vs, ddof=1)), vs)
        planners[p] = {"metrics": metrics, "trials": trials}
    c = {
        "case": case,
        "trials": TRIALS,
        "seed": 0,
        "planners": planners,
        "welch": {
            "makespan_s": {"t": 2.1, "p": 0.085},
            "path_length_m": {"t": 24.28, "p": 1e-5},
            "swept_volume_r1_m3": {"t": 35.0, "p": 0.0004},
            "collisions": {"t": float("nan"), "p": float("nan")},
        },
        "units": {
            "makespan_s": "s",
            "path_length_m": "m",
            "swept_volume_r1_m3": "m³",
            "collisions": "",
            "custom_score": "pt",
        },
        "wall_s": 12.5,
        "jobs": 2,
    }
    if not with_optional:
        return c
    c["paper"] = {"makespan_s": {"default": "467.9 ± 16.4", "gmm": "429.8 ± 37.1"}}
    s = np.linspace(0, 1, 101)
    c["profiles"] = {
        "deviation": {
            p: {
                r: {
                    "s": s.tolist(),
                    "mean": (a * np.sin(np.pi * s)).tolist(),
                    "std": (0.2 * a * np.sin(np.pi * s)).tolist(),
                }
                for r in ("r1", "r2")
            }
            for p, a in (("default", 0.7), ("gmm", 0.4))
        },
        "condition": {
            p: {
                "s": s.tolist(),
                "mean": (5 + a * np.exp(-(((s - 0.5) / 0.1) ** 2))).tolist(),
                "std": (0.5 + 0 * s).tolist(),
                "example": (4 + 2 * a * s).tolist(),
            }
            for p, a in (("default", 100.0), ("gmm", 10.0))
        },
    }
    c["objects"] = {
        p: {
            "cable_1": {
                "robot": "r1",
                "label": "cable",
                "time_s": {"mean": tm, "std": ts},
                "path_length_m": {"mean": lm, "std": ls},
            }
        }
        for p, tm, ts, lm, ls in (("default", 79.5, 19.4, 7.0, 2.2), ("gmm", 86.8, 10.6, 3.5, 0.4))
    }
    c["paper_objects"] = {
        "default": {"cable_1": "79.5 s 7.0 m"},
        "gmm": {"cable_1": "86.8 s 3.5 m"},
    }
    c["failed"] = {
        "default": [{"trial": 1, "id": "busbar_1", "reason": "gave up <script>"}],
        "gmm": [],
    }
    return c


# -- helpers ---------------------------------------------------------------------------------
def _images(html_path):
    html = html_path.read_text(encoding="utf-8")
    srcs = re.findall(r'<img src="([^"]+)"', html)
    for src in srcs:
        f = html_path.parent / src
        assert f.is_file(), src
        assert "/" not in src and not src.startswith("http"), src  # next to the page, relative
        assert f.read_bytes()[:8] == PNG_MAGIC
        with Image.open(f) as im:
            im.verify()
        with Image.open(f) as im:
            assert im.format == "PNG" and min(im.size) > 100, (src, im.size)
    return html, srcs


def _non_uniform(png):
    with Image.open(png) as im:
        rgb = im.convert("RGB")
        colors = rgb.getcolors(maxcolors=1 << 24)
        a = np.asarray(rgb, float)
    return a.std() > 5.0 and len(colors) > 20


# -- run report ------------------------------------------------------------------------------
def test_run_report_with_everything(tmp_path):
    out = tmp_path / "run"
    page = write_run_report(out, _results(), _recording(), _swept())
    assert page == out / "report.html"
    html, srcs = _images(page)
    assert len(srcs) == 4  # per-object bars, replay still, TCP paths, swept volume
    assert all(_non_uniform(out / s) for s in srcs)
    # header and per-object table, numbers with units
    for text in (
        "154.7 s",
        "50.0 s",
        "3.1×",
        "67.9 s",
        "3.40 m",
        "1.25 m",
        "0.139 m³",
        "0.034 m³",
        "0.061 m",
        "Robot 1 (r1)",
        "Robot 2 (r2)",
    ):
        assert text in html, text
    assert '<td rowspan="2">Robot 1 (r1)</td>' in html  # Table II: robot cell spans its rows
    # links to the replay and the MCAP file, relative
    assert 'href="replay.html"' in html and 'href="run.mcap"' in html
    assert "http" not in html and "<script" not in html
    # the reason with a script tag is shown escaped, twice (failed list and table)
    assert html.count("no plan &lt;script&gt;alert(1)&lt;/script&gt;") == 2


def test_run_report_without_optional_parts(tmp_path):
    res = _results()
    for k in ("swept_volume_m3", "overlap_m3", "count_planning_time", "min_separation_m"):
        res.pop(k)
    page = write_run_report(tmp_path, res, replay=None, mcap=None)
    html, srcs = _images(page)
    assert srcs == ["run_objects.png"]
    assert "href=" not in html
    assert "swept volume" not in html
    assert "154.7 s" in html
    # links: given names are linked, with a note when the file is not there yet
    (tmp_path / "replay.html").write_text("x")
    html = write_run_report(tmp_path, res).read_text()
    assert re.search(r'href="replay.html">[^<]*</a></li>', html)  # there: no note
    assert re.search(r'href="run.mcap">[^<]*</a> \(not written yet\)', html)


def test_into_a_path_under_a_file_raises_and_writes_nothing(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    before = sorted(p.name for p in tmp_path.rglob("*"))
    for fn, arg in ((write_run_report, _results()), (write_compare_report, _compare())):
        with pytest.raises(UserError, match="is a file"):
            fn(blocker / "sub" / "deeper", arg)
        with pytest.raises(UserError, match="is a file"):
            fn(blocker, arg)
    with pytest.raises(UserError, match="is a file"):
        tables.write_run_csv(blocker / "x", _results())
    with pytest.raises(UserError, match="is a file"):
        tables.write_compare_csv(blocker, _compare())
    assert sorted(p.name for p in tmp_path.rglob("*")) == before
    assert blocker.read_text() == "not a folder"


# -- figures ---------------------------------------------------------------------------------
def test_replay_still_draws_the_scene(tmp_path):
    rec = _recording()
    png = plots.replay_still(rec, 0.5, tmp_path / "still.png")
    assert png.is_file() and _non_uniform(png)
    with Image.open(png) as im:
        a = np.asarray(im.convert("RGB"), int)
    # both robot colours and the red near pair are in the image
    for rgb in ((51, 115, 217), (230, 115, 38), (255, 0, 0)):
        assert (np.abs(a - rgb).sum(-1) < 40).sum() > 30, rgb
    # a frame later than the recording clamps to the last frame; an empty recording still works
    assert _non_uniform(plots.replay_still(rec, 99.0, tmp_path / "late.png"))
    assert plots.replay_still({"t": [0.0]}, 0.0, tmp_path / "empty.png").is_file()


def test_frame_index_and_interesting_time():
    rec = _recording()
    assert plots.frame_index(rec, 0.0) == 0
    assert plots.frame_index(rec, 0.55) == 5
    assert plots.frame_index(rec, -1.0) == 0 and plots.frame_index(rec, 9.0) == 9
    assert plots.interesting_time(rec) == 0.5
    rec["events"] = []
    assert plots.interesting_time(rec) == pytest.approx(0.5)


def test_swept_stats_counts_voxels_and_overlap():
    st = plots.swept_stats(_swept())
    h3 = 0.03**3
    assert st["volume_m3"]["r1"] == pytest.approx(1000 * h3)
    assert st["volume_m3"]["r2"] == pytest.approx(1000 * h3)
    assert st["overlap_m3"] == pytest.approx(200 * h3)
    assert len(st["overlap_centers"]) == 200
    assert np.all(st["overlap_centers"][:, 0] >= 8 * 0.03 - 1e-9)


def test_swept_stats_agree_with_the_swept_sets_of_a_run():
    from takeapart.experiments.swept import SweptSet, overlap_m3

    rng = np.random.default_rng(3)
    a = SweptSet("r1", np.unique(rng.integers(-20, 20, (3000, 3)), axis=0))
    b = SweptSet("r2", np.unique(rng.integers(-5, 30, (3000, 3)), axis=0))
    st = plots.swept_stats({"r1": a.centers, "r2": b.centers})
    assert st["volume_m3"]["r1"] == pytest.approx(a.volume_m3)
    assert st["volume_m3"]["r2"] == pytest.approx(b.volume_m3)
    assert st["overlap_m3"] == pytest.approx(overlap_m3(a, b))


# -- compare report --------------------------------------------------------------------------
EXPECTED_ROWS = {
    "makespan": ("470.0 ± 15.8 s", "430.0 ± 37.1 s", "-8.5 %", "2.10", "0.085"),
    "TCP path length": ("48.80 ± 2.70 m", "17.90 ± 0.90 m", "-63.3 %", "24.28", "< 0.001"),
    "swept volume r1": ("0.583 ± 0.021 m³", "0.139 ± 0.007 m³", "-76.2 %", "35.00", "< 0.001"),
    "collisions": ("0.0 ± 0.0", "0.0 ± 0.0", "n/a", "n/a", "n/a"),
}


def _html_rows(html):
    rows = {}
    for tr in re.findall(r"<tr>(.*?)</tr>", html):
        cells = [re.sub(r"<[^>]+>", "", c) for c in re.findall(r"<td[^>]*>(.*?)</td>", tr)]
        if cells:
            rows[cells[0]] = cells[1:]
    return rows


def test_compare_table_numbers(tmp_path):
    c = _compare()
    rows = {r["label"]: r for r in tables.metric_rows(c)}
    for label, (d, g, ch, t, p) in EXPECTED_ROWS.items():
        r = rows[label]
        assert (r["default_text"], r["gmm_text"], r["change_text"], r["t_text"], r["p_text"]) == (
            d,
            g,
            ch,
            t,
            p,
        )
    # known metrics first, the unknown one after, with its unit; Welch computed when missing
    assert [r["metric"] for r in tables.metric_rows(c)] == [
        "makespan_s",
        "path_length_m",
        "swept_volume_r1_m3",
        "collisions",
        "custom_score",
    ]
    custom = rows["custom score"]
    assert custom["default_text"] == "2.50 ± 1.00 pt" and custom["change_text"] == "-60.0 %"
    # default 2.5 against gmm 1.0: the paper's sign, t > 0 when gmm is lower
    assert math.isfinite(custom["welch_t"]) and custom["welch_t"] > 0

    html, srcs = _images(write_compare_report(tmp_path, c))
    table = _html_rows(html.split("<h2>Figures</h2>")[0].replace("&lt;", "<"))
    for label, (d, g, ch, t, p) in EXPECTED_ROWS.items():
        key = next(k for k in table if k.startswith(label))
        assert table[key][:5] == [d, g, ch, t, p], (label, table[key])
    assert table["makespan (s)"][5:] == ["467.9 ± 16.4", "429.8 ± 37.1"]  # the paper's beside
    assert {
        "compare_metrics.png",
        "compare_deviation.png",
        "compare_condition.png",
        "compare_objects.png",
    } <= set(srcs)
    # per-object table: both planners side by side, with the paper's figures
    assert "79.5 ± 19.4 s" in html and "7.00 ± 2.20 m" in html and "86.8 ± 10.6 s" in html
    assert "79.5 s 7.0 m" in html and "86.8 s 3.5 m" in html
    # failures, escaped
    assert "gave up &lt;script&gt;" in html and "<script" not in html

    con = Console(file=io.StringIO(), width=250)
    con.print(tables.compare_table(c))
    text = con.file.getvalue()
    for d, g, ch, t, p in EXPECTED_ROWS.values():
        for s in (d, g, ch, t, p):
            assert s in text, s


def test_compare_report_case2_and_minimal(tmp_path):
    c2 = _compare(case=2)
    for k in ("objects", "paper_objects", "paper"):
        del c2[k]
    del c2["profiles"]["deviation"]
    html, srcs = _images(write_compare_report(tmp_path / "c2", c2))
    assert srcs == ["compare_metrics.png", "compare_experiments.png", "compare_condition.png"]
    assert all(_non_uniform(tmp_path / "c2" / s) for s in srcs)
    # no profiles, no objects, no paper, no failures, no welch
    c = _compare(with_optional=False)
    del c["welch"]
    html, srcs = _images(write_compare_report(tmp_path / "min", c))
    assert srcs == ["compare_metrics.png"]
    assert "No failures." in html and "<th>paper:" not in html
    assert "470.0 ± 15.8 s" in html


def test_format_rules():
    assert tables.fmt_p(0.0009) == "< 0.001" and tables.fmt_p(0.001) == "0.001"
    assert tables.fmt_p(float("nan")) == "n/a" and tables.fmt_t(None) == "n/a"
    assert tables.fmt_mean_std("makespan_s", 467.94, 16.36) == "467.9 ± 16.4 s"
    assert tables.fmt_mean_std("overlap_m3", 0.0644, 0.0031) == "0.064 ± 0.003 m³"
    assert tables.fmt_mean_std("condition_peak", 151.26, 20.04) == "151.3 ± 20.0"
    assert tables.fmt_change(48.8, 17.9) == "-63.3 %" and tables.fmt_change(0, 1) == "n/a"
    assert tables.metric_order(["zzz", "overlap_m3", "makespan_s"]) == [
        "makespan_s",
        "overlap_m3",
        "zzz",
    ]


# -- CSV and terminal tables -----------------------------------------------------------------
def _read_csv(path):
    with path.open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_compare_csv_round_trip(tmp_path):
    c = _compare(case=2)
    trials_csv, summary_csv = tables.write_compare_csv(tmp_path, c)
    assert (trials_csv.name, summary_csv.name) == ("trials.csv", "summary.csv")
    rows = _read_csv(trials_csv)
    assert len(rows) == 2 * TRIALS
    metrics = tables.metrics_of(c)
    for row in rows:
        trial = c["planners"][row["planner"]]["trials"][int(row["trial"])]
        assert int(row["seed"]) == trial["seed"]
        assert int(row["experiment"]) == trial["experiment"]
        for m in metrics:
            assert float(row[m]) == trial[m], (m, row[m])
        assert "objects" not in row
    summary = _read_csv(summary_csv)
    assert list(summary[0]) == [
        "metric",
        "unit",
        "default_mean",
        "default_std",
        "gmm_mean",
        "gmm_std",
        "welch_t",
        "welch_p",
    ]
    by = {r["metric"]: r for r in summary}
    assert set(by) == set(metrics)
    assert float(by["makespan_s"]["default_mean"]) == 470.0
    assert float(by["makespan_s"]["gmm_std"]) == 37.1
    assert float(by["makespan_s"]["welch_p"]) == 0.085
    assert by["swept_volume_r1_m3"]["unit"] == "m³"
    assert math.isnan(float(by["collisions"]["welch_t"]))


def test_run_csv_and_table(tmp_path):
    res = _results()
    rows = _read_csv(tables.write_run_csv(tmp_path, res))
    assert len(rows) == len(res["objects"])
    for row, o in zip(rows, res["objects"], strict=True):
        assert row["id"] == o["id"] and row["robot"] == o["robot"]
        assert row["time_s"] == ("" if o["time_s"] is None else repr(o["time_s"]))
        assert float(row["path_length_m"]) == o["path_length_m"]
        assert int(row["replans"]) == o["replans"] and row["reason"] == o["reason"]
    t = tables.run_table(res)
    assert t.row_count == 3
    con = Console(file=io.StringIO(), width=200)
    con.print(t)
    out = con.file.getvalue()
    assert "67.9" in out and "3.40" in out and "failed: no plan <script>" in out
    assert tables.run_summary(res).startswith("makespan 154.7 s (simulated)")
