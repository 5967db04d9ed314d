"""The EKF's per-control-step update compiled (numba), for the compiled flight core: `ekf_step` is
`EkfEstimator.update` (autopilot/estimation/ekf.py) of an aligned estimator using GPS (and, on the pad, of
one aligning, `align_step`, or aligned with its GPS checks running: `phase`), with the maths of
autopilot/estimation/ekf_core.py (`propagate_nominal`, `predict_covariance`, `fuse_direct`, `inject`,
`heading_innovation`) in its arithmetic order: the strapdown step every IMU sample, the covariance prediction
every FILTER_DT_S (F P F^T written out on F's entries), the state history, GPS position and velocity
fused against the delayed state with the all-axes gate rule, baro height and magnetic heading; then
`EkfEstimator._output`'s reading. `to_enu` is pymap3d.geodetic2enu's closed form (geodetic2ecef, then
uvw2enu) in pymap3d's order, as LocalFrame.to_enu calls it.

It sees only the sensor samples: a measurement vector m (M_N, the layout below, written by the world's sensor
kernels) and which slower samples arrived. It returns 1, having changed nothing the caller cannot restore,
when the reference would take a discrete decision at this step (a GPS fix failing the checks, a GPS timeout,
a validity flag about to change: events, messages, resets); the caller then hands the step to the reference.

Arrays (float64): ep (EP_N) parameters and constants, packed by `pack_params` with the reference's
expressions; es (ES_N) the estimator's scalar state (`pack_state` / `unpack_state`); x, P and the history are
EkfEstimator's own arrays, updated in place; rd (the reading): pos 0-2, vel 3-5, quat 6-9, euler 10-12,
omega 13-15, accel 16-18, on_ground 19, t 20. ew (`workspace()`): the covariance prediction's F P and
fuse_direct's column of P and correction, so that a step allocates nothing.
"""

from __future__ import annotations

import math

import numpy as np
import pymap3d
from numba import njit

from autopilot.compiled_cache import track
from autopilot.estimation import ekf as E
from autopilot.estimation import ekf_core_compiled as _core_compiled
from autopilot.estimation.ekf_core_compiled import (
    fuse_direct,
    heading_innovation,
    predict_covariance,
    propagate_nominal,
)
from autopilot.estimation.measurements import GpsSample, ImuSample
from autopilot.types import SensorReading

