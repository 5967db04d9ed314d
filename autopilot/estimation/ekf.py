"""The onboard INS/GNSS estimator (`--sensors realistic`): an error-state EKF in the spirit of PX4's EKF2.

Per IMU sample (the control rate): the nominal state is integrated (strapdown); every 10 ms of IMU time the
covariance is predicted over the accumulated interval (EKF2's 100 Hz filter update); GPS position and
velocity are fused against the state at their time of validity (EKF2_GPS_DELAY, from a short history of the
state), barometric height and magnetic heading on arrival; each with its innovation gate (EKF2_*_GATE).

Alignment on the ground: 1 s of IMU and magnetometer data, averaged, give roll and pitch (gravity), the gyro
biases (the vehicle is at rest) and the heading (the field plus the declination of the world magnetic model at
the first GPS fix, pygeomag, computed once). GPS is used once it has passed PX4's checks (3D fix,
EKF2_REQ_NSATS, EKF2_REQ_EPH) for EKF2_REQ_GPS_H; then the estimator is ready (pre-arm passes).

Health as PX4 reports it: position/velocity valid while GPS was fused within EKF2_NOAID_TOUT (inertial
dead-reckoning limit), height valid while baro or GPS height is fused, attitude valid once aligned; ESTIMATOR
flags and test ratios for ESTIMATOR_STATUS (see `status()`).
"""

from __future__ import annotations

import functools
import math
import threading

import numpy as np

from autopilot.estimation import ekf_core as core
from autopilot.estimation.measurements import RawSensors
from autopilot.mission.geo import LocalFrame
from autopilot.types import SensorReading

ALIGN_S = 1.0
FILTER_DT_S = 0.01  # covariance prediction period (EKF2_PREDICT_US = 10 ms)
HIST_DT_S = 0.01
HIST_N = 64  # 0.64 s of state history for delayed fusion
GPS_TIMEOUT_S = 1.0
SENSOR_TIMEOUT_S = 0.5
ONE_G = 9.80665

# MAVLink ESTIMATOR_STATUS_FLAGS
EST_ATTITUDE, EST_VEL_HORIZ, EST_VEL_VERT = 1, 2, 4
EST_POS_HORIZ_REL, EST_POS_HORIZ_ABS, EST_POS_VERT_ABS = 8, 16, 32
EST_CONST_POS_MODE, EST_PRED_POS_HORIZ_REL, EST_PRED_POS_HORIZ_ABS = 128, 256, 512
EST_GPS_GLITCH, EST_ACCEL_ERROR = 1024, 2048


def pressure_altitude_m(pressure_pa: float) -> float:
    """Standard-atmosphere (ISA troposphere) altitude of a static pressure: the inverse of the world's model."""
    return 288.15 / 0.0065 * (1.0 - (pressure_pa / 101325.0) ** (1.0 / 5.25588))


@functools.cache
def _geomag():
    """One pygeomag model per process (its first calculation reads the WMM coefficients; later ones reuse them,
    the same numbers), calculations one at a time."""
    from pygeomag import GeoMag

    return GeoMag(), threading.Lock()


def declination_rad(lat_deg: float, lon_deg: float, alt_m: float, year: float = 2026.9) -> float:
    """Magnetic declination (east positive) from the World Magnetic Model (pygeomag), looked up, as PX4's geo
    lookup is (a table), on a grid: the fix rounded to 0.001 deg (about 110 m) and 100 m of height, each grid
    point computed once per process (the model's declination moves ~1e-5 rad over such a cell, ~5e-5 rad near a
    magnetic pole: far under the heading's noise; a campaign's flights fix their first position within metres of
    one home)."""
    return _declination_at(round(lat_deg, 3), round(lon_deg, 3), round(alt_m, -2), year)


@functools.lru_cache(maxsize=1024)
def _declination_at(lat_deg: float, lon_deg: float, alt_m: float, year: float) -> float:
    model, lock = _geomag()
    with lock:
        return math.radians(model.calculate(glat=lat_deg, glon=lon_deg, alt=alt_m / 1000.0, time=year).d)


