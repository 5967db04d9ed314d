"""`gcs analyze LOG.mcap --out DIR`: metrics, the paper's figures, CSV series and a summary page from a log.

Two kinds of log:

- a vehicle log (`sitl fly/run --log`): the FlightSample series is rebuilt exactly from the JSON sample topics
  (gcs_scripts.mcap_read), the metrics are recomputed with the project's one metrics implementation
  (autopilot.mission.metrics.compute_metrics), and the figures follow the paper: Fig. 9 (centre-of-mass
  deviation along X, Y, Z and the attitude, stages I/II/III shaded), Fig. 10 (attitude deviation), Fig. 11
  (3D and top-view track against the reference), Fig. 12 (U1..U4), rotor speeds, and per axis the layout of
  Figs. 13-18 (wind along the axis, deviation along it, and the angle that axis couples to: X - pitch,
  Y - roll, Z - yaw).
- a ground-station log (`gcs record`): foxglove.LocationFix positions and raw MAVLink JSON. Track, altitude
  and attitude (ATTITUDE, converted from NED/FRD to ENU/FLU) are drawn; metrics needing the simulator's
  truth are written as null.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from typing import Any

import numpy as np

from gcs_scripts.mcap_read import (
    FlightLog,
    LogReadError,
    is_vehicle_log,
    parse_metadata,
    read_log,
    sample_records,
)
from gcs_scripts.plotting import stage_spans, time_plot, track_plots, wrap, write_csv

AXES = ("x", "y", "z")
RADPS_TO_RPM = 60.0 / (2.0 * math.pi)

class AnalyzeError(Exception):
    """Bad input for `gcs analyze` (one line for the user)."""


# ------------------------------------------------------------------------------------------------ helpers
def _clean(value: Any) -> Any:
    """JSON-safe: NaN/inf -> None, tuples -> lists, numpy -> Python."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if hasattr(value, "tolist"):
        return _clean(value.tolist())
    return value


def null_metrics(meta: dict[str, Any], landed: bool | None = None) -> dict[str, Any]:
    """The metrics JSON shape with null wherever the simulator's truth would be needed (ground logs)."""
    return {
        "mission": meta.get("mission"), "wind": meta.get("wind"), "controller": meta.get("controller"),
        "seed": meta.get("seed"), "sim_time_s": None, "wall_time_s": None, "real_time_factor": None,
        "deviation_m": {"mean_abs": None, "max_abs": None, "rms": None, "rms_3d": None},
        "path_deviation_m": {"mean_abs": None, "max_abs": None},
        "attitude_deviation_rad": {"mean_abs": None, "max_abs": None},
        "u_mean_abs": None, "u1_mean_n": None, "rotor_rpm": {"min": None, "max": None}, "segments": [],
        "recovery_time_s": None, "landed": landed, "final_position_error_m": None, "mpc": None,
    }


def run_meta(log: FlightLog) -> dict[str, Any]:
    """The ``meta`` of compute_metrics: mission, wind, controller, seed (from run_config), wall_time_s and mpc
    (from the run's summary, i.e. its metrics), calm_level_m (summary or run_config, when present)."""
    cfg = parse_metadata(log.metadata.get("run_config"))
    summary = parse_metadata(log.metadata.get("summary"))
    if not summary and "summary.json" in log.attachments:
        try:
            summary = json.loads(log.attachments["summary.json"])
        except ValueError:
            summary = {}
    wall = summary.get("wall_time_s") or summary.get("log_wall_time_s")
    meta: dict[str, Any] = {}
    for key in ("mission", "wind", "controller", "seed"):
        # the summary (the run's metrics) has them typed; run_config may hold plain strings
        meta[key] = summary[key] if key in summary else cfg.get(key)
    if isinstance(meta["seed"], str):
        try:
            meta["seed"] = int(meta["seed"])
        except ValueError:
            pass
    meta["wall_time_s"] = wall
    meta["mpc"] = summary.get("mpc")
    calm = summary.get("calm_level_m", cfg.get("calm_level_m"))
    if calm is not None:
        meta["calm_level_m"] = calm
    return meta


def vehicle_metrics(records: list[dict[str, Any]], meta: dict[str, Any]) -> dict[str, Any]:
    """The run's metrics recomputed from the rebuilt samples with the project's metrics function."""
    from autopilot.mission.estimation_metrics import add_estimation_error
    from autopilot.mission.metrics import FlightSeries, compute_metrics

    return add_estimation_error(compute_metrics(FlightSeries.from_records(records), meta), records)


