"""The summary page of `gcs analyze` (index.html, index.md): the run, the metrics with units and sensible
rounding, the paper's reported figures beside this flight's when the plan is the paper's, estimate vs truth
when the log has an estimator, the figures, the data files."""

from __future__ import annotations

import html
import math
import os
from typing import Any

# The paper's reported results (docs/results.md, /work/shared notes "Results the paper reports"): per wind case
# (metrics key, statistic, values, what the paper says). Units: m, rad.
PAPER_PLAN = "paper_table1"
PAPER_FIGURES: dict[str, list[tuple[str, str, tuple, str]]] = {
    "none": [("deviation_m", "mean_abs", (0.025, 0.01, 0.043), "mean abs deviation (m), no wind, PID-MPC"),
             ("attitude_deviation_rad", "mean_abs", (0.08, 0.08, 0.06), "mean abs attitude deviation (rad)")],
    "table3": [("deviation_m", "max_abs", (0.1, 0.28, 0.13), "max abs deviation (m), Table III random wind"),
               ("attitude_deviation_rad", "max_abs", (0.2, 0.45, 0.44), "max abs attitude deviation (rad)")],
    "table4": [("deviation_m", "max_abs", (0.056, 0.36, 0.27), "max abs deviation (m), Table IV deterministic wind")],
}
PAPER_ALWAYS = [("u1_mean_n", None, (18.43,), "mean U1 (N)"), ("rotor_rpm", "range", (5042.0, 5077.0),
                                                                  "rotor speed range (rpm)")]

_AXES = {"deviation_m": ("x", "y", "z"), "path_deviation_m": ("along", "cross", "vertical"),
         "attitude_deviation_rad": ("roll", "pitch", "yaw"), "u_mean_abs": ("U1", "U2", "U3", "U4")}
_LABELS = {"sim_time_s": ("sim time", "s"), "wall_time_s": ("wall time", "s"),
           "real_time_factor": ("real-time factor", "x"), "u1_mean_n": ("mean U1", "N"),
           "recovery_time_s": ("recovery time", "s"), "final_position_error_m": ("final position error", "m"),
           "landed": ("landed", ""), "mission": ("mission", ""), "wind": ("wind", ""),
           "controller": ("controller", ""), "seed": ("seed", "")}
_STATS = {"mean_abs": "mean abs", "max_abs": "max abs", "rms": "RMS", "rms_3d": "RMS 3D", "min": "min",
          "max": "max", "median": "median", "p99": "p99", "solves": "solves", "fallbacks": "fallbacks"}


def num(v: Any) -> str:
    """Sensible rounding: integers as they are, >= 100 whole, >= 1 two decimals, else 3 significant digits."""
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return "–"
        a = abs(v)
        if a >= 100:
            return f"{v:.0f}"
        if a >= 1:
            return f"{v:.2f}"
        return "0" if v == 0 else f"{v:.3g}"
    return str(v)


def _unit_of(key: str) -> str:
    for suffix, unit in (("_rad", "rad"), ("_m", "m"), ("_n", "N"), ("_s", "s"), ("_ms", "ms"), ("_rpm", "rpm")):
        if key.endswith(suffix):
            return unit
    return {"rotor_rpm": "rpm", "solve_time_ms": "ms", "u_mean_abs": "N, N m"}.get(key, "")


def _vector(key: str, v: list, unit: str) -> str:
    axes = _AXES.get(key, ("x", "y", "z", "w"))
    text = ", ".join(f"{a} {num(x)}" for a, x in zip(axes, v, strict=False))
    if unit == "rad":
        text += " (" + ", ".join(num(math.degrees(x)) if x is not None else "–" for x in v) + " deg)"
    return text


def metric_rows(metrics: dict[str, Any]) -> list[tuple[str, str, str]]:
    """(metric, value, unit) for every metric except the run's identity and the segments."""
    rows: list[tuple[str, str, str]] = []
    for key, value in metrics.items():
        if key in ("segments", "mission", "wind", "controller", "seed"):
            continue
        unit = _unit_of(key)
        bare = key[: -len(unit) - 1] if unit and key.endswith("_" + unit.lower()) else key
        label, unit = _LABELS.get(key, (bare.replace("_", " "), unit))
        if isinstance(value, dict):
            for sub, v in value.items():
                sub_unit = _unit_of(sub) or unit
                if isinstance(v, dict):
                    for sub2, v2 in v.items():
                        rows.append((f"{label}: {sub} {_STATS.get(sub2, sub2)}", num(v2), sub_unit))
                elif isinstance(v, list):
                    rows.append((f"{label}: {_STATS.get(sub, sub)}", _vector(key, v, unit), unit))
                else:
                    rows.append((f"{label}: {_STATS.get(sub, sub)}", num(v), sub_unit))
        elif isinstance(value, list):
            rows.append((label, _vector(key, value, unit), unit))
        else:
            rows.append((label, num(value), unit))
    return rows


