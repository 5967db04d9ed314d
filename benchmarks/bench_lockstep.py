"""Lockstep over flights against flights one after the other, for the same compiled step (issue 11, batched
campaigns: "find the fastest honest way").

Part 1, a reduced step written branch-free: the quadrotor of eq. 1-5 (Euler, wind drag, motor lag; no ground
contact), a PD position loop to a thrust vector, a PD attitude loop on the thrust axis (no trigonometry: the
tilt from the normalised thrust vector) and the mixer with its clip. Three layouts do exactly the same
arithmetic on the same numbers:

- sequential: the state of flight b in row b (B, 16); for each flight, every step (what `sitl campaign` does
  today with the real flight core, one flight after the other);
- lockstep, 2-D: the state as one (16, B) array indexed [i, b]; for each step, every flight in the innermost
  loop (numba's default error model);
- lockstep, columns: the same (16, B) array, but the loop reads and writes one 1-D view per state variable,
  and is compiled with error_model="numpy" (a division by zero gives inf instead of raising). Only this one
  lets LLVM vectorise the loop over flights (packed square roots and divisions: several flights per vector
  register). The 2-D indexing, or the Python error model's zero-division checks, each keep it scalar.

Part 2, the flight core's own quadrotor step (`sitl/dynamics/kernels.quad_step`, Euler, with its ground contact:
the rest on the pad below hover thrust, the touchdown that levels the attitude through atan2 / sin / cos):

- sequential: `kernels.quad_step` itself on each flight's (17,) and (11,) rows, every step;
- lockstep: `quad_step_columns` below, quad_step's arithmetic in its order over column views: one vectorised
  pass that takes every flight as airborne and selects the resting flights' values, then a scalar pass over
  the flights that touched down in this step (the only place with a transcendental function: libm's atan2,
  sin and cos have no vector form that gives the same bits).

Every layout must end in the same bits as the sequential one (checked: exit 1 if not). Reported: ns per
flight-step for batch sizes 1 .. 1024 and the ratio sequential / lockstep, in one run. What this measures is
the step alone: the flight core around it (sensors, EKF, guidance, the exits to Python) is not in lockstep.

    python benchmarks/bench_lockstep.py [--steps N] [--repeat R]
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time

import numpy as np
from numba import njit

from sitl.dynamics import kernels as K
from sitl.sensors import compiled as SC

# airframe (the paper's defaults: sitl/dynamics/quadrotor.py QuadParams), gains of a stiff PD cascade
M, L, KF, KM, IXX, IYY, IZZ, MU, G, LAG, WMAX = 1.5, 0.25, 1e-5, 1.5e-7, 0.03, 0.03, 0.05, 0.1, 9.81, 0.05, 1000.0
KP, KD, KA, KR = 2.0, 2.5, 40.0, 8.0
DT = 0.001


@njit(cache=True, inline="always")
def _step(px, py, pz, vx, vy, vz, ax_, ay_, az_, ox, oy, oz, w0, w1, w2, w3, wx):
    """One 1 ms step of the reduced flight: control, mixer, motor lag, dynamics; returns the new state."""
    # position PD -> thrust vector (world), the unit thrust axis and its magnitude
    fx = KP * (0.0 - px) - KD * vx
    fy = KP * (0.0 - py) - KD * vy
    fz = KP * (10.0 - pz) - KD * vz + G
    fn = np.sqrt(fx * fx + fy * fy + fz * fz)
    bx, by, bz = fx / fn, fy / fn, fz / fn
    # attitude: the body z axis (ax_, ay_, az_) towards b, small-angle PD in the body frame
    ex, ey = ay_ * bz - az_ * by, az_ * bx - ax_ * bz
    u1 = IXX * (KA * ex - KR * ox)
    u2 = IYY * (KA * ey - KR * oy)
    u3 = IZZ * (-KR * oz)
    u0 = M * fn
    # mixer (X layout) with the clip, then motor lag
    t0 = u0 / (4.0 * KF)
    r = u1 / (4.0 * KF * L)
    q = u2 / (4.0 * KF * L)
    y = u3 / (4.0 * KM)
    c0 = np.sqrt(max(0.0, min(WMAX * WMAX, t0 + r - q + y)))
    c1 = np.sqrt(max(0.0, min(WMAX * WMAX, t0 - r - q - y)))
    c2 = np.sqrt(max(0.0, min(WMAX * WMAX, t0 - r + q + y)))
    c3 = np.sqrt(max(0.0, min(WMAX * WMAX, t0 + r + q - y)))
    w0, w1, w2, w3 = w0 + LAG * (c0 - w0), w1 + LAG * (c1 - w1), w2 + LAG * (c2 - w2), w3 + LAG * (c3 - w3)
    s0, s1, s2, s3 = w0 * w0, w1 * w1, w2 * w2, w3 * w3
    thrust = KF * (s0 + s1 + s2 + s3)
    m1 = KF * L * (s0 - s1 - s2 + s3)
    m2 = KF * L * (-s0 - s1 + s2 + s3)
    m3 = KM * (s0 - s1 + s2 - s3)
    # dynamics (eq. 2-5): drag on the air-relative velocity, the body z axis turned by the body rates
    rx = vx - wx
    dvx = thrust / M * ax_ - MU * rx * abs(rx) / M
    dvy = thrust / M * ay_ - MU * vy * abs(vy) / M
    dvz = thrust / M * az_ - G - MU * vz * abs(vz) / M
    nax, nay, naz = ax_ + DT * (oy * az_ - oz * ay_), ay_ + DT * (oz * ax_ - ox * az_), az_ + DT * (ox * ay_ - oy * ax_)
    nn = np.sqrt(nax * nax + nay * nay + naz * naz)
    return (px + DT * vx, py + DT * vy, pz + DT * vz, vx + DT * dvx, vy + DT * dvy, vz + DT * dvz,
            nax / nn, nay / nn, naz / nn, ox + DT * (m1 + oy * oz * (IYY - IZZ)) / IXX,
            oy + DT * (m2 + ox * oz * (IZZ - IXX)) / IYY, oz + DT * (m3 + ox * oy * (IXX - IYY)) / IZZ,
            w0, w1, w2, w3)


@njit(cache=True)
def sequential(rows, wind, n):
    """rows (B, 16): each flight to the end, one after the other."""
    for b in range(rows.shape[0]):
        s = rows[b]
        x = (s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8], s[9], s[10], s[11], s[12], s[13], s[14], s[15])
        for k in range(n):
            x = _step(x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10], x[11], x[12], x[13],
                      x[14], x[15], wind[k])
        for i in range(16):
            s[i] = x[i]


@njit(cache=True)
def lockstep(cols, wind, n):
    """cols (16, B): every flight one step, then the next step (the flights in the innermost loop)."""
    B = cols.shape[1]
    c = cols
    for k in range(n):
        wx = wind[k]
        for b in range(B):
            x = _step(c[0, b], c[1, b], c[2, b], c[3, b], c[4, b], c[5, b], c[6, b], c[7, b], c[8, b], c[9, b],
                      c[10, b], c[11, b], c[12, b], c[13, b], c[14, b], c[15, b], wx)
            for i in range(16):
                c[i, b] = x[i]



@njit(cache=True, error_model="numpy")
def lockstep_columns(cols, wind, n):
    """cols (16, B): as lockstep, through one 1-D view per state variable (the loop LLVM vectorises)."""
    B = cols.shape[1]
    c0, c1, c2, c3, c4, c5, c6, c7 = cols[0], cols[1], cols[2], cols[3], cols[4], cols[5], cols[6], cols[7]
    c8, c9, c10, c11, c12, c13, c14, c15 = cols[8], cols[9], cols[10], cols[11], cols[12], cols[13], cols[14], cols[15]
    for k in range(n):
        wx = wind[k]
        for b in range(B):
            x = _step(c0[b], c1[b], c2[b], c3[b], c4[b], c5[b], c6[b], c7[b], c8[b], c9[b], c10[b], c11[b],
                      c12[b], c13[b], c14[b], c15[b], wx)
            c0[b], c1[b], c2[b], c3[b], c4[b], c5[b], c6[b], c7[b] = x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7]
            c8[b], c9[b], c10[b], c11[b], c12[b], c13[b], c14[b], c15[b] = \
                x[8], x[9], x[10], x[11], x[12], x[13], x[14], x[15]



# ---------------------------------------------------------------- part 2: the flight core's quadrotor step


@njit(cache=True, _nrt=False)
def sequential_quad(S, A, p, dt, C, wind, wscale, n):
    """S (B, 17), A (B, 11), C (B, 4): kernels.quad_step (Euler) on each flight to the end, one after the
    other; flight b's wind at step k is wind[k] * wscale[b]. Compiled without reference counting, as the
    flight core's fly_stretch is (with it, this loop takes ~3x as long)."""
    for b in range(S.shape[0]):
        s, a, f = S[b], A[b], wscale[b]
        c0, c1, c2, c3 = C[b, 0], C[b, 1], C[b, 2], C[b, 3]
        for k in range(n):
            K.quad_step(s, a, p, dt, c0, c1, c2, c3, wind[k, 0] * f, wind[k, 1] * f, wind[k, 2] * f, K.EULER)


