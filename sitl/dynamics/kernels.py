"""The quadrotor step (eq. 1-5) compiled with numba over plain arrays: the same arithmetic, in the same order,
as the readable reference `sitl/dynamics/quadrotor.py` (tests/test_compiled_core.py holds the two equal).

State vector s (17): pos 0-2, vel 3-5, quat 6-9 (w, x, y, z), omega 10-12, rotor speeds 13-16.
Auxiliary vector a (11): wind load Phi 0-2 (eq. 4), specific force in the body frame 3-5, U 6-9 (eq. 1),
on_ground 10 (1.0 / 0.0).
Parameter vector p (20): mass, arm, kf, km, ixx, iyy, izz, jr, mu_x, mu_y, mu_z, motor_tau, w_min, w_max, g,
motor-lag factor (1 - exp(-dt / tau), for the dt it was computed for), per-motor thrust factors 16-19
(injected motor faults, sitl/faults.py; 1 = healthy).

Compiled once and cached on disk (numba `cache=True`, in __pycache__ next to this file, or NUMBA_CACHE_DIR when
that directory is read-only).
"""

from __future__ import annotations

import math

from numba import njit

from autopilot.compiled_cache import track

N_STATE, N_AUX, N_PARAM = 17, 11, 20
EULER, RK4 = 0, 1


@njit(cache=True, inline="always")
def _deriv(p, vx_, vy_, vz_, qw, qx, qy, qz, wx, wy, wz, u0, u1, u2, u3, omega_r, windx, windy, windz):
    """eq. 2-5: a 13-tuple, [0:3] acceleration, [3:7] quaternion rate, [7:10] body angular acceleration,
    [10:13] Phi (a tuple, not an array: no allocation per step)."""
    r13 = 2.0 * (qx * qz + qw * qy)
    r23 = 2.0 * (qy * qz - qw * qx)
    r33 = 1.0 - 2.0 * (qx * qx + qy * qy)
    vx, vy, vz = vx_ - windx, vy_ - windy, vz_ - windz
    fx = p[8] * vx * abs(vx)
    fy = p[9] * vy * abs(vy)
    fz = p[10] * vz * abs(vz)
    inv_m = 1.0 / p[0]
    a_t = u0 * inv_m
    ixx, iyy, izz = p[4], p[5], p[6]
    jr_or = p[7] * omega_r
    return (a_t * r13 - fx * inv_m,
            a_t * r23 - fy * inv_m,
            a_t * r33 - p[14] - fz * inv_m,
            0.5 * (-qx * wx - qy * wy - qz * wz),
            0.5 * (qw * wx + qy * wz - qz * wy),
            0.5 * (qw * wy + qz * wx - qx * wz),
            0.5 * (qw * wz + qx * wy - qy * wx),
            (u1 + wy * wz * (iyy - izz) - jr_or * wy) / ixx,
            (u2 + wx * wz * (izz - ixx) + jr_or * wx) / iyy,
            (u3 + wx * wy * (ixx - iyy)) / izz,
            fx, fy, fz)


@njit(cache=True, inline="always")
def _clip(c, lo, hi):
    return lo if c < lo else (hi if c > hi else c)


@njit(cache=True, inline="always")
def level_at_yaw(qw, qx, qy, qz):
    """The touchdown's attitude: level at q's yaw, euler_to_quat(0, 0, yaw) as the reference computes it
    (cr = cp = 1, sr = sp = 0)."""
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    cy, sy = math.cos(yaw * 0.5), math.sin(yaw * 0.5)
    return (1.0 * 1.0 * cy + 0.0 * 0.0 * sy, 0.0 * 1.0 * cy - 1.0 * 0.0 * sy, 1.0 * 0.0 * cy + 0.0 * 1.0 * sy,
            1.0 * 1.0 * sy - 0.0 * 0.0 * cy)


