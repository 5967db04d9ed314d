"""Estimation error (contracts.md: `estimation_error` {position m, attitude rad: mean and max}): the estimate
the flight software flew on against the truth, over the metrics window (samples flagged `in_mission`).

From a sample series alone (FlightSample objects or the dicts `gcs analyze` rebuilds from /truth/state and
/estimate/state), so the run's metrics and the log's agree. No estimate in the samples (`--sensors ideal`):
nothing is added.
"""

from __future__ import annotations

import math


def _get(r, k):
    return r.get(k) if isinstance(r, dict) else getattr(r, k, None)


def attitude_error_rad(q_est, q_true) -> float:
    """Rotation angle between two unit quaternions (w, x, y, z)."""
    d = abs(q_est[0] * q_true[0] + q_est[1] * q_true[1] + q_est[2] * q_true[2] + q_est[3] * q_true[3])
    return 2.0 * math.acos(min(1.0, d))


def estimation_error(records) -> dict | None:
    pos, hor, att = [], [], []
    for r in records:
        e, q = _get(r, "est_pos_m"), _get(r, "est_quat")
        if e is None or q is None or not _get(r, "in_mission"):
            continue
        p = _get(r, "pos_m")
        dh = math.hypot(e[0] - p[0], e[1] - p[1])
        hor.append(dh)
        pos.append(math.hypot(dh, e[2] - p[2]))
        att.append(attitude_error_rad(q, _get(r, "quat")))
    if not pos:
        return None

    def stat(xs):
        return {"mean": sum(xs) / len(xs), "max": max(xs)}

    return {"position_m": stat(pos), "horizontal_m": stat(hor), "attitude_rad": stat(att)}


def add_estimation_error(metrics: dict, records) -> dict:
    """metrics + {"sensors": "realistic", "estimation_error": ...} when the samples carry an estimate."""
    if any(_get(r, "est_pos_m") is not None for r in records):
        metrics["sensors"] = "realistic"
        metrics["estimation_error"] = estimation_error(records)
    return metrics
