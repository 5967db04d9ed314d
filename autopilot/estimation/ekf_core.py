"""Error-state EKF core: plain numpy arrays in, arrays out, no objects (so numba can compile it later).

Nominal state x (16): p (0:3, ENU m), v (3:6, ENU m/s), q (6:10, w x y z, body FLU -> world ENU),
b_g (10:13, rad/s), b_a (13:16, m/s^2). Error state dx (15): dp, dv, dtheta (world-frame attitude error,
q_true = exp(dtheta) (x) q), db_g, db_a; covariance P (15 x 15).

- `propagate_nominal` integrates one IMU sample (strapdown: q <- q (x) exp((w_m - b_g) dt),
  v <- v + (R (a_m - b_a) + g) dt, p <- p + v dt), at IMU rate.
- `predict_covariance` advances P over an accumulated interval T with the linearised error dynamics
  dp' = dv, dv' = -[R a]x dtheta - R db_a, dtheta' = -R db_g, biases random walks; P <- F P F^T + Q with
  F = I + A T (the product written out on F's few entries). PX4's EKF2 does the same at its 100 Hz filter
  rate.
- `fuse_direct` is a sequential scalar update for a measurement of one error-state element (GPS position
  and velocity, baro height, heading: all are direct here): innovation gate on the test ratio
  r^2 / (gate^2 S), PX4's definition, and the correction injected into x at once (error reset to zero).
"""

from __future__ import annotations

import math

import numpy as np

N_X = 16
N_DX = 15
_LOWER = np.tril_indices(N_DX, -1)  # the strictly lower triangle's indices (predict_covariance's mirror)


def new_state() -> tuple[np.ndarray, np.ndarray]:
    x = np.zeros(N_X)
    x[6] = 1.0
    return x, np.zeros((N_DX, N_DX))


def quat_to_rot(x: np.ndarray) -> np.ndarray:
    w, qx, qy, qz = x[6], x[7], x[8], x[9]
    return np.array((
        (1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - w * qz), 2 * (qx * qz + w * qy)),
        (2 * (qx * qy + w * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - w * qx)),
        (2 * (qx * qz - w * qy), 2 * (qy * qz + w * qx), 1 - 2 * (qx * qx + qy * qy)),
    ))


# below this squared half-angle (|h| < 0.01 rad: an IMU step turns ~0.001-0.005) exp_half sums the series
SMALL_H2 = 1e-4
C2, C4, C6 = 1.0 / 2.0, 1.0 / 24.0, 1.0 / 720.0  # cos h = 1 - h^2/2! + h^4/4! - h^6/6! + O(h^8)
S2, S4, S6 = 1.0 / 6.0, 1.0 / 120.0, 1.0 / 5040.0  # sin h / h = 1 - h^2/3! + h^4/5! - h^6/7! + O(h^8)


def exp_half(hx: float, hy: float, hz: float) -> tuple[float, float, float, float]:
    """The unit quaternion exp(h) = (cos |h|, h sin|h| / |h|) of a half rotation vector h. Below SMALL_H2 in
    |h|^2 from the Taylor series of cos and sin(h)/h in h^2, three terms each (Horner): the first term left out
    is below h^8 / 8! < 3e-21, far under a double's rounding at 1, so the result is as exact as the library's
    sin and cos, without a square root, sine or cosine at every IMU step (the compiled EKF compiles this very
    function: ekf_core_compiled)."""
    h2 = hx * hx + hy * hy + hz * hz
    if h2 < SMALL_H2:
        c = 1.0 - h2 * (C2 - h2 * (C4 - h2 * C6))
        s = 1.0 - h2 * (S2 - h2 * (S4 - h2 * S6))
        return c, hx * s, hy * s, hz * s
    ang = math.sqrt(h2)
    s = math.sin(ang) / ang
    return math.cos(ang), hx * s, hy * s, hz * s


