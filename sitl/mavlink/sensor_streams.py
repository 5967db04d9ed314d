"""Raw-sensor and estimator telemetry (its own microservice: registers its builders with the telemetry service).

Under `--sensors realistic` the raw messages carry what the simulated sensors really measured: HIGHRES_IMU and
SCALED_IMU (accelerometer, gyro, magnetometer, baro), SCALED_PRESSURE, GPS_RAW_INT (the receiver's own fix:
noisy position, eph/epv, satellites, fix type; no fix while the GPS is off). ESTIMATOR_STATUS is streamed
(flags and test ratios as PX4 fills them) and SYS_STATUS reports the AHRS bit (estimator attitude valid) and
the health of failed sensors, as PX4 does. Under `--sensors ideal` the raw messages keep showing the true state
(there is nothing else to show) and ESTIMATOR_STATUS reports an always-healthy pass-through.
All conversions to NED / FRD go through sitl.mavlink.frames.
"""

from __future__ import annotations

import math

from sitl.mavlink import frames
from sitl.mavlink.links import mavlink

M = mavlink
ONE_G = 9.80665
UINT16_MAX = 65535
SENSOR_TIMEOUT_S = 0.5
UNIT_BITS = {"gyro": M.MAV_SYS_STATUS_SENSOR_3D_GYRO, "accel": M.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
             "mag": M.MAV_SYS_STATUS_SENSOR_3D_MAG, "baro": M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE,
             "gps": M.MAV_SYS_STATUS_SENSOR_GPS}


