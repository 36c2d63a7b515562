"""Tables of a run and of a planner comparison: CSV files, terminal (rich) tables, and the
number formatting that the HTML reports share, so that the terminal, the CSV summary and the
report show the same figures.

Formatting rules (one place, used everywhere):

* a value gets the decimals of its metric: times in s 1, lengths in m 2, volumes in m³ 3,
  counts 1 (a mean of counts), a condition number 1; an unknown metric 2 when |x| >= 1, else 3;
* "mean ± std unit", e.g. "467.9 ± 16.4 s";
* change % = (gmm − default) / |default| · 100 with one decimal and a sign ("-63.3 %");
* Welch t with two decimals; p with three, or "< 0.001"; NaN or missing as "n/a".
"""

from __future__ import annotations

import csv
import io
import math
import os
import re
from pathlib import Path
from typing import Any

from takeapart.errors import UserError
from takeapart.fileio import atomic_write_text

PLANNER_ORDER = ("default", "gmm")
PLANNER_LABELS = {"default": "Default-RRTConnect", "gmm": "GMM-informed RRTConnect"}

# known metrics first, in this order; anything else in `metrics` follows in its own order
# metric -> label, in the order tables show them; "{robot}" stands for any robot's name
KNOWN_METRICS: dict[str, str] = {
    "makespan_s": "makespan",
    "time_s": "time",
    "path_length_m": "TCP path length",
    "{robot}_path_length_m": "{robot} TCP path length",
    "{robot}_peak_deviation_m": "{robot} peak deviation",
    "condition_peak": "peak condition number λmax/λmin",
    "condition_mean": "mean condition number λmax/λmin",
    "swept_volume_{robot}_m3": "swept volume {robot}",
    "overlap_m3": "swept-volume overlap",
    "replans": "replans",
    "near_collisions": "near-collisions",
    "collisions": "collisions",
    "wall_s": "wall time",
}
_PATTERNS = [
    (re.compile("^" + re.escape(k).replace(re.escape("{robot}"), "(?P<robot>.+)") + "$"), k)
    for k in KNOWN_METRICS
]


def _known(name: str) -> tuple[int, str] | None:
    """(rank, label) of a known metric, per-robot ones matched by pattern."""
    for rank, (pat, key) in enumerate(_PATTERNS):
        m = pat.match(name)
        if m:
            label = KNOWN_METRICS[key]
            return rank, label.format(robot=m.group("robot")) if "robot" in m.groupdict() else label
    return None


COUNT_METRICS = {"replans", "near_collisions", "collisions"}
NA = "n/a"


# -- formatting ------------------------------------------------------------------------------
def is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def finite(x: Any) -> bool:
    return is_number(x) and math.isfinite(float(x))


def metric_order(names) -> list[str]:
    names = list(dict.fromkeys(names))
    ranked = [(_known(m), i, m) for i, m in enumerate(names)]
    known = sorted((k[0], i, m) for k, i, m in ranked if k is not None)
    return [m for _, _, m in known] + [m for k, _, m in ranked if k is None]


def metric_label(name: str) -> str:
    k = _known(name)
    return k[1] if k is not None else name.replace("_", " ")


def metric_unit(name: str, units: dict | None = None) -> str:
    """The unit of a metric: `units` when it names one, else read from the name's suffix."""
    if units and name in units:
        return str(units[name] or "")
    if name.endswith("_m3"):
        return "m³"
    if name.endswith("_s"):
        return "s"
    if name.endswith("_m"):
        return "m"
    return ""


def decimals(name: str, unit: str = "", value: float | None = None) -> int:
    """How many decimals a value of metric `name` shows (the module docstring's rule)."""
    if name in COUNT_METRICS or name.startswith("condition"):
        return 1
    if unit == "m³":
        return 3
    if unit == "s":
        return 1
    if unit == "m":
        return 2
    if value is not None and finite(value) and abs(value) < 1:
        return 3
    return 2