@njit(cache=True, error_model="numpy", _nrt=False)
def quad_run_columns(S, A, p, dt, C, wind, wscale, n, T, touched):
    """S (17, B), A (11, B), C (4, B): n Euler steps of kernels.quad_step on every flight, in lockstep (its
    arithmetic in its order). Per step, one pass over the flights that the compiler vectorises (each flight
    taken as airborne; a flight resting on the ground below hover thrust gets quad_step's early-return values
    by selection), then a scalar pass over the flights that touched down in this step. T (3, B) and touched
    (B,) are work space."""
    B = S.shape[1]
    px_, py_, pz_, vx_, vy_, vz_ = S[0], S[1], S[2], S[3], S[4], S[5]
    qw_, qx_, qy_, qz_, ox_, oy_, oz_ = S[6], S[7], S[8], S[9], S[10], S[11], S[12]
    r0_, r1_, r2_, r3_ = S[13], S[14], S[15], S[16]
    f0_, f1_, f2_, sx_, sy_, sz_, u0_, u1_, u2_, u3_, on_ = A[0], A[1], A[2], A[3], A[4], A[5], A[6], A[7], \
        A[8], A[9], A[10]
    c0_, c1_, c2_, c3_ = C[0], C[1], C[2], C[3]
    t0_, t1_, t2_ = T[0], T[1], T[2]
    lo, hi, kk, g, mg = p[12], p[13], p[15], p[14], p[0] * p[14]
    kf, km, L = p[2], p[3], p[1]
    e0, e1, e2, e3 = p[16], p[17], p[18], p[19]
    for k in range(n):
        wx, wy, wz = wind[k, 0], wind[k, 1], wind[k, 2]
        n_touch = 0
        for b in range(B):
            c0, c1, c2, c3 = c0_[b], c1_[b], c2_[b], c3_[b]
            c0 = lo if c0 < lo else (hi if c0 > hi else c0)
            c1 = lo if c1 < lo else (hi if c1 > hi else c1)
            c2 = lo if c2 < lo else (hi if c2 > hi else c2)
            c3 = lo if c3 < lo else (hi if c3 > hi else c3)
            w0 = r0_[b] + kk * (c0 - r0_[b])
            w1 = r1_[b] + kk * (c1 - r1_[b])
            w2 = r2_[b] + kk * (c2 - r2_[b])
            w3 = r3_[b] + kk * (c3 - r3_[b])
            r0_[b], r1_[b], r2_[b], r3_[b] = w0, w1, w2, w3
            w1s, w2s, w3s, w4s = w0 * w0 * e0, w1 * w1 * e1, w2 * w2 * e2, w3 * w3 * e3
            u0 = kf * (w1s + w2s + w3s + w4s)
            u1 = kf * L * (w1s - w2s - w3s + w4s)
            u2 = kf * L * (-w1s - w2s + w3s + w4s)
            u3 = km * (w1s - w2s + w3s - w4s)
            u0_[b], u1_[b], u2_[b], u3_[b] = u0, u1, u2, u3
            omega_r = w0 - w1 + w2 - w3
            rest = (on_[b] != 0.0) & (u0 <= mg)  # quad_step's early return: at rest on the ground
            f = wscale[b]
            px, py, pz, vx, vy, vz = px_[b], py_[b], pz_[b], vx_[b], vy_[b], vz_[b]
            qw, qx, qy, qz, ox, oy, oz = qw_[b], qx_[b], qy_[b], qz_[b], ox_[b], oy_[b], oz_[b]
            d = K._deriv(p, vx, vy, vz, qw, qx, qy, qz, ox, oy, oz, u0, u1, u2, u3, omega_r, wx * f, wy * f, wz * f)
            npx, npy, npz = px + dt * vx, py + dt * vy, pz + dt * vz
            nvx, nvy, nvz = vx + dt * d[0], vy + dt * d[1], vz + dt * d[2]
            nqw, nqx, nqy, nqz = qw + dt * d[3], qx + dt * d[4], qy + dt * d[5], qz + dt * d[6]
            nox, noy, noz = ox + dt * d[7], oy + dt * d[8], oz + dt * d[9]
            nn = 1.0 / math.sqrt(nqw * nqw + nqx * nqx + nqy * nqy + nqz * nqz)
            nqw, nqx, nqy, nqz = nqw * nn, nqx * nn, nqy * nn, nqz * nn
            touch = (npz <= 0.0) & (nvz <= 0.0) & ~rest
            ax, ay, az = d[0], d[1], d[2] + g
            t0_[b], t1_[b], t2_[b] = ax, ay, az
            touched[b] = 1.0 if touch else 0.0
            n_touch += 1 if touch else 0
            sx, sy, sz = SC.rotate_to_body(nqw, nqx, nqy, nqz, ax, ay, az)  # (quad_step's a[3:6], the same sums)
            px_[b], py_[b], pz_[b] = (px, py, pz) if rest else (npx, npy, npz)
            vx_[b], vy_[b], vz_[b] = (0.0, 0.0, 0.0) if rest else (nvx, nvy, nvz)
            qw_[b], qx_[b], qy_[b], qz_[b] = (qw, qx, qy, qz) if rest else (nqw, nqx, nqy, nqz)
            ox_[b], oy_[b], oz_[b] = (0.0, 0.0, 0.0) if rest else (nox, noy, noz)
            f0_[b], f1_[b], f2_[b] = (0.0, 0.0, 0.0) if rest else (d[10], d[11], d[12])
            sx_[b], sy_[b], sz_[b] = (0.0, 0.0, g) if rest else (sx, sy, sz)
            on_[b] = 1.0 if rest else 0.0
        if n_touch == 0:
            continue
        for b in range(B):  # the touchdown (quad_step's level attitude at the yaw), scalar: libm's atan2
            if touched[b] == 0.0:
                continue
            qw, qx, qy, qz = K.level_at_yaw(qw_[b], qx_[b], qy_[b], qz_[b])
            pz_[b] = 0.0
            vx_[b], vy_[b], vz_[b] = 0.0, 0.0, 0.0
            ox_[b], oy_[b], oz_[b] = 0.0, 0.0, 0.0
            qw_[b], qx_[b], qy_[b], qz_[b] = qw, qx, qy, qz
            on_[b] = 1.0
            ax, ay, az = t0_[b], t1_[b], t2_[b]
            sx_[b], sy_[b], sz_[b] = SC.rotate_to_body(qw, qx, qy, qz, ax, ay, az)


