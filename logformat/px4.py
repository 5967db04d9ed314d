"""Flight samples -> PX4 uORB topics in a ULog file, with PX4's topic and field names where the meaning matches.

Used by both sides: the vehicle's log writer (`sitl fly|run --ulog`) and `gcs analyze --ulog` (from an MCAP
log). Input: samples with the FlightSample attribute names (logformat.schema), battery readings, events, the
parameter table. Frames: our ENU/FLU becomes PX4's NED/FRD here (x_ned = y_enu, y_ned = x_enu,
z_ned = -z_enu; roll, -pitch, pi/2 - yaw). Times: ULog timestamps are microseconds of sim time since the
run's start (PX4: since boot).

| PX4 topic | rate | from |
|---|---|---|
| vehicle_local_position | 100 Hz | truth pos_m, vel_mps, acceleration by finite difference, ref = home |
| vehicle_local_position_setpoint | 100 Hz | ref_pos_m, ref_vel_mps, ref_acc_mps2, ref_yaw_rad |
| vehicle_attitude | 100 Hz | truth attitude (q, FRD -> NED) |
| vehicle_global_position | 10 Hz | truth lla |
| sensor_combined | 100 Hz | ideal IMU: body rates, specific force from the truth |
| actuator_outputs | 100 Hz | commanded rotor speeds, rad/s (output[0..3]; PX4 writes PWM or normalized values) |
| vehicle_status | 1 Hz and on change | arming_state, nav_state from armed and mode |
| input_rc | 1 Hz | no RC in the simulator: rc_lost true, channel_count 0 |
| battery_status | as given | the vehicle's BATTERY_STATUS (voltage, current, remaining) |
"""

from __future__ import annotations

import math
from typing import Any, BinaryIO

from logformat.ulog import UlogWriter

G_MPS2 = 9.80665
# PX4 vehicle_status.nav_state
NAV_STATE = {"MANUAL": 0, "ALTCTL": 1, "POSCTL": 2, "MISSION": 3, "HOLD": 4, "READY": 4, "RTL": 5,
             "OFFBOARD": 14, "STABILIZED": 15, "TAKEOFF": 17, "LAND": 18, "FOLLOW": 19, "ORBIT": 21}
ARMING_DISARMED, ARMING_ARMED = 1, 2

TOPICS: dict[str, list[str]] = {
    "vehicle_local_position": [
        "uint64_t timestamp", "uint64_t timestamp_sample", "bool xy_valid", "bool z_valid", "bool v_xy_valid",
        "bool v_z_valid", "float x", "float y", "float z", "float vx", "float vy", "float vz", "float ax",
        "float ay", "float az", "float heading", "bool xy_global", "bool z_global", "uint64_t ref_timestamp",
        "double ref_lat", "double ref_lon", "float ref_alt", "float eph", "float epv"],
    "vehicle_local_position_setpoint": [
        "uint64_t timestamp", "float x", "float y", "float z", "float yaw", "float vx", "float vy", "float vz",
        "float[3] acceleration"],
    "vehicle_attitude": ["uint64_t timestamp", "uint64_t timestamp_sample", "float[4] q"],
    "vehicle_global_position": [
        "uint64_t timestamp", "uint64_t timestamp_sample", "double lat", "double lon", "float alt", "float eph",
        "float epv", "bool dead_reckoning"],
    "sensor_combined": [
        "uint64_t timestamp", "float[3] gyro_rad", "uint32_t gyro_integral_dt",
        "int32_t accelerometer_timestamp_relative", "float[3] accelerometer_m_s2",
        "uint32_t accelerometer_integral_dt"],
    "actuator_outputs": ["uint64_t timestamp", "uint32_t noutputs", "float[16] output"],
    "vehicle_status": [
        "uint64_t timestamp", "uint64_t armed_time", "uint64_t nav_state_timestamp", "uint8_t arming_state",
        "uint8_t nav_state", "uint8_t nav_state_user_intention", "uint8_t vehicle_type", "bool failsafe",
        "uint8_t system_type", "uint8_t system_id", "uint8_t component_id", "bool is_vtol", "uint8_t hil_state"],
    "input_rc": [
        "uint64_t timestamp", "uint64_t timestamp_last_signal", "uint8_t channel_count", "int32_t rssi",
        "bool rc_failsafe", "bool rc_lost", "uint16_t[18] values"],
    "battery_status": [
        "uint64_t timestamp", "bool connected", "float voltage_v", "float current_a", "float discharged_mah",
        "float remaining", "uint8_t cell_count", "uint8_t id"],
}


def ned(v: tuple) -> tuple[float, float, float]:
    return v[1], v[0], -v[2]