def fmt_num(x: Any, nd: int, unit: str = "") -> str:
    if not finite(x):
        return NA
    s = f"{float(x):.{nd}f}"
    if s.startswith("-") and float(s) == 0:
        s = s[1:]
    return f"{s} {unit}" if unit else s


def fmt_value(name: str, x: Any, unit: str | None = None) -> str:
    unit = metric_unit(name) if unit is None else unit
    return fmt_num(x, decimals(name, unit, x if finite(x) else None), unit)


def fmt_mean_std(name: str, mean: Any, std: Any, unit: str | None = None) -> str:
    unit = metric_unit(name) if unit is None else unit
    if not finite(mean):
        return NA
    nd = decimals(name, unit, mean)
    sd = fmt_num(std, nd) if finite(std) else NA
    return f"{fmt_num(mean, nd)} ± {sd}" + (f" {unit}" if unit else "")


def fmt_change(default_mean: Any, gmm_mean: Any) -> str:
    if not (finite(default_mean) and finite(gmm_mean)) or float(default_mean) == 0:
        return NA
    c = (float(gmm_mean) - float(default_mean)) / abs(float(default_mean)) * 100.0
    return f"{c:+.1f} %"


def fmt_t(t: Any) -> str:
    return f"{float(t):.2f}" if finite(t) else NA


def fmt_p(p: Any) -> str:
    if not finite(p):
        return NA
    return "< 0.001" if float(p) < 0.001 else f"{float(p):.3f}"


def fmt_seconds(x: Any) -> str:
    return fmt_num(x, 1, "s")


# -- a comparison, read ----------------------------------------------------------------------
def planners_of(compare: dict) -> list[str]:
    have = list(compare.get("planners", {}))
    return [p for p in PLANNER_ORDER if p in have] + [p for p in have if p not in PLANNER_ORDER]


def metrics_of(compare: dict) -> list[str]:
    names: list[str] = []
    for p in planners_of(compare):
        names.extend(compare["planners"][p].get("metrics", {}))
    return metric_order(names)


def _stats(compare: dict, planner: str, metric: str) -> dict:
    return compare["planners"].get(planner, {}).get("metrics", {}).get(metric, {}) or {}


def welch(compare: dict, metric: str) -> tuple[float, float]:
    """Welch t and p of `metric`, default against gmm (the paper's sign: t > 0 when the
    default's mean is larger): from compare["welch"], else computed from the values
    (two-sided); NaN when it cannot be computed."""
    w = (compare.get("welch") or {}).get(metric)
    if w is not None:
        t, p = w.get("t"), w.get("p")
        return (float(t) if is_number(t) else math.nan, float(p) if is_number(p) else math.nan)
    a = [float(v) for v in _stats(compare, "default", metric).get("values", []) if finite(v)]
    b = [float(v) for v in _stats(compare, "gmm", metric).get("values", []) if finite(v)]
    return welch_t_test(a, b)


def welch_t_test(b: list[float], a: list[float]) -> tuple[float, float]:
    """Welch's two-sided t-test of mean(b) against mean(a): (t, p); NaN when undefined (fewer
    than two values in a group, or both groups constant)."""
    na, nb = len(a), len(b)
    if na < 2 or nb < 2:
        return math.nan, math.nan
    ma, mb = sum(a) / na, sum(b) / nb
    va = sum((x - ma) ** 2 for x in a) / (na - 1) / na
    vb = sum((x - mb) ** 2 for x in b) / (nb - 1) / nb
    if va + vb <= 0:
        return math.nan, math.nan
    t = (mb - ma) / math.sqrt(va + vb)
    df = (va + vb) ** 2 / (va**2 / (na - 1) + vb**2 / (nb - 1))
    from scipy.special import stdtr

    return t, float(2.0 * stdtr(df, -abs(t)))


