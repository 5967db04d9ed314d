"""The realistic sensor suite's per-control-step sampling compiled (numba), for the flight kernel
(sitl/dynamics/flight_kernel.py, `--core numba`): `sense_step` is `SensorSuite.read` (sitl/sensors/suite.py)
with no fault active, the models of sitl/sensors/models.py in their arithmetic order (IMU `ImuModel.sample`,
GPS `GpsModel.measure` / `deliver`, barometer `BaroModel.sample` with sitl/sensors/atmosphere.py, magnetometer
`MagModel.sample`), so the samples are the reference's bit for bit.

Noise: each model's `_Normals` rows (its block in use and blocks drawn ahead, `_Normals.rows`: BLOCK rows of
unit normals per numpy call, the same numbers as drawn on demand) are read row by row with its index; when a
draw would need more rows than the arrays hold, `sense_blocked` says so before anything moves and the kernel
hands that step to the reference, which draws the next block with the same call.
Whatever depends on parameters only (rates, Gauss-Markov coefficients, eph / epv, 4 w_max^2) is computed once
in Python by `pack_params` with the reference's expressions (FlightKernel repacks after any parameter set).

Arrays (float64): sp (SP_N) the parameters below; ss (SS_N) the models' state; last (LS_N) the latest sample
of each sensor (SensorSuite.last); gq (RING_N, GQ_N) the GPS fixes measured and not yet delivered (a ring:
head ss[S_HEAD], count ss[S_COUNT]); nk (4, int64) the normals' row indices (IMU, GPS, baro, mag).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from autopilot.compiled_cache import track
from autopilot.control import compiled as C
from autopilot.estimation import ekf_compiled as _ekf_compiled
from autopilot.estimation.ekf_compiled import GOT_BARO, GOT_GPS, GOT_MAG, M_BARO, M_GPS, M_MAG, M_N
from autopilot.estimation.measurements import BaroSample, GpsSample, ImuSample, MagSample
from sitl.sensors import atmosphere
from sitl.sensors import atmosphere as _atmosphere

# sp: IMU 0-7, GPS 8-20, baro 21-24, mag 25-29, atmosphere 30-34
P_GB, P_AB, P_GN, P_AN, P_VIB, P_GRW, P_ARW, P_W4 = range(8)
P_GPS_PERIOD, P_GPS_A, P_GPS_B, P_SH, P_SV, P_SW, P_SVEL, P_DELAY, P_EPH = range(8, 17)  # then epv, sacc, fix, sats
P_BARO_PERIOD, P_DRIFT, P_BARO_NOISE, P_HOME_ALT, P_MAG_PERIOD, P_MAG_NOISE, P_FIELD = range(21, 28)  # field 27-29
P_P0, P_T0, P_LAPSE, P_EXP, P_C0_K = range(30, 35)
SP_N = 35
# ss: gyro walk 0-2, accel walk 3-5, gyro bias unit 6-8, accel bias unit 9-11, previous read time 12, GPS error
# 13-15, GPS next fix 16, baro drift 17, baro next 18, baro last 19, mag next 20, ring head 21, ring count 22
S_GW, S_AW, S_GU, S_AU, S_TPREV, S_ERR, S_GPS_NEXT, S_DRIFT, S_BARO_NEXT, S_BARO_LAST, S_MAG_NEXT, S_HEAD, \
    S_COUNT = 0, 3, 6, 9, 12, 13, 16, 17, 18, 19, 20, 21, 22
SS_N = 23
# last: the estimator's measurement vector (ekf_compiled.M_*: IMU 0-7, GPS 8-19 as a GQ row, baro 20-22, mag
# 23-26); sense_step's result: which slower samples arrived this step (ekf_compiled.GOT_*)
LS_N = M_N
GQ_N = 12  # a GPS fix: t (delivery) 0, lat 1, lon 2, alt 3, vel ENU 4-6, eph 7, epv 8, sacc 9, fix 10, sats 11
RING_N = 8


def pack_params(suite, quad) -> np.ndarray:
    """sp from the models' current parameters, each figure by the reference's own expression."""
    sp = np.zeros(SP_N)
    v = suite.imu.v
    sp[0:7] = (v["SIM_GYRO_BIAS"], v["SIM_ACC_BIAS"], v["SIM_GYRO_NOISE"], v["SIM_ACC_NOISE"], v["SIM_ACC_VIB"],
               v["SIM_GYRO_RW"], v["SIM_ACC_RW"])
    sp[P_W4] = 4.0 * quad.p.w_max_radps ** 2
    p = suite.params
    period = 1.0 / p["SIM_GPS_RATE_HZ"]  # GpsModel.measure
    a = math.exp(-period / p["SIM_GPS_TAU_S"])
    b = math.sqrt(max(0.0, 1.0 - a * a))
    sh, sv, sw = p["SIM_GPS_H_NOISE"], p["SIM_GPS_V_NOISE"], p["SIM_GPS_WHITE"]
    svel = p["SIM_GPS_VELNOISE"]
    sats = int(p["SIM_GPS_USED"])
    fix = 3 if sats >= 4 else 0
    eph = math.sqrt(2.0 * (sh * sh + sw * sw)) if fix else 100.0
    epv = math.sqrt(sv * sv + 2.25 * sw * sw) if fix else 100.0
    sp[8:21] = (period, a, b, sh, sv, sw, svel, p["SIM_GPS_DELAY_S"], max(eph, 0.01), max(epv, 0.01),
                max(svel, 0.01) if fix else 100.0, fix, sats)
    sp[21:25] = (1.0 / p["SIM_BARO_RATE_HZ"], p["SIM_BARO_DRIFT"], p["SIM_BARO_NOISE"], suite.baro.home_alt_m)
    sp[25:30] = (1.0 / p["SIM_MAG_RATE_HZ"], p["SIM_MAG_NOISE"], *suite.mag.field_enu)
    sp[30:35] = (atmosphere.P0_PA, atmosphere.T0_K, atmosphere.LAPSE_K_PER_M, atmosphere.EXPONENT, 273.15)
    return sp


def fix_row(g: GpsSample) -> tuple:
    return (g.t_s, g.lat_deg, g.lon_deg, g.alt_m, *g.vel_enu_mps, g.eph_m, g.epv_m, g.sacc_mps, g.fix_type,
            g.satellites)


NO_FIX = (math.nan,) * GQ_N  # the GPS part of `last` before the first fix arrives (SensorSuite.last's None)


def fix_of(r: list) -> GpsSample:
    return GpsSample(r[0], r[1], r[2], r[3], (r[4], r[5], r[6]), r[7], r[8], r[9], int(r[10]), int(r[11]))


def pack_state(suite, ss: np.ndarray, last: np.ndarray, gq: np.ndarray, nk: np.ndarray) -> bool:
    """The suite's state into the arrays; False if it does not fit (more pending fixes than the ring holds)."""
    imu, gps, baro, mag = suite.imu, suite.gps, suite.baro, suite.mag
    pend = gps.pending
    if len(pend) > RING_N - 2:
        return False
    ss[:] = (*imu.gyro_walk, *imu.acc_walk, *imu.gyro_bias_unit, *imu.acc_bias_unit, suite._t_prev, *gps.err,
             gps.next_t, baro.drift_pa, baro.next_t, baro.last_t, mag.next_t, 0.0, len(pend))
    for i, g in enumerate(pend):
        gq[i] = fix_row(g)
    li, lg, lb, lm = (suite.last[u] for u in ("imu", "gps", "baro", "mag"))
    last[:] = (li.t_s, li.dt_s, *li.gyro_radps, *li.accel_mps2, *(NO_FIX if lg is None else fix_row(lg)), lb.t_s,
               lb.pressure_pa, lb.temperature_c, lm.t_s, *lm.field_gauss)
    for j, m in enumerate((imu, gps, baro, mag)):
        nk[j] = m.noise.k
    return True