def quat_ned_frd(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """(w, x, y, z) body FRD -> NED from ENU/FLU Euler angles (ZYX)."""
    r, p, y = roll, -pitch, math.pi / 2 - yaw
    cr, sr, cp, sp, cy, sy = (math.cos(r / 2), math.sin(r / 2), math.cos(p / 2), math.sin(p / 2),
                              math.cos(y / 2), math.sin(y / 2))
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


def _rotate_world_to_body(q: tuple, v: tuple) -> tuple[float, float, float]:
    """v (world) in the body frame of quaternion q = (w, x, y, z) body -> world: R(q)^T v."""
    w, x, y, z = q
    vx, vy, vz = v
    return ((1 - 2 * (y * y + z * z)) * vx + 2 * (x * y + w * z) * vy + 2 * (x * z - w * y) * vz,
            2 * (x * y - w * z) * vx + (1 - 2 * (x * x + z * z)) * vy + 2 * (y * z + w * x) * vz,
            2 * (x * z + w * y) * vx + 2 * (y * z - w * x) * vy + (1 - 2 * (x * x + y * y)) * vz)


class Px4UlogExporter:
    """Writes one ULog: ``sample(s)`` at the sample rate, ``battery``, ``event``; ``close()`` at the end."""

    def __init__(self, stream: BinaryIO, params: dict[str, float | int], info: dict[str, Any],
                 home_lla: tuple[float, float, float], sample_rate_hz: float = 100.0) -> None:
        self._w = UlogWriter(stream, 0)
        self._home = tuple(float(v) for v in home_lla)
        self._dt_us = int(round(1e6 / sample_rate_hz))
        base = {"sys_name": "coastal-sitl", "ver_hw": "SITL", "sys_mcu": "python", "time_ref_utc": 0}
        base.update(info)
        for topic, fields in TOPICS.items():
            self._w.add_format(topic, fields)
        for key, value in base.items():
            self._w.info(key, value)
        for name, value in sorted(params.items()):
            self._w.parameter(name, value)
        for topic in TOPICS:
            self._w.subscribe(topic)
        self._n = 0
        self._prev: tuple[float, tuple] | None = None
        self._status: tuple | None = None
        self._status_t_us = -10**12
        self._armed_us = 0
        self._nav_t_us = 0
        self._last_us = 0

    @staticmethod
    def us(t_s: float) -> int:
        return max(0, int(round(t_s * 1e6)))

    def sample(self, s: Any) -> None:
        t = self.us(s.t_s)
        self._last_us = t
        w = self._w
        pos, vel = ned(s.pos_m), ned(s.vel_mps)
        if self._prev is not None and s.t_s > self._prev[0]:
            dt = s.t_s - self._prev[0]
            acc = tuple((a - b) / dt for a, b in zip(s.vel_mps, self._prev[1], strict=True))
        else:
            acc = (0.0, 0.0, 0.0)
        self._prev = (s.t_s, tuple(s.vel_mps))
        heading = math.pi / 2 - s.euler_rad[2]
        heading = math.atan2(math.sin(heading), math.cos(heading))
        lat, lon, alt = self._home
        w.write("vehicle_local_position", (t, t, True, True, True, True, *pos, *vel, *ned(acc), heading, True,
                                           True, 0, lat, lon, alt, 0.0, 0.0))
        ref_yaw = math.atan2(math.cos(s.ref_yaw_rad), math.sin(s.ref_yaw_rad))  # pi/2 - yaw, wrapped
        w.write("vehicle_local_position_setpoint", (t, *ned(s.ref_pos_m), ref_yaw, *ned(s.ref_vel_mps),
                                                    *ned(s.ref_acc_mps2)))
        w.write("vehicle_attitude", (t, t, *quat_ned_frd(*s.euler_rad)))
        if self._n % 10 == 0:
            w.write("vehicle_global_position", (t, t, s.lla[0], s.lla[1], s.lla[2], 0.0, 0.0, False))
        om = s.omega_radps
        spec = (acc[0], acc[1], acc[2] + G_MPS2)  # specific force, world ENU
        fb = _rotate_world_to_body(s.quat, spec)
        w.write("sensor_combined", (t, om[0], -om[1], -om[2], self._dt_us, 0, fb[0], -fb[1], -fb[2], self._dt_us))
        cmd = tuple(s.rotor_cmd_radps)
        w.write("actuator_outputs", (t, len(cmd), *cmd, *([0.0] * (16 - len(cmd)))))
        nav = NAV_STATE.get(str(s.mode).upper(), 0)
        armed = bool(s.armed)
        status = (armed, nav)
        if status != self._status or t - self._status_t_us >= 1_000_000:
            if self._status is None or armed != self._status[0]:
                self._armed_us = t if armed else 0
            if self._status is None or nav != self._status[1]:
                self._nav_t_us = t
            self._status, self._status_t_us = status, t
            w.write("vehicle_status", (t, self._armed_us, self._nav_t_us, ARMING_ARMED if armed else ARMING_DISARMED,
                                       nav, nav, 2, False, 2, 1, 1, False, 1))
            w.write("input_rc", (t, 0, 0, -1, True, True, *([0] * 18)))
        self._n += 1

    def battery(self, t_s: float, voltage_v: float, current_a: float, remaining: float,
                discharged_mah: float = float("nan"), cells: int = 0) -> None:
        t = max(self.us(t_s), self._last_us)
        self._w.write("battery_status", (t, True, voltage_v, current_a, discharged_mah, remaining, cells, 0))

    def battery_from_mavlink(self, t_s: float, d: dict) -> None:
        """From a BATTERY_STATUS message's fields (mV cells, cA, percent)."""
        cells = [v for v in d.get("voltages", []) if v not in (None, 65535)]
        volts = sum(cells) / 1000.0 if cells else float("nan")
        cur = d.get("current_battery")
        pct = d.get("battery_remaining")
        cons = d.get("current_consumed")
        self.battery(t_s, volts, float("nan") if cur in (None, -1) else cur / 100.0,
                     float("nan") if pct in (None, -1) else pct / 100.0,
                     float("nan") if cons in (None, -1) else float(cons), len(cells))

    def event(self, t_s: float, level: str, text: str) -> None:
        self._w.log(max(self.us(t_s), 0), level, text)

    def close(self) -> None:
        self._w.flush()


def params_from_run_config(cfg: dict[str, Any]) -> dict[str, float | int]:
    """The run's parameters (run_config "params": JSON string or dict) as ULog parameters."""
    import json

    raw = cfg.get("params", {})
    if isinstance(raw, str):
        raw = json.loads(raw) if raw else {}
    return {str(k): (int(v) if isinstance(v, int) and not isinstance(v, bool) else float(v))
            for k, v in raw.items() if isinstance(v, (int, float))}
