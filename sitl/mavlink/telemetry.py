"""Telemetry streams at PX4-like default rates, built from what the autopilot senses (SensorReading), never truth.

Rates are nominal (vehicle time). With --speed X the streams run X times faster on the wall clock, as PX4
SITL's do under a speed factor, but never faster than WALL_RATE_CAP_HZ per stream and link (so a sped-up
vehicle does not flood its ground station) and never slower than nominal in wall time (so a slowed-down vehicle
still heartbeats within MAVSDK's 3 s). SET_MESSAGE_INTERVAL changes a stream per link (-1 off, 0 default).
Every conversion to NED / degE7 goes through sitl.mavlink.frames.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from sitl.mavlink import frames
from sitl.mavlink.heartbeat_modes import available_modes_monitor, current_mode
from sitl.mavlink.links import mavlink

WALL_RATE_CAP_HZ = 50.0
M = mavlink

# THE stream table: message id, builder (a TelemetryService method), default interval in s (None: off by
# default, sent on SET_MESSAGE_INTERVAL / REQUEST_MESSAGE). Defaults are a little above PX4's rates, so "at
# least N Hz" holds with margin. Adding a stream is one row here (and its builder), or one
# `register_stream` call from the service that owns the message.
STREAMS: tuple[tuple[int, str, float | None], ...] = (
    (M.MAVLINK_MSG_ID_HEARTBEAT, "heartbeat", 0.8),
    (M.MAVLINK_MSG_ID_SYS_STATUS, "sys_status", 0.8),
    (M.MAVLINK_MSG_ID_BATTERY_STATUS, "battery_status", 0.8),
    (M.MAVLINK_MSG_ID_GPS_RAW_INT, "gps_raw_int", 0.15),
    (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, "global_position_int", 0.1),
    (M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, "local_position_ned", 0.1),
    (M.MAVLINK_MSG_ID_ATTITUDE, "attitude", 0.05),
    (M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, "attitude_quaternion", 0.05),
    (M.MAVLINK_MSG_ID_VFR_HUD, "vfr_hud", 0.2),
    (M.MAVLINK_MSG_ID_ALTITUDE, "altitude", 0.8),
    (M.MAVLINK_MSG_ID_HOME_POSITION, "home_position", 1.5),
    (M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, "extended_sys_state", 0.5),
    (M.MAVLINK_MSG_ID_CURRENT_MODE, "current_mode", 1.0),
    (M.MAVLINK_MSG_ID_AVAILABLE_MODES_MONITOR, "available_modes_monitor", 2.0),
    (M.MAVLINK_MSG_ID_SYSTEM_TIME, "system_time", None),
    (M.MAVLINK_MSG_ID_HIGHRES_IMU, "highres_imu", None),
    (M.MAVLINK_MSG_ID_SCALED_IMU, "scaled_imu", None),
    (M.MAVLINK_MSG_ID_ODOMETRY, "odometry", None),
    (M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, "position_target_local_ned", None),
)
# streams other services register (their builders live there): id -> default interval, for tools and benches
SERVICE_STREAMS_S: dict[int, float] = {M.MAVLINK_MSG_ID_MISSION_CURRENT: 0.5,
                                       M.MAVLINK_MSG_ID_ORBIT_EXECUTION_STATUS: 0.5,
                                       M.MAVLINK_MSG_ID_ESTIMATOR_STATUS: 1.0}  # sensor_streams.py
DEFAULT_INTERVALS_S: dict[int, float] = {i: iv for i, _, iv in STREAMS if iv is not None} | SERVICE_STREAMS_S

SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL | M.MAV_SYS_STATUS_SENSOR_3D_MAG
           | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_AHRS
           | M.MAV_SYS_STATUS_SENSOR_BATTERY)
CONTROLS = (M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
            | M.MAV_SYS_STATUS_SENSOR_YAW_POSITION | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
            | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS)
GPS_BIT = M.MAV_SYS_STATUS_SENSOR_GPS
PREARM = M.MAV_SYS_STATUS_PREARM_CHECK
UINT16_MAX = 65535
INT16_MAX = 32767


def effective_interval_s(nominal_s: float, speed: float) -> float:
    """Wall-clock interval of a stream: nominal / speed, capped in rate, never slower than nominal."""
    return min(nominal_s, max(nominal_s / speed, 1.0 / WALL_RATE_CAP_HZ))


class TelemetryService:
    """Builds and schedules the streamed messages (per link) and answers REQUEST_MESSAGE for them."""

    def __init__(self, server) -> None:
        self.s = server
        self.builders: dict[int, Callable[[], object]] = {}
        self.defaults_s: dict[int, float] = {}
        for msg_id, name, iv in STREAMS:
            self.register_stream(msg_id, getattr(self, name), iv)
        self._next_due: dict[tuple[int, int], float] = {}
        self._cache: dict[int, object] = {}
        self._lla: tuple[float, float, float] | None = None
        self.sent: dict[int, int] = {}

    # ------------------------------------------------------------------ scheduling
    def register_stream(self, msg_id: int, builder: Callable[[], object], interval_s: float | None = None) -> None:
        """A streamed message: builder() returns it (or None to skip); interval_s its default period, None for
        a message that is only sent on request (SET_MESSAGE_INTERVAL / REQUEST_MESSAGE)."""
        self.builders[msg_id] = builder
        if interval_s is not None:
            self.defaults_s[msg_id] = float(interval_s)

    def interval_s(self, link, msg_id: int) -> float | None:
        """Nominal interval for this link, None when the stream is off."""
        iv = link.intervals.get(msg_id)
        if iv is None:
            iv = self.defaults_s.get(msg_id)
        if iv is None or iv < 0:
            return None
        return iv

    def streamable(self, msg_id: int) -> bool:
        return msg_id in self.builders

    def set_interval(self, link, msg_id: int, interval_us: float) -> bool:
        """SET_MESSAGE_INTERVAL on one link: -1 off, 0 default, else microseconds. False if unknown."""
        if msg_id not in self.builders:
            return False
        if interval_us == 0:
            link.intervals.pop(msg_id, None)
        elif interval_us < 0:
            link.intervals[msg_id] = -1.0
        else:
            link.intervals[msg_id] = max(interval_us * 1e-6, 1e-3)
        self._next_due.pop((link.index, msg_id), None)
        return True

    def next_deadline(self) -> float:
        return min(self._next_due.values(), default=math.inf)

    def tick(self, now: float) -> None:
        """Send every stream that is due on every link; a message that goes out on several links in this pass
        is one entry of the log (the same message: built once a pass)."""
        self._cache.clear()
        self._lla = None
        speed = self.s.speed
        logged: set[int] = set()
        for link in self.s.links:
            li = link.index
            for msg_id in self.builders:
                iv = self.interval_s(link, msg_id)
                if iv is None:
                    continue
                key = (li, msg_id)
                due = self._next_due.get(key, now)
                if now < due:
                    continue
                wall_iv = effective_interval_s(iv, speed)
                nxt = due + wall_iv
                self._next_due[key] = nxt if nxt > now - wall_iv else now + wall_iv
                msg = self.message(msg_id)
                if msg is not None:
                    self.s.send(link, msg, log=msg_id not in logged)  # (built once a pass: logged once)
                    logged.add(msg_id)
                    self.sent[msg_id] = self.sent.get(msg_id, 0) + 1

    def message(self, msg_id: int):
        """The current value of a stream (built once per tick)."""
        m = self._cache.get(msg_id)
        if m is None:
            b = self.builders.get(msg_id)
            if b is None:
                return None
            try:
                m = b()
            except (ValueError, OverflowError, TypeError, ArithmeticError):
                self.s.handler_errors += 1  # e.g. a non-finite state: skip this one, never stop streaming
                return None
            self._cache[msg_id] = m
        return m

    def reset_heartbeat(self, now: float) -> None:
        """A heartbeat just went out on every link (mode/arm change): restart its period."""
        for link in self.s.links:
            iv = self.interval_s(link, M.MAVLINK_MSG_ID_HEARTBEAT)
            if iv is not None:
                self._next_due[(link.index, M.MAVLINK_MSG_ID_HEARTBEAT)] = now + effective_interval_s(iv, self.s.speed)

    # ------------------------------------------------------------------ state helpers
    def _reading(self):
        return self.s.ap.last_reading

    def lla(self) -> tuple[float, float, float]:
        if self._lla is None:
            r = self._reading()
            self._lla = self.s.ap.frame.to_geodetic(r.pos_m) if r is not None else self.s.ap.home
        return self._lla

    def _usec(self) -> int:
        return int(self.s.sim.t_s * 1e6)

    # ------------------------------------------------------------------ builders
    def heartbeat(self):
        return self.s.heartbeat_msg()

    def current_mode(self):
        return current_mode(self.s.ap.mode)

    @staticmethod
    def available_modes_monitor():
        return available_modes_monitor()

    def sys_status(self):
        s, b = self.s, self.s.battery
        ap = s.ap
        ok, _ = ap.ready_to_fly()
        aligned = s.estimator_ok()
        present = SENSORS | CONTROLS | PREARM
        enabled = SENSORS | PREARM | (CONTROLS if ap.armed else 0)
        health = SENSORS | CONTROLS
        if not aligned:
            health &= ~GPS_BIT
        if ok and aligned and b.charge_state < 3:
            health |= PREARM
        return M.MAVLink_sys_status_message(
            present, enabled, health, int(min(s.load_fraction, 1.0) * 1000), int(b.voltage_v * 1000),
            int(b.current_a * 100), int(round(b.remaining * 100)), 0, min(s.bad_input_count(), 65535), 0, 0, 0, 0,
            0, 0, 0)

    def battery_status(self):
        b = self.s.battery
        n = b.cells
        cell_mv = min(int(b.cell_voltage_v * 1000), UINT16_MAX - 1)
        voltages = [cell_mv if i < n else UINT16_MAX for i in range(10)]
        tr = b.time_remaining_s
        return M.MAVLink_battery_status_message(
            0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, INT16_MAX, voltages, int(b.current_a * 100),
            int(b.consumed_mah), int(b.energy_j / 100.0), int(round(b.remaining * 100)),
            0 if not math.isfinite(tr) else int(min(tr, 2**31 - 1)), b.charge_state, [0, 0, 0, 0], 0, 0)

    def gps_raw_int(self):
        r = self._reading()
        lat, lon, alt = self.lla()
        if r is None or not self.s.estimator_ok():
            return M.MAVLink_gps_raw_int_message(self._usec(), M.GPS_FIX_TYPE_NO_FIX, 0, 0, 0, UINT16_MAX,
                                                 UINT16_MAX, UINT16_MAX, UINT16_MAX, 0, 0, 0, 0, 0, 0, 0)
        ve, vn, _ = r.vel_mps
        gs = math.hypot(ve, vn)
        cog = int(round(math.degrees(frames.wrap_2pi(math.atan2(ve, vn))) * 100)) % 36000 if gs > 0.2 else UINT16_MAX
        hdop = min(max(int(r.eph_m * 100 / 1.0), 1), UINT16_MAX - 1)
        vdop = min(max(int(r.epv_m * 100 / 1.0), 1), UINT16_MAX - 1)
        return M.MAVLink_gps_raw_int_message(
            self._usec(), min(r.gps_fix, 6), frames.deg_to_e7(lat), frames.deg_to_e7(lon), frames.m_to_mm(alt),
            hdop, vdop, min(int(gs * 100), UINT16_MAX - 1), cog, r.satellites, frames.m_to_mm(alt),
            frames.m_to_mm(r.eph_m), frames.m_to_mm(r.epv_m), 200, 0, 0)

    def global_position_int(self):
        r = self._reading()
        lat, lon, alt = self.lla()
        pos = r.pos_m if r else (0.0, 0.0, 0.0)
        vn, ve, vd = frames.enu_to_ned(r.vel_mps if r else (0.0, 0.0, 0.0))
        yaw = frames.yaw_enu_to_ned(r.euler_rad[2]) if r else 0.0
        hdg = int(round(math.degrees(frames.wrap_2pi(yaw)) * 100)) % 36000
        return M.MAVLink_global_position_int_message(
            self.s.time_boot_ms(), frames.deg_to_e7(lat), frames.deg_to_e7(lon), frames.m_to_mm(alt),
            frames.m_to_mm(pos[2]), frames.mps_to_cmps(vn), frames.mps_to_cmps(ve), frames.mps_to_cmps(vd), hdg)

    def local_position_ned(self):
        r = self._reading()
        x, y, z = frames.enu_to_ned(r.pos_m if r else (0.0, 0.0, 0.0))
        vx, vy, vz = frames.enu_to_ned(r.vel_mps if r else (0.0, 0.0, 0.0))
        return M.MAVLink_local_position_ned_message(self.s.time_boot_ms(), x, y, z, vx, vy, vz)

    def _attitude_ned(self):
        r = self._reading()
        if r is None:
            return (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        return frames.euler_enu_to_ned(r.euler_rad), frames.quat_enu_to_ned(r.quat), frames.flu_to_frd(r.omega_radps)

    def attitude(self):
        (roll, pitch, yaw), _, (p, q, rr) = self._attitude_ned()
        return M.MAVLink_attitude_message(self.s.time_boot_ms(), roll, pitch, yaw, p, q, rr)

    def attitude_quaternion(self):
        _, qn, (p, q, rr) = self._attitude_ned()
        return M.MAVLink_attitude_quaternion_message(self.s.time_boot_ms(), qn[0], qn[1], qn[2], qn[3], p, q, rr,
                                                     [0.0, 0.0, 0.0, 0.0])

    def vfr_hud(self):
        r = self._reading()
        _, _, alt = self.lla()
        ve, vn, vu = r.vel_mps if r else (0.0, 0.0, 0.0)
        gs = math.hypot(ve, vn)
        yaw = frames.yaw_enu_to_ned(r.euler_rad[2]) if r else 0.0
        heading = int(round(math.degrees(frames.wrap_2pi(yaw)))) % 360
        return M.MAVLink_vfr_hud_message(gs, gs, heading, self.s.throttle_percent(), alt, vu)

    def altitude(self):
        r = self._reading()
        _, _, alt = self.lla()
        up = r.pos_m[2] if r else 0.0
        return M.MAVLink_altitude_message(self._usec(), alt, alt, -up, up, math.nan, math.nan)

    def home_position(self):
        lat, lon, alt = self.s.ap.home_position
        return M.MAVLink_home_position_message(
            frames.deg_to_e7(lat), frames.deg_to_e7(lon), frames.m_to_mm(alt), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
            0.0, 0.0, 0.0, self._usec())

    def extended_sys_state(self):
        return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_MC, self.s.landed_state())

    def system_time(self):
        import time

        return M.MAVLink_system_time_message(int(time.time() * 1e6), self.s.time_boot_ms())

    def _imu(self):
        r = self._reading()
        if r is None:
            return (0.0, 0.0, 9.81), (0.0, 0.0, 0.0)
        a = frames.flu_to_frd(r.accel_mps2)
        return (-a[0], -a[1], -a[2]), frames.flu_to_frd(r.omega_radps)

    def highres_imu(self):
        (ax, ay, az), (gx, gy, gz) = self._imu()
        _, _, alt = self.lla()
        return M.MAVLink_highres_imu_message(self._usec(), ax, ay, az, gx, gy, gz, 0.21, 0.0, 0.42, 1013.25, 0.0,
                                             alt, 25.0, 0x1FFF, 0)

    def scaled_imu(self):
        (ax, ay, az), (gx, gy, gz) = self._imu()
        return M.MAVLink_scaled_imu_message(self.s.time_boot_ms(), int(ax / 9.80665 * 1000), int(ay / 9.80665 * 1000),
                                            int(az / 9.80665 * 1000), int(gx * 1000), int(gy * 1000),
                                            int(gz * 1000), 210, 0, 420, 2500)

    def odometry(self):
        r = self._reading()
        x, y, z = frames.enu_to_ned(r.pos_m if r else (0.0, 0.0, 0.0))
        _, qn, (p, q, rr) = self._attitude_ned()
        vn, ve, vd = frames.enu_to_ned(r.vel_mps if r else (0.0, 0.0, 0.0))
        nan21 = [math.nan] * 21
        return M.MAVLink_odometry_message(self._usec(), M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_NED, x, y, z,
                                          list(qn), vn, ve, vd, p, q, rr, nan21, nan21, 0, M.MAV_ESTIMATOR_TYPE_GPS,
                                          100)

    def position_target_local_ned(self):
        ref = self.s.ap.last_ref
        if ref is None:
            return None
        x, y, z = frames.enu_to_ned(ref.pos_m)
        vx, vy, vz = frames.enu_to_ned(ref.vel_mps)
        ax, ay, az = frames.enu_to_ned(ref.acc_mps2)
        return M.MAVLink_position_target_local_ned_message(
            self.s.time_boot_ms(), M.MAV_FRAME_LOCAL_NED, 0, x, y, z, vx, vy, vz, ax, ay, az,
            frames.yaw_enu_to_ned(ref.yaw_rad), -ref.yaw_rate_radps)