def strapdown(qw: float, qx: float, qy: float, qz: float, vx0: float, vy0: float, vz0: float, fx: float,
              fy: float, fz: float, dw: float, dx: float, dy: float, dz: float, dt: float, g: float) -> tuple:
    """The strapdown step's arithmetic on scalars: the bias-corrected specific force f rotated with the attitude
    q at the start of the step (world frame), the velocity after dt, the attitude q (x) d normalised (d =
    exp_half(w dt / 2)). Returns (awx, awy, awz, vx1, vy1, vz1, nw, nx, ny, nz). Plain floats only, so that
    the compiled EKF compiles this very function (ekf_core_compiled)."""
    awx = (1 - 2 * (qy * qy + qz * qz)) * fx + 2 * (qx * qy - qw * qz) * fy + 2 * (qx * qz + qw * qy) * fz
    awy = 2 * (qx * qy + qw * qz) * fx + (1 - 2 * (qx * qx + qz * qz)) * fy + 2 * (qy * qz - qw * qx) * fz
    awz = 2 * (qx * qz - qw * qy) * fx + 2 * (qy * qz + qw * qx) * fy + (1 - 2 * (qx * qx + qy * qy)) * fz
    vx1 = vx0 + awx * dt
    vy1 = vy0 + awy * dt
    vz1 = vz0 + (awz - g) * dt
    nw = qw * dw - qx * dx - qy * dy - qz * dz
    nx = qw * dx + qx * dw + qy * dz - qz * dy
    ny = qw * dy - qx * dz + qy * dw + qz * dx
    nz = qw * dz + qx * dy - qy * dx + qz * dw
    n = 1.0 / math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
    return awx, awy, awz, vx1, vy1, vz1, nw * n, nx * n, ny * n, nz * n


def rotate_left(dw: float, ex: float, ey: float, ez: float, qw: float, qx: float, qy: float,
                qz: float) -> tuple[float, float, float, float]:
    """d (x) q normalised, on scalars (inject's attitude update; compiled as it is, like `strapdown`)."""
    nw = dw * qw - ex * qx - ey * qy - ez * qz
    nx = dw * qx + ex * qw + ey * qz - ez * qy
    ny = dw * qy - ex * qz + ey * qw + ez * qx
    nz = dw * qz + ex * qy - ey * qx + ez * qw
    n = 1.0 / math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
    return nw * n, nx * n, ny * n, nz * n


def propagate_nominal(x: np.ndarray, gx: float, gy: float, gz: float, ax: float, ay: float, az: float,
                      dt: float, g: float) -> tuple[float, float, float]:
    """One strapdown step in place; returns the bias-corrected specific force in the world frame."""
    px, py, pz, vx0, vy0, vz0, qw, qx, qy, qz, bgx, bgy, bgz, bax, bay, baz = x.tolist()
    wx, wy, wz = gx - bgx, gy - bgy, gz - bgz
    # q <- q (x) exp(w dt / 2), the specific force rotated with the attitude at the start of the step
    dw, dx_, dy_, dz_ = exp_half(0.5 * wx * dt, 0.5 * wy * dt, 0.5 * wz * dt)
    awx, awy, awz, vx1, vy1, vz1, nw, nx, ny, nz = strapdown(qw, qx, qy, qz, vx0, vy0, vz0, ax - bax, ay - bay,
                                                             az - baz, dw, dx_, dy_, dz_, dt, g)
    x[0:10] = (px + 0.5 * (vx0 + vx1) * dt, py + 0.5 * (vy0 + vy1) * dt, pz + 0.5 * (vz0 + vz1) * dt,
               vx1, vy1, vz1, nw, nx, ny, nz)
    return awx, awy, awz


