"""Flight metrics against the plan's reference (contracts.md "Metrics JSON"), from a sample series alone.

The flight loop and `gcs analyze` both call `compute_metrics` on the same 100 Hz sample stream (the run
directly, the analysis from the MCAP log), so the numbers agree.

- Deviation = actual centre of mass minus the reference at the same instant, ENU, over the metrics window
  (samples flagged `in_mission`: from the start of take-off to touchdown). The final descent's reference
  continues below the ground until contact (so the controller presses the vehicle down); for the deviation
  the reference height is taken as at least 0, the ground the plan ends on.
- Path deviation (eq. 20): Delta = T10(chi) (r - r_ref): along-track, cross-track, vertical, with chi the
  heading of the current leg.
- Attitude deviation: roll and pitch against the inner loop's setpoints, yaw against the reference heading.
- Segments: maximal runs of one stage name inside the window; a segment ends where the next one starts.
- recovery_time_s: from the instant of the largest disturbance (the peak wind speed |V_B|) until the 3-D
  deviation is back within twice its calm level and stays there for 1 s; the calm level is
  `meta["calm_level_m"]` when given (e.g. the calm flight's median deviation), else the median deviation
  over the samples whose wind speed is under 5 % of the peak (the rms deviation if there are none).
  null without wind, or when the deviation never recovers inside the window.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from itertools import chain
from operator import attrgetter, itemgetter

import numpy as np

RPM_PER_RADPS = 60.0 / (2.0 * math.pi)


@dataclass
class FlightSeries:
    t_s: np.ndarray
    pos_m: np.ndarray  # (N, 3)
    ref_pos_m: np.ndarray  # (N, 3)
    euler_rad: np.ndarray  # (N, 3)
    att_sp_rad: np.ndarray  # (N, 3)
    ref_yaw_rad: np.ndarray
    heading_rad: np.ndarray
    u: np.ndarray  # (N, 4)
    rotor_radps: np.ndarray  # (N, 4)
    wind_mps: np.ndarray  # (N, 3)
    on_ground: np.ndarray  # bool
    in_mission: np.ndarray  # bool
    stage: list[str]

    @classmethod
    def concat(cls, parts: list[FlightSeries]) -> FlightSeries:
        """One series of consecutive parts."""
        if len(parts) == 1:
            return parts[0]
        arrays = {k: np.concatenate([getattr(p, k) for p in parts]) for k in cls.__dataclass_fields__
                  if k != "stage"}
        return cls(**arrays, stage=[s for p in parts for s in p.stage])

    @classmethod
    def from_records(cls, records: list) -> FlightSeries:
        """From FlightSample objects or dicts with the FlightSample field names."""
        dicts = bool(records) and isinstance(records[0], dict)

        def column(k):
            return map(itemgetter(k) if dicts else attrgetter(k), records)

        def arr(k, width=None):
            # one pass of np.fromiter over the flattened column: the same floats as np.asarray of the
            # list, without building a list of tuples (a campaign computes this once per flight)
            n = len(records)
            try:
                if not width:
                    return np.fromiter(column(k), dtype=float, count=n)
                return np.fromiter(chain.from_iterable(column(k)), dtype=float, count=n * width).reshape(n, width)
            except (TypeError, ValueError):  # a None (NaN) or a ragged row: as np.asarray treats them
                return np.asarray(list(column(k)), dtype=float) if n else np.zeros((0, width) if width else 0)

        return cls(
            t_s=arr("t_s"), pos_m=arr("pos_m", 3), ref_pos_m=arr("ref_pos_m", 3), euler_rad=arr("euler_rad", 3),
            att_sp_rad=arr("att_sp_rad", 3), ref_yaw_rad=arr("ref_yaw_rad"), heading_rad=arr("heading_rad"),
            u=arr("u", 4), rotor_radps=arr("rotor_radps", 4), wind_mps=arr("wind_mps", 3),
            on_ground=np.fromiter(map(bool, column("on_ground")), dtype=bool, count=len(records)),
            in_mission=np.fromiter(map(bool, column("in_mission")), dtype=bool, count=len(records)),
            stage=[str(v) for v in column("stage")],
        )


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def _row_norms(a: np.ndarray) -> np.ndarray:
    """np.linalg.norm(a, axis=1) of a real (N, 3) array, its own arithmetic (the square root of the row sums of
    a * a), without its copies (conj) and checks."""
    return np.sqrt(np.add.reduce(a * a, axis=1))


def _stats(d: np.ndarray) -> dict:
    """mean |d|, max |d| and rms per axis, and the rms of the 3-D norm, of an (N, 3) series."""
    return _stats_t(np.ascontiguousarray(d.T))  # (3, N): each axis reduced along contiguous memory


def _stats_t(t: np.ndarray) -> dict:
    """_stats of a (3, N) series, each axis a contiguous row."""
    if t.shape[1] == 0:
        return {"mean_abs": [None] * 3, "max_abs": [None] * 3, "rms": [None] * 3, "rms_3d": None}
    sq = t * t
    return {**_abs_stats(t), "rms": np.sqrt(sq.mean(axis=1)).tolist(),
            "rms_3d": float(np.sqrt((sq[0] + sq[1] + sq[2]).mean()))}


def _abs_stats(t: np.ndarray) -> dict:
    """_stats' mean |d| and max |d| per axis, of a (3, N) series (each axis a contiguous row)."""
    if t.shape[1] == 0:
        return {"mean_abs": [None] * 3, "max_abs": [None] * 3}
    a = np.abs(t)
    return {"mean_abs": a.mean(axis=1).tolist(), "max_abs": a.max(axis=1).tolist()}


