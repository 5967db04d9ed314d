"""The metrics' per-sample arithmetic over a window that is one run of samples, compiled (numba): what
autopilot/mission/metrics.py's `compute_metrics` computes element by element with numpy before it reduces,
in one pass over the series and with numpy's own expressions, so the arrays are numpy's bit for bit
(tests/test_analyze.py): the deviation (the reference height at least 0, numpy.maximum's rule), the path
deviation (eq. 20: T10(chi) rotation with the library's cos and sin), the attitude deviation (the yaw wrapped
as Python's and numpy's floor modulo), the 3-D deviation ((x^2 + y^2) + z^2, numpy's order along a row), |u|
and u1. The reductions stay numpy's (compute_metrics), over these contiguous arrays.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from autopilot.compiled_cache import track

# one signature, any layout (the series' arrays are views into sample rows or arrays of their own)
_SIG = ("Tuple((f8[:, ::1], f8[:, ::1], f8[:, ::1], f8[::1], f8[:, ::1], f8[::1]))"
        "(f8[:, :], f8[:, :], f8[:], f8[:, :], f8[:, :], f8[:], f8[:, :], i8, i8)")


@njit(_SIG, cache=True, nogil=True)
def window_arrays(pos, ref, heading, euler, att_sp, ref_yaw, u, i0, i1):
    """Samples i0 .. i1 - 1: the deviation d (3, n), the path deviation (3, n), the attitude deviation (3, n),
    the 3-D deviation (n), |u| (n, 4) and u1 (n)."""
    n = i1 - i0
    d, path, att = np.empty((3, n)), np.empty((3, n)), np.empty((3, n))
    dev3, ua, u0 = np.empty(n), np.empty((n, 4)), np.empty(n)
    for j in range(n):
        i = i0 + j
        rz = ref[i, 2]
        rz = rz if (rz >= 0.0 or rz != rz) else 0.0  # numpy.maximum(rz, 0.0)
        dx, dy, dz = pos[i, 0] - ref[i, 0], pos[i, 1] - ref[i, 1], pos[i, 2] - rz
        d[0, j], d[1, j], d[2, j] = dx, dy, dz
        c, sn = math.cos(heading[i]), math.sin(heading[i])
        path[0, j] = c * dx + sn * dy
        path[1, j] = -sn * dx + c * dy
        path[2, j] = dz
        att[0, j] = euler[i, 0] - att_sp[i, 0]
        att[1, j] = euler[i, 1] - att_sp[i, 1]
        att[2, j] = (euler[i, 2] - ref_yaw[i] + math.pi) % (2.0 * math.pi) - math.pi
        dev3[j] = math.sqrt((dx * dx + dy * dy) + dz * dz)
        for q in range(4):
            ua[j, q] = abs(u[i, q])
        u0[j] = u[i, 0]
    return d, path, att, dev3, ua, u0


@njit("f8[::1](f8[:, :], i8, i8)", cache=True, nogil=True)
def row_norms(a, i0, i1):
    """The norms of rows i0 .. i1 - 1 of an (N, 3) array, sqrt((x^2 + y^2) + z^2): numpy's order along a row
    (metrics._row_norms' numbers), without its temporaries."""
    out = np.empty(i1 - i0)
    for j in range(i1 - i0):
        x, y, z = a[i0 + j, 0], a[i0 + j, 1], a[i0 + j, 2]
        out[j] = math.sqrt((x * x + y * y) + z * z)
    return out


# numba's cache stamp: this file (autopilot/compiled_cache.py)
track(globals())
