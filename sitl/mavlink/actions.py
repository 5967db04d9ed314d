"""Commands and messages for the extra PX4 modes and a few PX4 commands (autopilot/modes/ does the flying).

- MAV_CMD_DO_ORBIT (34): p1 radius (m, > 0 clockwise; NaN: keep / 1 m), p2 tangential speed (NaN: keep /
  1 m/s), p3 yaw behaviour (ORBIT_YAW_BEHAVIOUR; NaN: keep / front to centre), p5/p6 (x/y) centre (NaN or
  INT32_MAX: the current orbit's centre, else where the vehicle is), p7 (z) altitude AMSL whatever the frame
  (PX4's FlightTaskOrbit ignores it; MAVSDK's do_orbit sends AMSL in GLOBAL_RELATIVE_ALT_INT); NaN: keep.
  TEMPORARILY_REJECTED when not flying (PX4's answer to a mode whose requirements fail). PX4's Orbit mode
  (POSCTL sub 1) with ORBIT_EXECUTION_STATUS streamed at 2 Hz while orbiting.
- FOLLOW_TARGET: the target for Follow Me (AUTO sub 8, PX4's FLW_TGT_* parameters).
- MANUAL_CONTROL (x, y, r in [-1000, 1000], z in [0, 1000]) -> the sticks of Position, Altitude, Stabilized,
  Acro and Manual; RC loss after COM_RC_LOSS_T (scaled by --speed) -> NAV_RCL_ACT.
- SET_ATTITUDE_TARGET (offboard): quaternion (NED/FRD) and thrust [0, 1], or body rates (type_mask bit 7
  ignores the attitude, bits 0-2 the rates); restarts the offboard-loss timer like the position setpoints.
- MAV_CMD_DO_SET_HOME (179): p1 1 = here, else the given position; MAV_CMD_DO_SET_ROI_LOCATION (195) and
  DO_SET_ROI_NONE (197): the nose points at the ROI in Hold and Mission; PLAY_TUNE: accepted (no buzzer);
  STATUSTEXT from a ground station: written to the log's /events.
"""

from __future__ import annotations

import math

from autopilot.modes import AttitudeSetpoint
from sitl.mavlink import frames
from sitl.mavlink.commands import ACCEPTED, DENIED, TEMP_REJECTED, _nan
from sitl.mavlink.links import mavlink

M = mavlink
ORBIT_STATUS_INTERVAL_S = 0.5
IGNORE_RATES = 0b111
IGNORE_THRUST = 64
IGNORE_ATTITUDE = 128