def quad_start(B: int, n: int) -> tuple:
    """B flights of the paper's airframe (QuadParams), as a campaign's are, mostly in the air: of each eight,
    five hover 2-4 m up on commands a little above hover (they climb slowly), one sinks from there and touches
    down (then rests), one rests on the pad below hover thrust, one takes off from the pad; each with its own
    motor-command spread (slow turns) and wind scale."""
    from sitl.dynamics.quadrotor import QuadParams

    q = QuadParams()
    p = np.zeros(K.N_PARAM)
    p[:15] = (q.mass_kg, q.arm_m, q.kf, q.km, q.ixx, q.iyy, q.izz, q.jr, q.mu[0], q.mu[1], q.mu[2],
              q.motor_tau_s, q.w_min_radps, q.w_max_radps, q.g_mps2)
    p[15] = 1.0 - math.exp(-DT / q.motor_tau_s)
    p[16:20] = 1.0
    w_hover = math.sqrt(q.mass_kg * q.g_mps2 / (4.0 * q.kf))
    N = max(B, QUAD_FLIGHTS)  # (drawn for QUAD_FLIGHTS and cut: flight b is the same flight for every B)
    rng = np.random.default_rng(0)
    S, A, C = np.zeros((N, K.N_STATE)), np.zeros((N, K.N_AUX)), np.zeros((N, 4))
    S[:, 6] = 1.0
    kind = np.arange(N) % 8  # 0: resting on the pad, 1: sinking to a touchdown, 2-6: in the air, 7: take-off
    air = (kind >= 1) & (kind <= 6)
    S[:, 2] = np.where(air, rng.uniform(2.0, 4.0, N), 0.0)
    A[~air, 10] = 1.0  # on the ground
    level = np.where(kind == 0, 0.9, np.where(kind == 1, 0.99, np.where(kind == 7, 1.05, rng.uniform(1.01, 1.02, N))))
    C[:] = w_hover * (level[:, None] + rng.uniform(-5e-5, 5e-5, (N, 4)))
    S[:, 13:17] = C
    wind = np.zeros((n, 3))
    wind[:, 0] = 3.0 * np.sin(np.arange(n) * DT)
    wind[:, 1] = 1.0 * np.cos(0.7 * np.arange(n) * DT)
    ws = rng.uniform(0.5, 1.5, N)
    return p, S[:B].copy(), A[:B].copy(), C[:B].copy(), wind, ws[:B].copy()