def _selector(idx: np.ndarray):
    """The window's indices as a slice when they are one run (views, no gather: the same numbers), else idx."""
    if len(idx) and idx[-1] - idx[0] + 1 == len(idx):
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx


def _compiled_pass() -> bool:
    """Whether a one-run window's per-sample arithmetic takes the compiled pass (metrics_compiled): in a process
    that has numba loaded already (a flight's, a campaign worker's). Elsewhere (`gcs analyze`) numpy computes
    the same arrays bit for bit (tests/test_analyze.py), without importing numba for them (~0.5-0.9 s)."""
    return "numba" in sys.modules


def segments(s: FlightSeries, idx: np.ndarray) -> list[tuple[str, int, int]]:
    """(stage, first index, index after the last) for the runs of one stage among window indices."""
    if len(idx) == 0:
        return []
    sel = _selector(idx)
    if isinstance(sel, slice):  # one run of indices (the usual window): cut where the stage changes
        names = np.asarray(s.stage[sel], dtype=object)
        cut = np.nonzero(names[1:] != names[:-1])[0] + 1
    else:
        names = np.asarray(s.stage, dtype=object)[idx]
        # a run ends where the stage changes or the window skips an index
        cut = np.nonzero((names[1:] != names[:-1]) | (np.diff(idx) != 1))[0] + 1
    first = [0, *cut.tolist()]
    last = [*cut.tolist(), len(idx)]
    return [(str(names[a]), int(idx[a]), int(idx[b - 1]) + 1) for a, b in zip(first, last, strict=True)]


def recovery_time(s: FlightSeries, idx: np.ndarray, dev3: np.ndarray, calm_level: float | None) -> float | None:
    if len(idx) == 0:
        return None
    sel = _selector(idx)
    if isinstance(sel, slice) and _compiled_pass():  # (one run of samples: compiled, the same numbers)
        from autopilot.mission.metrics_compiled import row_norms

        f = row_norms(s.wind_mps, sel.start, sel.stop)
    else:
        f = _row_norms(s.wind_mps[sel])
    peak = float(f.max())
    if peak <= 1e-9:
        return None
    k0 = int(np.argmax(f))
    if calm_level is None:
        calm = dev3[f < 0.05 * peak]
        calm_level = float(np.median(calm)) if len(calm) else float(np.sqrt(np.mean(dev3 ** 2)))
    thresh = 2.0 * max(calm_level, 1e-3)
    t = s.t_s[sel]
    hold_s = 1.0
    k = k0
    # first the deviation has to grow (the disturbance acts), then come back under the threshold
    while k < len(idx) and dev3[k] <= thresh and t[k] - t[k0] < 0.5:
        k += 1
    # the runs of samples under the threshold from k on: the first that lasts hold_s, else one still running at
    # the end of the window after at least 0.2 s
    below = np.concatenate(([0], (dev3[k:] <= thresh).view(np.int8), [0]))
    edges = np.diff(below)
    starts, ends = np.nonzero(edges == 1)[0] + k, np.nonzero(edges == -1)[0] + k  # [start, end)
    if len(starts) == 0:
        return None
    held = np.nonzero(t[ends - 1] - t[starts] >= hold_s)[0]
    if len(held):
        return float(t[starts[held[0]]] - t[k0])
    if ends[-1] == len(idx) and t[-1] - t[starts[-1]] >= 0.2:
        return float(t[starts[-1]] - t[k0])
    return None