@njit(cache=True, inline="always")  # (inlined: no reference counting of its arrays per step)
def quad_step(s, a, p, dt, c0, c1, c2, c3, windx, windy, windz, integrator):
    """One step of `Quadrotor.step` in place on (s, a)."""
    lo, hi, k = p[12], p[13], p[15]
    c0, c1, c2, c3 = _clip(c0, lo, hi), _clip(c1, lo, hi), _clip(c2, lo, hi), _clip(c3, lo, hi)
    w0 = s[13] + k * (c0 - s[13])
    w1 = s[14] + k * (c1 - s[14])
    w2 = s[15] + k * (c2 - s[15])
    w3 = s[16] + k * (c3 - s[16])
    s[13], s[14], s[15], s[16] = w0, w1, w2, w3
    w1s, w2s, w3s, w4s = w0 * w0 * p[16], w1 * w1 * p[17], w2 * w2 * p[18], w3 * w3 * p[19]
    kf, km, L = p[2], p[3], p[1]
    u0 = kf * (w1s + w2s + w3s + w4s)
    u1 = kf * L * (w1s - w2s - w3s + w4s)
    u2 = kf * L * (-w1s - w2s + w3s + w4s)
    u3 = km * (w1s - w2s + w3s - w4s)
    a[6], a[7], a[8], a[9] = u0, u1, u2, u3
    omega_r = w0 - w1 + w2 - w3
    g = p[14]
    if a[10] != 0.0:
        if u0 <= p[0] * g:
            for i in range(3, 6):
                s[i] = 0.0
            for i in range(10, 13):
                s[i] = 0.0
            a[0], a[1], a[2] = 0.0, 0.0, 0.0
            a[3], a[4], a[5] = 0.0, 0.0, g
            return
        a[10] = 0.0
    px, py, pz, vx, vy, vz = s[0], s[1], s[2], s[3], s[4], s[5]
    qw, qx, qy, qz, ox, oy, oz = s[6], s[7], s[8], s[9], s[10], s[11], s[12]
    if integrator == EULER:
        d = _deriv(p, vx, vy, vz, qw, qx, qy, qz, ox, oy, oz, u0, u1, u2, u3, omega_r, windx, windy, windz)
        accx, accy, accz = d[0], d[1], d[2]
        fx, fy, fz = d[10], d[11], d[12]
        px, py, pz = px + dt * vx, py + dt * vy, pz + dt * vz
        vx, vy, vz = vx + dt * d[0], vy + dt * d[1], vz + dt * d[2]
        qw, qx, qy, qz = qw + dt * d[3], qx + dt * d[4], qy + dt * d[5], qz + dt * d[6]
        ox, oy, oz = ox + dt * d[7], oy + dt * d[8], oz + dt * d[9]
    else:
        h = dt
        k1 = _deriv(p, vx, vy, vz, qw, qx, qy, qz, ox, oy, oz, u0, u1, u2, u3, omega_r, windx, windy, windz)
        h2 = h / 2
        v2x, v2y, v2z = vx + h2 * k1[0], vy + h2 * k1[1], vz + h2 * k1[2]
        k2 = _deriv(p, v2x, v2y, v2z, qw + h2 * k1[3], qx + h2 * k1[4], qy + h2 * k1[5], qz + h2 * k1[6],
                    ox + h2 * k1[7], oy + h2 * k1[8], oz + h2 * k1[9], u0, u1, u2, u3, omega_r, windx, windy, windz)
        v3x, v3y, v3z = vx + h2 * k2[0], vy + h2 * k2[1], vz + h2 * k2[2]
        k3 = _deriv(p, v3x, v3y, v3z, qw + h2 * k2[3], qx + h2 * k2[4], qy + h2 * k2[5], qz + h2 * k2[6],
                    ox + h2 * k2[7], oy + h2 * k2[8], oz + h2 * k2[9], u0, u1, u2, u3, omega_r, windx, windy, windz)
        v4x, v4y, v4z = vx + h * k3[0], vy + h * k3[1], vz + h * k3[2]
        k4 = _deriv(p, v4x, v4y, v4z, qw + h * k3[3], qx + h * k3[4], qy + h * k3[5], qz + h * k3[6],
                    ox + h * k3[7], oy + h * k3[8], oz + h * k3[9], u0, u1, u2, u3, omega_r, windx, windy, windz)
        c = h / 6.0
        px = px + c * (vx + 2 * v2x + 2 * v3x + v4x)
        py = py + c * (vy + 2 * v2y + 2 * v3y + v4y)
        pz = pz + c * (vz + 2 * v2z + 2 * v3z + v4z)
        vx = vx + c * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        vy = vy + c * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        vz = vz + c * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
        qw = qw + c * (k1[3] + 2 * k2[3] + 2 * k3[3] + k4[3])
        qx = qx + c * (k1[4] + 2 * k2[4] + 2 * k3[4] + k4[4])
        qy = qy + c * (k1[5] + 2 * k2[5] + 2 * k3[5] + k4[5])
        qz = qz + c * (k1[6] + 2 * k2[6] + 2 * k3[6] + k4[6])
        ox = ox + c * (k1[7] + 2 * k2[7] + 2 * k3[7] + k4[7])
        oy = oy + c * (k1[8] + 2 * k2[8] + 2 * k3[8] + k4[8])
        oz = oz + c * (k1[9] + 2 * k2[9] + 2 * k3[9] + k4[9])
        accx, accy, accz = k1[0], k1[1], k1[2]
        fx, fy, fz = k1[10], k1[11], k1[12]
    n = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    qw, qx, qy, qz = qw * n, qx * n, qy * n, qz * n
    if pz <= 0.0 and vz <= 0.0:
        pz = 0.0
        vx, vy, vz = 0.0, 0.0, 0.0
        ox, oy, oz = 0.0, 0.0, 0.0
        qw, qx, qy, qz = level_at_yaw(qw, qx, qy, qz)
        a[10] = 1.0
    s[0], s[1], s[2], s[3], s[4], s[5] = px, py, pz, vx, vy, vz
    s[6], s[7], s[8], s[9], s[10], s[11], s[12] = qw, qx, qy, qz, ox, oy, oz
    a[0], a[1], a[2] = fx, fy, fz
    ax, ay, az = accx, accy, accz + g
    a[3] = (1 - 2 * (qy * qy + qz * qz)) * ax + 2 * (qx * qy + qw * qz) * ay + 2 * (qx * qz - qw * qy) * az
    a[4] = 2 * (qx * qy - qw * qz) * ax + (1 - 2 * (qx * qx + qz * qz)) * ay + 2 * (qy * qz + qw * qx) * az
    a[5] = 2 * (qx * qz + qw * qy) * ax + 2 * (qy * qz - qw * qx) * ay + (1 - 2 * (qx * qx + qy * qy)) * az


@njit(cache=True)
def quad_run(s, a, p, dt, c0, c1, c2, c3, windx, windy, windz, integrator, n):
    """n steps with the same rotor commands and wind (the zero-order hold between control steps)."""
    for _ in range(n):
        quad_step(s, a, p, dt, c0, c1, c2, c3, windx, windy, windz, integrator)


@njit(cache=True)
def quad_period(s, a, p, dt, c0, c1, c2, c3, winds, m, integrator, grounded):
    """One control period in one call: m steps of `quad_step` with the same rotor commands (the zero-order
    hold), step j in the wind winds[j] (m x 3); grounded[j] = the on-ground flag after step j."""
    for j in range(m):
        quad_step(s, a, p, dt, c0, c1, c2, c3, winds[j, 0], winds[j, 1], winds[j, 2], integrator)
        grounded[j] = a[10]


# numba's cache stamp: this file and what its kernels call or read (autopilot/compiled_cache.py)
track(globals())
