"""The random sinusoid's series (eq. 7-9, `RandomSinusoid._series`) compiled (numba): per time, the interval
it falls in, sin(Omega_k (tau - t_k)) and V_mean + s_k A_k sin(...) clipped per axis, in the per-call path's
arithmetic (`RandomSinusoid._at`: math.sin, the same products and sums in the same order), so a stretch's wind
is the reference's bit for bit (tests/test_flight_kernel.py: test_wind_series_equals_the_per_call_wind).
One loop over the times instead of a dozen numpy temporaries per block: the wind of a 20,000-step stretch."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from autopilot.compiled_cache import track


@njit(cache=True, inline="always")
def _value(tau, i, starts, omegas, amps, mean, lo, hi, clip, out, j):
    """out[j] = the velocity at tau, searching its interval from i (the last one used); returns the interval."""
    if not (starts[i] <= tau < starts[i + 1]):
        i = np.searchsorted(starts, tau, side="right") - 1
    s = math.sin(omegas[i] * (tau - starts[i]))
    for c in range(3):
        v = mean[c] + amps[i, c] * s
        if clip:
            v = lo[c] if v < lo[c] else (hi[c] if v > hi[c] else v)
        out[j, c] = v
    return i


@njit(cache=True)
def sinusoid_series(tau, starts, omegas, amps, mean, lo, hi, clip, i0, out):
    """out[j] = the velocity at tau[j]; starts (k + 1,) ascending interval starts, the last past max(tau);
    i0 the interval to try first (the last one used); returns the interval of the last time."""
    i = min(max(i0, 0), starts.shape[0] - 2)
    for j in range(tau.shape[0]):
        i = _value(tau[j], i, starts, omegas, amps, mean, lo, hi, clip, out, j)
    return i


@njit(cache=True)
def sinusoid_steps(k0, n, dt, mode, t_off, lo_t, hi_t, starts, omegas, amps, mean, lo, hi, clip, i0, out):
    """The series of physics steps k0 .. k0 + n - 1 (t = k dt) through a window (Window.step_span: mode, t_off,
    lo_t, hi_t): out[j] the velocity at that step's tau where the window is open, zero where it is closed, as
    RandomSinusoid.series_mps on np.arange(k0, k0 + n) * dt gives it (the same times, taus and interval search
    over the open steps in order); returns the interval of the last open time (i0 if none)."""
    i = min(max(i0, 0), starts.shape[0] - 2)
    last = i0
    for j in range(n):
        t = (k0 + j) * dt
        if mode == 2:
            tau = t
        elif mode == 1:
            tau = t - t_off
            if not tau >= 0.0:
                out[j, 0], out[j, 1], out[j, 2] = 0.0, 0.0, 0.0
                continue
        elif mode == 3 and t >= lo_t and t < hi_t:
            tau = t - lo_t
        else:
            out[j, 0], out[j, 1], out[j, 2] = 0.0, 0.0, 0.0
            continue
        i = last = _value(tau, i, starts, omegas, amps, mean, lo, hi, clip, out, j)
    return last


@njit(cache=True)
def schedule_block(lengths, z, pick, coin, f_lo, f_hi, amp_sigma, amp_mean, start0):
    """RandomSinusoid._extend's arithmetic on one block of draws (lengths L_k, unit normals z (n, 3), the
    uniforms `pick` and `coin`), element by element numpy's expressions in numpy's order: the amplitudes
    A_k = z sigma + mean, s_k = -1 if coin < 0.5 else 1, n_k among ceil(2 L_k f_lo) .. floor(2 L_k f_hi) (the
    nearest whole number of half-waves when none fits), Omega_k = pi n_k / L_k, the interval starts the running
    sum of the lengths from start0. Returns (starts (n,), omegas, raw amplitudes, signs, signed amplitudes)."""
    n = lengths.shape[0]
    starts, omegas, signs = np.empty(n), np.empty(n), np.empty(n)
    raw, amps = np.empty((n, 3)), np.empty((n, 3))
    t = start0
    for k in range(n):
        L = lengths[k]
        lo = max(1.0, np.ceil(2.0 * L * f_lo - 1e-9))
        hi = np.floor(2.0 * L * f_hi + 1e-9)
        if hi < lo:  # no whole number of half-waves fits the frequency range: the nearest (half to even)
            lo = hi = max(1.0, np.rint(2.0 * L * f_hi))
        half_waves = lo + min(np.trunc(pick[k] * (hi - lo + 1.0)), hi - lo)
        omegas[k] = math.pi * half_waves / L
        t += L
        starts[k] = t
        sg = -1.0 if coin[k] < 0.5 else 1.0
        signs[k] = sg
        for c in range(3):
            a = z[k, c] * amp_sigma[c] + amp_mean[c]
            raw[k, c] = a
            amps[k, c] = a * sg
    return starts, omegas, raw, signs, amps


# numba's cache stamp: this file and what its kernels call or read (autopilot/compiled_cache.py)
track(globals())