# ------------------------------------------------------------------------------------------ vehicle logs
def _vehicle_outputs(log: FlightLog, records: list[dict[str, Any]], out_dir: str, files: list[str]) -> None:
    t = np.array([r["t_s"] for r in records], dtype=float)
    arr = {k: np.array([r[k] for r in records], dtype=float) for k in (
        "pos_m", "ref_pos_m", "euler_rad", "att_sp_rad", "u", "rotor_radps", "rotor_cmd_radps", "wind_mps",
        "wind_force_n", "vel_mps")}
    stages = [str(r["stage"]) for r in records]
    spans = stage_spans(t, stages)
    pos, ref = arr["pos_m"], arr["ref_pos_m"]
    dev = pos - ref
    eul, sp = arr["euler_rad"], arr["att_sp_rad"]
    att_dev = eul - sp
    att_dev[:, 2] = wrap(att_dev[:, 2])
    # deviation figures cover the metrics window (in_mission: take-off start to touchdown), like the metrics
    outside = ~np.array([bool(r["in_mission"]) for r in records])
    dev_plot, att_dev_plot = dev.copy(), att_dev.copy()
    dev_plot[outside] = np.nan
    att_dev_plot[outside] = np.nan
    rpm = arr["rotor_radps"] * RADPS_TO_RPM

    time_plot(out_dir, "fig09_position_deviation.png",
               "Centre-of-mass deviation from the reference (Fig. 9 a-c); I, II, III: take-off, cruise, "
               "landing",
               t, [(f"Δ{a} [m]", [(dev_plot[:, i], "", "C0")]) for i, a in enumerate(AXES)], spans, files)
    names = (("roll φ", 0), ("pitch θ", 1), ("yaw ψ", 2))
    time_plot(out_dir, "fig09_attitude.png", "Attitude and its setpoint (Fig. 9 d-f)", t,
               [(f"{n} [rad]", [(eul[:, i], "actual", "C0"), (sp[:, i], "setpoint", "k--")])
                for n, i in names],
               spans, files)
    time_plot(out_dir, "fig10_attitude_deviation.png", "Attitude deviation from the setpoint (Fig. 10)", t,
               [(f"Δ{n} [rad]", [(att_dev_plot[:, i], "", "C3")]) for n, i in names], spans, files)
    path_poses = None
    path_msgs = log.messages("/reference/path")
    if path_msgs:
        last = path_msgs[-1].data
        path_poses = np.array([(p.position.x, p.position.y, p.position.z) for p in last.poses], dtype=float)
    track_plots(out_dir, "fig11_", pos, ref, path_poses, files)
    u = arr["u"]
    time_plot(out_dir, "fig12_controls.png", "Controlled states U1..U4 (Fig. 12)", t,
               [("U1 [N]", [(u[:, 0], "", "C0")]), ("U2 [N m]", [(u[:, 1], "", "C1")]),
                ("U3 [N m]", [(u[:, 2], "", "C2")]), ("U4 [N m]", [(u[:, 3], "", "C3")])], spans, files)
    time_plot(out_dir, "rotor_speeds.png", "Rotor speeds", t,
               [("rotor speed [rpm]", [(rpm[:, i], f"rotor {i + 1}", f"C{i}") for i in range(4)])],
               spans, files)
    wind, force = arr["wind_mps"], arr["wind_force_n"]
    couples = (("x", 0, "pitch θ", 1, 13), ("y", 1, "roll φ", 0, 14), ("z", 2, "yaw ψ", 2, 15))
    for axis, i, angle, j, fig_no in couples:
        time_plot(out_dir, f"fig{fig_no}_wind_{axis}.png",
                   f"Wind along {axis.upper()}, deviation along {axis.upper()}, and {angle} "
                   f"(layout of Figs. {fig_no} and {fig_no + 3})", t,
                   [(f"wind V_{axis} [m/s]", [(wind[:, i], "velocity", "C0")]),
                    (f"drag Φ_{axis} [N]", [(force[:, i], "force", "C1")]),
                    (f"Δ{axis} [m]", [(dev_plot[:, i], "", "C2")]),
                    (f"Δ{angle} [rad]", [(att_dev_plot[:, j], "", "C3")])], spans, files)

    if all(r.get("est_pos_m") is not None for r in records):
        _estimate_plot(out_dir, t, records, pos, eul, spans, files)
    write_csv(out_dir, "position.csv",
               ["t_s", "x_m", "y_m", "z_m", "ref_x_m", "ref_y_m", "ref_z_m", "dev_x_m", "dev_y_m", "dev_z_m",
                "vx_mps", "vy_mps", "vz_mps", "stage", "leg", "in_mission"],
               [t, *pos.T, *ref.T, *dev.T, *arr["vel_mps"].T, stages, [r["leg"] for r in records],
                [r["in_mission"] for r in records]], files)
    write_csv(out_dir, "attitude.csv",
               ["t_s", "roll_rad", "pitch_rad", "yaw_rad", "roll_sp_rad", "pitch_sp_rad", "yaw_sp_rad",
                "roll_dev_rad", "pitch_dev_rad", "yaw_dev_rad"], [t, *eul.T, *sp.T, *att_dev.T], files)
    write_csv(out_dir, "controls.csv", ["t_s", "u1_n", "u2_nm", "u3_nm", "u4_nm"], [t, *u.T], files)
    write_csv(out_dir, "rotors.csv",
               ["t_s"] + [f"w{i}_radps" for i in range(1, 5)] + [f"w{i}_rpm" for i in range(1, 5)]
               + [f"cmd{i}_radps" for i in range(1, 5)],
               [t, *arr["rotor_radps"].T, *rpm.T, *arr["rotor_cmd_radps"].T], files)
    write_csv(out_dir, "wind.csv",
               ["t_s", "wind_x_mps", "wind_y_mps", "wind_z_mps", "force_x_n", "force_y_n", "force_z_n"],
               [t, *wind.T, *force.T], files)