def _window(s: FlightSeries, idx: np.ndarray, sel) -> tuple:
    """The window's per-sample arrays: the deviation d (3, N) (the reference height at least 0: the final
    descent's reference goes on below the ground until contact, the plan ends on the ground), the path deviation
    (3, N), the attitude deviation (3, N), the 3-D deviation (N), |u| (N, 4), u1 (N). A window of one run of
    samples: in one compiled pass (metrics_compiled.window_arrays, the same numbers) where numba is loaded
    (`_compiled_pass`); else with numpy."""
    n = len(idx)
    if isinstance(sel, slice) and _compiled_pass():
        from autopilot.mission.metrics_compiled import window_arrays

        return window_arrays(s.pos_m, s.ref_pos_m, s.heading_rad, s.euler_rad, s.att_sp_rad, s.ref_yaw_rad, s.u,
                             sel.start, sel.stop)
    ref = np.array(s.ref_pos_m[sel])
    np.maximum(ref[:, 2], 0.0, out=ref[:, 2])
    d = s.pos_m[sel] - ref
    chi = s.heading_rad[sel]
    c, sn = np.cos(chi), np.sin(chi)
    path, att = np.empty((3, n)), np.empty((3, n))  # (3, N) rows: what _stats_t reduces along
    if n:
        path[0] = c * d[:, 0] + sn * d[:, 1]
        path[1] = -sn * d[:, 0] + c * d[:, 1]
        path[2] = d[:, 2]
        e, sp = s.euler_rad[sel], s.att_sp_rad[sel]
        att[0] = e[:, 0] - sp[:, 0]
        att[1] = e[:, 1] - sp[:, 1]
        att[2] = _wrap(e[:, 2] - s.ref_yaw_rad[sel])
    dev3 = _row_norms(d) if n else np.zeros(0)
    u_abs = np.abs(s.u[sel]) if n else np.zeros((0, 4))
    return np.ascontiguousarray(d.T), path, att, dev3, u_abs, np.ascontiguousarray(s.u[sel, 0])


def compute_metrics(s: FlightSeries, meta: dict) -> dict:
    """The metrics dict of contracts.md for the series `s` and the run's identity in `meta`."""
    idx = np.nonzero(s.in_mission)[0]
    sel = _selector(idx)
    d, path, att, dev3, u_abs, u1 = _window(s, idx, sel)
    airborne = ~s.on_ground
    # (the rates of the airborne samples, a view when they are one run; a positive factor keeps their order, so
    # the rpm's min and max are the factor times the rates')
    r_air = s.rotor_radps[_selector(np.nonzero(airborne)[0])]
    segs = []
    seg_list = segments(s, idx)
    for k, (name, a, b) in enumerate(seg_list):
        t_end = float(s.t_s[seg_list[k + 1][1]]) if k + 1 < len(seg_list) else float(s.t_s[b - 1])
        if isinstance(sel, slice):  # (the window one run: the segment's columns of d, the same differences)
            dd = np.ascontiguousarray(d[:, a - sel.start:b - sel.start])
        else:
            dd = np.ascontiguousarray((s.pos_m[a:b] - np.column_stack([s.ref_pos_m[a:b, :2],
                                                                       np.maximum(s.ref_pos_m[a:b, 2], 0.0)])).T)
        segs.append({"name": name, "t_start": float(s.t_s[a]), "t_end": t_end, "deviation_m": _stats_t(dd)})
    last = len(s.t_s) - 1
    landed = bool(len(s.t_s) and s.on_ground[last] and airborne.any())
    if len(s.t_s):
        target = s.ref_pos_m[last].copy()
        target[2] = max(target[2], 0.0)
        final_err = float(np.linalg.norm(s.pos_m[last] - target))
    else:
        final_err = None
    wall = meta.get("wall_time_s")
    sim_t = float(s.t_s[last]) if len(s.t_s) else 0.0
    stats = _stats_t(d)
    return {
        "mission": meta.get("mission"), "wind": meta.get("wind"), "controller": meta.get("controller"),
        "seed": meta.get("seed"),
        "sim_time_s": sim_t, "wall_time_s": wall,
        "real_time_factor": (sim_t / wall) if wall else None,
        "deviation_m": stats,
        "path_deviation_m": _abs_stats(path),
        "attitude_deviation_rad": _abs_stats(att),
        "u_mean_abs": [float(x) for x in u_abs.mean(axis=0)] if len(idx) else [None] * 4,
        "u1_mean_n": float(u1.mean()) if len(idx) else None,
        "rotor_rpm": {"min": float(r_air.min() * RPM_PER_RADPS) if r_air.size else None,
                      "max": float(r_air.max() * RPM_PER_RADPS) if r_air.size else None},
        "segments": segs,
        "recovery_time_s": recovery_time(s, idx, dev3, meta.get("calm_level_m")),
        "landed": landed,
        "final_position_error_m": final_err,
        "mpc": meta.get("mpc"),
    }