class ActionService:
    def __init__(self, server) -> None:
        self.s = server
        c = server.commands
        c.register(M.MAV_CMD_DO_ORBIT, self.orbit)
        c.register(M.MAV_CMD_DO_SET_HOME, self.set_home)
        c.register(M.MAV_CMD_DO_SET_ROI_LOCATION, self.set_roi)
        c.register(M.MAV_CMD_DO_SET_ROI_NONE, self.roi_none)
        server.register("FOLLOW_TARGET", self.follow_target)
        server.register("MANUAL_CONTROL", self.manual_control)
        server.register("SET_ATTITUDE_TARGET", self.attitude_target)
        server.register("PLAY_TUNE", self.play_tune)
        server.register("STATUSTEXT", self.gcs_statustext)
        server.telemetry.register_stream(M.MAVLINK_MSG_ID_ORBIT_EXECUTION_STATUS, self.orbit_status,
                                         ORBIT_STATUS_INTERVAL_S)
        server.ap.set_link_time_scale(server.speed)
        self.tunes = 0
        self.center_ll: tuple | None = None  # (centre ENU, (lat, lon)) of the last commanded orbit

    # ------------------------------------------------------------------ commands
    def orbit(self, link, cmd) -> tuple[int, str]:
        ap = self.s.ap
        center = None
        if not (_nan(cmd.lat) or _nan(cmd.lon)):
            if not (-90.0 <= cmd.lat <= 90.0 and -180.0 <= cmd.lon <= 180.0):
                return DENIED, "orbit refused: centre out of range"
            center = ap.frame.horizontal_enu(cmd.lat, cmd.lon)
        alt = None if _nan(cmd.alt) else cmd.alt - ap.home[2]  # PX4 reads p7 as AMSL whatever the frame
        radius = math.nan if _nan(cmd.p1) else float(cmd.p1)
        speed = math.nan if _nan(cmd.p2) else float(cmd.p2)
        if ap.mode == "ORBIT" and ap.orbit is not None and _nan(cmd.p2):
            speed = ap.orbit.speed_mps
        yaw_b = -1 if _nan(cmd.p3) else int(cmd.p3)
        ok, why = ap.start_orbit(center, alt, radius, speed, yaw_b)
        if ok and center is not None:  # report the centre as it was given (no round trip through ENU)
            self.center_ll = (ap.orbit_status()[1], (float(cmd.lat), float(cmd.lon)))
        # PX4: a mode whose requirements fail (Orbit needs the vehicle armed and flying) is TEMPORARILY_REJECTED
        return (ACCEPTED, "") if ok else (TEMP_REJECTED, f"orbit refused: {why}")

    def set_home(self, link, cmd) -> tuple[int, str]:
        ap = self.s.ap
        if not _nan(cmd.p1) and cmd.p1 >= 0.5:
            lla = self.s.telemetry.lla()
        else:
            if _nan(cmd.lat) or _nan(cmd.lon) or not (-90 <= cmd.lat <= 90 and -180 <= cmd.lon <= 180):
                return DENIED, "set home refused: no valid position"
            alt = ap.home[2] if _nan(cmd.alt) else (cmd.alt if cmd.amsl else ap.home[2] + cmd.alt)
            lla = (float(cmd.lat), float(cmd.lon), float(alt))
        ap.set_home(lla)
        self.s.send_all(self.s.telemetry.home_position())
        return ACCEPTED, ""

    def set_roi(self, link, cmd) -> tuple[int, str]:
        ap = self.s.ap
        if _nan(cmd.lat) or _nan(cmd.lon):
            return DENIED, "ROI refused: no position"
        e, n = ap.frame.horizontal_enu(cmd.lat, cmd.lon)
        u = 0.0 if _nan(cmd.alt) else (cmd.alt - ap.home[2] if cmd.amsl else cmd.alt)
        ap.set_roi((e, n, u))
        return ACCEPTED, ""

    def roi_none(self, link, cmd) -> tuple[int, str]:
        self.s.ap.set_roi(None)
        return ACCEPTED, ""

    # ------------------------------------------------------------------ messages
    def follow_target(self, link, msg) -> None:
        lat, lon = frames.e7_to_deg(int(msg.lat)), frames.e7_to_deg(int(msg.lon))
        if not (math.isfinite(lat) and math.isfinite(lon) and -90 <= lat <= 90 and -180 <= lon <= 180):
            return
        ap = self.s.ap
        e, n = ap.frame.horizontal_enu(lat, lon)
        alt = float(msg.alt)
        u = alt - ap.home[2] if math.isfinite(alt) else 0.0
        vel = frames.ned_to_enu(tuple(msg.vel)) if int(msg.est_capabilities) & 2 else None
        ap.follow_target_update((e, n, u), vel)

    def manual_control(self, link, msg) -> None:
        if int(msg.target) not in (0, 1):
            return
        self.s.ap.manual_input(msg.x / 1000.0, msg.y / 1000.0, msg.z / 1000.0, msg.r / 1000.0)

    def attitude_target(self, link, msg) -> None:
        if not self.s.for_me(msg):
            return
        mask = int(msg.type_mask)
        thrust = float(msg.thrust)
        if mask & IGNORE_THRUST or not math.isfinite(thrust):
            thrust = 0.0
        if not mask & IGNORE_ATTITUDE:
            q = tuple(float(v) for v in msg.q)
            n = math.sqrt(sum(v * v for v in q))
            if not all(math.isfinite(v) for v in q) or n < 1e-6:
                return
            roll, pitch, yaw = frames.euler_ned_to_enu(frames.quat_to_euler(tuple(v / n for v in q)))
            rate_yaw = 0.0 if mask & 4 or not math.isfinite(msg.body_yaw_rate) else -float(msg.body_yaw_rate)
            sp = AttitudeSetpoint(roll, pitch, yaw, rate_yaw, None, thrust)
        elif (mask & IGNORE_RATES) != IGNORE_RATES:
            rates = (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate)
            if not all(math.isfinite(v) for v in rates):
                return
            sp = AttitudeSetpoint(body_rates=frames.frd_to_flu(rates), thrust=thrust)
        else:
            return
        self.s.ap.set_offboard_attitude(sp)
        self.s.offboard_seen()

    def play_tune(self, link, msg) -> None:
        if self.s.for_me(msg):
            self.tunes += 1

    def gcs_statustext(self, link, msg) -> None:
        rec = self.s.recorder
        if rec is not None and hasattr(rec, "on_event"):
            rec.on_event(self.s.sim.t_s, "info", f"ground station {msg.get_srcSystem()}: {msg.text}")

    # ------------------------------------------------------------------ stream
    def orbit_status(self):
        st = self.s.ap.orbit_status()
        if st is None:
            return None
        radius, (x, y), alt = st
        lat, lon, _ = self.s.ap.frame.to_geodetic((x, y, alt))
        if self.center_ll is not None and self.center_ll[0] == (x, y):
            lat, lon = self.center_ll[1]
        amsl = self.s.ap.home[2] + alt
        return M.MAVLink_orbit_execution_status_message(int(self.s.sim.t_s * 1e6), radius, M.MAV_FRAME_GLOBAL,
                                                        frames.deg_to_e7(lat), frames.deg_to_e7(lon), amsl)
