"""The offboard microservice: SET_POSITION_TARGET_LOCAL_NED and SET_POSITION_TARGET_GLOBAL_INT.

Local frames LOCAL_NED, LOCAL_OFFSET_NED and the body frames (BODY_NED, BODY_OFFSET_NED, BODY_FRD: turned by
the heading); position, or velocity only (type_mask), yaw or yaw rate. Every accepted setpoint restarts the
server's offboard-loss timer (server.offboard_seen). NED -> ENU through sitl.mavlink.frames.
"""

from __future__ import annotations

import math

from sitl.mavlink import frames
from sitl.mavlink.links import mavlink

M = mavlink
BODY_FRAMES = (M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED, M.MAV_FRAME_BODY_FRD)
LOCAL_FRAMES = (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED)


class OffboardService:
    def __init__(self, server) -> None:
        self.s = server
        server.register("SET_POSITION_TARGET_LOCAL_NED", self.sp_local)
        server.register("SET_POSITION_TARGET_GLOBAL_INT", self.sp_global)

    def _setpoint(self, pos_enu, vel_enu, mask: int, yaw: float, yaw_rate: float) -> None:
        ap = self.s.ap
        use_pos = (mask & 0b111) != 0b111
        use_vel = (mask & 0b111000) != 0b111000
        yaw_enu = None if (mask & 1024) or not math.isfinite(yaw) else frames.yaw_ned_to_enu(yaw)
        rate = 0.0 if (mask & 2048) or not math.isfinite(yaw_rate) else -yaw_rate
        vel = vel_enu if use_vel and all(math.isfinite(v) for v in vel_enu) else (0.0, 0.0, 0.0)
        if use_pos and all(math.isfinite(v) for v in pos_enu):
            ap.set_offboard_setpoint(pos_enu, vel, yaw_enu, rate)
        elif use_vel:
            ap.set_offboard_setpoint(None, vel, yaw_enu, rate)
        else:
            return
        self.s.offboard_seen()

    def sp_local(self, link, msg) -> None:
        if not self.s.for_me(msg):
            return
        frame = int(msg.coordinate_frame)
        body = frame in BODY_FRAMES
        if frame not in LOCAL_FRAMES and not body:
            return
        pos_ned, vel_ned = (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz)
        if body:  # forward-right-down, turned by the current heading
            psi = frames.yaw_enu_to_ned(self.s.ap.yaw)
            c, s_ = math.cos(psi), math.sin(psi)
            pos_ned = (c * msg.x - s_ * msg.y, s_ * msg.x + c * msg.y, msg.z)
            vel_ned = (c * msg.vx - s_ * msg.vy, s_ * msg.vx + c * msg.vy, msg.vz)
        pos = frames.ned_to_enu(pos_ned)
        if frame != M.MAV_FRAME_LOCAL_NED:  # offsets from where the vehicle is
            here = self.s.ap.pos
            pos = (here[0] + pos[0], here[1] + pos[1], here[2] + pos[2])
        self._setpoint(pos, frames.ned_to_enu(vel_ned), int(msg.type_mask), msg.yaw, msg.yaw_rate)

    def sp_global(self, link, msg) -> None:
        if not self.s.for_me(msg):
            return
        frame = int(msg.coordinate_frame)
        lat, lon = frames.e7_to_deg(int(msg.lat_int)), frames.e7_to_deg(int(msg.lon_int))
        if math.isnan(lat) or math.isnan(lon):
            return
        alt = float(msg.alt)
        ap = self.s.ap
        e, n = ap.frame.horizontal_enu(lat, lon)
        u = alt - ap.home[2] if frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT) else alt
        self._setpoint((e, n, u), frames.ned_to_enu((msg.vx, msg.vy, msg.vz)), int(msg.type_mask), msg.yaw,
                       msg.yaw_rate)