class EkfEstimator:
    """Raw sensors in, `SensorReading` (the estimate, with validity flags) out, once per control step."""

    def __init__(self, params, home: tuple[float, float, float]) -> None:
        self.params = params
        self.frame = LocalFrame(home)
        self.x, self.P = core.new_state()
        self.g = ONE_G  # the flight software's own constant (PX4's CONSTANTS_ONE_G), not the world's
        self.aligned = False
        self._align_n = 0
        self._align_t0: float | None = None
        self._acc_sum = np.zeros(3)
        self._gyr_sum = np.zeros(3)
        self._mag_sum = np.zeros(3)
        self._mag_n = 0
        self.declination_rad: float | None = None
        self.baro_origin_m: float | None = None
        self._baro_sum = 0.0  # pressure altitudes summed over the alignment (their mean is the baro origin)
        self._baro_n = 0
        self.gps_in_use = False
        self._gps_stopped = False
        self._gps_good_since: float | None = None
        self.gps_fail_reason = "no GPS data"
        self.last_gps = None
        self.t_s = 0.0
        self._t_pred = 0.0
        self._f_sum = [0.0, 0.0, 0.0]
        self._q = (0.0, 0.0, 0.0, 0.0)
        self._read_params()
        params.subscribe(lambda name, value: self._read_params())
        self._f_n = 0
        self._hist = np.zeros((HIST_N, 6))
        self._hist_i = 0
        self._hist_t = 0.0
        self.t_last_pos_fuse = -1e9
        self.t_last_vel_fuse = -1e9
        self.t_last_hgt_fuse = -1e9
        self.t_last_imu = -1e9
        self.t_last_mag = -1e9
        self.ratio = {"vel": 0.0, "pos_h": 0.0, "pos_v": 0.0, "mag": 0.0}
        self.innov = {"pos_h": (0.0, 0.0), "vel": (0.0, 0.0, 0.0), "baro": 0.0, "hdg": 0.0}
        self.rejected = {"pos": 0, "vel": 0, "baro": 0, "hdg": 0}
        self.last_imu = None
        self._valid_prev = (False, False, False, False)
        self._reading: SensorReading | None = None
        self.events: list[tuple[float, str, str]] = []  # (t, level, text): announced by the services

    # ------------------------------------------------------------------ helpers
    def _read_params(self) -> None:
        p = self.params  # process noises read once per change (a PARAM_SET takes effect at once)
        self._q = (float(p["EKF2_ACC_NOISE"]), float(p["EKF2_GYR_NOISE"]), float(p["EKF2_GYR_B_NOISE"]),
                   float(p["EKF2_ACC_B_NOISE"]))
        self._noaid_s = p["EKF2_NOAID_TOUT"] * 1e-6

    def _p(self, name: str) -> float:
        return float(self.params[name])

    def _emit(self, level: str, text: str) -> None:
        self.events.append((self.t_s, level, text))

    @property
    def ready(self) -> bool:
        return self.aligned and self.gps_in_use and not self._gps_stopped \
            and self.t_s - self.t_last_imu < SENSOR_TIMEOUT_S

    def not_ready_reason(self) -> str:
        if not self.aligned:
            return "ekf2 not aligned (tilt/heading alignment in progress)" if self.t_last_imu > -1e8 \
                else "ekf2 missing IMU data"
        if self.t_s - self.t_last_imu >= SENSOR_TIMEOUT_S:
            return "ekf2 IMU data stopped"
        if not self.gps_in_use or self._gps_stopped:
            return f"ekf2 GPS checks failed: {self.gps_fail_reason}"
        return ""

    # ------------------------------------------------------------------ the step
    def update(self, raw: RawSensors) -> SensorReading:
        imu = raw.imu
        self.t_s = raw.t_s
        if imu is not None:
            self.t_last_imu = imu.t_s
            self.last_imu = imu
            if not self.aligned:
                self._align_step(raw)
            else:
                self._predict(imu)
        if raw.mag is not None:
            self.t_last_mag = raw.mag.t_s
        if self.aligned:
            if raw.gps is not None:
                self._gps(raw.gps)
            elif self.gps_in_use and not self._gps_stopped and self.last_gps is not None \
                    and self.t_s - self.last_gps.t_s > GPS_TIMEOUT_S:
                self._gps_lost("GPS data stopped")
            if raw.baro is not None:
                self._baro(raw.baro)
            if raw.mag is not None:
                self._mag(raw.mag)
        return self._output(raw.on_ground)

    def _align_step(self, raw: RawSensors) -> None:
        imu = raw.imu
        if self._align_t0 is None:
            self._align_t0 = imu.t_s
        self._acc_sum += imu.accel_mps2
        self._gyr_sum += imu.gyro_radps
        self._align_n += 1
        if raw.mag is not None:
            self._mag_sum += raw.mag.field_gauss
            self._mag_n += 1
        if raw.baro is not None:
            self._baro_sum += pressure_altitude_m(raw.baro.pressure_pa)
            self._baro_n += 1
        if raw.gps is not None:
            self._gps_checks(raw.gps)
            if self.declination_rad is None and raw.gps.fix_type >= 3:
                self.declination_rad = declination_rad(raw.gps.lat_deg, raw.gps.lon_deg, raw.gps.alt_m)
        if imu.t_s - self._align_t0 < ALIGN_S or self._mag_n == 0 or self.declination_rad is None \
                or self._baro_n == 0:
            return
        a = self._acc_sum / self._align_n
        roll = math.atan2(a[1], a[2])
        pitch = math.atan2(-a[0], math.hypot(a[1], a[2]))
        m = self._mag_sum / self._mag_n
        # level the field with roll/pitch, then heading of body x from the field's direction
        cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
        mx_l = cp * m[0] + sp * sr * m[1] + sp * cr * m[2]
        my_l = cr * m[1] - sr * m[2]
        field_angle_body = math.atan2(my_l, mx_l)  # field direction relative to body x, CCW
        yaw = (0.5 * math.pi - self.declination_rad) - field_angle_body
        yaw = math.remainder(yaw, 2 * math.pi)
        cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
        cr2, sr2, cp2, sp2 = math.cos(roll / 2), math.sin(roll / 2), math.cos(pitch / 2), math.sin(pitch / 2)
        x = self.x
        x[6] = cr2 * cp2 * cy + sr2 * sp2 * sy
        x[7] = sr2 * cp2 * cy - cr2 * sp2 * sy
        x[8] = cr2 * sp2 * cy + sr2 * cp2 * sy
        x[9] = cr2 * cp2 * sy - sr2 * sp2 * cy
        x[10:13] = self._gyr_sum / self._align_n  # at rest: the mean rate is the bias
        self.baro_origin_m = self._baro_sum / self._baro_n
        x[0:6] = 0.0
        P = self.P
        P[:, :] = 0.0
        for i in range(3):
            P[i, i] = 100.0  # position unknown until GPS
            P[3 + i, 3 + i] = 0.25
            P[9 + i, 9 + i] = (0.1 * self._p("EKF2_GBIAS_INIT")) ** 2
            P[12 + i, 12 + i] = self._p("EKF2_ABIAS_INIT") ** 2
        P[6, 6] = P[7, 7] = 0.01 ** 2
        P[8, 8] = 0.1 ** 2
        P[2, 2] = 0.5 ** 2  # height from the baro origin
        self.aligned = True
        self._t_pred = imu.t_s
        self._hist_t = imu.t_s
        self._emit("info", "EKF2: tilt and yaw alignment complete")

    def _predict(self, imu) -> None:
        x = self.x
        g, a = imu.gyro_radps, imu.accel_mps2
        f = core.propagate_nominal(x, g[0], g[1], g[2], a[0], a[1], a[2], imu.dt_s, self.g)
        fs = self._f_sum
        fs[0] += f[0]
        fs[1] += f[1]
        fs[2] += f[2]
        self._f_n += 1
        t = imu.t_s
        if t - self._t_pred >= FILTER_DT_S - 1e-9:
            q = self._q
            core.predict_covariance(x, self.P, np.array(fs) / self._f_n, t - self._t_pred, q[0], q[1], q[2], q[3])
            self._t_pred = t
            self._f_sum = [0.0, 0.0, 0.0]
            self._f_n = 0
        if t - self._hist_t >= HIST_DT_S - 1e-9:
            self._hist_i = (self._hist_i + 1) % HIST_N
            self._hist[self._hist_i, :] = x[0:6]
            self._hist_t = t

    def _delayed(self, delay_s: float) -> np.ndarray:
        k = min(HIST_N - 1, int(round(delay_s / HIST_DT_S)))
        return self._hist[(self._hist_i - k) % HIST_N]

    # ------------------------------------------------------------------ GPS
    def _gps_checks(self, gps) -> bool:
        ok = True
        if gps.fix_type < 3:
            ok, why = False, "no 3D fix"
        elif gps.satellites < self.params["EKF2_REQ_NSATS"]:
            ok, why = False, f"{gps.satellites} satellites < EKF2_REQ_NSATS"
        elif gps.eph_m > self._p("EKF2_REQ_EPH"):
            ok, why = False, f"EPH {gps.eph_m:.1f} m > EKF2_REQ_EPH"
        if not ok:
            self._gps_good_since = None
            self.gps_fail_reason = why
            return False
        if self._gps_good_since is None:
            self._gps_good_since = gps.t_s
        if gps.t_s - self._gps_good_since < self._p("EKF2_REQ_GPS_H"):
            self.gps_fail_reason = "GPS quality checks running"
            return False
        return True

    def _gps(self, gps) -> None:
        self.last_gps = gps
        good = self._gps_checks(gps)
        if self._gps_stopped:
            if not good:
                return
            self._gps_stopped = False
            if self.validity()[0]:
                self._emit("info", "EKF2: GPS data resumed")
            else:  # dead-reckoning ran out: start again from the fix, as EKF2 resets on regained aiding
                self.gps_in_use = False
        if not self.gps_in_use:
            if not good:
                return
            # start GPS fusion: reset position and velocity to the fix
            e, n, u = self.frame.to_enu(gps.lat_deg, gps.lon_deg, gps.alt_m)
            x = self.x
            x[0], x[1] = e, n
            x[3:6] = gps.vel_enu_mps
            self._hist[:, :] = x[0:6]
            self.P[0:6, :] = 0.0
            self.P[:, 0:6] = 0.0
            for i in range(2):
                self.P[i, i] = max(gps.eph_m, self._p("EKF2_GPS_P_NOISE")) ** 2
            self.P[2, 2] = 0.5 ** 2
            for i in range(3, 6):
                self.P[i, i] = self._p("EKF2_GPS_V_NOISE") ** 2
            self.gps_in_use = True
            self.t_last_pos_fuse = self.t_last_vel_fuse = gps.t_s
            self._emit("info", "EKF2: GPS checks passed, using GPS")
            return
        if gps.fix_type < 3:
            return
        e, n, u = self.frame.to_enu(gps.lat_deg, gps.lon_deg, gps.alt_m)
        old = self._delayed(self._p("EKF2_GPS_DELAY") * 1e-3)
        rp = max(gps.eph_m, self._p("EKF2_GPS_P_NOISE")) ** 2
        rv = max(gps.sacc_mps, self._p("EKF2_GPS_V_NOISE")) ** 2
        gate_p, gate_v = self._p("EKF2_GPS_P_GATE"), self._p("EKF2_GPS_V_GATE")
        x, P = self.x, self.P
        ie, inn = e - old[0], n - old[1]
        ive, ivn, ivu = (gps.vel_enu_mps[0] - old[3], gps.vel_enu_mps[1] - old[4], gps.vel_enu_mps[2] - old[5])
        self.innov["pos_h"] = (ie, inn)
        self.innov["vel"] = (ive, ivn, ivu)
        # PX4 fuses a measurement group only when every axis passes its gate
        sp = [ie * ie / (gate_p * gate_p * (P[i, i] + rp)) for i, ie in ((0, ie), (1, inn))]
        sv = [iv * iv / (gate_v * gate_v * (P[i, i] + rv)) for i, iv in ((3, ive), (4, ivn), (5, ivu))]
        self.ratio["pos_h"], self.ratio["vel"] = max(sp), max(sv)
        if max(sv) <= 1.0:
            for i, iv in ((3, ive), (4, ivn), (5, ivu)):
                core.fuse_direct(x, P, i, iv, rv, 1e9)
            self.t_last_vel_fuse = gps.t_s
        else:
            self.rejected["vel"] += 1
        if max(sp) <= 1.0:
            for i, ip in ((0, ie), (1, inn)):
                core.fuse_direct(x, P, i, ip, rp, 1e9)
            self.t_last_pos_fuse = gps.t_s
        else:
            self.rejected["pos"] += 1
        # height: the barometer is the reference (EKF2_HGT_REF = baro); GPS height is not fused, so the
        # receiver's slowly wandering vertical error does not move the vehicle

    def _gps_lost(self, why: str) -> None:
        if not self._gps_stopped:
            self._gps_stopped = True
            self._emit("warning", f"EKF2: {why}, dead-reckoning")
        self.gps_fail_reason = why
        self._gps_good_since = None

    # ------------------------------------------------------------------ baro, mag
    def _baro(self, baro) -> None:
        h = pressure_altitude_m(baro.pressure_pa) - self.baro_origin_m
        innov = h - self.x[2]
        r = self._p("EKF2_BARO_NOISE") ** 2
        self.innov["baro"] = innov
        ratio = core.fuse_direct(self.x, self.P, 2, innov, r, self._p("EKF2_BARO_GATE"))
        self.ratio["pos_v"] = ratio
        if ratio <= 1.0:
            self.t_last_hgt_fuse = baro.t_s
        else:
            self.rejected["baro"] += 1

    def _mag(self, mag) -> None:
        m = mag.field_gauss
        innov = core.heading_innovation(self.x, m[0], m[1], m[2], self.declination_rad or 0.0)
        self.innov["hdg"] = innov
        ratio = core.fuse_direct(self.x, self.P, 8, innov, self._p("EKF2_HEAD_NOISE") ** 2,
                                 self._p("EKF2_HDG_GATE"))
        self.ratio["mag"] = ratio
        if ratio > 1.0:
            self.rejected["hdg"] += 1

    # ------------------------------------------------------------------ output and health
    def validity(self) -> tuple[bool, bool, bool, bool]:
        """(pos_valid, vel_valid, hgt_valid, att_valid) as PX4's local position flags."""
        t, tout = self.t_s, self._noaid_s
        att = self.aligned and t - self.t_last_imu < SENSOR_TIMEOUT_S
        pos = att and self.gps_in_use and t - self.t_last_pos_fuse < tout
        vel = att and self.gps_in_use and t - self.t_last_vel_fuse < tout
        hgt = att and t - self.t_last_hgt_fuse < tout
        return pos, vel, hgt, att

    def _output(self, on_ground: bool) -> SensorReading:
        xs = self.x.tolist()
        t, tout = self.t_s, self._noaid_s
        att = self.aligned and t - self.t_last_imu < SENSOR_TIMEOUT_S
        gps = att and self.gps_in_use
        valid = (gps and t - self.t_last_pos_fuse < tout, gps and t - self.t_last_vel_fuse < tout,
                 att and t - self.t_last_hgt_fuse < tout, att)
        w, qx, qy, qz = q = (xs[6], xs[7], xs[8], xs[9])
        roll = math.atan2(2.0 * (w * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
        s = 2.0 * (w * qy - qz * qx)
        pitch = math.asin(1.0 if s > 1.0 else (-1.0 if s < -1.0 else s))
        yaw = math.atan2(2.0 * (w * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        imu = self.last_imu
        if imu is not None:
            g, a = imu.gyro_radps, imu.accel_mps2
            omega = (g[0] - xs[10], g[1] - xs[11], g[2] - xs[12])
            accel = (a[0] - xs[13], a[1] - xs[14], a[2] - xs[15])
        else:
            omega, accel = (0.0, 0.0, 0.0), (0.0, 0.0, self.g)
        gps = self.last_gps
        fresh = gps is not None and self.t_s - gps.t_s < GPS_TIMEOUT_S
        ready = self.aligned and self.gps_in_use and not self._gps_stopped and valid[3]
        if valid != self._valid_prev:
            self._announce_validity(valid)
        r = SensorReading(
            self.t_s, (xs[0], xs[1], xs[2]), (xs[3], xs[4], xs[5]), q, (roll, pitch, yaw), omega, accel,
            on_ground, gps.fix_type if fresh else 0, gps.satellites if fresh else 0,
            gps.eph_m if fresh else 99.0, gps.epv_m if fresh else 99.0,
            valid[0], valid[1], valid[2], valid[3], ready, "" if ready else self.not_ready_reason())
        self._reading = r
        return r

    def _announce_validity(self, valid: tuple[bool, bool, bool, bool]) -> None:
        old, self._valid_prev = self._valid_prev, valid
        if not self.aligned:
            return
        names = ("horizontal position", "velocity", "height", "attitude")
        for name, was, now in zip(names, old, valid, strict=True):
            if was and not now:
                self._emit("critical", f"EKF2: {name} estimate invalid (no aiding)")
            elif now and not was and old[3]:
                self._emit("info", f"EKF2: {name} estimate valid")

    def std(self) -> tuple[float, float]:
        """Horizontal and vertical 1-sigma position uncertainty (m), from the covariance."""
        return math.sqrt(max(0.0, self.P[0, 0] + self.P[1, 1])), math.sqrt(max(0.0, self.P[2, 2]))

    def flags(self) -> int:
        """ESTIMATOR_STATUS_FLAGS only (cheap: the log writes it at the sample rate)."""
        pos_v, vel_v, hgt_v, att_v = self.validity()
        return ((EST_ATTITUDE if att_v else 0) | (EST_VEL_HORIZ | EST_VEL_VERT if vel_v else 0)
                | (EST_POS_HORIZ_REL | EST_POS_HORIZ_ABS | EST_PRED_POS_HORIZ_REL | EST_PRED_POS_HORIZ_ABS
                   if pos_v else 0) | (EST_POS_VERT_ABS if hgt_v else 0))

    def status(self) -> dict:
        """ESTIMATOR_STATUS content (flags as ESTIMATOR_STATUS_FLAGS, test ratios as PX4 defines them)."""
        pos_v, vel_v, hgt_v, att_v = self.validity()
        flags = 0
        if att_v:
            flags |= EST_ATTITUDE
        if vel_v:
            flags |= EST_VEL_HORIZ | EST_VEL_VERT
        if pos_v:
            flags |= EST_POS_HORIZ_REL | EST_POS_HORIZ_ABS | EST_PRED_POS_HORIZ_REL | EST_PRED_POS_HORIZ_ABS
        if hgt_v:
            flags |= EST_POS_VERT_ABS
        if att_v and not pos_v:
            flags |= EST_CONST_POS_MODE if self._reading is not None and self._reading.on_ground else 0
        h, v = self.std()
        return {"flags": flags, "vel_ratio": self.ratio["vel"], "pos_horiz_ratio": self.ratio["pos_h"],
                "pos_vert_ratio": self.ratio["pos_v"], "mag_ratio": self.ratio["mag"],
                "pos_horiz_accuracy": h, "pos_vert_accuracy": v, "ready": self.ready,
                "reason": "" if self.ready else self.not_ready_reason()}


class PassThroughEstimator:
    """`--sensors ideal`: the sensor model already hands over the state; nothing is estimated."""

    def flags(self) -> int:
        return self.status()["flags"]

    aligned = True
    ready = True
    events: list = []

    def __init__(self) -> None:
        self.events = []
        self._reading: SensorReading | None = None

    def update(self, reading: SensorReading) -> SensorReading:
        self._reading = reading
        return reading

    def status(self) -> dict:
        return {"flags": EST_ATTITUDE | EST_VEL_HORIZ | EST_VEL_VERT | EST_POS_HORIZ_REL | EST_POS_HORIZ_ABS
                | EST_POS_VERT_ABS | EST_PRED_POS_HORIZ_REL | EST_PRED_POS_HORIZ_ABS,
                "vel_ratio": 0.0, "pos_horiz_ratio": 0.0, "pos_vert_ratio": 0.0, "mag_ratio": 0.0,
                "pos_horiz_accuracy": 0.0, "pos_vert_accuracy": 0.0, "ready": True, "reason": ""}