def _estimate_plot(out_dir: str, t: np.ndarray, records: list[dict[str, Any]], pos: np.ndarray, eul: np.ndarray,
                   spans: list[tuple[str, float, float]], files: list[str]) -> None:
    """Realistic sensing: the onboard estimate (/estimate/state) against the truth, position and attitude."""
    est = np.array([r["est_pos_m"] for r in records], dtype=float)
    est_eul = np.array([r["est_euler_rad"] for r in records], dtype=float)
    time_plot(out_dir, "estimate_vs_truth.png", "Onboard estimate (EKF) against the truth", t,
               [(f"{a} [m]", [(pos[:, i], "truth", "C0"), (est[:, i], "estimate", "C1--")])
                for i, a in enumerate(AXES)]
               + [(f"{n} [rad]", [(eul[:, i], "truth", "C0"), (est_eul[:, i], "estimate", "C1--")])
                  for i, n in enumerate(("roll", "pitch", "yaw"))], spans, files)
    write_csv(out_dir, "estimate.csv", ["t_s", "est_x_m", "est_y_m", "est_z_m", "est_roll_rad", "est_pitch_rad",
                                         "est_yaw_rad"], [t, *est.T, *est_eul.T], files)


# ------------------------------------------------------------------------------------------- ground logs
def _mavlink(log: FlightLog, name: str) -> list[Any]:
    msgs = log.messages(f"/mavlink/in/{name}")
    return msgs if msgs else log.messages(f"/mavlink/out/{name}")