QUAD_FLIGHTS = 1024


def start(B: int) -> np.ndarray:
    rng = np.random.default_rng(B)
    rows = np.zeros((B, 16))
    rows[:, 0:3] = rng.uniform(-2.0, 2.0, (B, 3)) + (0.0, 0.0, 10.0)
    rows[:, 8] = 1.0  # body z axis up
    rows[:, 12:16] = np.sqrt(M * G / (4.0 * KF))
    return rows


def _best(fn, make, repeat: int) -> tuple[float, tuple]:
    """The best wall time of `fn(*make())` over `repeat` runs, and the arrays of the last run."""
    t_best = float("inf")
    for _ in range(repeat):
        args = make()
        t0 = time.perf_counter()
        fn(*args)
        t_best = min(t_best, time.perf_counter() - t0)
    return t_best, args


def _toy(n: int, repeat: int) -> bool:
    wind = np.sin(np.arange(n) * DT) * 3.0
    for fn, layout in ((sequential, start), (lockstep, lambda b: np.ascontiguousarray(start(b).T)),
                       (lockstep_columns, lambda b: np.ascontiguousarray(start(b).T))):
        fn(layout(2), wind, 10)  # (load or compile)
    print("\npart 1, the reduced branch-free step:\n")
    print("| flights B | sequential ns / flight-step | lockstep 2-D | lockstep columns | sequential / 2-D | "
          "sequential / columns |")
    print("|---|---|---|---|---|---|")
    ok = True
    for B in (1, 4, 16, 64, 256, 1024):
        ts, (rows, _, _) = _best(sequential, lambda B=B: (start(B), wind, n), repeat)
        t2, (c2, _, _) = _best(lockstep, lambda B=B: (np.ascontiguousarray(start(B).T), wind, n), repeat)
        tc, (cc, _, _) = _best(lockstep_columns, lambda B=B: (np.ascontiguousarray(start(B).T), wind, n), repeat)
        same = np.array_equal(rows, c2.T) and np.array_equal(rows, cc.T)
        ok = ok and same
        f = [t / (B * n) * 1e9 for t in (ts, t2, tc)]
        print(f"| {B} | {f[0]:.1f} | {f[1]:.1f} | {f[2]:.1f} | {f[0] / f[1]:.2f}x | {f[0] / f[2]:.2f}x"
              f"{'' if same else ' (RESULTS DIFFER)'} |")
    return ok