# the measurement vector m: IMU t 0, dt 1, gyro 2-4, accel 5-7; GPS t (delivery) 8, lat 9, lon 10, alt 11,
# vel ENU 12-14, eph 15, epv 16, sacc 17, fix 18, satellites 19; baro t 20, pressure 21, temperature 22;
# mag t 23, field 24-26
M_IMU, M_GPS, M_BARO, M_MAG = 0, 8, 20, 23
M_N = 27
GOT_GPS, GOT_BARO, GOT_MAG = 1, 2, 4
# ep: g, the process noises (EKF2_ACC_NOISE, _GYR_NOISE, _GYR_B_NOISE, _ACC_B_NOISE), EKF2_NOAID_TOUT in s, the
# GPS delay in history rows, GPS noises and gates, baro and heading variances (m^2, rad^2) and gates, the
# declination (rad) and baro origin (m AMSL) of the alignment, 2.0; WGS-84 a^2, a, b, (b/a)^2 (m), the origin's
# ECEF (m) and cos / sin of its longitude and latitude (pymap3d's); pressure_altitude_m's constants; the GPS
# checks (EKF2_REQ_NSATS, EKF2_REQ_EPH m, EKF2_REQ_GPS_H s) and the time the fixes have passed them since
P_G, P_QACC, P_QGYR, P_QBG, P_QBA, P_TOUT, P_HIST_K, P_PNOISE, P_VNOISE, P_GATE_P, P_GATE_V = range(11)
P_BARO_R, P_BARO_GATE, P_HEAD_R, P_HDG_GATE, P_DECL, P_BARO_ORIGIN, P_TWO = range(11, 18)
P_A2, P_A, P_B, P_BA2, P_ECEF0 = range(18, 23)  # ECEF origin 22-24
P_CLON0, P_SLON0, P_CLAT0, P_SLAT0, P_H_SCALE, P_P_REF, P_H_EXP = range(25, 32)
P_REQ_NSATS, P_REQ_EPH, P_REQ_H, P_GOOD_SINCE = range(32, 36)
EP_N = 36
# es: t 0, covariance prediction start 1, specific-force sum 2-4, its count 5, history index 6, its time 7,
# last fusion times pos 8, vel 9, height 10, last IMU 11, last mag 12, ratios vel 13, pos_h 14, pos_v 15,
# mag 16, innovations pos_h 17-18, vel 19-21, baro 22, heading 23, rejected pos 24, vel 25, baro 26,
# heading 27, last GPS delivery 28 (-1e9: none used yet); the phase 29 (PH_*); the alignment on the pad
# (EkfEstimator._align_step): its start 30, IMU samples 31, their accel sum 32-34 and gyro sum 35-37, mag
# samples 38, their sum 39-41, baro samples 42, their pressure altitudes' sum 43, the declination known 44;
# the GPS checks while aligning: the time the fixes have passed them since 45 (nan: they have not), that time
# before the stretch's last checked fix 46, a fix checked in the stretch 47
S_T, S_TPRED, S_FSUM, S_FN, S_HI, S_HT, S_TPOS, S_TVEL, S_THGT, S_TIMU, S_TMAG, S_RATIO, S_INNOV, S_REJ, \
    S_TGPS = 0, 1, 2, 5, 6, 7, 8, 9, 10, 11, 12, 13, 17, 24, 28
S_PHASE, S_AT0, S_AN, S_ACC, S_GYR, S_MN, S_MAG_SUM, S_BN, S_BSUM, S_DECL_KNOWN = 29, 30, 31, 32, 35, 38, 39, 42, \
    43, 44
S_GOOD, S_GOOD_PREV, S_CHECKED = 45, 46, 47
ES_N = 48
# the estimator's phase in es[S_PHASE]: flying (aligned, GPS in use, every flag valid), aligning on the pad,
# aligned with the GPS checks still to pass (height and attitude valid, no fix used yet)
PH_FLYING, PH_ALIGNING, PH_NO_GPS = 0.0, 1.0, 2.0
HIST_N = E.HIST_N


def pack_params(est) -> np.ndarray:
    """ep from the estimator's parameters and its alignment (declination, baro origin)."""
    p = est._p
    ell = pymap3d.Ellipsoid.from_name("wgs84")
    a, b = ell.semimajor_axis, ell.semiminor_axis
    f = est.frame
    lat0, lon0 = np.radians(f.lat0), np.radians(f.lon0)  # pymap3d.uvw2enu's, per call
    ep = np.zeros(EP_N)
    ep[0:P_ECEF0] = (est.g, *est._q, est._noaid_s,
                     min(E.HIST_N - 1, int(round(p("EKF2_GPS_DELAY") * 1e-3 / E.HIST_DT_S))),
                     p("EKF2_GPS_P_NOISE"), p("EKF2_GPS_V_NOISE"), p("EKF2_GPS_P_GATE"), p("EKF2_GPS_V_GATE"),
                     p("EKF2_BARO_NOISE") ** 2, p("EKF2_BARO_GATE"), p("EKF2_HEAD_NOISE") ** 2, p("EKF2_HDG_GATE"),
                     est.declination_rad or 0.0, nan_if_none(est.baro_origin_m), 2.0, a ** 2, a, b, (b / a) ** 2)
    ep[P_ECEF0:P_ECEF0 + 3] = pymap3d.geodetic2ecef(f.lat0, f.lon0, f.alt0)
    ep[P_CLON0:P_SLAT0 + 1] = (np.cos(lon0), np.sin(lon0), np.cos(lat0), np.sin(lat0))
    ep[P_H_SCALE:P_H_EXP + 1] = (288.15 / 0.0065, 101325.0, 1.0 / 5.25588)  # ekf.pressure_altitude_m
    ep[P_REQ_NSATS:P_REQ_H + 1] = (est.params["EKF2_REQ_NSATS"], p("EKF2_REQ_EPH"), p("EKF2_REQ_GPS_H"))
    ep[P_GOOD_SINCE] = nan_if_none(est._gps_good_since)
    return ep