def _ground_outputs(log: FlightLog, out_dir: str, files: list[str]) -> dict[str, Any]:
    import pymap3d

    t0_ns = log.first_time_ns() or 0
    lla_t: list[float] = []
    lla: list[tuple[float, float, float]] = []
    fix_topics = [t for t in log.topics_with_schema("foxglove.LocationFix")]
    if fix_topics:
        topic = max(fix_topics, key=lambda t: len(log.messages(t)))
        for m in log.messages(topic):
            lla_t.append((m.log_time_ns - t0_ns) / 1e9)
            lla.append((m.data.latitude, m.data.longitude, m.data.altitude))
    else:
        for m in _mavlink(log, "GLOBAL_POSITION_INT"):
            d = m.data
            lla_t.append((m.log_time_ns - t0_ns) / 1e9)
            lla.append((d["lat"] / 1e7, d["lon"] / 1e7, d["alt"] / 1e3))
    info: dict[str, Any] = {"position_source": None, "attitude_source": None}
    spans: list[tuple[str, float, float]] = []
    if lla:
        home_msgs = _mavlink(log, "HOME_POSITION")
        if home_msgs:
            h = home_msgs[-1].data
            home = (h["latitude"] / 1e7, h["longitude"] / 1e7, h["altitude"] / 1e3)
        else:
            home = lla[0]
        a = np.array(lla, dtype=float)
        e, n, u = pymap3d.geodetic2enu(a[:, 0], a[:, 1], a[:, 2], home[0], home[1], home[2])
        pos = np.column_stack([e, n, u])
        tt = np.array(lla_t)
        info["position_source"] = fix_topics and "foxglove.LocationFix" or "GLOBAL_POSITION_INT"
        track_plots(out_dir, "", pos, None, None, files)
        time_plot(out_dir, "altitude.png", "Altitude above home", tt,
                   [("up [m]", [(pos[:, 2], "", "C0")]), ("AMSL [m]", [(a[:, 2], "", "C1")])], spans, files)
        write_csv(out_dir, "track.csv", ["t_s", "lat_deg", "lon_deg", "alt_m", "x_m", "y_m", "z_m"],
                   [tt, *a.T, *pos.T], files)
    else:
        local = _mavlink(log, "LOCAL_POSITION_NED")
        if local:
            tt = np.array([(m.log_time_ns - t0_ns) / 1e9 for m in local])
            pos = np.array([(m.data["y"], m.data["x"], -m.data["z"]) for m in local], dtype=float)
            info["position_source"] = "LOCAL_POSITION_NED"
            track_plots(out_dir, "", pos, None, None, files)
            write_csv(out_dir, "track.csv", ["t_s", "x_m", "y_m", "z_m"], [tt, *pos.T], files)
    att = _mavlink(log, "ATTITUDE")
    if att:
        ta = np.array([(m.log_time_ns - t0_ns) / 1e9 for m in att])
        ned = np.array([(m.data["roll"], m.data["pitch"], m.data["yaw"]) for m in att], dtype=float)
        # NED/FRD -> ENU/FLU: roll unchanged, pitch negated, yaw = pi/2 - yaw_ned.
        enu = np.column_stack([ned[:, 0], -ned[:, 1], wrap(np.pi / 2 - ned[:, 2])])
        info["attitude_source"] = "ATTITUDE"
        time_plot(out_dir, "attitude.png", "Attitude (from ATTITUDE, ENU/FLU)", ta,
                   [("roll φ [rad]", [(enu[:, 0], "", "C0")]), ("pitch θ [rad]", [(enu[:, 1], "", "C1")]),
                    ("yaw ψ [rad]", [(enu[:, 2], "", "C2")])], spans, files)
        write_csv(out_dir, "attitude.csv", ["t_s", "roll_rad", "pitch_rad", "yaw_rad"], [ta, *enu.T], files)
    landed = None
    ext = _mavlink(log, "EXTENDED_SYS_STATE")
    if ext:
        states = [m.data.get("landed_state") for m in ext]
        landed = bool(any(s in (2, 3, 4) for s in states) and states[-1] == 1)  # went up, ended ON_GROUND
    info["landed"] = landed
    return info


# ------------------------------------------------------------------------------------------------ report
def _fmt(v: Any) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return ", ".join(_fmt(x) for x in v)
    return str(v)


def run_identity(log: FlightLog, metrics: dict[str, Any], kind: str) -> dict[str, Any]:
    """mission, wind, controller, seed for the page, filled for every kind of flight: a linked flight's
    mission was uploaded over MAVLink (its size from MISSION_COUNT); a ground log has no run_config."""
    run = {k: metrics.get(k) for k in ("mission", "wind", "controller", "seed")}
    if not run["mission"]:
        counts = [m.data.get("count") for m in log.messages("/mavlink/in/MISSION_COUNT") + log.messages(
            "/mavlink/out/MISSION_COUNT") if isinstance(m.data, dict) and m.data.get("mission_type", 0) == 0]
        run["mission"] = (f"uploaded over MAVLink ({counts[-1]} items)" if counts else
                          "none (no plan loaded or uploaded)" if kind == "vehicle" else "not in a ground log")
    for k in ("wind", "controller", "seed"):
        if run[k] in (None, ""):
            run[k] = "not in a ground log" if kind == "ground" else "unknown"
    return run


