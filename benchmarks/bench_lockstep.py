"""Lockstep over flights against flights one after the other, for the same compiled step (issue 11, batched
campaigns: "find the fastest honest way").

The step is a reduced one, written branch-free so that the compiler may put several flights in one vector
register: the quadrotor of eq. 1-5 (Euler, wind drag, motor lag; no ground contact), a PD position loop to a
thrust vector, a PD attitude loop on the thrust axis (no trigonometry: the tilt from the normalised thrust
vector) and the mixer with its clip. Both layouts do exactly the same arithmetic on the same numbers:

- sequential: the state of flight b in row b (B, 17); for each flight, every step (what `sitl campaign` does
  today with the real flight core, one flight after the other);
- lockstep: the state as (17, B) arrays; for each step, every flight, in the innermost loop (the layout a
  batched core would use).

The flights differ in their start offsets; the two layouts must end in the same bits (checked). Reported: ns
per flight-step for batch sizes 1 .. 1024, and the ratio sequential / lockstep, in one run.

    python benchmarks/bench_lockstep.py [--steps N] [--repeat R]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np
from numba import njit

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


def start(B: int) -> np.ndarray:
    rng = np.random.default_rng(B)
    rows = np.zeros((B, 16))
    rows[:, 0:3] = rng.uniform(-2.0, 2.0, (B, 3)) + (0.0, 0.0, 10.0)
    rows[:, 8] = 1.0  # body z axis up
    rows[:, 12:16] = np.sqrt(M * G / (4.0 * KF))
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000, help="steps per flight (default 20,000: 20 s)")
    ap.add_argument("--repeat", type=int, default=5, help="best of R runs per row")
    args = ap.parse_args(argv)
    n = args.steps
    wind = np.sin(np.arange(n) * DT) * 3.0
    sequential(start(2), wind, 10)
    lockstep(np.ascontiguousarray(start(2).T), wind, 10)
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}; "
          f"{n} steps per flight, best of {args.repeat}")
    print("\n| flights B | sequential ns / flight-step | lockstep ns / flight-step | sequential / lockstep |")
    print("|---|---|---|---|")
    for B in (1, 4, 16, 64, 256, 1024):
        best = {}
        for name, fn, layout in (("seq", sequential, lambda r: r),
                                 ("lock", lockstep, lambda r: np.ascontiguousarray(r.T))):
            t_best = float("inf")
            for _ in range(args.repeat):
                data = layout(start(B))
                t0 = time.perf_counter()
                fn(data, wind, n)
                t_best = min(t_best, time.perf_counter() - t0)
                out = data if name == "seq" else data.T
            best[name] = (t_best, out.copy())
        same = np.array_equal(best["seq"][1], best["lock"][1])
        ts, tl = best["seq"][0] / (B * n) * 1e9, best["lock"][0] / (B * n) * 1e9
        print(f"| {B} | {ts:.1f} | {tl:.1f} | {ts / tl:.2f}x{'' if same else ' (RESULTS DIFFER)'} |")
        if not same:
            return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