def _vectorising(fn):
    """fn compiled anew (not cached) with LLVM's loop vectoriser allowed up to VEC_CHECKS run-time checks that
    two arrays do not overlap (its default, 128, is fewer than quad_run_columns' 31 written and 5 read columns
    need, so it leaves that loop scalar). The option is global to the process and set here, after every other
    kernel of this benchmark is compiled; it changes no arithmetic (no fast-math: the same bits)."""
    import llvmlite.binding as ll

    ll.set_option("bench_lockstep", f"-vectorize-memory-check-threshold={VEC_CHECKS}")
    return njit(error_model="numpy", _nrt=False)(fn.py_func)


VEC_CHECKS = 4096


def _quad(n: int, repeat: int) -> bool:
    def seq(B):
        p, S, A, C, wind, ws = quad_start(B, n)
        return S, A, p, DT, C, wind, ws, n

    def lock(B):
        p, S, A, C, wind, ws = quad_start(B, n)
        return (np.ascontiguousarray(S.T), np.ascontiguousarray(A.T), p, DT, np.ascontiguousarray(C.T), wind, ws,
                n, np.zeros((3, B)), np.zeros(B))

    sequential_quad(*seq(3)[:7], 10)
    quad_run_columns(*lock(3)[:7], 10, *lock(3)[8:])
    vec = _vectorising(quad_run_columns)
    vec(*lock(3)[:7], 10, *lock(3)[8:])
    print("\npart 2, the flight core's quadrotor step (kernels.quad_step, Euler, ground contact); 'vectorised' is "
          f"quad_run_columns compiled with -vectorize-memory-check-threshold={VEC_CHECKS}:\n")
    print("| flights B | sequential ns / flight-step | lockstep columns | lockstep columns, vectorised | "
          "sequential / lockstep | sequential / vectorised | on the ground at the end |")
    print("|---|---|---|---|---|---|---|")
    ok = True
    for B in (1, 4, 16, 64, 256, 1024):
        ts, a = _best(sequential_quad, lambda B=B: seq(B), repeat)
        tl, b = _best(quad_run_columns, lambda B=B: lock(B), repeat)
        tv, c = _best(vec, lambda B=B: lock(B), repeat)
        same = all(np.array_equal(a[0], x[0].T) and np.array_equal(a[1], x[1].T) for x in (b, c))
        ok = ok and same
        f = [t / (B * n) * 1e9 for t in (ts, tl, tv)]
        print(f"| {B} | {f[0]:.1f} | {f[1]:.1f} | {f[2]:.1f} | {f[0] / f[1]:.2f}x | {f[0] / f[2]:.2f}x"
              f"{'' if same else ' (RESULTS DIFFER)'} | {int(a[1][:, 10].sum())} of {B} |")
    return ok


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000, help="steps per flight (default 20,000: 20 s)")
    ap.add_argument("--repeat", type=int, default=5, help="best of R runs per row")
    args = ap.parse_args(argv)
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}; "
          f"{args.steps} steps per flight, best of {args.repeat}")
    ok = _toy(args.steps, args.repeat)
    ok = _quad(args.steps, args.repeat) and ok
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