def estimate_rows(log: FlightLog, records: list[dict[str, Any]]) -> list[tuple[str, str, str]]:
    """Estimate vs truth for every /estimate/* JSON topic with a pos_m field (the estimator's position)."""
    from gcs_scripts.report import num

    truth = {m.log_time_ns: m.data.get("pos_m") for m in log.messages("/truth/state") if isinstance(m.data, dict)}
    rows = []
    for topic in sorted(t for t in log.topics if t.startswith("/estimate/")):
        errs = [[e - t for e, t in zip(m.data["pos_m"], truth[m.log_time_ns], strict=True)]
                for m in log.messages(topic) if isinstance(m.data, dict) and m.data.get("pos_m") is not None
                and truth.get(m.log_time_ns) is not None and None not in m.data["pos_m"]]
        if errs:
            a = np.abs(np.array(errs, dtype=float))
            rows.append((f"{topic} pos_m mean abs", ", ".join(num(float(v)) for v in a.mean(axis=0)), "m"))
            rows.append((f"{topic} pos_m max abs", ", ".join(num(float(v)) for v in a.max(axis=0)), "m"))
    return rows


def analyze(log_path: str, out_dir: str, ulog: str | None = None) -> dict[str, Any]:
    """Analyse a vehicle or ground-station log into ``out_dir`` (and a PX4 ULog at ``ulog``); returns
    {"kind": "vehicle"|"ground", "metrics": {...}, "files": [...], "samples": int, "complete": bool}."""
    try:
        log = read_log(log_path)
    except LogReadError as exc:
        raise AnalyzeError(str(exc)) from None
    os.makedirs(out_dir, exist_ok=True)
    files: list[str] = []
    if is_vehicle_log(log):
        records = sample_records(log)
        if not records:
            raise AnalyzeError(f"{log_path}: no complete flight sample in the log")
        kind = "vehicle"
        metrics = vehicle_metrics(records, run_meta(log))
        _vehicle_outputs(log, records, out_dir, files)
        n = len(records)
        extra: dict[str, Any] = {}
        if ulog:
            from gcs_scripts.ulog_export import export_ulog

            extra["ulog"] = export_ulog(log, records, ulog)
    else:
        if ulog:
            raise AnalyzeError(f"{log_path}: --ulog needs a vehicle log (sitl fly/run --log); this is a ground log")
        kind = "ground"
        records = []
        extra = _ground_outputs(log, out_dir, files)
        if not files:
            raise AnalyzeError(f"{log_path}: neither flight samples nor ground positions/attitude in the log")
        metrics = null_metrics(run_meta(log), extra.get("landed"))
        n = sum(len(v) for v in log.topics.values())
    metrics = _clean(metrics)
    with open(os.path.join(out_dir, "metrics.json"), "w") as f:
        json.dump(metrics, f, indent=2, allow_nan=False)
        f.write("\n")
    figures = [f for f in files if f.endswith(".png")]
    tables = [f for f in files if f.endswith(".csv")]
    info = {"complete": log.complete, "samples": n}
    from gcs_scripts.report import write_index

    estimate = estimate_rows(log, records) if kind == "vehicle" else []
    pages = write_index(out_dir, log_path, kind, metrics, info, figures, tables, run_identity(log, metrics, kind),
                        estimate)
    return {"kind": kind, "metrics": metrics, "files": files + ["metrics.json"] + pages, "samples": n,
            "complete": log.complete, **{k: v for k, v in extra.items() if k != "landed"}}


# ------------------------------------------------------------------------------------------------ CLI
def add_analyze_subparser(subparsers: Any) -> argparse.ArgumentParser:
    """Register `analyze LOG.mcap --out DIR` (for `gcs analyze`)."""
    p = subparsers.add_parser("analyze", help="metrics, figures, CSV and a summary page from an MCAP log")
    p.add_argument("log", metavar="LOG.mcap")
    p.add_argument("--out", metavar="DIR", default=None, help="output folder (default: LOG-analysis)")
    p.add_argument("--ulog", metavar="OUT.ulg", default=None, help="also write the flight as a PX4 ULog")
    p.set_defaults(func=run_analyze)
    return p


def run_analyze(args: argparse.Namespace) -> int:
    """Run `gcs analyze`; returns the exit code (0 ok, 2 bad input)."""
    out = args.out or os.path.splitext(args.log)[0] + "-analysis"
    try:
        result = analyze(args.log, out, ulog=getattr(args, "ulog", None))
    except AnalyzeError as exc:
        print(f"gcs analyze: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"gcs analyze: error: {exc.filename or out}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    m = result["metrics"]
    dev = (m.get("deviation_m") or {}).get("mean_abs")
    note = "" if result["complete"] else " (truncated log)"
    print(f"{result['kind']} log{note}: {result['samples']} samples; mean |deviation| {_fmt(dev)} m; "
          f"{len(result['files'])} files in {out}/ (index.md)")
    return 0
