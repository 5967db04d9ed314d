"""`sitl compare`: PID against the adaptive PID-based MPC on one plan and wind over seeds 1..N.

  sitl compare PLAN --wind NAME --seeds N [--out DIR] [--workers K] [--param NAME=VALUE ...] [--quiet]

Each (controller, seed) is one headless flight (the same code path as `sitl fly`), run in worker processes
(default: as many as cores, at most 2). Prints a markdown report and writes DIR/compare.md, DIR/compare.json
(every run's metrics) and DIR/fig11_track.png (the paper's Fig. 11: 3-D track of both controllers against
the reference, first seed, plus the 3-D deviation over time).

Table columns: deviation mean / max / RMS per axis (m), attitude deviation mean / max (rad), mean |U|,
rotor speed range (rpm), recovery time (s), QP solve median / p99 (ms). Over seeds: mean of the means, max of
the maxima, RMS of the RMS values, min/max of the rotor range, median of the recovery times.
"""

from __future__ import annotations

import json
import math
import os
import statistics
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

CONTROLLERS = ("pid", "pid-mpc")
TRACK_EVERY = 5  # samples (100 Hz) per track point kept for the figure


def add_compare_subparser(subparsers) -> None:
    p = subparsers.add_parser("compare", help="PID vs PID-MPC over seeds: markdown table and Fig. 11")
    p.add_argument("plan", help="QGC .plan or .waypoints file")
    p.add_argument("--wind", default="none", help="built-in scenario name or scenario .toml (default none)")
    p.add_argument("--seeds", type=int, default=5, help="seeds 1..N (default 5)")
    p.add_argument("--out", default=None, metavar="DIR", help="write compare.md, compare.json, fig11_track.png")
    p.add_argument("--workers", type=int, default=None, help="worker processes (default min(2, cores))")
    p.add_argument("--dt", type=float, default=0.001, help="physics step in s (default 0.001)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="set a parameter for both controllers (repeatable)")
    p.add_argument("--params", metavar="FILE", help="parameter file for both controllers")
    p.add_argument("--quiet", action="store_true", help="do not print the report")


def fly_one(plan: str, wind: str, controller: str, seed: int, params: dict, dt_s: float = 0.001,
            sensors: str = "ideal", faults: tuple[str, ...] = ()) -> dict:
    """One headless flight: {"metrics": ..., "track": {"t", "pos", "ref"}} (track: in-mission samples).
    `sensors` ideal (the paper's assumption) | realistic; `faults`: `--inject` strings (T:UNIT:TYPE)."""
    from autopilot.mission.qgc import load_mission
    from sitl.faults import parse_inject
    from sitl.sim import SampleCollector, SimConfig, Simulation, fly_headless, run_metrics

    p = dict(params)
    if controller == "pid":
        p.setdefault("CTRL_TYPE", 0)
    cfg = SimConfig(mission=load_mission(plan), wind=wind, controller=controller, seed=seed, dt_s=dt_s,
                    params=p, mission_name=Path(plan).name, sensors=sensors,
                    faults=[parse_inject(text) for text in faults])
    sim = Simulation(cfg)
    col = SampleCollector()
    sim.sinks.append(col)
    wall = fly_headless(sim)
    metrics = run_metrics(sim, col, wall, Path(plan).name)
    inm = [s for s in col.samples if s.in_mission][::TRACK_EVERY]
    track = {"t": [s.t_s for s in inm], "pos": [list(s.pos_m) for s in inm], "ref": [list(s.ref_pos_m) for s in inm]}
    return {"metrics": metrics, "track": track}


def _job(args: tuple) -> dict:
    return fly_one(*args)


def run_compare(plan: str, wind: str, seeds: int, params: dict | None = None, workers: int | None = None,
                dt_s: float = 0.001) -> dict[str, list[dict]]:
    """Both controllers over seeds 1..seeds: {"pid": [result per seed], "pid-mpc": [...]}."""
    plan = str(Path(plan).resolve())
    jobs = [(plan, wind, c, s, params or {}, dt_s) for s in range(1, seeds + 1) for c in CONTROLLERS]
    n = workers or min(2, os.cpu_count() or 1)
    if n <= 1 or len(jobs) == 1:
        results = [_job(j) for j in jobs]
    else:
        with ProcessPoolExecutor(max_workers=min(n, len(jobs))) as ex:
            results = list(ex.map(_job, jobs))
    out: dict[str, list[dict]] = {c: [] for c in CONTROLLERS}
    for j, r in zip(jobs, results, strict=True):
        out[j[2]].append(r)
    return out


# ---------------------------------------------------------------------- summary
def _fmt(v, nd=4) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return f"{v:.{nd}f}"


def summarize(runs: list[dict]) -> dict:
    """Aggregate the metrics of one controller's runs (see the module docstring)."""
    ms = [r["metrics"] for r in runs]

    def axis(key, sub, i):
        return [m[key][sub][i] for m in ms if m[key][sub][i] is not None]

    s: dict = {"runs": len(ms), "landed": sum(1 for m in ms if m["landed"])}
    s["mean_abs"] = [statistics.fmean(axis("deviation_m", "mean_abs", i)) for i in range(3)]
    s["max_abs"] = [max(axis("deviation_m", "max_abs", i)) for i in range(3)]
    s["rms"] = [math.sqrt(statistics.fmean(x * x for x in axis("deviation_m", "rms", i))) for i in range(3)]
    rms3 = [m["deviation_m"]["rms_3d"] for m in ms]
    s["rms_3d"] = {"mean": statistics.fmean(rms3), "median": statistics.median(rms3), "max": max(rms3)}
    s["att_mean"] = [statistics.fmean(axis("attitude_deviation_rad", "mean_abs", i)) for i in range(3)]
    s["att_max"] = [max(axis("attitude_deviation_rad", "max_abs", i)) for i in range(3)]
    s["u_mean_abs"] = [statistics.fmean(m["u_mean_abs"][i] for m in ms) for i in range(4)]
    s["rpm"] = [min(m["rotor_rpm"]["min"] for m in ms), max(m["rotor_rpm"]["max"] for m in ms)]
    rec = [m["recovery_time_s"] for m in ms if m["recovery_time_s"] is not None]
    s["recovery_s"] = {"median": statistics.median(rec) if rec else None, "max": max(rec) if rec else None,
                       "n": len(rec)}
    mpc = [m["mpc"] for m in ms if m.get("mpc")]
    if mpc:
        s["qp_ms"] = {"median": statistics.median(x["solve_time_ms"]["median"] for x in mpc),
                      "p99": max(x["solve_time_ms"]["p99"] for x in mpc)}
        s["fallbacks"] = sum(x.get("fallbacks", 0) for x in mpc)
        s["solves"] = sum(x["solves"] for x in mpc)
    return s


def ratios(results: dict[str, list[dict]]) -> list[float]:
    """Per seed: rms_3d(PID-MPC) / rms_3d(PID)."""
    out = []
    for a, b in zip(results["pid"], results["pid-mpc"], strict=True):
        ra, rb = a["metrics"]["deviation_m"]["rms_3d"], b["metrics"]["deviation_m"]["rms_3d"]
        out.append(rb / ra if ra else math.nan)
    return out


def markdown(plan: str, wind: str, results: dict[str, list[dict]]) -> str:
    sums = {c: summarize(results[c]) for c in CONTROLLERS}
    n = len(results["pid"])
    lines = [f"# PID vs adaptive PID-based MPC: {Path(plan).name}, wind `{wind}`, seeds 1..{n}", ""]
    lines += ["## Summary over seeds", "",
              "| metric | " + " | ".join(CONTROLLERS) + " |", "|---|" + "---|" * len(CONTROLLERS)]

    def row(name, fn):
        lines.append(f"| {name} | " + " | ".join(fn(sums[c]) for c in CONTROLLERS) + " |")

    def trip(v, nd=4):
        return " / ".join(_fmt(x, nd) for x in v)

    row("deviation mean x / y / z (m)", lambda s: trip(s["mean_abs"]))
    row("deviation max x / y / z (m)", lambda s: trip(s["max_abs"]))
    row("deviation RMS x / y / z (m)", lambda s: trip(s["rms"]))
    row("rms_3d mean / median / max (m)", lambda s: trip([s["rms_3d"]["mean"], s["rms_3d"]["median"],
                                                          s["rms_3d"]["max"]]))
    row("attitude mean roll / pitch / yaw (rad)", lambda s: trip(s["att_mean"]))
    row("attitude max roll / pitch / yaw (rad)", lambda s: trip(s["att_max"]))
    row("mean abs U1 (N) / U2, U3, U4 (N m)", lambda s: _fmt(s["u_mean_abs"][0], 3) + " / "
        + trip(s["u_mean_abs"][1:], 4))
    row("rotor speed range (rpm)", lambda s: f"{s['rpm'][0]:.0f} - {s['rpm'][1]:.0f}")
    row("recovery time median / max (s)", lambda s: f"{_fmt(s['recovery_s']['median'], 2)} / "
        f"{_fmt(s['recovery_s']['max'], 2)} ({s['recovery_s']['n']}/{s['runs']} runs)")
    row("QP solve median / p99 (ms)", lambda s: f"{_fmt(s['qp_ms']['median'], 3)} / {_fmt(s['qp_ms']['p99'], 3)}"
        if "qp_ms" in s else "-")
    row("QP fallbacks / solves", lambda s: f"{s['fallbacks']} / {s['solves']}" if "qp_ms" in s else "-")
    row("landed", lambda s: f"{s['landed']}/{s['runs']}")
    rr = ratios(results)
    lines += ["", f"Median rms_3d ratio PID-MPC / PID: **{statistics.median(rr):.3f}** "
              f"(per seed: {', '.join(f'{x:.3f}' for x in rr)})", ""]
    lines += ["## Per seed", "",
              "| seed | rms_3d PID | rms_3d MPC | ratio | max x/y/z PID (m) | max x/y/z MPC (m) "
              "| recovery PID / MPC (s) | QP median / p99 (ms) | fallbacks |", "|---|---|---|---|---|---|---|---|---|"]
    for k, (a, b) in enumerate(zip(results["pid"], results["pid-mpc"], strict=True)):
        ma, mb = a["metrics"], b["metrics"]
        mpc = mb.get("mpc") or {}
        st = mpc.get("solve_time_ms") or {}
        lines.append(
            f"| {ma['seed']} | {_fmt(ma['deviation_m']['rms_3d'])} | {_fmt(mb['deviation_m']['rms_3d'])} | "
            f"{_fmt(rr[k], 3)} | {trip(ma['deviation_m']['max_abs'], 3)} | {trip(mb['deviation_m']['max_abs'], 3)} | "
            f"{_fmt(ma['recovery_time_s'], 2)} / {_fmt(mb['recovery_time_s'], 2)} | "
            f"{_fmt(st.get('median'), 3)} / {_fmt(st.get('p99'), 3)} | {mpc.get('fallbacks', '-')} |")
    lines.append("")
    return "\n".join(lines)


def figure(results: dict[str, list[dict]], path: Path, title: str) -> None:
    """Fig. 11: the 3-D track of both controllers against the reference (first seed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig = plt.figure(figsize=(11, 5.2))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    ref = np.asarray(results["pid"][0]["track"]["ref"])
    ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], "k--", lw=1.2, label="reference")
    styles = {"pid": ("tab:orange", "PID"), "pid-mpc": ("tab:blue", "adaptive PID-based MPC")}
    dev_max = max(float(np.abs(np.asarray(results[c][0]["track"]["pos"]) - np.asarray(results[c][0]["track"]["ref"]))
                        .max()) for c in CONTROLLERS)
    # deviations of millimetres vanish at the mission's scale: exaggerate them by a power of ten (labelled)
    k = 1.0
    if dev_max > 0:
        steps = [m * 10.0 ** e for e in range(0, 4) for m in (1.0, 2.0, 5.0)]
        k = max([x for x in steps if x * dev_max <= 1.0] or [1.0])
    for c in CONTROLLERS:
        tr = results[c][0]["track"]
        r = np.asarray(tr["ref"])
        p = np.asarray(tr["pos"])
        color, label = styles[c]
        shown = r + k * (p - r)
        ax.plot(shown[:, 0], shown[:, 1], shown[:, 2], color=color, lw=1.0, label=label)
        d = np.linalg.norm(p - np.asarray(tr["ref"]), axis=1)
        ax2.plot(tr["t"], d * 1000.0, color=color, lw=1.0, label=label)
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_zlabel("z up (m)")
    ax.set_title("3-D track (seed 1)" + (f", deviations x{k:g}" if k != 1.0 else ""))
    ax.legend(loc="upper left", fontsize=8)
    ax2.set_xlabel("time (s)")
    ax2.set_ylabel("3-D deviation from the reference (mm)")
    ax2.set_title("deviation |r - r_ref|")
    ax2.grid(True, alpha=0.3)
    ax2.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run_compare_command(args) -> int:
    from sitl.cli import EXIT_FLIGHT, CliError, load_params, load_plan, make_wind, mission_lands

    if args.seeds < 1:
        raise CliError(f"--seeds {args.seeds}: must be at least 1", 2)
    if args.workers is not None and args.workers < 1:
        raise CliError(f"--workers {args.workers}: must be at least 1", 2)
    if not (0 < args.dt <= 0.02):
        raise CliError(f"--dt {args.dt}: must be in (0, 0.02] s")
    mission = load_plan(args.plan)  # one-line errors for a bad plan / wind / parameter, before any worker starts
    make_wind(args.wind, 1)
    params = load_params(args)
    results = run_compare(args.plan, args.wind, args.seeds, params, args.workers, args.dt)
    text = markdown(args.plan, args.wind, results)
    if not args.quiet:
        print(text)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "compare.md").write_text(text + "\n", encoding="utf-8")
        (out / "compare.json").write_text(json.dumps(
            {c: [r["metrics"] for r in results[c]] for c in CONTROLLERS}, indent=1) + "\n", encoding="utf-8")
        figure(results, out / "fig11_track.png", f"Fig. 11: {Path(args.plan).name}, wind {args.wind}")
        if not args.quiet:
            print(f"wrote {out / 'compare.md'}, {out / 'compare.json'}, {out / 'fig11_track.png'}", file=sys.stderr)
    ok = all(r["metrics"]["landed"] for c in CONTROLLERS for r in results[c])
    return 0 if ok or not mission_lands(mission) else EXIT_FLIGHT
