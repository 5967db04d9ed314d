"""Estimation error (contracts.md: `estimation_error` {position m, attitude rad: mean and max}): the estimate
the flight software flew on against the truth, over the metrics window (samples flagged `in_mission`).

From a sample series alone (FlightSample objects or the dicts `gcs analyze` rebuilds from /truth/state and
/estimate/state), so the run's metrics and the log's agree. No estimate in the samples (`--sensors ideal`):
nothing is added.
"""

from __future__ import annotations

import numpy as np


def _get(r, k):
    return r.get(k) if isinstance(r, dict) else getattr(r, k, None)


def attitude_error_rad(q_est, q_true):
    """Rotation angle between unit quaternions (w, x, y, z): two of them, or (n, 4) arrays row by row."""
    qe, qt = np.asarray(q_est, dtype=float), np.asarray(q_true, dtype=float)
    d = np.abs((qe * qt).sum(axis=-1))
    out = 2.0 * np.arccos(np.minimum(1.0, d))
    return float(out) if out.ndim == 0 else out


def estimate_arrays(records) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(truth position (n, 3), truth quaternion (n, 4), estimated position, estimated quaternion) of the
    records that carry an estimate and are in the metrics window."""
    rows = [(_get(r, "pos_m"), _get(r, "quat"), e, q) for r in records
            if (e := _get(r, "est_pos_m")) is not None and (q := _get(r, "est_quat")) is not None
            and _get(r, "in_mission")]
    if not rows:
        return np.zeros((0, 3)), np.zeros((0, 4)), np.zeros((0, 3)), np.zeros((0, 4))
    p, q, e, qe = zip(*rows, strict=True)
    return np.array(p, dtype=float), np.array(q, dtype=float), np.array(e, dtype=float), np.array(qe, dtype=float)


def error_of_arrays(pos, quat, est_pos, est_quat) -> dict | None:
    """The estimation error's statistics over rows of truth and estimate (estimate_arrays' layout)."""
    if len(pos) == 0:
        return None
    dh = np.hypot(est_pos[:, 0] - pos[:, 0], est_pos[:, 1] - pos[:, 1])
    d3 = np.hypot(dh, est_pos[:, 2] - pos[:, 2])
    att = attitude_error_rad(est_quat, quat)

    def stat(xs):
        return {"mean": float(xs.mean()), "max": float(xs.max())}

    return {"position_m": stat(d3), "horizontal_m": stat(dh), "attitude_rad": stat(att)}


def estimation_error(records) -> dict | None:
    return error_of_arrays(*estimate_arrays(records))


def add_estimation_error(metrics: dict, records=None, arrays=None) -> dict:
    """metrics + {"sensors": "realistic", "estimation_error": ...} when the samples carry an estimate: from the
    records, or from `arrays` (estimate_arrays' layout, None: no sample carries an estimate)."""
    if arrays is None and records is not None and any(_get(r, "est_pos_m") is not None for r in records):
        arrays = estimate_arrays(records)
    if arrays is not None:
        metrics["sensors"] = "realistic"
        metrics["estimation_error"] = error_of_arrays(*arrays)
    return metrics
