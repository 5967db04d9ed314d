"""`--sensors realistic`: the sensor suite the onboard estimator reads (PX4 SITL's simulated IMU, GPS, baro
and magnetometer), with failure injection applied per sample (sitl/faults.py).

`read(quad)` is called once per control step and returns a `RawSensors`: an IMU sample every step (the IMU
runs at the control rate, >= 250 Hz), and GPS / baro / magnetometer samples on the steps where one is due.
`last` keeps the latest sample of each sensor for telemetry (HIGHRES_IMU, SCALED_PRESSURE, GPS_RAW_INT...).
"""

from __future__ import annotations

import numpy as np

from autopilot.estimation.measurements import GpsSample, RawSensors
from autopilot.mission.geo import LocalFrame
from sitl.dynamics.quadrotor import Quadrotor
from sitl.faults import FaultState
from sitl.sensors.models import BaroModel, GpsModel, ImuModel, MagModel

WRONG_GYRO_RADPS = 0.1
WRONG_ACC_MPS2 = 1.0
WRONG_BARO_PA = -1200.0  # about +100 m


class SensorSuite:
    realistic = True

    def __init__(self, params, rng: np.random.Generator, home: tuple[float, float, float],
                 faults: FaultState | None = None) -> None:
        self.params = params
        seeds = rng.integers(0, 2**63 - 1, size=5).tolist()  # one generator per sensor, from the run's
        self.imu = ImuModel(params, np.random.default_rng(seeds[0]))
        self.gps = GpsModel(params, np.random.default_rng(seeds[1]), LocalFrame(home))
        self.baro = BaroModel(params, np.random.default_rng(seeds[2]), float(home[2]))
        self.mag = MagModel(params, np.random.default_rng(seeds[3]), home)
        self.fault_rng = np.random.default_rng(seeds[4])
        self.faults = faults or FaultState()
        self.last: dict = {"imu": None, "gps": None, "baro": None, "mag": None}
        self._stuck: dict = {}
        self._t_prev: float | None = None

    def refresh(self) -> None:
        """Parameters are read at every sample; nothing is cached (kept for the ideal model's interface)."""

    def _apply(self, unit: str, sample):
        if not self.faults.active:
            return sample
        mode = self.faults.sensors[unit]
        if mode == "ok":
            if sample is not None:
                self._stuck[unit] = sample
            return sample
        if sample is None:
            return None
        if mode == "off":
            return None
        if mode == "intermittent":
            return sample if self.fault_rng.random() < 0.5 else None
        if mode == "stuck":
            old = self._stuck.setdefault(unit, sample)
            return _restamp(old, sample.t_s)
        return _wrong(unit, sample)  # wrong

    def read(self, q: Quadrotor) -> RawSensors:
        t = q.t_s
        dt = t - self._t_prev if self._t_prev is not None else 1.0 / self.params["CTRL_RATE_HZ"]
        self._t_prev = t
        r = q.rotor_radps
        frac2 = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2] + r[3] * r[3]) / (4.0 * q.p.w_max_radps ** 2)
        raw = RawSensors(t_s=t, on_ground=q.on_ground)
        imu = self.imu.sample(t, dt if dt > 0 else 1e-3, q.omega_radps, q.last_accel_body, frac2)
        if self.faults.active:
            g = self._apply("gyro", imu)
            a = self._apply("accel", imu)
            # the estimator needs both halves of the IMU
            imu = None if g is None or a is None else type(imu)(t, imu.dt_s, g.gyro_radps, a.accel_mps2)
        raw.imu = imu
        if imu is not None:
            self.last["imu"] = imu
        gps = self.gps
        if t >= gps.next_t - 1e-9:
            gps.measure(t, q.pos_m, q.vel_mps)
        if gps.pending and gps.pending[0].t_s <= t + 1e-9:
            raw.gps = self._apply("gps", gps.deliver(t))
            if raw.gps is not None:
                self.last["gps"] = raw.gps
        if t >= self.baro.next_t - 1e-9:
            raw.baro = self._apply("baro", self.baro.sample(t, q.pos_m[2]))
            if raw.baro is not None:
                self.last["baro"] = raw.baro
        if t >= self.mag.next_t - 1e-9:
            raw.mag = self._apply("mag", self.mag.sample(t, q.quat))
            if raw.mag is not None:
                self.last["mag"] = raw.mag
        return raw


def _restamp(sample, t_s: float):
    from dataclasses import replace

    return replace(sample, t_s=t_s)


def _wrong(unit: str, s):
    from dataclasses import replace

    if unit == "gps":  # PX4 failureInjection.cpp: +1 deg lat/lon, +100 m, velocity offsets (NED n+5 e-8 d+2)
        v = s.vel_enu_mps
        return replace(s, lat_deg=s.lat_deg + 1.0, lon_deg=s.lon_deg + 1.0, alt_m=s.alt_m + 100.0,
                       vel_enu_mps=(v[0] - 8.0, v[1] + 5.0, v[2] - 2.0))
    if unit == "baro":
        return replace(s, pressure_pa=s.pressure_pa + WRONG_BARO_PA)
    if unit == "mag":
        f = s.field_gauss
        return replace(s, field_gauss=(-f[0], -f[1], f[2]))
    if unit == "gyro":
        w = s.gyro_radps
        return replace(s, gyro_radps=(w[0] + WRONG_GYRO_RADPS, w[1] + WRONG_GYRO_RADPS, w[2] + WRONG_GYRO_RADPS))
    a = s.accel_mps2
    return replace(s, accel_mps2=(a[0] + WRONG_ACC_MPS2, a[1] + WRONG_ACC_MPS2, a[2] + WRONG_ACC_MPS2))


__all__ = ["SensorSuite", "GpsSample"]