def unpack_state(suite, ss: np.ndarray, last: np.ndarray, gq: np.ndarray, nk: np.ndarray) -> ImuSample:
    """The arrays back into the suite (as SensorSuite.read would have left it); returns the last IMU sample."""
    imu, gps, baro, mag = suite.imu, suite.gps, suite.baro, suite.mag
    s = ss.tolist()
    imu.gyro_walk[:] = s[0:3]
    imu.acc_walk[:] = s[3:6]
    suite._t_prev = s[S_TPREV]
    gps.err[:] = s[13:16]
    gps.next_t = s[S_GPS_NEXT]
    baro.drift_pa, baro.next_t, baro.last_t, mag.next_t = s[17], s[18], s[19], s[20]
    head, count = int(s[S_HEAD]), int(s[S_COUNT])
    pend = gps.pending
    # the same fixes still pending (delivery times increase from fix to fix): the deque stands
    if count != len(pend) or count and (gq[head, 0] != pend[0].t_s or gq[(head + count - 1) % RING_N, 0]
                                         != pend[-1].t_s):
        pend.clear()
        for i in range(count):
            pend.append(fix_of(gq[(head + i) % RING_N].tolist()))
    for j, m in enumerate((imu, gps, baro, mag)):
        m.noise.consumed(int(nk[j]))
        nk[j] = m.noise.k  # (relative to the block in use now)
    L = last.tolist()
    lv = suite.last
    li = ImuSample(L[0], L[1], (L[2], L[3], L[4]), (L[5], L[6], L[7]))
    lv["imu"] = li
    lg = lv["gps"]
    if (L[M_GPS] != lg.t_s) if lg is not None else not math.isnan(L[M_GPS]):  # (a sample's time tells it)
        lv["gps"] = fix_of(L[8:20])
    if L[20] != lv["baro"].t_s:
        lv["baro"] = BaroSample(L[20], L[21], L[22])
    if L[23] != lv["mag"].t_s:
        lv["mag"] = MagSample(L[23], (L[24], L[25], L[26]))
    return li


