"""Inverse of eq. 1: motion modes U -> rotor forces -> rotor speeds, with saturation that keeps attitude first.

Forces from U (the rows of eq. 1's matrix are orthogonal, so its inverse is its transpose / 4), with
a = U2/L, b = U3/L, c = U4 k_f/k_m:
  F1 = (U1 + a - b + c)/4,  F2 = (U1 - a - b - c)/4,  F3 = (U1 - a + b + c)/4,  F4 = (U1 + a + b - c)/4.
Saturation, in order of priority, as PX4's sequential desaturation (control_allocator
ControlAllocationSequentialDesaturation, MC_AIRMODE 1 "roll/pitch"): the roll/pitch differential is kept (scaled
down only if its span alone exceeds the rotor range) and the collective shifted to fit it; then yaw is added
and desaturated along its own column, with the rotors allowed 15 % of their range above the maximum (PX4's
mixYaw: some yaw response at full thrust), and finally the collective is reduced, never raised, to bring them
back under the maximum. So yaw gives way first, then thrust, and roll/pitch last.
`saturation` reports, per axis, the directions in which more torque would push a rotor further past its limit
(PX4's saturation status), for the controllers' anti-windup.
"""

from __future__ import annotations

import math

from autopilot.control.base import Airframe

# sign of each rotor's force in U2 (roll), U3 (pitch), U4 (yaw): the rows of eq. 1's matrix
ROLL_SIGN = (1.0, -1.0, -1.0, 1.0)
PITCH_SIGN = (-1.0, -1.0, 1.0, 1.0)
YAW_SIGN = (1.0, -1.0, 1.0, -1.0)
THRUST_SIGN = (1.0, 1.0, 1.0, 1.0)
YAW_HEADROOM = 0.15  # PX4 mixYaw: yaw may push a rotor 15 % of the range past its maximum, then thrust gives way


def _desat_gain(vec, f, fmin: float, fmax: float) -> float:
    """PX4's computeDesaturationGain: the shift along `vec` that brings the rotors back into [fmin, fmax]
    as far as one direction allows (k_min + k_max over the saturated rotors)."""
    k_min = k_max = 0.0
    for i in range(4):
        v = vec[i]
        if abs(v) < 1e-12:
            continue
        fi = f[i]
        if fi < fmin:
            k = (fmin - fi) / v
        elif fi > fmax:
            k = (fmax - fi) / v
        else:
            continue
        k_min = k if k < k_min else k_min
        k_max = k if k > k_max else k_max
    return k_min + k_max


def _desaturate(f: list, vec, fmin: float, fmax: float, reduce_only: bool = False) -> None:
    """PX4's desaturateActuators: shift along `vec` by the gain, then by half the remaining gain."""
    k = _desat_gain(vec, f, fmin, fmax)
    if reduce_only and k > 0.0:
        return
    for i in range(4):
        f[i] += k * vec[i]
    k = 0.5 * _desat_gain(vec, f, fmin, fmax)
    for i in range(4):
        f[i] += k * vec[i]


def mix(u1: float, u2: float, u3: float, u4: float, af: Airframe
        ) -> tuple[tuple[float, float, float, float], tuple[float, float, float, float]]:
    """Return (rotor speed commands rad/s, U actually produced) for the requested U."""
    fmax = af.f_max_n
    fmin = af.kf * af.w_min_radps * af.w_min_radps
    a = u2 / af.arm_m
    b = u3 / af.arm_m
    c = u4 * af.kf / af.km
    # roll/pitch differential per rotor
    r = ((a - b) * 0.25, (-a - b) * 0.25, (-a + b) * 0.25, (a + b) * 0.25)
    rmax, rmin = max(r), min(r)
    span = rmax - rmin
    room = fmax - fmin
    if span > room:
        k = room / span
        r = (r[0] * k, r[1] * k, r[2] * k, r[3] * k)
        rmax, rmin = rmax * k, rmin * k
    coll = u1 * 0.25
    lo, hi = fmin - rmin, fmax - rmax
    coll = lo if coll < lo else (hi if coll > hi else coll)
    # yaw, as PX4's mixYaw: added, desaturated along the yaw column with 15 % headroom above the maximum,
    # then the collective is reduced (never raised) to bring the rotors back under it
    c4 = c * 0.25
    f = [coll + r[0] + c4, coll + r[1] - c4, coll + r[2] + c4, coll + r[3] - c4]
    if min(f) < fmin or max(f) > fmax:  # (inside the range both steps shift by zero: skip them)
        _desaturate(f, YAW_SIGN, fmin, fmax + YAW_HEADROOM * room)
        _desaturate(f, THRUST_SIGN, fmin, fmax, reduce_only=True)
        f = [fmin if fi < fmin else (fmax if fi > fmax else fi) for fi in f]
    inv_kf = 1.0 / af.kf
    w = tuple(math.sqrt(fi * inv_kf) if fi > 0.0 else 0.0 for fi in f)
    L = af.arm_m
    km_kf = af.km / af.kf
    u_out = (f[0] + f[1] + f[2] + f[3], (f[0] - f[1] - f[2] + f[3]) * L, (-f[0] - f[1] + f[2] + f[3]) * L,
             (f[0] - f[1] + f[2] - f[3]) * km_kf)
    return (w[0], w[1], w[2], w[3]), u_out




def saturation(rotor_cmd_radps, af: Airframe) -> tuple[tuple[bool, bool], tuple[bool, bool], tuple[bool, bool]]:
    """((roll+, roll-), (pitch+, pitch-), (yaw+, yaw-)): True where asking for more torque in that direction
    would drive a rotor that is at its upper (or lower) command limit further out of range."""
    hi, lo = af.w_max_radps * (1.0 - 1e-9), af.w_min_radps * (1.0 + 1e-9) + 1e-9
    flags = [[False, False], [False, False], [False, False]]
    for i, w in enumerate(rotor_cmd_radps):
        d = 1.0 if w >= hi else (-1.0 if w <= lo else 0.0)  # +1: at the top, -1: at the bottom
        if d == 0.0:
            continue
        for axis, signs in enumerate((ROLL_SIGN, PITCH_SIGN, YAW_SIGN)):
            flags[axis][0 if signs[i] * d > 0.0 else 1] = True
    return (flags[0][0], flags[0][1]), (flags[1][0], flags[1][1]), (flags[2][0], flags[2][1])