def metric_rows(compare: dict) -> list[dict]:
    """One row per metric: raw numbers and the formatted strings of the paper-style table."""
    units = compare.get("units") or {}
    paper = compare.get("paper") or {}
    rows = []
    for m in metrics_of(compare):
        unit = metric_unit(m, units)
        row: dict[str, Any] = {"metric": m, "label": metric_label(m), "unit": unit}
        for p in planners_of(compare):
            s = _stats(compare, p, m)
            row[f"{p}_mean"] = s.get("mean")
            row[f"{p}_std"] = s.get("std")
            row[f"{p}_text"] = fmt_mean_std(m, s.get("mean"), s.get("std"), unit)
            row[f"paper_{p}"] = str((paper.get(m) or {}).get(p, ""))
        t, pv = welch(compare, m)
        row.update(
            welch_t=t,
            welch_p=pv,
            t_text=fmt_t(t),
            p_text=fmt_p(pv),
            change_text=fmt_change(row.get("default_mean"), row.get("gmm_mean")),
        )
        rows.append(row)
    return rows


def has_paper(compare: dict) -> bool:
    return any((compare.get("paper") or {}).values())


# -- CSV -------------------------------------------------------------------------------------
def _csv_text(header: list[str], rows: list[list]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r in rows:
        w.writerow(["" if v is None else (repr(v) if isinstance(v, float) else v) for v in r])
    return buf.getvalue()


def check_out_dir(out_dir: str | os.PathLike[str], create: bool = True) -> Path:
    """`out_dir` as a Path, checked to be writable by writing (and removing) a probe file in
    it, or, while it does not exist, in the nearest folder above it that does; a UserError
    when it or a folder above it is a file, or when nothing can be written there. With
    `create` the folder is made; without, nothing is left behind (a command checks its --out
    before any work, and makes the folder only when it has something to put in it)."""
    out = Path(out_dir)
    existing = out
    for p in (out, *out.parents):
        if p.exists() or p.is_symlink():
            if not p.is_dir():
                what = "is" if p == out else f"cannot be made: {p} is"
                raise UserError(f"output folder {out} {what} a file, not a folder")
            existing = p
            break
    _probe(out, existing)
    if create:
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"output folder {out} cannot be made: {exc.strerror}") from None
        if existing != out:
            _probe(out, out)
    return out


def _probe(out: Path, folder: Path) -> None:
    import tempfile

    try:
        fd, name = tempfile.mkstemp(prefix=".takeapart-probe-", dir=folder)
        os.close(fd)
        os.unlink(name)
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
        where = "" if folder == out else f" (nothing can be written in {folder})"
        raise UserError(f"output folder {out} is not writable: {why}{where}") from None


OBJECT_COLUMNS = (
    "robot",
    "id",
    "label",
    "time_s",
    "path_length_m",
    "replans",
    "near_collisions",
    "status",
    "reason",
)


def write_run_csv(out_dir: str | os.PathLike[str], results: dict) -> Path:
    """`out_dir/objects.csv`: one row per object of a run (results.json's `objects`)."""
    out = check_out_dir(out_dir)
    rows = [[o.get(c) for c in OBJECT_COLUMNS] for o in results.get("objects", [])]
    return atomic_write_text(out / "objects.csv", _csv_text(list(OBJECT_COLUMNS), rows))


_TRIAL_KEYS = ("trial", "seed", "experiment", "repeat")


def _scalar(v: Any) -> bool:
    return v is None or isinstance(v, str | int | float | bool)


def trial_columns(compare: dict) -> list[str]:
    trials = [t for p in planners_of(compare) for t in compare["planners"][p].get("trials", [])]
    ids = [k for k in _TRIAL_KEYS if any(k in t for t in trials)]
    names = metrics_of(compare)
    extra = [
        k for t in trials for k, v in t.items() if k not in ids and k not in names and _scalar(v)
    ]
    return ids + names + metric_order(dict.fromkeys(extra))