def nan_if_none(v: float | None) -> float:
    """A figure the estimator has not yet (None before the alignment, the GPS checks) as nan in ep."""
    return math.nan if v is None else v


def workspace() -> np.ndarray:
    """ew: [0] the covariance prediction's F P, [1] rows 0 and 1 fuse_direct's column of P and its correction."""
    return np.zeros((2, 15, 15))


def phase(est) -> float | None:
    """The phase in which `ekf_step` can stand for EkfEstimator.update now (PH_*), None in none. Flying: aligned,
    GPS in use and passing its checks, all four validity flags true (and announced). Aligning: on the pad, begun
    (the first IMU sample in), no fix used. Aligned, GPS not yet in use (its checks running): height and
    attitude valid and announced, the last fix used (if any) fresh. In each, no event pending."""
    if est.events or est.last_imu is None or est._gps_stopped:
        return None
    if est.aligned and est.gps_in_use:
        ok = (est.last_gps is not None and est._gps_good_since is not None and est.baro_origin_m is not None
              and est._valid_prev == (True, True, True, True))
        return PH_FLYING if ok else None
    if not est.aligned:
        ok = est._align_t0 is not None and est.last_gps is None and est._valid_prev == (False, False, False, False)
        return PH_ALIGNING if ok else None
    ok = est.baro_origin_m is not None and est._valid_prev == (False, False, True, True) \
        and (est.last_gps is None or est.t_s - est.last_gps.t_s < E.GPS_TIMEOUT_S)
    return PH_NO_GPS if ok else None


def pack_state(est, es: np.ndarray) -> None:
    r, i, j = est.ratio, est.innov, est.rejected
    es[:S_PHASE] = (est.t_s, est._t_pred, *est._f_sum, est._f_n, est._hist_i, est._hist_t, est.t_last_pos_fuse,
                    est.t_last_vel_fuse, est.t_last_hgt_fuse, est.t_last_imu, est.t_last_mag, r["vel"],
                    r["pos_h"], r["pos_v"], r["mag"], *i["pos_h"], *i["vel"], i["baro"], i["hdg"], j["pos"],
                    j["vel"], j["baro"], j["hdg"], -1e9 if est.last_gps is None else est.last_gps.t_s)
    es[S_PHASE:] = 0.0
    es[S_PHASE] = phase(est) or 0.0
    if not est.aligned:
        es[S_AT0], es[S_AN] = est._align_t0, est._align_n
        es[S_ACC:S_ACC + 3], es[S_GYR:S_GYR + 3] = est._acc_sum, est._gyr_sum
        es[S_MN], es[S_MAG_SUM:S_MAG_SUM + 3] = est._mag_n, est._mag_sum
        es[S_BN], es[S_BSUM] = est._baro_n, est._baro_sum
        es[S_DECL_KNOWN] = 0.0 if est.declination_rad is None else 1.0
        es[S_GOOD] = nan_if_none(est._gps_good_since)


