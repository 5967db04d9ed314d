"""Quintic polynomial segments (eq. 18) and the heading of eq. 19.

p(t) = sum_{i=0..5} c_i t^i on [0, T], with position, velocity and acceleration given at both ends.
"""

from __future__ import annotations

import math

# peak speed and peak acceleration of the rest-to-rest quintic over distance D in time T:
# v_max = 15/8 D/T, a_max = 10 / sqrt(3) D/T^2
QUINTIC_PEAK_SPEED = 15.0 / 8.0
QUINTIC_PEAK_ACCEL = 10.0 / math.sqrt(3.0)


def quintic_coeffs(p0: float, v0: float, a0: float, p1: float, v1: float, a1: float,
                   T: float) -> tuple[float, float, float, float, float, float]:
    """Coefficients c0..c5 of the quintic meeting the six boundary conditions (eq. 18)."""
    if T <= 0.0:
        return (p1, 0.0, 0.0, 0.0, 0.0, 0.0)
    T2, T3, T4, T5 = T * T, T ** 3, T ** 4, T ** 5
    h = p1 - p0
    c3 = (20 * h - (8 * v1 + 12 * v0) * T - (3 * a0 - a1) * T2) / (2 * T3)
    c4 = (-30 * h + (14 * v1 + 16 * v0) * T + (3 * a0 - 2 * a1) * T2) / (2 * T4)
    c5 = (12 * h - 6 * (v1 + v0) * T - (a0 - a1) * T2) / (2 * T5)
    return (p0, v0, 0.5 * a0, c3, c4, c5)


def quintic_position(c: tuple[float, ...], t: float) -> float:
    """Position at t (Horner form): quintic_eval's first term."""
    c0, c1, c2, c3, c4, c5 = c
    return c0 + t * (c1 + t * (c2 + t * (c3 + t * (c4 + t * c5))))


def quintic_eval(c: tuple[float, ...], t: float) -> tuple[float, float, float]:
    """Position, velocity and acceleration at t (Horner form)."""
    c0, c1, c2, c3, c4, c5 = c
    p = quintic_position(c, t)
    v = c1 + t * (2 * c2 + t * (3 * c3 + t * (4 * c4 + t * 5 * c5)))
    a = 2 * c2 + t * (6 * c3 + t * (12 * c4 + t * 20 * c5))
    return p, v, a


def heading_rad(dx: float, dy: float) -> float:
    """chi = atan2(dY, dX) (eq. 19), the direction of travel in ENU (0 = east, counter-clockwise)."""
    return math.atan2(dy, dx)


def wrap_pi(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi
