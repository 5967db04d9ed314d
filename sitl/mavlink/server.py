"""The vehicle's MAVLink side: links and message dispatch to the microservices. It only translates.

sysid 1, compid 1, PX4 autopilot, quadrotor. Messages addressed to another system or component are left
alone. Per message, handling is wrapped: no input, however malformed, escapes the receive loop; failures are
counted (SYS_STATUS errors_comm) and the first few are logged to stderr.
The failsafes are the commander's (autopilot/commander.py, on sim time): this side reports the ground-station
heartbeats it sees (`ap.gcs_heartbeat()`) and the speed factor that PX4 SITL scales the link timeouts by.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable

from sitl.mavlink.actions import ActionService
from sitl.mavlink.commands import ACCEPTED, TEMP_REJECTED, CommandService
from sitl.mavlink.failure import FailureService
from sitl.mavlink.flight_logs import LogService
from sitl.mavlink.ftp import FtpService
from sitl.mavlink.ftp_tree import VirtualTree
from sitl.mavlink.heartbeat_modes import (
    available_modes,
    current_mode,
    decode_custom_mode,
    heartbeat,
    mode_from_main_sub,
)
from sitl.mavlink.links import MAV_COMP_ID, MAV_SYS_ID, Link, mavlink
from sitl.mavlink.metadata import MetadataService
from sitl.mavlink.missions import MissionService
from sitl.mavlink.offboard import OffboardService
from sitl.mavlink.param_pack import pack_params
from sitl.mavlink.params import ParamService
from sitl.mavlink.sensor_streams import SensorStreams
from sitl.mavlink.telemetry import TelemetryService

SERVICES: list[Callable] = []  # further services: constructors taking the server, run after the core ones

M = mavlink
ESTIMATOR_ALIGN_S = 1.0  # sim time before the estimator (and GPS) report a good 3D solution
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
        self.battery = self.ap.battery  # what the flight software estimates (the world's pack is `battery`)
        self.links = links
        self.recorder = recorder
        self.speed = float(speed)
        self.wall = clock
        self.ap.set_alignment_time(ESTIMATOR_ALIGN_S)
        self.ap.set_link_time_scale(self.speed)
        self.handlers: dict[str, list[Callable]] = {}  # message type -> the services' handlers (link, msg)
        self.requests: dict[int, Callable] = {}  # REQUEST_MESSAGE id -> fn(cmd) -> [messages] | None
        self.tickers: list[Callable[[float], None]] = []  # the services' periodic work, fn(wall now)
        self.register("HEARTBEAT", self._heartbeat_in)
        self.register("SET_MODE", self._set_mode_msg)
        self.register("TIMESYNC", self._timesync)
        self.register("PING", self._ping)
        self.register_request(M.MAVLINK_MSG_ID_AVAILABLE_MODES, self._available_modes)
        # each service registers its own handlers, streams and requestable messages (MAVSDK-plugin style)
        self.commands = CommandService(self)
        self.telemetry = TelemetryService(self)
        self.missions = MissionService(self)
        self.params_service = ParamService(self)
        self.offboard = OffboardService(self)
        self.ftp = FtpService(self, VirtualTree())
        self.metadata = MetadataService(self, self.ftp.tree)
        self.logs = LogService(self)
        self.ftp.tree.mount("fs/microsd/log", self.logs.directory)
        self.ftp.tree.add_file("@PARAM/param.pck", lambda: pack_params(self.params))
        self.sensor_streams = SensorStreams(self)  # raw sensors, ESTIMATOR_STATUS, sensor/AHRS health
        self.failures = FailureService(self)  # MAV_CMD_INJECT_FAILURE
        self.actions = ActionService(self)
        for extra in SERVICES:
            extra(self)
        self.handler_errors = 0
        self.load_fraction = 0.0
        self._last_mode = self.ap.mode
        self._last_armed = self.ap.armed
        self._statustext_id = 0
        self._events: list[tuple[str, str]] = []
        self.gcs: dict[int, tuple[int, int]] = {}  # link index -> (sysid, compid) of the ground station
        self.ap.listeners_event.append(lambda level, text: self._events.append((level, text)))

    # ------------------------------------------------------------------ registration (services call these)
    def register(self, msg_type: str, handler: Callable) -> None:
        """handler(link, msg) is called for every received message of this type (several may listen)."""
        self.handlers.setdefault(msg_type, []).append(handler)

    def register_request(self, msg_id: int, fn: Callable) -> None:
        """REQUEST_MESSAGE msg_id: fn(cmd) returns the messages to send after the ACK, or None (refused)."""
        self.requests[msg_id] = fn

    def register_tick(self, fn: Callable[[float], None]) -> None:
        """fn(now) runs on every tick after the physics caught up (now: the server's wall clock)."""
        self.tickers.append(fn)

    def offboard_seen(self) -> None:
        """An offboard setpoint arrived: the commander restarts its offboard-loss timer (on sim time)."""
        self.ap.offboard_setpoint_seen()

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
    def send(self, link: Link, msg, log: bool = True) -> None:
        """msg on one link, logged on /mavlink/out unless `log` is False (the telemetry's second link of a
        pass: one message sent on several links is one log entry, as send_all's)."""
        link.send(msg)
        if log and self.recorder is not None:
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
        return heartbeat(self.ap.mode, self.ap.armed, self.ap.in_failsafe)

    # ------------------------------------------------------------------ state for the services
    def time_boot_ms(self) -> int:
        return int(self.sim.t_s * 1000) & 0xFFFFFFFF

    def estimator_ok(self) -> bool:
        return self.sim.t_s >= ESTIMATOR_ALIGN_S and self.ap.last_reading is not None and self.sim.estimator.ready

    def landed_state(self) -> int:
        """EXTENDED_SYS_STATE.landed_state, from the autopilot's land detector as PX4 reports it."""
        return getattr(M, "MAV_LANDED_STATE_" + self.ap.landed_state())

    def throttle_percent(self) -> int:
        u = self.ap.last_out.u[0] if self.ap.armed and self.ap.last_out is not None else 0.0
        thrust_max = 4.0 * self.params["AP_KF"] * self.params["AP_MOT_WMAX"] ** 2
        return int(max(0.0, min(100.0, 100.0 * u / thrust_max)))

    def bad_input_count(self) -> int:
        return self.handler_errors + sum(link.bad_frames for link in self.links)

    def requestable(self, msg_id: int, cmd) -> list | None:
        """REQUEST_MESSAGE: the messages to send after the ACK, or None (UNSUPPORTED)."""
        fn = self.requests.get(msg_id)
        if fn is not None:
            return fn(cmd)
        if self.telemetry.streamable(msg_id):
            m = self.telemetry.message(msg_id)
            return [m] if m is not None else None
        return None

    @staticmethod
    def _available_modes(cmd) -> list | None:
        p2 = cmd.p2
        return available_modes(0 if p2 is None or math.isnan(p2) else int(p2))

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
                self.offboard_seen()
            return ACCEPTED, ""
        return TEMP_REJECTED, f"mode {mode} refused: {why}"  # PX4: a denied mode change

    # ------------------------------------------------------------------ message handlers
    def _heartbeat_in(self, link, msg) -> None:
        if msg.type == M.MAV_TYPE_GCS:
            self.gcs[link.index] = (msg.get_srcSystem(), msg.get_srcComponent())
            self.ap.gcs_heartbeat()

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
                for h in self.handlers.get(msg.get_type(), ()):  # none: a message we do not serve, ignored
                    try:
                        h(link, msg)
                    except Exception as exc:  # noqa: BLE001 - no input may escape the receive loop
                        self.handler_errors += 1
                        if self.handler_errors <= MAX_LOGGED_ERRORS:
                            print(f"sitl run: bad {msg.get_type()} from {msg.get_srcSystem()}/"
                                  f"{msg.get_srcComponent()} ignored: {type(exc).__name__}: {exc}",
                                  file=sys.stderr)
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
        if ap.mode != self._last_mode or ap.armed != self._last_armed:
            self._last_mode, self._last_armed = ap.mode, ap.armed
            self.send_all(self.heartbeat_msg())
            self.telemetry.reset_heartbeat(now)
            self.missions.mark_current()
            self.send_all(self.telemetry.extended_sys_state())
            self.send_all(current_mode(ap.mode))
        self.params_service.tick()
        self.missions.tick(now)
        for fn in self.tickers:
            fn(now)
        self.telemetry.tick(now)
        for link in self.links:  # radio-like links (sitl/mavlink/linkfaults.py) report their radio
            status = link.injector.radio_status_due(now) if link.injector is not None else None
            if status is not None:
                self.send(link, M.MAVLink_radio_status_message(*status))

    def close(self) -> None:
        for link in self.links:
            link.close()