def unpack_state(est, es: np.ndarray, last_imu: ImuSample, last_gps: GpsSample) -> None:
    """es back into the estimator, with the types the reference leaves (numpy scalars where its arithmetic
    made them). Aligning: only what EkfEstimator.update changes then (its clocks, the last IMU sample, the
    alignment's sums and counts)."""
    s = es.tolist()
    if s[S_PHASE] == PH_ALIGNING:
        est.t_s, est.t_last_imu, est.t_last_mag = s[S_T], s[S_TIMU], s[S_TMAG]
        est._align_n, est._mag_n, est._baro_n = int(s[S_AN]), int(s[S_MN]), int(s[S_BN])
        est._acc_sum[:] = es[S_ACC:S_ACC + 3]
        est._gyr_sum[:] = es[S_GYR:S_GYR + 3]
        est._mag_sum[:] = es[S_MAG_SUM:S_MAG_SUM + 3]
        est._baro_sum = s[S_BSUM]
        est.last_imu = last_imu
        if s[S_CHECKED] != 0.0:  # the last fix's checks again, from the time before them: the reason, the time
            est._gps_good_since = None if math.isnan(s[S_GOOD_PREV]) else s[S_GOOD_PREV]
            est._gps_checks(last_gps)
        return
    f64 = np.float64
    est.t_s, est._t_pred = s[S_T], s[S_TPRED]
    est._f_sum = s[2:5]
    est._f_n, est._hist_i, est._hist_t = int(s[S_FN]), int(s[S_HI]), s[S_HT]
    est.t_last_pos_fuse, est.t_last_vel_fuse, est.t_last_hgt_fuse = s[8], s[9], s[10]
    est.t_last_imu, est.t_last_mag = s[11], s[12]
    est.ratio.update(vel=f64(s[13]), pos_h=f64(s[14]), pos_v=f64(s[15]), mag=f64(s[16]))
    est.innov.update(pos_h=(f64(s[17]), f64(s[18])), vel=(f64(s[19]), f64(s[20]), f64(s[21])), baro=f64(s[22]),
                     hdg=s[23])
    j = est.rejected
    j["pos"], j["vel"], j["baro"], j["hdg"] = int(s[24]), int(s[25]), int(s[26]), int(s[27])
    est.last_imu = last_imu
    if s[S_PHASE] == PH_FLYING:  # (else every fix went to the reference: est.last_gps is its own)
        est.last_gps = last_gps


def reading_of(rd: np.ndarray, m: np.ndarray, est=None) -> SensorReading:
    """EkfEstimator._output's reading from the kernel's rd and the measurements m it was made from (the last
    GPS fix's quality; every flag valid: the kernel stops before a change). est: the estimator after a stretch
    in a phase before flying, whose flags, readiness, reason and fix (est.last_gps, fresh) a stretch cannot
    change (the kernel hands back the step that would)."""
    r = rd.tolist()
    if est is not None:
        g = est.last_gps
        fix = (0, 0, 99.0, 99.0) if g is None else (g.fix_type, g.satellites, g.eph_m, g.epv_m)
        return SensorReading(r[20], (r[0], r[1], r[2]), (r[3], r[4], r[5]), (r[6], r[7], r[8], r[9]),
                             (r[10], r[11], r[12]), (r[13], r[14], r[15]), (r[16], r[17], r[18]), r[19] != 0.0,
                             *fix, *est.validity(), False, est.not_ready_reason())
    g = m[M_GPS:M_GPS + 12].tolist()
    return SensorReading(r[20], (r[0], r[1], r[2]), (r[3], r[4], r[5]), (r[6], r[7], r[8], r[9]),
                         (r[10], r[11], r[12]), (r[13], r[14], r[15]), (r[16], r[17], r[18]), r[19] != 0.0,
                         int(g[10]), int(g[11]), g[7], g[8], True, True, True, True, True, "")


