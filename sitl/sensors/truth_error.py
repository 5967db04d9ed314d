"""Estimation error: the estimate the flight software acted on against the world's truth, over the metrics
window (contracts.md: `estimation_error` {position m, attitude rad: mean and max}). Only the world can say
this, so it lives in sitl/ and never feeds back into the flight.
"""

from __future__ import annotations

import math


def attitude_error_rad(q_est, q_true) -> float:
    """Rotation angle between two unit quaternions (w, x, y, z)."""
    d = abs(q_est[0] * q_true[0] + q_est[1] * q_true[1] + q_est[2] * q_true[2] + q_est[3] * q_true[3])
    return 2.0 * math.acos(min(1.0, d))


class EstimationError:
    __slots__ = ("n", "pos_sum", "pos_max", "att_sum", "att_max", "hor_sum", "hor_max")

    def __init__(self) -> None:
        self.n = 0
        self.pos_sum = self.pos_max = self.att_sum = self.att_max = self.hor_sum = self.hor_max = 0.0

    def add(self, quad, reading) -> None:
        if reading is None:
            return
        p, e = quad.pos_m, reading.pos_m
        dh = math.hypot(e[0] - p[0], e[1] - p[1])
        d = math.hypot(dh, e[2] - p[2])
        a = attitude_error_rad(reading.quat, quad.quat)
        self.n += 1
        self.pos_sum += d
        self.hor_sum += dh
        self.att_sum += a
        self.pos_max = max(self.pos_max, d)
        self.hor_max = max(self.hor_max, dh)
        self.att_max = max(self.att_max, a)

    def summary(self) -> dict | None:
        if self.n == 0:
            return None
        n = self.n
        return {"position_m": {"mean": self.pos_sum / n, "max": self.pos_max},
                "horizontal_m": {"mean": self.hor_sum / n, "max": self.hor_max},
                "attitude_rad": {"mean": self.att_sum / n, "max": self.att_max}}
