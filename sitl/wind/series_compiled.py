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


@njit(cache=True)
def sinusoid_series(tau, starts, omegas, amps, mean, lo, hi, clip, i0, out):
    """out[j] = the velocity at tau[j]; starts (k + 1,) ascending interval starts, the last past max(tau);
    i0 the interval to try first (the last one used); returns the interval of the last time."""
    m = starts.shape[0] - 1
    i = min(max(i0, 0), m - 1)
    for j in range(tau.shape[0]):
        t = tau[j]
        if not (starts[i] <= t < starts[i + 1]):
            i = np.searchsorted(starts, t, side="right") - 1
        s = math.sin(omegas[i] * (t - starts[i]))
        for c in range(3):
            v = mean[c] + amps[i, c] * s
            if clip:
                v = lo[c] if v < lo[c] else (hi[c] if v > hi[c] else v)
            out[j, c] = v
    return i


# numba's cache stamp: this file and what its kernels call or read (autopilot/compiled_cache.py)
track(globals())