# ---------------------------------------------------------------------------------------------- the step
@njit(cache=True, inline="always")
def ekf_step(ep, es, x, P, hist, m, got, t, on_ground, rd, ew):
    """EkfEstimator.update at t on the samples in m (the IMU's always, GPS / baro / mag where `got` says),
    then its reading into rd; 0, or 1 if the reference must take this step (see the module docstring)."""
    ph = es[S_PHASE]
    if ph == PH_ALIGNING:
        return align_step(ep, es, x, m, got, t, on_ground, rd)
    if got & GOT_GPS:  # EkfEstimator._gps_checks must pass (else: a reason, maybe a reset)
        if ph == PH_NO_GPS:  # (the checks' reason, or GPS fusion starting: the reference's step)
            return 1
        if m[M_GPS + 10] < 3 or m[M_GPS + 11] < ep[P_REQ_NSATS] or m[M_GPS + 7] > ep[P_REQ_EPH] \
                or m[M_GPS] - ep[P_GOOD_SINCE] < ep[P_REQ_H]:
            return 1
    elif ph == PH_FLYING and t - es[S_TGPS] > E.GPS_TIMEOUT_S:  # "GPS data stopped"
        return 1
    es[S_T] = t
    es[S_TIMU] = m[M_IMU]
    _predict(ep, es, x, P, hist, m, ew)
    if got & GOT_MAG:
        es[S_TMAG] = m[M_MAG]
    if got & GOT_GPS:
        _gps(ep, es, x, P, hist, m, ew)
    if got & GOT_BARO:
        _baro(ep, es, x, P, m, ew)
    if got & GOT_MAG:
        innov = heading_innovation(x, m[M_MAG + 1], m[M_MAG + 2], m[M_MAG + 3], ep[P_DECL])
        es[S_INNOV + 6] = innov
        ratio = fuse_direct(x, P, 8, innov, ep[P_HEAD_R], ep[P_HDG_GATE], ew[1])
        es[S_RATIO + 3] = ratio
        if ratio > 1.0:
            es[S_REJ + 3] += 1.0
    tout = ep[P_TOUT]
    if ph == PH_NO_GPS:  # height and attitude stay valid, the last fix used (if any) fresh
        if not (t - es[S_TIMU] < E.SENSOR_TIMEOUT_S and t - es[S_THGT] < tout
                and (es[S_TGPS] < -1e8 or t - es[S_TGPS] < E.GPS_TIMEOUT_S)):
            return 1
        _output(x, m, t, on_ground, rd)
        return 0
    if not (t - es[S_TIMU] < E.SENSOR_TIMEOUT_S and t - es[S_TPOS] < tout and t - es[S_TVEL] < tout
            and t - es[S_THGT] < tout and t - es[S_TGPS] < E.GPS_TIMEOUT_S):
        return 1  # a validity flag would change (an event) or the fix would no longer be fresh
    _output(x, m, t, on_ground, rd)
    return 0


@njit(cache=True)
def align_step(ep, es, x, m, got, t, on_ground, rd):
    """EkfEstimator.update while aligning (_align_step): the IMU (and mag, baro) samples summed, a fix's GPS
    checks (_gps_checks' outcome: the time they have passed since; its reason is the reference's, from the
    last fix, at unpack_state), the reading of the state as new_state() left it; 1 (the reference's step) at
    the first 3-D fix (its declination) or when the alignment would complete at this step (its attitude, the
    covariance, the event)."""
    if got & GOT_GPS:
        g = M_GPS
        if es[S_DECL_KNOWN] == 0.0 and m[g + 10] >= 3:
            return 1
        es[S_GOOD_PREV] = es[S_GOOD]
        es[S_CHECKED] = 1.0
        if m[g + 10] < 3 or m[g + 11] < ep[P_REQ_NSATS] or m[g + 7] > ep[P_REQ_EPH]:
            es[S_GOOD] = math.nan
        elif math.isnan(es[S_GOOD]):
            es[S_GOOD] = m[g]
    es[S_T] = t
    es[S_TIMU] = m[M_IMU]
    for i in range(3):
        es[S_ACC + i] += m[5 + i]
        es[S_GYR + i] += m[2 + i]
    es[S_AN] += 1.0
    if got & GOT_MAG:
        for i in range(3):
            es[S_MAG_SUM + i] += m[M_MAG + 1 + i]
        es[S_MN] += 1.0
    if got & GOT_BARO:
        es[S_BSUM] += ep[P_H_SCALE] * (1.0 - math.pow(m[M_BARO + 1] / ep[P_P_REF], ep[P_H_EXP]))
        es[S_BN] += 1.0
    if not (m[M_IMU] - es[S_AT0] < E.ALIGN_S or es[S_MN] == 0.0 or es[S_DECL_KNOWN] == 0.0 or es[S_BN] == 0.0):
        return 1
    if got & GOT_MAG:
        es[S_TMAG] = m[M_MAG]
    _output(x, m, t, on_ground, rd)
    return 0


