"""The vehicle's MAVLink side: links, message dispatch to the microservices, and the wall-clock failsafes.

sysid 1, compid 1, PX4 autopilot, quadrotor. Messages addressed to another system or component are left
alone. Per message, handling is wrapped: no input, however malformed, escapes the receive loop; failures are
counted (SYS_STATUS errors_comm) and the first few are logged to stderr.
Failsafes on wall time: data-link loss (no ground-station heartbeat for COM_DL_LOSS_T s; NAV_DLL_ACT says what
to do), offboard setpoint loss (1 s), and the pre-flight auto-disarm (COM_DISARM_PRFLT s armed on the ground).
"""

from __future__ import annotations

import math
import sys
import time

from sitl.mavlink import frames
from sitl.mavlink.commands import ACCEPTED, TEMP_REJECTED, CommandService, autopilot_version_msg
from sitl.mavlink.heartbeat_modes import (
    available_modes,
    current_mode,
    decode_custom_mode,
    heartbeat,
    mode_from_main_sub,
)
from sitl.mavlink.links import MAV_COMP_ID, MAV_SYS_ID, Link, mavlink
from sitl.mavlink.missions import MissionService
from sitl.mavlink.params import ParamService
from sitl.mavlink.telemetry import TelemetryService

M = mavlink
ESTIMATOR_ALIGN_S = 1.0  # sim time before the estimator (and GPS) report a good 3D solution
OFFBOARD_LOSS_S = 1.0  # PX4 COM_OF_LOSS_T
SEVERITY = {"emergency": 0, "alert": 1, "critical": 2, "error": 3, "warning": 4, "warn": 4, "notice": 5,
            "info": 6, "debug": 7}
STATUSTEXT_CHUNK = 50
MAX_LOGGED_ERRORS = 20