@njit(cache=True, inline="always")
def sense_blocked(sp, ss, nk, gq, t, n_imu, n_gps, n_baro, n_mag):
    """Whether `sense_step` at t would need more normals than its arrays hold (or a ring slot): checked before
    it runs."""
    if nk[0] >= n_imu.shape[0]:
        return True
    if t >= ss[S_GPS_NEXT] - 1e-9 and (nk[1] >= n_gps.shape[0] or ss[S_COUNT] >= RING_N):
        return True
    if t >= ss[S_BARO_NEXT] - 1e-9 and nk[2] >= n_baro.shape[0]:
        return True
    return t >= ss[S_MAG_NEXT] - 1e-9 and nk[3] >= n_mag.shape[0]


@njit(cache=True, inline="always")
def sense_step(sp, ss, nk, gq, last, n_imu, n_gps, n_baro, n_mag, geo, s, a, t):
    """SensorSuite.read at t (the quadrotor's clock) on the state s, a (sitl/dynamics/kernels.py layout), no
    fault active: the IMU sample into last, the GPS / baro / mag samples that arrive; returns GOT_* bits."""
    dt = t - ss[S_TPREV]
    ss[S_TPREV] = t
    frac2 = (s[13] * s[13] + s[14] * s[14] + s[15] * s[15] + s[16] * s[16]) / sp[P_W4]
    _imu(sp, ss, n_imu, nk[0], t, dt if dt > 0 else 1e-3, s[10], s[11], s[12], a[3], a[4], a[5], frac2, last)
    nk[0] += 1
    got = 0
    if t >= ss[S_GPS_NEXT] - 1e-9:
        _gps_measure(sp, ss, gq, n_gps, nk[1], geo, t, s)
        nk[1] += 1
    head, count = int(ss[S_HEAD]), int(ss[S_COUNT])
    if count > 0 and gq[head, 0] <= t + 1e-9:  # GpsModel.deliver: the latest fix due
        while count > 0 and gq[head, 0] <= t + 1e-9:
            for i in range(GQ_N):
                last[M_GPS + i] = gq[head, i]
            head = (head + 1) % RING_N
            count -= 1
        ss[S_HEAD], ss[S_COUNT] = head, count
        got |= GOT_GPS
    if t >= ss[S_BARO_NEXT] - 1e-9:
        _baro(sp, ss, n_baro, nk[2], t, s[2], last)
        nk[2] += 1
        got |= GOT_BARO
    if t >= ss[S_MAG_NEXT] - 1e-9:
        ss[S_MAG_NEXT] = t + sp[P_MAG_PERIOD]
        j = nk[3]
        nk[3] += 1
        sm = sp[P_MAG_NOISE]
        bx, by, bz = rotate_to_body(s[6], s[7], s[8], s[9], sp[P_FIELD], sp[P_FIELD + 1], sp[P_FIELD + 2])
        last[M_MAG], last[M_MAG + 1], last[M_MAG + 2], last[M_MAG + 3] = t, bx + sm * n_mag[j, 0], \
            by + sm * n_mag[j, 1], bz + sm * n_mag[j, 2]
        got |= GOT_MAG
    return got