@njit(cache=True, inline="always")
def prediction_due(es, t):
    """Whether the covariance prediction runs at IMU time t (EkfEstimator._predict's FILTER_DT_S rule)."""
    return t - es[S_TPRED] >= E.FILTER_DT_S - 1e-9


@njit(cache=True, inline="always")
def may_change_p(es, m, got):
    """Whether `ekf_step` on the samples in m may change P: a covariance prediction due, or a GPS, baro or mag
    sample to fuse (it changes P nowhere else). The flight kernel saves P for a take-back only then."""
    return got != 0 or prediction_due(es, m[M_IMU])


@njit(cache=True, inline="always")
def _predict(ep, es, x, P, hist, m, ew):
    """EkfEstimator._predict."""
    fx, fy, fz = propagate_nominal(x, m[2], m[3], m[4], m[5], m[6], m[7], m[1], ep[P_G])
    es[S_FSUM] += fx
    es[S_FSUM + 1] += fy
    es[S_FSUM + 2] += fz
    es[S_FN] += 1.0
    t = m[M_IMU]
    if prediction_due(es, t):
        n = es[S_FN]
        predict_covariance(x, P, es[S_FSUM] / n, es[S_FSUM + 1] / n, es[S_FSUM + 2] / n, t - es[S_TPRED],
                           ep[P_QACC], ep[P_QGYR], ep[P_QBG], ep[P_QBA], ew)
        es[S_TPRED] = t
        es[S_FSUM], es[S_FSUM + 1], es[S_FSUM + 2], es[S_FN] = 0.0, 0.0, 0.0, 0.0
    if t - es[S_HT] >= E.HIST_DT_S - 1e-9:
        i = (int(es[S_HI]) + 1) % HIST_N
        es[S_HI] = i
        for j in range(6):
            hist[i, j] = x[j]
        es[S_HT] = t


@njit(cache=True)
def _gps(ep, es, x, P, hist, m, ew):
    """EkfEstimator._gps of a fix that passed its checks, GPS in use: position and velocity against the
    delayed state, each group fused only when every axis passes its gate."""
    g = M_GPS
    es[S_TGPS] = m[g]
    e, n = to_enu(ep, m[g + 1], m[g + 2], m[g + 3])
    old = hist[(int(es[S_HI]) - int(ep[P_HIST_K])) % HIST_N]
    mp = m[g + 7]
    mp = ep[P_PNOISE] if ep[P_PNOISE] > mp else mp
    rp = math.pow(mp, ep[P_TWO])
    mv = m[g + 9]
    mv = ep[P_VNOISE] if ep[P_VNOISE] > mv else mv
    rv = math.pow(mv, ep[P_TWO])
    gate_p, gate_v = ep[P_GATE_P], ep[P_GATE_V]
    ie, inn = e - old[0], n - old[1]
    ive, ivn, ivu = m[g + 4] - old[3], m[g + 5] - old[4], m[g + 6] - old[5]
    es[S_INNOV], es[S_INNOV + 1] = ie, inn
    es[S_INNOV + 2], es[S_INNOV + 3], es[S_INNOV + 4] = ive, ivn, ivu
    sp0 = ie * ie / (gate_p * gate_p * (P[0, 0] + rp))
    sp1 = inn * inn / (gate_p * gate_p * (P[1, 1] + rp))
    sv0 = ive * ive / (gate_v * gate_v * (P[3, 3] + rv))
    sv1 = ivn * ivn / (gate_v * gate_v * (P[4, 4] + rv))
    sv2 = ivu * ivu / (gate_v * gate_v * (P[5, 5] + rv))
    msp = sp1 if sp1 > sp0 else sp0  # max(), first of equals
    msv = sv1 if sv1 > sv0 else sv0
    msv = sv2 if sv2 > msv else msv
    es[S_RATIO + 1], es[S_RATIO] = msp, msv
    if msv <= 1.0:
        fuse_direct(x, P, 3, ive, rv, 1e9, ew[1])
        fuse_direct(x, P, 4, ivn, rv, 1e9, ew[1])
        fuse_direct(x, P, 5, ivu, rv, 1e9, ew[1])
        es[S_TVEL] = m[g]
    else:
        es[S_REJ + 1] += 1.0
    if msp <= 1.0:
        fuse_direct(x, P, 0, ie, rp, 1e9, ew[1])
        fuse_direct(x, P, 1, inn, rp, 1e9, ew[1])
        es[S_TPOS] = m[g]
    else:
        es[S_REJ] += 1.0


