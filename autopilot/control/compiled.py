"""The flight software's per-step kernels compiled with numba (`njit(cache=True)`) over plain float arrays: the
PID cascade of eq. 13 with its attitude/rate loops, integrators and anti-windup (autopilot/control/pid.py), the
mixer with PX4's sequential desaturation (autopilot/control/mixer.py), the quintic segment sample of eq. 18-19
(autopilot/guidance/segments.py, quintic.py); the battery estimate's is autopilot/battery_compiled.py.

The same arithmetic in the same order as the readable reference, which stays the definition: the world-side
driver sitl/dynamics/flight_kernel.py runs whole stretches of a headless flight through these kernels and
tests/test_flight_kernel.py holds the flights equal. Two operations are not left to numba because its versions
round differently from CPython's in the last bit: `math.hypot` (CPython computes it with its own scaled,
error-compensated sum: `hypot2` below does the same) and `x ** 2` on a float (CPython calls the C library's
`pow`; numba would multiply: `pow2` calls `math.pow` with an exponent read at run time so that it stays a
library call).

Packed arrays (built by the `pack_*` functions from the parameter table's objects, never from the world):
- PID parameters `pp` (PP_N): gains, the airframe the flight software believes in (AP_*), its limits.
- PID state `ps` (PS_N): integrators ix, iy, iz, iroll, ipitch, iyaw, then the six saturation flags.
- a guidance element `el` (EL_N): kind (EL_SEGMENT / EL_HOLD), t0, T, the three quintics, yaw blend.
This module never imports the simulator.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from autopilot.compiled_cache import track
from autopilot.control import mixer as _mixer
from autopilot.control.mixer import YAW_HEADROOM
from autopilot.guidance.segments import Hold, Segment
from autopilot.navigator import Touchdown

# PID parameters
(P_POS_P, P_POS_D, P_POS_I, P_Z_P, P_Z_D, P_Z_I, P_ATT_P, P_ATT_D, P_ATT_I, P_YAW_P, P_YAW_D, P_YAW_I, P_I_LIM,
 P_TILT, P_LIM_R, P_LIM_P, P_LIM_Y, P_MASS, P_ARM, P_KF, P_KM, P_IXX, P_IYY, P_IZZ, P_WMIN, P_WMAX, P_G, P_FMAX,
 P_TWO, P_HEADROOM, P_TAN_TILT) = range(31)
PP_N = 31  # (P_TAN_TILT: math.tan of P_TILT, the value the reference computes at each step, computed once)
PS_N = 12
EL_SEGMENT, EL_HOLD, EL_TOUCHDOWN = 0.0, 1.0, 2.0
EL_N = 27  # kind, t0, T, cx 3-8, cy 9-14, cz 15-20, T_yaw, yaw0, yaw1, hold/touchdown yaw 25, touchdown speed 26
# (the point of a hold or a touchdown in cx[0], cy[0], cz[0])


def pack_pid(ctrl) -> np.ndarray:
    """The parameters of a `PidCascade` (its gains, airframe and integrator limits) as one array."""
    g, af = ctrl.gains, ctrl.af
    return np.array([g.pos_p, g.pos_d, g.pos_i, g.z_p, g.z_d, g.z_i, g.att_p, g.att_d, g.att_i, g.yaw_p, g.yaw_d,
                     g.yaw_i, g.i_lim, g.tilt_max_rad, *ctrl.att_lim, af.mass_kg, af.arm_m, af.kf, af.km, af.ixx,
                     af.iyy, af.izz, af.w_min_radps, af.w_max_radps, af.g_mps2, af.f_max_n, 2.0, YAW_HEADROOM,
                     math.tan(g.tilt_max_rad)],
                    dtype=np.float64)


def pid_state(ctrl) -> np.ndarray:
    (a, b), (c, d), (e, f) = ctrl.sat
    return np.array([ctrl.ix, ctrl.iy, ctrl.iz, ctrl.iroll, ctrl.ipitch, ctrl.iyaw, a, b, c, d, e, f], np.float64)


def set_pid_state(ctrl, ps) -> None:
    v = ps.tolist()
    ctrl.ix, ctrl.iy, ctrl.iz, ctrl.iroll, ctrl.ipitch, ctrl.iyaw = v[:6]
    ctrl.sat = ((v[6] != 0.0, v[7] != 0.0), (v[8] != 0.0, v[9] != 0.0), (v[10] != 0.0, v[11] != 0.0))


def pack_element(el) -> np.ndarray | None:
    """A Segment or a Hold as an array (None for any other element: the compiled path does not fly it)."""
    out = np.zeros(EL_N)
    if type(el) is Segment:
        out[0], out[1], out[2] = EL_SEGMENT, el.t0, el.T
        out[3:9], out[9:15], out[15:21] = el.cx, el.cy, el.cz
        out[21], out[22], out[23] = el.T_yaw, el.yaw0, el.yaw1
        return out
    if type(el) is Hold or type(el) is Touchdown:
        out[0], out[1], out[2] = (EL_HOLD if type(el) is Hold else EL_TOUCHDOWN), el.t0, el.T
        out[3], out[9], out[15] = el.pos
        out[25] = el.yaw
        if type(el) is Touchdown:
            out[26] = el.speed
        return out
    return None


# ---------------------------------------------------------------------------------------------- elementary
@njit(cache=True, inline="always")
def wrap_pi(a):
    b = a + math.pi
    if 0.0 <= b < 2.0 * math.pi:  # (then b % 2 pi is b itself, exactly: no library call)
        return b - math.pi
    return b % (2.0 * math.pi) - math.pi


@njit(cache=True, inline="always")
def pow2(x, two):
    """CPython's `x ** 2` (the C library's pow); `two` is 2.0 read from an array (kept a library call)."""
    return math.pow(x, two)


@njit(cache=True, inline="always")
def _two_prod(x, y):
    """hi = fl(x y) and the exact error lo (Dekker's product with Veltkamp's split)."""
    hi = x * y
    c = 134217729.0
    t = c * x
    xh = t - (t - x)
    xl = x - xh
    t = c * y
    yh = t - (t - y)
    yl = y - yh
    lo = ((xh * yh - hi) + xh * yl + xl * yh) + xl * yl
    return hi, lo


@njit(cache=True, inline="always")
def hypot2(x, y):
    """math.hypot(x, y) as CPython computes it (scaled, lossless squares and sums, one correction)."""
    ax, ay = abs(x), abs(y)
    mx = ay if ay > ax else ax
    if math.isinf(mx):
        return mx
    if math.isnan(x) or math.isnan(y):
        return math.nan
    if mx == 0.0:
        return mx
    e = math.frexp(mx)[1]
    if e < -1023:  # deep in the subnormals (never at flight magnitudes): the library's
        return math.hypot(x, y)
    scale = math.ldexp(1.0, -e)
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for v in (ax, ay):
        v = v * scale
        hi, lo = _two_prod(v, v)
        s = csum + hi
        z = s - csum
        slo = hi - z
        csum = s
        frac1 += lo
        frac2 += slo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = _two_prod(-h, h)
    s = csum + hi
    z = s - csum
    slo = hi - z
    csum = s
    frac1 += lo
    frac2 += slo
    v = csum - 1.0 + (frac1 + frac2)
    h += v / (2.0 * h)
    return h / scale


@njit(cache=True, inline="always")
def _clamp(v, lim):
    return lim if v > lim else (-lim if v < -lim else v)


@njit(cache=True, inline="always")
def quat_to_euler(qw, qx, qy, qz, out, o):
    """sitl.dynamics.quadrotor.quat_to_euler into out[o:o+3] (the reading's and the sample's Euler angles)."""
    out[o] = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
    s = 2.0 * (qw * qy - qz * qx)
    out[o + 1] = math.asin(1.0 if s > 1.0 else (-1.0 if s < -1.0 else s))
    out[o + 2] = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


@njit(cache=True, inline="always")
def to_geodetic(g, three, e, n, u, out, o):
    """LocalFrame.to_geodetic (g: LocalFrame.geodetic_params()) into out[o:o+3]: lat, lon (deg), alt AMSL."""
    x = g[0] + g[3] * e + g[4] * n + g[5] * u
    y = g[1] + g[6] * e + g[7] * n + g[8] * u
    z = g[2] + g[9] * e + g[10] * n + g[11] * u
    a, b, ep2, e2 = g[12], g[13], g[14], g[15]
    p = hypot2(x, y)
    th = math.atan2(z * a, p * b)
    st, ct = math.sin(th), math.cos(th)
    lat = math.atan2(z + ep2 * b * math.pow(st, three), p - e2 * a * math.pow(ct, three))
    sl = math.sin(lat)
    nrad = a / math.sqrt(1.0 - e2 * sl * sl)
    out[o] = _degrees(lat)
    out[o + 1] = _degrees(math.atan2(y, x))
    out[o + 2] = p / math.cos(lat) - nrad


@njit(cache=True, inline="always")
def _degrees(x):
    return x * (180.0 / math.pi)  # CPython's math.degrees


# ---------------------------------------------------------------------------------------------- guidance
@njit(cache=True, inline="always")
def _quintic(el, o, tau, ref, r):
    c0, c1, c2, c3, c4, c5 = el[o], el[o + 1], el[o + 2], el[o + 3], el[o + 4], el[o + 5]
    ref[r] = c0 + tau * (c1 + tau * (c2 + tau * (c3 + tau * (c4 + tau * c5))))
    ref[r + 3] = c1 + tau * (2 * c2 + tau * (3 * c3 + tau * (4 * c4 + tau * 5 * c5)))
    ref[r + 6] = 2 * c2 + tau * (6 * c3 + tau * (12 * c4 + tau * 20 * c5))


@njit(cache=True, inline="always")
def element_sample(el, t, two, ref):
    """Segment.sample / Hold.sample at t into ref: pos 0-2, vel 3-5, acc 6-8, yaw 9, yaw rate 10."""
    if el[0] == EL_HOLD:
        ref[0], ref[1], ref[2] = el[3], el[9], el[15]
        for i in range(3, 9):
            ref[i] = 0.0
        ref[9], ref[10] = el[25], 0.0
        return
    if el[0] == EL_TOUCHDOWN:  # navigator.Touchdown.sample
        speed = el[26]
        dz = -speed * (t - el[1])
        dz = dz if dz > -1.0 else -1.0
        ref[0], ref[1], ref[2] = el[3], el[9], el[15] + dz
        ref[3], ref[4], ref[5] = 0.0, 0.0, (-speed if dz > -1 else 0.0)
        for i in range(6, 9):
            ref[i] = 0.0
        ref[9], ref[10] = el[25], 0.0
        return
    t0, T = el[1], el[2]
    tau = t - t0
    tau = 0.0 if tau < 0.0 else (T if tau > T else tau)
    _quintic(el, 3, tau, ref, 0)
    _quintic(el, 9, tau, ref, 1)
    _quintic(el, 15, tau, ref, 2)
    t_yaw, yaw0, yaw1 = el[21], el[22], el[23]
    ty = t - t0
    if t_yaw <= 0.0 or ty >= t_yaw:
        yaw, yaw_rate = yaw1, 0.0
    else:
        ty = max(ty, 0.0)
        s = ty / t_yaw
        blend = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
        dblend = 30.0 * s * s * pow2(1.0 - s, two) / t_yaw
        yaw = yaw0 + (yaw1 - yaw0) * blend
        yaw_rate = (yaw1 - yaw0) * dblend
    ref[9], ref[10] = wrap_pi(yaw), yaw_rate


# ---------------------------------------------------------------------------------------------- mixer
@njit(cache=True, inline="always")
def _desat_gain(v0, v1, v2, v3, f, fmin, fmax):
    k_min = 0.0
    k_max = 0.0
    for i in range(4):
        v = v0 if i == 0 else (v1 if i == 1 else (v2 if i == 2 else v3))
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


@njit(cache=True, inline="always")
def _desaturate(f, v0, v1, v2, v3, fmin, fmax, reduce_only):
    k = _desat_gain(v0, v1, v2, v3, f, fmin, fmax)
    if reduce_only and k > 0.0:
        return
    f[0] += k * v0
    f[1] += k * v1
    f[2] += k * v2
    f[3] += k * v3
    k = 0.5 * _desat_gain(v0, v1, v2, v3, f, fmin, fmax)
    f[0] += k * v0
    f[1] += k * v1
    f[2] += k * v2
    f[3] += k * v3


@njit(cache=True, inline="always")
def _max4(a, b, c, d):
    m = a
    if b > m:
        m = b
    if c > m:
        m = c
    if d > m:
        m = d
    return m


@njit(cache=True, inline="always")
def _min4(a, b, c, d):
    m = a
    if b < m:
        m = b
    if c < m:
        m = c
    if d < m:
        m = d
    return m


@njit(cache=True, inline="always")
def mix(pp, u1, u2, u3, u4, f, out):
    """mixer.mix: rotor speed commands into out[0:4] and the U actually produced into out[4:8]; f: 4 scratch."""
    fmax = pp[P_FMAX]
    kf, km, L, wmin = pp[P_KF], pp[P_KM], pp[P_ARM], pp[P_WMIN]
    fmin = kf * wmin * wmin
    a = u2 / L
    b = u3 / L
    c = u4 * kf / km
    r0, r1, r2, r3 = (a - b) * 0.25, (-a - b) * 0.25, (-a + b) * 0.25, (a + b) * 0.25
    rmax, rmin = _max4(r0, r1, r2, r3), _min4(r0, r1, r2, r3)
    span = rmax - rmin
    room = fmax - fmin
    if span > room:
        k = room / span
        r0, r1, r2, r3 = r0 * k, r1 * k, r2 * k, r3 * k
        rmax, rmin = rmax * k, rmin * k
    coll = u1 * 0.25
    lo, hi = fmin - rmin, fmax - rmax
    coll = lo if coll < lo else (hi if coll > hi else coll)
    c4 = c * 0.25
    f[0], f[1], f[2], f[3] = coll + r0 + c4, coll + r1 - c4, coll + r2 + c4, coll + r3 - c4
    if _min4(f[0], f[1], f[2], f[3]) < fmin or _max4(f[0], f[1], f[2], f[3]) > fmax:
        _desaturate(f, 1.0, -1.0, 1.0, -1.0, fmin, fmax + pp[P_HEADROOM] * room, False)
        _desaturate(f, 1.0, 1.0, 1.0, 1.0, fmin, fmax, True)
        for i in range(4):
            fi = f[i]
            f[i] = fmin if fi < fmin else (fmax if fi > fmax else fi)
    inv_kf = 1.0 / kf
    for i in range(4):
        out[i] = math.sqrt(f[i] * inv_kf) if f[i] > 0.0 else 0.0
    km_kf = km / kf
    out[4] = f[0] + f[1] + f[2] + f[3]
    out[5] = (f[0] - f[1] - f[2] + f[3]) * L
    out[6] = (-f[0] - f[1] + f[2] + f[3]) * L
    out[7] = (f[0] - f[1] + f[2] - f[3]) * km_kf


# ---------------------------------------------------------------------------------------------- PID cascade
@njit(cache=True, inline="always")
def _integrate(i, de, lim, sat_pos, sat_neg):
    if (de > 0.0 and sat_pos != 0.0) or (de < 0.0 and sat_neg != 0.0):
        return i
    return _clamp(i + de, lim)


@njit(cache=True, inline="always")
def _short(asked, given, at_pos, at_neg, ps, o):
    d = asked - given
    tol = 1e-9 + 1e-6 * abs(asked)
    ps[o] = 1.0 if (at_pos != 0.0 or d > tol) else 0.0
    ps[o + 1] = 1.0 if (at_neg != 0.0 or d < -tol) else 0.0


@njit(cache=True, inline="always")
def pid_update(pp, ps, rd, ref, dt, on_ground, f, out):
    """PidCascade.update for the reading rd (pos 0-2, vel 3-5, quat 6-9, euler 10-12, omega 13-15) and the
    reference ref (element_sample's layout). out: rotor commands 0-3, U 4-7, attitude setpoints 8-10, the
    tilt-limited acceleration command 11-13 (the log's a_cmd). ps (the integrators, the saturation flags) is
    updated in place."""
    ax, ay, az = pid_acceleration(pp, ps, rd, ref, dt, on_ground)
    pid_from_acceleration(pp, ps, rd, ref, ax, ay, az, ref[10], dt, on_ground, f, out)


@njit(cache=True, inline="always")
def pid_acceleration(pp, ps, rd, ref, dt, on_ground):
    """PidCascade.acceleration_command: the outer loop's commanded acceleration (integrators in ps)."""
    ex, ey, ez = ref[0] - rd[0], ref[1] - rd[1], ref[2] - rd[2]
    if not on_ground:
        lim = pp[P_I_LIM]
        if pp[P_POS_I] > 0.0:
            ps[0] = _clamp(ps[0] + ex * dt, lim / pp[P_POS_I])
            ps[1] = _clamp(ps[1] + ey * dt, lim / pp[P_POS_I])
        if pp[P_Z_I] > 0.0:
            ps[2] = _clamp(ps[2] + ez * dt, lim / pp[P_Z_I])
    ax = ref[6] + pp[P_POS_P] * ex + pp[P_POS_D] * (ref[3] - rd[3]) + pp[P_POS_I] * ps[0]
    ay = ref[7] + pp[P_POS_P] * ey + pp[P_POS_D] * (ref[4] - rd[4]) + pp[P_POS_I] * ps[1]
    az = ref[8] + pp[P_Z_P] * ez + pp[P_Z_D] * (ref[5] - rd[5]) + pp[P_Z_I] * ps[2]
    return ax, ay, az


@njit(cache=True, inline="always")
def pid_from_acceleration(pp, ps, rd, ref, ax, ay, az, yaw_rate, dt, on_ground, f, out):
    """PidCascade.from_acceleration for a commanded acceleration and the yaw-rate setpoint (out as pid_update)."""
    grav = pp[P_G]
    azg = az + grav
    if azg < 0.1 * grav:
        azg = 0.1 * grav
    axy = hypot2(ax, ay)
    axy_max = azg * pp[P_TAN_TILT]
    if axy > axy_max:
        k = axy_max / axy
        ax, ay = ax * k, ay * k
    yaw_d = ref[9]
    yaw_now = rd[12]
    cy, sy = math.cos(yaw_now), math.sin(yaw_now)
    a_fwd = ax * cy + ay * sy
    a_left = -ax * sy + ay * cy
    norm = math.sqrt(ax * ax + ay * ay + azg * azg)
    roll_d = math.asin(_clamp(-a_left / norm, 1.0))
    pitch_d = math.atan2(a_fwd, azg)
    qw, qx, qy, qz = rd[6], rd[7], rd[8], rd[9]
    b3x = 2.0 * (qx * qz + qw * qy)
    b3y = 2.0 * (qy * qz - qw * qx)
    b3z = 1.0 - 2.0 * (qx * qx + qy * qy)
    proj = ax * b3x + ay * b3y + azg * b3z
    if proj < 0.3 * norm:
        proj = 0.3 * norm
    u1 = pp[P_MASS] * proj
    roll, pitch, yaw = rd[10], rd[11], rd[12]
    wx, wy, wz = rd[13], rd[14], rd[15]
    e_r, e_p, e_y = roll_d - roll, pitch_d - pitch, wrap_pi(yaw_d - yaw)
    if not on_ground:
        if pp[P_ATT_I] > 0.0:
            ps[3] = _integrate(ps[3], e_r * dt, pp[P_LIM_R], ps[6], ps[7])
            ps[4] = _integrate(ps[4], e_p * dt, pp[P_LIM_P], ps[8], ps[9])
        if pp[P_YAW_I] > 0.0:
            ps[5] = _integrate(ps[5], e_y * dt, pp[P_LIM_Y], ps[10], ps[11])
    ixx, iyy, izz = pp[P_IXX], pp[P_IYY], pp[P_IZZ]
    u2 = ixx * (pp[P_ATT_P] * e_r + pp[P_ATT_I] * ps[3] - pp[P_ATT_D] * wx) - wy * wz * (iyy - izz)
    u3 = iyy * (pp[P_ATT_P] * e_p + pp[P_ATT_I] * ps[4] - pp[P_ATT_D] * wy) - wx * wz * (izz - ixx)
    u4 = izz * (pp[P_YAW_P] * e_y + pp[P_YAW_I] * ps[5] + pp[P_YAW_D] * (yaw_rate - wz))
    mix(pp, u1, u2, u3, u4, f, out)
    # mixer.saturation, then the flags the next step's integrators read
    hi, lo = pp[P_WMAX] * (1.0 - 1e-9), pp[P_WMIN] * (1.0 + 1e-9) + 1e-9
    sr0 = sr1 = sp0 = sp1 = sy0 = sy1 = 0.0
    for i in range(4):
        w = out[i]
        d = 1.0 if w >= hi else (-1.0 if w <= lo else 0.0)
        if d == 0.0:
            continue
        rs = 1.0 if (i == 0 or i == 3) else -1.0
        pz = 1.0 if (i == 2 or i == 3) else -1.0
        ys = 1.0 if (i == 0 or i == 2) else -1.0
        if rs * d > 0.0:
            sr0 = 1.0
        else:
            sr1 = 1.0
        if pz * d > 0.0:
            sp0 = 1.0
        else:
            sp1 = 1.0
        if ys * d > 0.0:
            sy0 = 1.0
        else:
            sy1 = 1.0
    _short(u2, out[5], sr0, sr1, ps, 6)
    _short(u3, out[6], sp0, sp1, ps, 8)
    _short(u4, out[7], sy0, sy1, ps, 10)
    out[8], out[9], out[10] = roll_d, pitch_d, yaw_d
    out[11], out[12], out[13] = ax, ay, az


# numba's cache stamp: this file and what its kernels call or read (autopilot/compiled_cache.py)
track(globals(), _mixer)