class MavlinkServer:
    def __init__(self, sim, links: list[Link], battery, recorder=None, speed: float = 1.0,
                 clock=time.monotonic) -> None:
        self.sim = sim
        self.ap = sim.autopilot
        self.params = sim.params
        self.battery = battery
        self.links = links
        self.recorder = recorder
        self.speed = float(speed)
        self.wall = clock
        self.ap.ready_after_s = ESTIMATOR_ALIGN_S
        self.missions = MissionService(self)
        self.params_service = ParamService(self)
        self.commands = CommandService(self)
        self.telemetry = TelemetryService(self)
        self.dispatch = {
            "HEARTBEAT": self._heartbeat_in,
            "COMMAND_LONG": self.commands.handle, "COMMAND_INT": self.commands.handle,
            "PARAM_REQUEST_LIST": self.params_service.handle, "PARAM_REQUEST_READ": self.params_service.handle,
            "PARAM_SET": self.params_service.handle,
            "SET_MODE": self._set_mode_msg,
            "TIMESYNC": self._timesync, "PING": self._ping,
            "SET_POSITION_TARGET_LOCAL_NED": self._sp_local, "SET_POSITION_TARGET_GLOBAL_INT": self._sp_global,
        }
        for t in ("MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_LIST",
                  "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT",
                  "MISSION_ACK"):
            self.dispatch[t] = self.missions.handle
        self.handler_errors = 0
        self.load_fraction = 0.0
        self.failsafe = False
        self._last_mode = self.ap.mode
        self._last_armed = self.ap.armed
        self._gcs_seen_wall: float | None = None
        self._dl_lost = False
        self._offboard_wall: float | None = None
        self._idle_since_wall: float | None = None
        self._battery_warned = 1
        self._statustext_id = 0
        self._events: list[tuple[str, str]] = []
        self.gcs: dict[int, tuple[int, int]] = {}  # link index -> (sysid, compid) of the ground station
        self.ap.listeners_event.append(lambda level, text: self._events.append((level, text)))

    # ------------------------------------------------------------------ addressing
    @staticmethod
    def for_me(msg) -> bool:
        ts = getattr(msg, "target_system", 0)
        if ts not in (0, MAV_SYS_ID):
            return False
        tc = getattr(msg, "target_component", 0)
        return tc in (0, MAV_COMP_ID)

    def gcs_target(self, link) -> tuple[int, int]:
        return self.gcs.get(link.index, (0, 0))

    # ------------------------------------------------------------------ sending
    def send(self, link: Link, msg) -> None:
        link.send(msg)
        if self.recorder is not None:
            self.recorder.mavlink(self.sim.t_s, "out", msg)

    def send_all(self, msg) -> None:
        for link in self.links:
            link.send(msg)
        if self.recorder is not None:
            self.recorder.mavlink(self.sim.t_s, "out", msg)

    def statustext(self, level: str, text: str) -> None:
        sev = SEVERITY.get(level, 6)
        data = text.encode("utf-8", errors="replace")
        if len(data) <= STATUSTEXT_CHUNK:
            self.send_all(M.MAVLink_statustext_message(sev, data, 0, 0))
            return
        self._statustext_id = self._statustext_id % 65535 + 1
        chunks = [data[i:i + STATUSTEXT_CHUNK] for i in range(0, len(data), STATUSTEXT_CHUNK)][:255]
        if len(chunks[-1]) == STATUSTEXT_CHUNK:
            chunks.append(b"")  # a full last chunk needs an empty terminator
        for k, c in enumerate(chunks):
            self.send_all(M.MAVLink_statustext_message(sev, c, self._statustext_id, k))

    def heartbeat_msg(self):
        return heartbeat(self.ap.mode, self.ap.armed, self.failsafe)

    # ------------------------------------------------------------------ state for the services
    def time_boot_ms(self) -> int:
        return int(self.sim.t_s * 1000) & 0xFFFFFFFF

    def estimator_ok(self) -> bool:
        return self.sim.t_s >= ESTIMATOR_ALIGN_S and self.ap.last_reading is not None

    def landed_state(self) -> int:
        """EXTENDED_SYS_STATE.landed_state, from the autopilot's land detector as PX4 reports it."""
        return getattr(M, "MAV_LANDED_STATE_" + self.ap.landed_state())

    def throttle_percent(self) -> int:
        u = self.sim.quad.last_u[0] if self.ap.armed else 0.0
        thrust_max = 4.0 * self.params["SIM_KF"] * self.params["SIM_MOT_WMAX"] ** 2
        return int(max(0.0, min(100.0, 100.0 * u / thrust_max)))

    def bad_input_count(self) -> int:
        return self.handler_errors + sum(link.bad_frames for link in self.links)

    def requestable(self, msg_id: int, cmd) -> list | None:
        """REQUEST_MESSAGE: the messages to send after the ACK, or None (UNSUPPORTED)."""
        if msg_id == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return [autopilot_version_msg()]
        if msg_id == M.MAVLINK_MSG_ID_AVAILABLE_MODES:
            p2 = cmd.p2
            return available_modes(0 if p2 is None or math.isnan(p2) else int(p2))
        if msg_id == M.MAVLINK_MSG_ID_MISSION_CURRENT:
            return [self.missions.mission_current_msg()]
        if msg_id == M.MAVLINK_MSG_ID_PARAM_VALUE:
            return None
        if self.telemetry.streamable(msg_id):
            m = self.telemetry.message(msg_id)
            return [m] if m is not None else None
        return None

    def change_mode(self, mode: str) -> tuple[int, str]:
        ap = self.ap
        if mode == "READY" and ap.armed and not ap.landed:
            return TEMP_REJECTED, "mode Ready refused: flying"
        if mode in ("TAKEOFF",) and not self.estimator_ok():
            return TEMP_REJECTED, "mode Takeoff refused: estimator not aligned yet"
        if mode == ap.mode and mode in ("HOLD", "RTL", "LAND", "TAKEOFF") and ap.armed:
            return ACCEPTED, ""  # already there: PX4 acknowledges and keeps going
        ok, why = ap.set_mode(mode)
        if ok:
            if mode == "OFFBOARD":
                self._offboard_wall = self.wall()
            return ACCEPTED, ""
        return TEMP_REJECTED, f"mode {mode} refused: {why}"  # PX4: a denied mode change

    # ------------------------------------------------------------------ message handlers
    def _heartbeat_in(self, link, msg) -> None:
        if msg.type == M.MAV_TYPE_GCS:
            self.gcs[link.index] = (msg.get_srcSystem(), msg.get_srcComponent())
            self._gcs_seen_wall = self.wall()
            if self._dl_lost:
                self._dl_lost = False
                self.statustext("info", "data link regained")

    def _set_mode_msg(self, link, msg) -> None:
        if msg.target_system not in (0, MAV_SYS_ID):
            return
        if not int(msg.base_mode) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self.statustext("warning", "SET_MODE without custom mode ignored")
            return
        main, sub = decode_custom_mode(msg.custom_mode)
        mode = mode_from_main_sub(main, sub)
        if mode is None:
            self.statustext("warning", f"mode main {main} sub {sub} is not available")
            return
        result, why = self.change_mode(mode)
        if result != ACCEPTED and why:
            self.statustext("warning", why)

    def _timesync(self, link, msg) -> None:
        if int(msg.tc1) == 0:
            self.send(link, M.MAVLink_timesync_message(int(self.sim.t_s * 1e9) + 1, int(msg.ts1)))

    def _ping(self, link, msg) -> None:
        if int(msg.target_system) == 0:
            self.send(link, M.MAVLink_ping_message(int(msg.time_usec), int(msg.seq), msg.get_srcSystem(),
                                                   msg.get_srcComponent()))

    def _offboard_sp(self, pos_enu, vel_enu, mask: int, yaw: float, yaw_rate: float) -> None:
        ap = self.ap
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
        self._offboard_wall = self.wall()

    def _sp_local(self, link, msg) -> None:
        if not self.for_me(msg):
            return
        frame = int(msg.coordinate_frame)
        body = frame in (M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED, M.MAV_FRAME_BODY_FRD)
        if frame not in (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED) and not body:
            return
        pos_ned, vel_ned = (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz)
        if body:  # forward-right-down, turned by the current heading
            psi = frames.yaw_enu_to_ned(self.ap.yaw)
            c, s_ = math.cos(psi), math.sin(psi)
            pos_ned = (c * msg.x - s_ * msg.y, s_ * msg.x + c * msg.y, msg.z)
            vel_ned = (c * msg.vx - s_ * msg.vy, s_ * msg.vx + c * msg.vy, msg.vz)
        pos = frames.ned_to_enu(pos_ned)
        if frame != M.MAV_FRAME_LOCAL_NED:  # offsets from where the vehicle is
            here = self.ap.pos
            pos = (here[0] + pos[0], here[1] + pos[1], here[2] + pos[2])
        self._offboard_sp(pos, frames.ned_to_enu(vel_ned), int(msg.type_mask), msg.yaw, msg.yaw_rate)

    def _sp_global(self, link, msg) -> None:
        if not self.for_me(msg):
            return
        frame = int(msg.coordinate_frame)
        lat, lon = frames.e7_to_deg(int(msg.lat_int)), frames.e7_to_deg(int(msg.lon_int))
        if math.isnan(lat) or math.isnan(lon):
            return
        alt = float(msg.alt)
        e, n = self.ap.frame.horizontal_enu(lat, lon)
        u = alt - self.ap.home[2] if frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT) else alt
        self._offboard_sp((e, n, u), frames.ned_to_enu((msg.vx, msg.vy, msg.vz)), int(msg.type_mask), msg.yaw,
                          msg.yaw_rate)

    # ------------------------------------------------------------------ the loop's two calls
    def poll(self) -> int:
        """Receive and handle everything waiting on every link. Returns the number of messages handled."""
        n = 0
        for link in self.links:
            for msg in link.receive():
                n += 1
                if self.recorder is not None:
                    try:
                        self.recorder.mavlink(self.sim.t_s, "in", msg)
                    except Exception:  # noqa: BLE001 - logging must not take the vehicle down
                        pass
                h = self.dispatch.get(msg.get_type())
                if h is None:
                    continue  # a message we do not serve: ignored quietly
                try:
                    h(link, msg)
                except Exception as exc:  # noqa: BLE001 - no input may escape the receive loop
                    self.handler_errors += 1
                    if self.handler_errors <= MAX_LOGGED_ERRORS:
                        print(f"sitl run: bad {msg.get_type()} from {msg.get_srcSystem()}/"
                              f"{msg.get_srcComponent()} ignored: {type(exc).__name__}: {exc}", file=sys.stderr)
        return n

    def tick(self, now: float) -> None:
        """Periodic work after the physics caught up: events, failsafes, transfers, telemetry."""
        try:
            self._tick(now)
        except Exception as exc:  # noqa: BLE001 - the vehicle keeps flying and talking
            self.handler_errors += 1
            if self.handler_errors <= MAX_LOGGED_ERRORS:
                print(f"sitl run: periodic work failed: {type(exc).__name__}: {exc}", file=sys.stderr)

    def _tick(self, now: float) -> None:
        ap = self.ap
        for level, text in self._events:
            self.statustext(level, text)
        self._events.clear()
        self._failsafes(now)
        if ap.mode != self._last_mode or ap.armed != self._last_armed:
            self._last_mode, self._last_armed = ap.mode, ap.armed
            self.send_all(self.heartbeat_msg())
            self.telemetry.reset_heartbeat(now)
            self.missions._mark()
            self.send_all(self.telemetry.extended_sys_state())
            self.send_all(current_mode(ap.mode))
        self.params_service.tick()
        self.missions.tick(now)
        self.telemetry.tick(now)

    def _failsafes(self, now: float) -> None:
        ap, p = self.ap, self.params
        # pre-flight auto-disarm: armed on the ground without taking off
        if ap.armed and ap.idle_on_ground and ap.mode not in ("TAKEOFF",) and ap._landed_since is None:
            if self._idle_since_wall is None:
                self._idle_since_wall = now
            limit = p["COM_DISARM_PRFLT"]
            if limit > 0 and now - self._idle_since_wall >= limit:
                ap.disarm(reason="auto-disarm: no take-off")
                self._idle_since_wall = None
        else:
            self._idle_since_wall = None
        # offboard setpoints stopped
        if ap.mode == "OFFBOARD" and self._offboard_wall is not None and now - self._offboard_wall > OFFBOARD_LOSS_S:
            self.statustext("warning", "offboard setpoints lost: holding")
            ap.set_mode("HOLD")
        # data link
        action = int(p["NAV_DLL_ACT"])
        if self._gcs_seen_wall is not None and not self._dl_lost and now - self._gcs_seen_wall > p["COM_DL_LOSS_T"]:
            self._dl_lost = True
            self.statustext("critical", "data link lost")
            if action and ap.armed and not ap.landed:
                mode = {1: "HOLD", 2: "RTL", 3: "LAND", 5: "RTL", 6: "LAND"}.get(action)
                if mode:
                    self.statustext("warning", f"data link lost: switching to {mode}")
                    ap.set_mode(mode)
        # battery
        cs = self.battery.charge_state
        if cs > self._battery_warned:
            self._battery_warned = cs
            word = {2: "low", 3: "critical", 4: "emergency"}[cs]
            self.statustext("critical" if cs >= 3 else "warning",
                            f"battery {word}: {self.battery.remaining * 100:.0f}% remaining")
        self.failsafe = self._dl_lost and bool(action) or cs >= 3

    def close(self) -> None:
        for link in self.links:
            link.close()