@njit(cache=True)
def _baro(ep, es, x, P, m, ew):
    """EkfEstimator._baro: height above the baro origin (ekf.pressure_altitude_m)."""
    h = ep[P_H_SCALE] * (1.0 - math.pow(m[M_BARO + 1] / ep[P_P_REF], ep[P_H_EXP])) - ep[P_BARO_ORIGIN]
    innov = h - x[2]
    es[S_INNOV + 5] = innov
    ratio = fuse_direct(x, P, 2, innov, ep[P_BARO_R], ep[P_BARO_GATE], ew[1])
    es[S_RATIO + 2] = ratio
    if ratio <= 1.0:
        es[S_THGT] = m[M_BARO]
    else:
        es[S_REJ + 2] += 1.0


@njit(cache=True, inline="always")
def _output(x, m, t, on_ground, rd):
    """EkfEstimator._output's numbers: the state, its Euler angles, the bias-corrected last IMU sample."""
    for i in range(10):
        rd[i] = x[i]
    w, qx, qy, qz = x[6], x[7], x[8], x[9]
    rd[10] = math.atan2(2.0 * (w * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
    s = 2.0 * (w * qy - qz * qx)
    rd[11] = math.asin(1.0 if s > 1.0 else (-1.0 if s < -1.0 else s))
    rd[12] = math.atan2(2.0 * (w * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    for i in range(3):
        rd[13 + i] = m[2 + i] - x[10 + i]
        rd[16 + i] = m[5 + i] - x[13 + i]
    rd[19] = 1.0 if on_ground else 0.0
    rd[20] = t


@njit(cache=True)
def to_enu(ep, lat_deg, lon_deg, alt):
    """LocalFrame.to_enu's east and north: pymap3d.geodetic2ecef of the point, minus the origin's, rotated by
    pymap3d.uvw2enu (numpy's radians, cos, sin and hypot are the C library's, as numba's)."""
    lat = lat_deg * (math.pi / 180.0)
    lon = lon_deg * (math.pi / 180.0)
    a, b = ep[P_A], ep[P_B]
    N = ep[P_A2] / math.hypot(a * math.cos(lat), b * math.sin(lat))
    x1 = (N + alt) * math.cos(lat) * math.cos(lon)
    y1 = (N + alt) * math.cos(lat) * math.sin(lon)
    z1 = (N * ep[P_BA2] + alt) * math.sin(lat)
    u, v, w = x1 - ep[P_ECEF0], y1 - ep[P_ECEF0 + 1], z1 - ep[P_ECEF0 + 2]
    clon, slon, clat, slat = ep[P_CLON0], ep[P_SLON0], ep[P_CLAT0], ep[P_SLAT0]
    t = clon * u + slon * v
    east = -slon * u + clon * v
    north = -slat * t + clat * w
    return east, north


# numba's cache stamp: this file and what its kernels call or read (autopilot/compiled_cache.py)
track(globals(), E, _core_compiled)