@njit(cache=True, inline="always")
def _imu(sp, ss, nz, j, t, dt, ox, oy, oz, fx, fy, fz, frac2, last):
    """ImuModel.sample with the normals of row j of nz (indexed, not a row view: no reference counting)."""
    sg, sa = sp[P_GN], sp[P_AN]
    vib = sp[P_VIB] * frac2
    if vib > 0.0:
        sa = math.sqrt(sa * sa + vib * vib)
    sq = math.sqrt(dt)
    rg, ra = sp[P_GRW] * sq, sp[P_ARW] * sq
    for i in range(3):
        ss[S_GW + i] += rg * nz[j, 6 + i]
        ss[S_AW + i] += ra * nz[j, 9 + i]
    b, ab = sp[P_GB], sp[P_AB]
    last[0], last[1] = t, dt
    om, f = (ox, oy, oz), (fx, fy, fz)
    for i in range(3):
        bg = b * ss[S_GU + i] + ss[S_GW + i]
        ba = ab * ss[S_AU + i] + ss[S_AW + i]
        last[2 + i] = om[i] + bg + sg * nz[j, i]
        last[5 + i] = f[i] + ba + sa * nz[j, 3 + i]


@njit(cache=True)
def _gps_measure(sp, ss, gq, nz, j, geo, t, s):
    """GpsModel.measure: a fix of the truth at t, queued for delivery SIM_GPS_DELAY_S later (normals: row j)."""
    ss[S_GPS_NEXT] = t + sp[P_GPS_PERIOD]
    a, b = sp[P_GPS_A], sp[P_GPS_B]
    sh, sv, sw = sp[P_SH], sp[P_SV], sp[P_SW]
    e0 = a * ss[S_ERR] + b * sh * nz[j, 0]
    e1 = a * ss[S_ERR + 1] + b * sh * nz[j, 1]
    e2 = a * ss[S_ERR + 2] + b * sv * nz[j, 2]
    ss[S_ERR], ss[S_ERR + 1], ss[S_ERR + 2] = e0, e1, e2
    x = s[0] + e0 + sw * nz[j, 3]
    y = s[1] + e1 + sw * nz[j, 4]
    z = s[2] + e2 + 1.5 * sw * nz[j, 5]
    svel = sp[P_SVEL]
    r = gq[int(ss[S_HEAD] + ss[S_COUNT]) % RING_N]
    r[0] = t + sp[P_DELAY]
    C.to_geodetic(geo, geo[16], x, y, z, r, 1)
    r[4], r[5], r[6] = s[3] + svel * nz[j, 6], s[4] + svel * nz[j, 7], s[5] + svel * nz[j, 8]
    for i in range(5):
        r[7 + i] = sp[P_EPH + i]
    ss[S_COUNT] += 1.0


@njit(cache=True, inline="always")
def _baro(sp, ss, nz, j, t, z, last):
    """BaroModel.sample with atmosphere.pressure_pa / temperature_k at the true altitude AMSL."""
    ss[S_BARO_NEXT] = t + sp[P_BARO_PERIOD]
    dt = t - ss[S_BARO_LAST]
    dt = dt if dt > 0.0 else 0.0  # max(0.0, dt)
    ss[S_BARO_LAST] = t
    ss[S_DRIFT] += sp[P_DRIFT] * math.sqrt(dt) * nz[j, 1]
    alt = sp[P_HOME_ALT] + z
    temp = sp[P_T0] - sp[P_LAPSE] * alt
    pres = sp[P_P0] * math.pow(temp / sp[P_T0], sp[P_EXP]) + sp[P_BARO_NOISE] * nz[j, 0] + ss[S_DRIFT]
    last[M_BARO], last[M_BARO + 1], last[M_BARO + 2] = t, pres, temp - sp[P_C0_K]


@njit(cache=True, inline="always")
def rotate_to_body(qw, qx, qy, qz, x, y, z):
    """models.rotate_to_body: R^T v for a body->world quaternion."""
    return ((1 - 2 * (qy * qy + qz * qz)) * x + 2 * (qx * qy + qw * qz) * y + 2 * (qx * qz - qw * qy) * z,
            2 * (qx * qy - qw * qz) * x + (1 - 2 * (qx * qx + qz * qz)) * y + 2 * (qy * qz + qw * qx) * z,
            2 * (qx * qz + qw * qy) * x + 2 * (qy * qz - qw * qx) * y + (1 - 2 * (qx * qx + qy * qy)) * z)


# numba's cache stamp: this file and what its kernels call or read (autopilot/compiled_cache.py)
track(globals(), C, _ekf_compiled, _atmosphere)