def predict_covariance(x: np.ndarray, P: np.ndarray, f_world: np.ndarray, T: float, q_acc: float,
                       q_gyr: float, q_bg: float, q_ba: float) -> None:
    """P <- F P F^T + Q over T seconds; f_world is the mean world-frame specific force over T.
    q_*: noise standard deviations (EKF2_ACC_NOISE, EKF2_GYR_NOISE, EKF2_GYR_B_NOISE, EKF2_ACC_B_NOISE).

    F = I + E with E's only entries: dp/dv = T I, dv/dtheta = -[f]x T (s_ij below), dv/db_a = dtheta/db_g = -R T
    (a_ij). F P and then (F P) F^T are written out on those entries, rows then columns, each sum left to right
    (about a tenth of the dense product's arithmetic); the compiled twin (ekf_compiled.predict_covariance)
    writes the same sums in the same order, so the two agree bit for bit. The result's upper triangle is
    mirrored into its lower one (as PX4's EKF2 computes the upper triangle and copies it): P leaves exactly
    symmetric, which `fuse_direct` keeps without a symmetrising pass."""
    R = quat_to_rot(x)
    fx, fy, fz = f_world[0], f_world[1], f_world[2]
    s37, s38, s46, s48, s56, s57 = fz * T, -fy * T, -fz * T, fx * T, fy * T, -fx * T  # -[f]x T
    A = -R * T
    FP = P.copy()  # rows 9-14 of F are the identity's
    FP[0:3] = P[0:3] + T * P[3:6]
    FP[3] = P[3] + s37 * P[7] + s38 * P[8] + A[0, 0] * P[12] + A[0, 1] * P[13] + A[0, 2] * P[14]
    FP[4] = P[4] + s46 * P[6] + s48 * P[8] + A[1, 0] * P[12] + A[1, 1] * P[13] + A[1, 2] * P[14]
    FP[5] = P[5] + s56 * P[6] + s57 * P[7] + A[2, 0] * P[12] + A[2, 1] * P[13] + A[2, 2] * P[14]
    FP[6:9] = P[6:9] + A[:, 0:1] * P[9] + A[:, 1:2] * P[10] + A[:, 2:3] * P[11]
    out = FP.copy()  # (F P) F^T: the same entries on the columns
    out[:, 0:3] = FP[:, 0:3] + T * FP[:, 3:6]
    out[:, 3] = FP[:, 3] + s37 * FP[:, 7] + s38 * FP[:, 8] + A[0, 0] * FP[:, 12] + A[0, 1] * FP[:, 13] \
        + A[0, 2] * FP[:, 14]
    out[:, 4] = FP[:, 4] + s46 * FP[:, 6] + s48 * FP[:, 8] + A[1, 0] * FP[:, 12] + A[1, 1] * FP[:, 13] \
        + A[1, 2] * FP[:, 14]
    out[:, 5] = FP[:, 5] + s56 * FP[:, 6] + s57 * FP[:, 7] + A[2, 0] * FP[:, 12] + A[2, 1] * FP[:, 13] \
        + A[2, 2] * FP[:, 14]
    out[:, 6:9] = FP[:, 6:9] + A[:, 0] * FP[:, 9:10] + A[:, 1] * FP[:, 10:11] + A[:, 2] * FP[:, 11:12]
    out[_LOWER] = out.T[_LOWER]  # the upper triangle mirrored (a copy: signed zeros too)
    P[:, :] = out
    add_process_noise(P, T, q_acc, q_gyr, q_bg, q_ba)


def add_process_noise(P: np.ndarray, T: float, q_acc: float, q_gyr: float, q_bg: float, q_ba: float) -> None:
    """P += Q over T seconds: the noise densities on the velocity, attitude and bias diagonals (element by
    element, so that the compiled EKF compiles this very function)."""
    qa, qg = q_acc * q_acc * T, q_gyr * q_gyr * T
    qbg, qba = q_bg * q_bg * T, q_ba * q_ba * T
    for i in range(3):
        P[3 + i, 3 + i] += qa
        P[6 + i, 6 + i] += qg
        P[9 + i, 9 + i] += qbg
        P[12 + i, 12 + i] += qba


def inject(x: np.ndarray, dx: np.ndarray) -> None:
    """x <- x [+] dx: additive for p, v and biases; q <- exp(dtheta) (x) q."""
    x[0:6] += dx[0:6]
    x[10:16] += dx[9:15]
    dw, ex, ey, ez = exp_half(0.5 * dx[6], 0.5 * dx[7], 0.5 * dx[8])
    x[6], x[7], x[8], x[9] = rotate_left(dw, ex, ey, ez, x[6], x[7], x[8], x[9])


def fuse_direct(x: np.ndarray, P: np.ndarray, i: int, innov: float, r_var: float, gate: float) -> float:
    """Scalar update of error-state element i with innovation `innov` (measurement minus prediction) and
    measurement variance r_var. Returns the test ratio; fused only when it is <= 1 (else the state is left).

    P <- P - c c^T / s with c = P[:, i] (P symmetric: the gain k = c / s times P's row i), each entry as
    (c_a c_b) (1 / s): the same product both sides of the diagonal, so a symmetric P stays exactly symmetric
    and no symmetrising pass is needed (predict_covariance leaves P symmetric, every reset sets rows and
    columns alike)."""
    s = P[i, i] + r_var
    ratio = innov * innov / (gate * gate * s)
    if ratio > 1.0:
        return ratio
    c = P[:, i].copy()
    P -= np.outer(c, c) * (1.0 / s)
    inject(x, (c / s) * innov)
    return ratio


def heading_innovation(x: np.ndarray, mx: float, my: float, mz: float, declination_rad: float) -> float:
    """Magnetic heading innovation (rad) about world z: the body-frame field rotated by the estimated
    attitude should point to magnetic north, which is `declination_rad` east of true north."""
    R = quat_to_rot(x)
    ex = R[0, 0] * mx + R[0, 1] * my + R[0, 2] * mz
    ny = R[1, 0] * mx + R[1, 1] * my + R[1, 2] * mz
    seen = math.atan2(ny, ex)  # ENU angle of the field's horizontal part, from east
    expected = 0.5 * math.pi - declination_rad
    return math.remainder(expected - seen, 2.0 * math.pi)