class SensorStreams:
    def __init__(self, server) -> None:
        self.s = server
        tel = server.telemetry
        self._sys_status = tel.builders[M.MAVLINK_MSG_ID_SYS_STATUS]
        self._gps_raw_ideal = tel.builders[M.MAVLINK_MSG_ID_GPS_RAW_INT]
        self._highres_ideal = tel.builders[M.MAVLINK_MSG_ID_HIGHRES_IMU]
        self._scaled_ideal = tel.builders[M.MAVLINK_MSG_ID_SCALED_IMU]
        tel.builders[M.MAVLINK_MSG_ID_SYS_STATUS] = self.sys_status  # wraps the core one (health bits)
        tel.register_stream(M.MAVLINK_MSG_ID_ESTIMATOR_STATUS, self.estimator_status, 1.0)
        tel.register_stream(M.MAVLINK_MSG_ID_SCALED_PRESSURE, self.scaled_pressure, None)
        if self.realistic:
            tel.builders[M.MAVLINK_MSG_ID_GPS_RAW_INT] = self.gps_raw_int
            tel.builders[M.MAVLINK_MSG_ID_HIGHRES_IMU] = self.highres_imu
            tel.builders[M.MAVLINK_MSG_ID_SCALED_IMU] = self.scaled_imu

    @property
    def realistic(self) -> bool:
        return bool(getattr(self.s.sim.sensors, "realistic", False))

    def _last(self, name: str):
        return self.s.sim.sensors.last.get(name)

    def _fresh(self, name: str):
        m = self._last(name)
        return m if m is not None and self.s.sim.t_s - m.t_s < SENSOR_TIMEOUT_S + 1.0 else None

    # ------------------------------------------------------------------ health
    def sys_status(self):
        msg = self._sys_status()
        st = self.s.sim.estimator.status()
        health = msg.onboard_control_sensors_health
        if not st["flags"] & 1:  # ESTIMATOR_ATTITUDE
            health &= ~M.MAV_SYS_STATUS_AHRS
        if self.realistic:
            faults = self.s.sim.faults.sensors
            for unit, bit in UNIT_BITS.items():
                timeout = 2.0 if unit == "gps" else SENSOR_TIMEOUT_S
                last = self._last("imu" if unit in ("gyro", "accel") else unit)
                if faults.get(unit, "ok") != "ok" or last is None or self.s.sim.t_s - last.t_s > timeout:
                    health &= ~bit
            if not st["ready"]:
                health &= ~M.MAV_SYS_STATUS_PREARM_CHECK
        msg.onboard_control_sensors_health = health
        return msg

    def estimator_status(self):
        st = self.s.sim.estimator.status()
        return M.MAVLink_estimator_status_message(
            int(self.s.sim.t_s * 1e6), st["flags"], st["vel_ratio"], st["pos_horiz_ratio"], st["pos_vert_ratio"],
            st["mag_ratio"], 0.0, 0.0, st["pos_horiz_accuracy"], st["pos_vert_accuracy"])

    # ------------------------------------------------------------------ raw sensors
    def gps_raw_int(self):
        g = self._fresh("gps")
        usec = int(self.s.sim.t_s * 1e6)
        if g is None:
            return M.MAVLink_gps_raw_int_message(usec, M.GPS_FIX_TYPE_NO_FIX, 0, 0, 0, UINT16_MAX, UINT16_MAX,
                                                 UINT16_MAX, UINT16_MAX, 0, 0, 0, 0, 0, 0, 0)
        ve, vn, _ = g.vel_enu_mps
        gs = math.hypot(ve, vn)
        cog = int(round(math.degrees(frames.wrap_2pi(math.atan2(ve, vn))) * 100)) % 36000 if gs > 0.2 else UINT16_MAX
        hdop = min(max(int(g.eph_m * 100), 1), UINT16_MAX - 1)
        vdop = min(max(int(g.epv_m * 100), 1), UINT16_MAX - 1)
        return M.MAVLink_gps_raw_int_message(
            usec, min(g.fix_type, 6), frames.deg_to_e7(g.lat_deg), frames.deg_to_e7(g.lon_deg),
            frames.m_to_mm(g.alt_m), hdop, vdop, min(int(gs * 100), UINT16_MAX - 1), cog, g.satellites,
            frames.m_to_mm(g.alt_m), frames.m_to_mm(g.eph_m), frames.m_to_mm(g.epv_m),
            min(int(g.sacc_mps * 1000), 2**32 - 1), 0, 0)

    def _imu_frd(self):
        imu = self._last("imu")
        if imu is None:
            return None
        a = frames.flu_to_frd(imu.accel_mps2)
        return a, frames.flu_to_frd(imu.gyro_radps)

    def _mag_frd(self):
        m = self._last("mag")
        return frames.flu_to_frd(m.field_gauss) if m is not None else (0.0, 0.0, 0.0)

    def _baro(self):
        b = self._last("baro")
        return (b.pressure_pa, b.temperature_c) if b is not None else (math.nan, math.nan)

    def highres_imu(self):
        frd = self._imu_frd()
        if frd is None:
            return self._highres_ideal()
        (ax, ay, az), (gx, gy, gz) = frd
        mx, my, mz = self._mag_frd()
        p_pa, temp = self._baro()
        from autopilot.estimation.ekf import pressure_altitude_m

        alt = pressure_altitude_m(p_pa) if math.isfinite(p_pa) else math.nan
        return M.MAVLink_highres_imu_message(int(self.s.sim.t_s * 1e6), ax, ay, az, gx, gy, gz, mx, my, mz,
                                             p_pa / 100.0, 0.0, alt, temp, 0x1FFF, 0)

    def scaled_imu(self):
        frd = self._imu_frd()
        if frd is None:
            return self._scaled_ideal()
        (ax, ay, az), (gx, gy, gz) = frd
        mx, my, mz = self._mag_frd()
        _, temp = self._baro()
        return M.MAVLink_scaled_imu_message(
            self.s.time_boot_ms(), int(ax / ONE_G * 1000), int(ay / ONE_G * 1000), int(az / ONE_G * 1000),
            int(gx * 1000), int(gy * 1000), int(gz * 1000), int(mx * 1000), int(my * 1000), int(mz * 1000),
            int(temp * 100) if math.isfinite(temp) else 0)

    def scaled_pressure(self):
        p_pa, temp = self._baro()
        if not math.isfinite(p_pa):  # ideal sensing: the standard atmosphere at the true altitude
            from sitl.sensors.atmosphere import pressure_pa, temperature_k

            alt = self.s.ap.home[2] + self.s.sim.quad.pos_m[2]
            p_pa, temp = pressure_pa(alt), temperature_k(alt) - 273.15
        return M.MAVLink_scaled_pressure_message(self.s.time_boot_ms(), p_pa / 100.0, 0.0, int(temp * 100), 0)
