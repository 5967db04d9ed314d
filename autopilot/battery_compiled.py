"""The flight software's battery estimate (autopilot/battery_monitor.py, `BatteryMonitor`) compiled (numba)
over one float64 array, for the flight kernel (sitl/dynamics/flight_kernel.py): the same arithmetic in the same
order, so a stretch's estimate is the reference's bit for bit (tests/test_flight_kernel.py, whole flights)."""

from __future__ import annotations

import numpy as np
from numba import njit

from autopilot.compiled_cache import track

# the estimate's state, then its parameters
(B_V, B_I, B_MAH, B_J, B_SOC, B_INIT, B_LAST_T, B_CELLS, B_VE, B_VC, B_R, B_CAP, B_EMERG, B_CRIT,
 B_LOW) = range(15)
BM_N = 15


def pack_monitor(mon) -> np.ndarray:
    """The battery estimate's state and parameters (autopilot/battery_monitor.py)."""
    p = mon.params
    st = mon.state()
    return np.array([*st, float(mon.cells), float(p["BAT1_V_EMPTY"]), float(p["BAT1_V_CHARGED"]),
                     float(p["BAT1_R_INTERNAL"]), float(p["BAT1_CAPACITY"]), float(p["BAT_EMERGEN_THR"]),
                     float(p["BAT_CRIT_THR"]), float(p["BAT_LOW_THR"])], np.float64)


@njit(cache=True, inline="always")
def monitor_update(bm, t, voltage, current):
    """BatteryMonitor.update in place on bm."""
    dt = 0.0 if bm[B_INIT] == 0.0 else t - bm[B_LAST_T]
    bm[B_LAST_T] = t
    bm[B_V], bm[B_I] = voltage, current
    used = current * dt / 3.6 if dt > 0 else 0.0
    bm[B_MAH] += used
    if dt > 0:
        bm[B_J] += voltage * current * dt
    ve, vc = bm[B_VE], bm[B_VC]
    v = voltage / bm[B_CELLS] + current * bm[B_R]
    x = (v - ve) / (vc - ve)
    x = x if x > 0.0 else 0.0
    soc_v = x if x < 1.0 else 1.0
    if bm[B_INIT] == 0.0:
        bm[B_INIT] = 1.0
        bm[B_SOC] = soc_v
    w = 0.03 * (1.0 - soc_v)
    soc = (1.0 - w) * bm[B_SOC] + w * soc_v - used / bm[B_CAP]
    cr = 1.0 - bm[B_MAH] / bm[B_CAP]
    cr = cr if cr > 0.0 else 0.0
    m = cr if cr < soc else soc
    bm[B_SOC] = m if m > 0.0 else 0.0


@njit(cache=True, inline="always")
def monitor_charge_state(bm):
    """BatteryMonitor.charge_state: 4 emergency, 3 critical, 2 low, 1 none."""
    r = bm[B_SOC]
    if r < bm[B_EMERG]:
        return 4
    if r < bm[B_CRIT]:
        return 3
    if r < bm[B_LOW]:
        return 2
    return 1


# numba's cache stamp: this file and what its kernels call or read (autopilot/compiled_cache.py)
track(globals())