def paper_rows(metrics: dict[str, Any], run: dict[str, Any]) -> list[tuple[str, str, str]]:
    """(what, the paper's figure, this flight's) when the plan is the paper's Table I mission."""
    if PAPER_PLAN not in str(run.get("mission") or ""):
        return []
    out = []
    for key, stat, paper, what in PAPER_FIGURES.get(str(run.get("wind")), []) + PAPER_ALWAYS:
        value = metrics.get(key)
        if stat == "range" and isinstance(value, dict):
            ours = [value.get("min"), value.get("max")]
        elif stat is not None and isinstance(value, dict):
            ours = value.get(stat)
        else:
            ours = value
        fmt = (lambda v: " / ".join(num(x) for x in v)) if isinstance(ours, list) or len(paper) > 1 else num
        out.append((what, " / ".join(num(x) for x in paper), fmt(ours if ours is not None else [None])))
    return out


_CSS = ("body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}"
        "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #ccc;padding:4px 8px;text-align:left}"
        "th{background:#f3f3f3}td.num{font-variant-numeric:tabular-nums}img{max-width:100%;margin:.5em 0}"
        ".note{color:#666;font-size:90%}")


def _table(head: tuple[str, ...], rows: list[tuple]) -> list[str]:
    esc = html.escape
    out = ["<table><tr>" + "".join(f"<th>{esc(h)}</th>" for h in head) + "</tr>"]
    out += ["<tr>" + "".join(f"<td class='num'>{esc(str(c))}</td>" for c in r) + "</tr>" for r in rows]
    return out + ["</table>"]


def write_index(out_dir: str, log_path: str, kind: str, metrics: dict[str, Any], info: dict[str, Any],
                figures: list[str], tables: list[str], run: dict[str, Any],
                estimate: list[tuple[str, str, str]] | None = None) -> list[str]:
    """index.md and index.html; ``run``: mission, wind, controller, seed as shown (filled for every kind)."""
    state = "complete" if info["complete"] else "truncated: read to its last whole chunk"
    ident = [(k, str(run.get(k) if run.get(k) not in (None, "") else "–")) for k in
             ("mission", "wind", "controller", "seed")]
    rows = metric_rows(metrics)
    paper = paper_rows(metrics, run)
    segs = [(s.get("name"), num(s.get("t_start")), num(s.get("t_end")),
             _vector("deviation_m", (s.get("deviation_m") or {}).get("mean_abs") or [], "m"))
            for s in metrics.get("segments") or []]
    md = [f"# Flight analysis: {os.path.basename(log_path)}", "", f"- log: `{log_path}` ({kind} log, {state})",
          f"- samples / messages: {info['samples']}", ""]
    md += [f"- {k}: {v}" for k, v in ident]
    md += ["", "## Summary", "", "| metric | value | unit |", "|---|---|---|"] + [f"| {a} | {b} | {c} |"
                                                                                 for a, b, c in rows]
    if paper:
        md += ["", "## The paper's figures beside this flight's", "", "| quantity | paper | this flight |",
               "|---|---|---|"] + [f"| {a} | {b} | {c} |" for a, b, c in paper]
    if estimate:
        md += ["", "## Estimate vs truth", "", "| topic | error | unit |", "|---|---|---|"]
        md += [f"| {a} | {b} | {c} |" for a, b, c in estimate]
    if segs:
        md += ["", "## Segments", "", "| segment | t_start [s] | t_end [s] | mean abs deviation [m] |",
               "|---|---|---|---|"] + [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in segs]
    md += ["", "## Figures", ""] + [f"![{f}]({f})" for f in figures]
    md += ["", "## Data (CSV, time first)", ""] + [f"- [{c}]({c})" for c in tables]
    md += ["", "Metrics: [metrics.json](metrics.json)", ""]
    with open(os.path.join(out_dir, "index.md"), "w") as f:
        f.write("\n".join(md))

    esc = html.escape
    body = [f"<h1>Flight analysis: {esc(os.path.basename(log_path))}</h1>",
            f"<p class='note'>{esc(kind)} log, {esc(state)}; {info['samples']} samples</p>", "<h2>Run</h2>"]
    body += _table(("", ""), ident)
    body += ["<h2>Summary</h2>"] + _table(("metric", "value", "unit"), rows)
    if paper:
        body += ["<h2>The paper's figures beside this flight's</h2>"] + _table(("quantity", "paper", "this flight"),
                                                                               paper)
        body.append("<p class='note'>The paper's mean U1 and rotor speeds cannot both hold with its Table II "
                    "coefficients (see docs/results.md); the model is not tuned to hit them.</p>")
    if estimate:
        body += ["<h2>Estimate vs truth</h2>"] + _table(("topic", "error", "unit"), estimate)
    if segs:
        body += ["<h2>Segments</h2>"] + _table(("segment", "t_start [s]", "t_end [s]", "mean abs deviation [m]"), segs)
    body.append("<h2>Figures</h2>")
    body += [f"<figure><img src='{esc(f)}' alt='{esc(f)}'><figcaption>{esc(f)}</figcaption></figure>"
             for f in figures]
    body.append("<h2>Data</h2><ul>")
    body += [f"<li><a href='{esc(c)}'>{esc(c)}</a></li>" for c in tables + ["metrics.json"]]
    body.append("</ul>")
    with open(os.path.join(out_dir, "index.html"), "w") as f:
        f.write("<!doctype html><html lang='en'><head><meta charset='utf-8'>"
                "<meta name='viewport' content='width=device-width, initial-scale=1'>"
                f"<title>Flight analysis: {esc(os.path.basename(log_path))}</title>"
                f"<link rel='icon' href='data:,'><style>{_CSS}</style></head><body>"
                + "\n".join(body) + "</body></html>\n")
    return ["index.md", "index.html"]