def write_compare_csv(out_dir: str | os.PathLike[str], compare: dict) -> list[Path]:
    """`trials.csv` (one row per planner × trial, every scalar metric) and `summary.csv`
    (metric, unit, per planner mean and std, Welch t and p) in `out_dir`."""
    out = check_out_dir(out_dir)
    cols = trial_columns(compare)
    rows = []
    for p in planners_of(compare):
        entry = compare["planners"][p]
        metrics = entry.get("metrics", {})
        for i, t in enumerate(entry.get("trials", [])):
            row = [p]
            for c in cols:
                v = t.get(c)
                if v is None and c in metrics:
                    vals = metrics[c].get("values", [])
                    v = vals[i] if i < len(vals) else None
                row.append(v if _scalar(v) else None)
            rows.append(row)
    trials = atomic_write_text(out / "trials.csv", _csv_text(["planner", *cols], rows))
    planners = planners_of(compare)
    header = ["metric", "unit"]
    for p in planners:
        header += [f"{p}_mean", f"{p}_std"]
    header += ["welch_t", "welch_p"]
    srows = []
    for r in metric_rows(compare):
        line = [r["metric"], r["unit"]]
        for p in planners:
            line += [r.get(f"{p}_mean"), r.get(f"{p}_std")]
        line += [r["welch_t"], r["welch_p"]]
        srows.append(line)
    summary = atomic_write_text(out / "summary.csv", _csv_text(header, srows))
    return [trials, summary]


# -- terminal tables -------------------------------------------------------------------------
def run_table(results: dict):
    """The per-object table of a run (paper's Table II layout) for the terminal."""
    from rich.markup import escape
    from rich.table import Table

    t = Table("robot", "object", "time (s)", "path length (m)", "replans", "near", "status")
    for o in results.get("objects", []):
        reason = o.get("reason") or ""
        status = str(o.get("status", ""))
        t.add_row(
            escape(str(o.get("robot", ""))),
            escape(str(o.get("id", ""))),
            "-" if o.get("time_s") is None else f"{o['time_s']:.1f}",
            f"{o.get('path_length_m', 0.0):.2f}",
            str(o.get("replans", 0)),
            str(o.get("near_collisions", 0)),
            escape(status if not reason else f"{status}: {reason[:60]}"),
        )
    return t


def run_summary(results: dict) -> str:
    """The one line under the run table: makespan, path length, collisions, counts, wall."""
    return (
        f"makespan {results['makespan_s']:.1f} s (simulated), path length "
        f"{results['path_length_m']:.2f} m, collisions {results['collisions']}, "
        f"completed {len(results['completed'])}, failed {len(results['failed'])}, "
        f"wall {results['wall_s']:.1f} s"
    )


def setup_lines(compare: dict) -> list[str]:
    """One line per planner: its sampler, goal policy and what a trial's seed varies
    (`experiments.compare.describe_setup`), and one for what no seed varies; none for a
    report written before they were recorded."""
    setup = compare.get("setup") or {}
    lines = [
        f"{PLANNER_LABELS.get(p, p)}: sampler {v['sampler']}, goal policy {v['goal_policy']}; "
        f"the seed varies {'; '.join(v['seed_varies'])}"
        for p, v in setup.items()
    ]
    if compare.get("not_varied"):
        lines.append(f"not varied: {'; '.join(compare['not_varied'])}")
    return lines


def compare_table(compare: dict):
    """The paper-style comparison table for the terminal (same strings as the HTML)."""
    from rich.markup import escape
    from rich.table import Table

    planners = planners_of(compare)
    paper = has_paper(compare)
    title = f"case {compare.get('case', '?')}, {compare.get('trials', '?')} trials per planner"
    caption = "\n".join(setup_lines(compare)) or None
    t = Table(title=escape(title), caption=None if caption is None else escape(caption),
              caption_justify="left")  # fmt: skip
    t.add_column("metric")
    for p in planners:
        t.add_column(escape(PLANNER_LABELS.get(p, p)), justify="right")
    t.add_column("change", justify="right")
    t.add_column("Welch t", justify="right")
    t.add_column("p", justify="right")
    if paper:
        for p in planners:
            t.add_column(escape(f"paper {p}"), justify="right")
    for r in metric_rows(compare):
        cells = [r["label"]] + [r[f"{p}_text"] for p in planners]
        cells += [r["change_text"], r["t_text"], r["p_text"]]
        if paper:
            cells += [r[f"paper_{p}"] or "" for p in planners]
        t.add_row(*(escape(c) for c in cells))
    return t
