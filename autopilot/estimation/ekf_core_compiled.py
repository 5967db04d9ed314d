"""ekf_core's maths compiled (numba) for the compiled EKF step (autopilot/estimation/ekf_compiled.py): the
strapdown step (`propagate_nominal`, `_exp_half`), the covariance prediction on F's few entries
(`predict_covariance`), the scalar fusion and its injection (`fuse_direct`, `inject`), the magnetic heading
innovation (`heading_innovation`, `remainder`), each in autopilot/estimation/ekf_core.py's arithmetic order, so
the compiled EKF equals the reference bit for bit (tests/test_flight_kernel_sensing.py).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from autopilot.compiled_cache import track
from autopilot.estimation import ekf_core as core

# ekf_core's scalar pieces compiled as they are (one source: the reference's own functions)
_exp_half = njit(cache=True)(core.exp_half)
_strapdown = njit(cache=True, inline="always")(core.strapdown)
_rotate_left = njit(cache=True, inline="always")(core.rotate_left)
_add_process_noise = njit(cache=True, inline="always")(core.add_process_noise)


@njit(cache=True, inline="always")
def propagate_nominal(x, gx, gy, gz, ax, ay, az, dt, g):
    """ekf_core.propagate_nominal on the array in place."""
    vx0, vy0, vz0 = x[3], x[4], x[5]
    dw, dx_, dy_, dz_ = _exp_half(0.5 * (gx - x[10]) * dt, 0.5 * (gy - x[11]) * dt, 0.5 * (gz - x[12]) * dt)
    awx, awy, awz, vx1, vy1, vz1, nw, nx, ny, nz = _strapdown(x[6], x[7], x[8], x[9], vx0, vy0, vz0, ax - x[13],
                                                              ay - x[14], az - x[15], dw, dx_, dy_, dz_, dt, g)
    x[0] = x[0] + 0.5 * (vx0 + vx1) * dt
    x[1] = x[1] + 0.5 * (vy0 + vy1) * dt
    x[2] = x[2] + 0.5 * (vz0 + vz1) * dt
    x[3], x[4], x[5] = vx1, vy1, vz1
    x[6], x[7], x[8], x[9] = nw, nx, ny, nz
    return awx, awy, awz


@njit(cache=True)
def predict_covariance(x, P, fx, fy, fz, T, q_acc, q_gyr, q_bg, q_ba, ew):
    """ekf_core.predict_covariance: P <- F P F^T + Q on F's few entries, the same sums in the same order; F P in
    the workspace (no allocation), rows 0-8 only (what (F P) F^T reads). Of (F P) F^T only the upper triangle
    of rows 0-8 is computed: below the diagonal the mirror of the upper triangle overwrites it, as in ekf_core,
    and rows 9-14 lie below the diagonal where it changes. The entries computed are ekf_core's sums, bit for
    bit."""
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    # -R T, R as ekf_core.quat_to_rot
    a00, a01, a02 = -(1 - 2 * (qy * qy + qz * qz)) * T, -(2 * (qx * qy - qw * qz)) * T, -(2 * (qx * qz + qw * qy)) * T
    a10, a11, a12 = -(2 * (qx * qy + qw * qz)) * T, -(1 - 2 * (qx * qx + qz * qz)) * T, -(2 * (qy * qz - qw * qx)) * T
    a20, a21, a22 = -(2 * (qx * qz - qw * qy)) * T, -(2 * (qy * qz + qw * qx)) * T, -(1 - 2 * (qx * qx + qy * qy)) * T
    s37, s38, s46, s48, s56, s57 = fz * T, -fy * T, -fz * T, fx * T, fy * T, -fx * T
    FP = ew[0]
    n = P.shape[0]
    for i in range(3):  # (row by row: each a contiguous loop LLVM vectorises, the same sums)
        for j in range(n):
            FP[i, j] = P[i, j] + T * P[3 + i, j]
    for j in range(n):
        FP[3, j] = P[3, j] + s37 * P[7, j] + s38 * P[8, j] + a00 * P[12, j] + a01 * P[13, j] + a02 * P[14, j]
    for j in range(n):
        FP[4, j] = P[4, j] + s46 * P[6, j] + s48 * P[8, j] + a10 * P[12, j] + a11 * P[13, j] + a12 * P[14, j]
    for j in range(n):
        FP[5, j] = P[5, j] + s56 * P[6, j] + s57 * P[7, j] + a20 * P[12, j] + a21 * P[13, j] + a22 * P[14, j]
    for j in range(n):
        FP[6, j] = P[6, j] + a00 * P[9, j] + a01 * P[10, j] + a02 * P[11, j]
    for j in range(n):
        FP[7, j] = P[7, j] + a10 * P[9, j] + a11 * P[10, j] + a12 * P[11, j]
    for j in range(n):
        FP[8, j] = P[8, j] + a20 * P[9, j] + a21 * P[10, j] + a22 * P[11, j]
    for r in range(9):  # (the upper triangle: what lies below it is the mirror's)
        for i in range(r, 3):
            P[r, i] = FP[r, i] + T * FP[r, 3 + i]
        if r <= 3:
            P[r, 3] = FP[r, 3] + s37 * FP[r, 7] + s38 * FP[r, 8] + a00 * FP[r, 12] + a01 * FP[r, 13] \
                + a02 * FP[r, 14]
        if r <= 4:
            P[r, 4] = FP[r, 4] + s46 * FP[r, 6] + s48 * FP[r, 8] + a10 * FP[r, 12] + a11 * FP[r, 13] \
                + a12 * FP[r, 14]
        if r <= 5:
            P[r, 5] = FP[r, 5] + s56 * FP[r, 6] + s57 * FP[r, 7] + a20 * FP[r, 12] + a21 * FP[r, 13] \
                + a22 * FP[r, 14]
        if r <= 6:
            P[r, 6] = FP[r, 6] + a00 * FP[r, 9] + a01 * FP[r, 10] + a02 * FP[r, 11]
        if r <= 7:
            P[r, 7] = FP[r, 7] + a10 * FP[r, 9] + a11 * FP[r, 10] + a12 * FP[r, 11]
        P[r, 8] = FP[r, 8] + a20 * FP[r, 9] + a21 * FP[r, 10] + a22 * FP[r, 11]
        for i in range(9, n):
            P[r, i] = FP[r, i]
    for a in range(1, n):  # the upper triangle mirrored (rows 9-14 of F P are P's: their upper part stands)
        for b in range(a):
            P[a, b] = P[b, a]
    _add_process_noise(P, T, q_acc, q_gyr, q_bg, q_ba)


@njit(cache=True, inline="always")
def inject(x, dx):
    """ekf_core.inject: x <- x [+] dx."""
    for i in range(6):
        x[i] += dx[i]
    for i in range(6):
        x[10 + i] += dx[9 + i]
    dw, ex, ey, ez = _exp_half(0.5 * dx[6], 0.5 * dx[7], 0.5 * dx[8])
    x[6], x[7], x[8], x[9] = _rotate_left(dw, ex, ey, ez, x[6], x[7], x[8], x[9])


@njit(cache=True, inline="always")
def fuse_direct(x, P, i, innov, r_var, gate, kr):
    """ekf_core.fuse_direct: scalar update of error-state element i; returns the test ratio. kr: row 0 P's column
    i before the update, row 1 the correction (the workspace's, no allocation). One pass, row by row. (Only the
    upper triangle, mirrored, took 2.3x as long: the full rows are contiguous and LLVM vectorises them.)"""
    s = P[i, i] + r_var
    ratio = innov * innov / (gate * gate * s)
    if ratio > 1.0:
        return ratio
    n = P.shape[0]
    for a in range(n):
        kr[0, a] = P[a, i]
    inv = 1.0 / s
    for a in range(n):
        ca = kr[0, a]
        for b in range(n):
            P[a, b] -= (ca * kr[0, b]) * inv
    for a in range(n):
        kr[1, a] = (kr[0, a] / s) * innov
    inject(x, kr[1])
    return ratio


@njit(cache=True, inline="always")
def heading_innovation(x, mx, my, mz, declination_rad):
    """ekf_core.heading_innovation."""
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    ex = (1 - 2 * (qy * qy + qz * qz)) * mx + 2 * (qx * qy - qw * qz) * my + 2 * (qx * qz + qw * qy) * mz
    ny = 2 * (qx * qy + qw * qz) * mx + (1 - 2 * (qx * qx + qz * qz)) * my + 2 * (qy * qz - qw * qx) * mz
    seen = math.atan2(ny, ex)
    expected = 0.5 * math.pi - declination_rad
    return remainder(expected - seen, 2.0 * math.pi)


@njit(cache=True, inline="always")
def remainder(x, y):
    """math.remainder (IEEE 754) for finite x and y != 0, as CPython's m_remainder computes it (exact)."""
    absx, absy = abs(x), abs(y)
    if absx <= 0.5 * absy:  # (the nearest multiple is 0, a tie to the even one too: x itself, no library call)
        return x
    m = np.fmod(absx, absy)  # (exact, as the C library's fmod)
    c = absy - m
    if m < c:
        r = m
    elif m > c:
        r = -c
    else:
        r = m - 2.0 * np.fmod(0.5 * (absx - m), absy)
    return math.copysign(1.0, x) * r


# numba's cache stamp: this file and what its kernels call or read (autopilot/compiled_cache.py)
track(globals(), core)
