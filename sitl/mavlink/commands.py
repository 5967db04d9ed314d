"""The command microservice: COMMAND_LONG and COMMAND_INT, each answered with one COMMAND_ACK.

Supported: arm/disarm (p2 21196 forces: arm without checks, disarm in the air = kill), take-off (MAVSDK's
all-NaN form uses MIS_TAKEOFF_ALT; QGC's p7 is the target altitude AMSL), land, return, DO_REPOSITION (goto
and hold; all-NaN position = pause here), DO_CHANGE_SPEED, DO_SET_MISSION_CURRENT, MISSION_START,
DO_SET_MODE, flight termination, REQUEST_MESSAGE, SET_MESSAGE_INTERVAL / GET_MESSAGE_INTERVAL (per link),
REQUEST_AUTOPILOT_CAPABILITIES and the legacy GET_HOME_POSITION. Result codes are PX4's (Commander::handle_command):
a refused arm, disarm or mode change is TEMPORARILY_REJECTED, a bad parameter DENIED, an unknown command or
an ARM_DISARM param1 that rounds to neither 0 nor 1 UNSUPPORTED.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.mission.model import AMSL_FRAMES
from sitl.mavlink import frames
from sitl.mavlink.heartbeat_modes import mode_from_command
from sitl.mavlink.links import mavlink

M = mavlink
FORCE_MAGIC = 21196
ACCEPTED = M.MAV_RESULT_ACCEPTED
TEMP_REJECTED = M.MAV_RESULT_TEMPORARILY_REJECTED
DENIED = M.MAV_RESULT_DENIED
UNSUPPORTED = M.MAV_RESULT_UNSUPPORTED
FAILED = M.MAV_RESULT_FAILED

# PX4 v1.15.0, official release: major << 24 | minor << 16 | patch << 8 | FIRMWARE_VERSION_TYPE_OFFICIAL
FLIGHT_SW_VERSION = (1 << 24) | (15 << 16) | (0 << 8) | M.FIRMWARE_VERSION_TYPE_OFFICIAL
CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
                | M.MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
                | M.MAV_PROTOCOL_CAPABILITY_FTP)
VENDOR_ID, PRODUCT_ID = 0x26AC, 0x0011  # what PX4 SITL reports
UID = 0x53414C494E4153  # "SALINAS"


@dataclass(slots=True)
class Cmd:
    """A command from either message, positions decoded (NaN = not given)."""

    command: int
    p1: float
    p2: float
    p3: float
    p4: float
    lat: float
    lon: float
    alt: float
    amsl: bool  # alt is above mean sea level (else above home)
    sysid: int
    compid: int
    is_int: bool


def decode(msg) -> Cmd:
    if msg.get_type() == "COMMAND_INT":
        frame = int(msg.frame)
        lat, lon = frames.e7_to_deg(int(msg.x)), frames.e7_to_deg(int(msg.y))
        if int(msg.x) == 0 and int(msg.y) == 0:
            lat = lon = math.nan
        return Cmd(int(msg.command), msg.param1, msg.param2, msg.param3, msg.param4, lat, lon, float(msg.z),
                   frame in AMSL_FRAMES, msg.get_srcSystem(), msg.get_srcComponent(), True)
    return Cmd(int(msg.command), msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
               msg.param7, True, msg.get_srcSystem(), msg.get_srcComponent(), False)


def autopilot_version_msg():
    return M.MAVLink_autopilot_version_message(
        CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, [0x63, 0x6F, 0x61, 0x73, 0x74, 0x61, 0x6C, 0x00],
        [0] * 8, [0] * 8, VENDOR_ID, PRODUCT_ID, UID, [0] * 18)


def round_half_away(v: float) -> int | None:
    """C's lroundf for the values a command may carry; None for NaN and infinities."""
    if v is None or not math.isfinite(v) or abs(v) > 2**31:
        return None
    return int(math.copysign(math.floor(abs(v) + 0.5), v))


def _nan(v: float) -> bool:
    return v is None or math.isnan(v)


def _finite(v: float) -> bool:
    return v is not None and math.isfinite(v)


class CommandService:
    def __init__(self, server) -> None:
        self.s = server
        self.handlers = {
            M.MAV_CMD_COMPONENT_ARM_DISARM: self.arm_disarm,
            M.MAV_CMD_NAV_TAKEOFF: self.takeoff,
            M.MAV_CMD_NAV_LAND: self.land,
            M.MAV_CMD_NAV_RETURN_TO_LAUNCH: self.rtl,
            M.MAV_CMD_DO_REPOSITION: self.reposition,
            M.MAV_CMD_NAV_LOITER_UNLIM: self.loiter,
            M.MAV_CMD_DO_CHANGE_SPEED: self.change_speed,
            M.MAV_CMD_DO_SET_MISSION_CURRENT: self.set_mission_current,
            M.MAV_CMD_MISSION_START: self.mission_start,
            M.MAV_CMD_DO_SET_MODE: self.set_mode,
            M.MAV_CMD_DO_FLIGHTTERMINATION: self.terminate,
            M.MAV_CMD_REQUEST_MESSAGE: self.request_message,
            M.MAV_CMD_SET_MESSAGE_INTERVAL: self.set_message_interval,
            M.MAV_CMD_GET_MESSAGE_INTERVAL: self.get_message_interval,
            M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self.capabilities,
            M.MAV_CMD_GET_HOME_POSITION: self.get_home,
        }
        self.counts: dict[int, int] = {}
        self._after_ack: list = []
        server.register("COMMAND_LONG", self.handle)
        server.register("COMMAND_INT", self.handle)
        server.register_request(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, lambda cmd: [autopilot_version_msg()])

    def register(self, command: int, handler) -> None:
        """Another service serves this command: handler(link, cmd) -> (MAV_RESULT, reason for a refusal)."""
        self.handlers[command] = handler

    def after_ack(self, msg) -> None:
        """Send msg right after the COMMAND_ACK of the command being handled."""
        self._after_ack.append(msg)

    # ------------------------------------------------------------------ plumbing
    def handle(self, link, msg) -> None:
        if not self.s.for_me(msg):
            return
        cmd = decode(msg)
        self.counts[cmd.command] = self.counts.get(cmd.command, 0) + 1
        h = self.handlers.get(cmd.command)
        self._after_ack = []
        if h is None:
            result, why = UNSUPPORTED, ""  # PX4 (and MAVSDK shows it as CommandUnsupported)
        else:
            try:
                result, why = h(link, cmd)
            except (OverflowError, ValueError, TypeError) as exc:  # e.g. +inf where an integer is meant
                result, why = DENIED, f"command {cmd.command} refused: bad parameter ({exc})"
        self.s.send(link, M.MAVLink_command_ack_message(cmd.command, result, 0, 0, cmd.sysid, cmd.compid))
        for m in self._after_ack:
            self.s.send(link, m)
        self._after_ack = []
        if why and result in (DENIED, TEMP_REJECTED, FAILED, UNSUPPORTED):
            self.s.statustext("warning", why)

    def _result(self, ok_why: tuple[bool, str], what: str) -> tuple[int, str]:
        """PX4's answer to a refused arm, disarm or mode change (take-off, land, return, Hold...) is
        TEMPORARILY_REJECTED (Commander::handle_command: a denied transition), with the reason in STATUSTEXT."""
        ok, why = ok_why
        if ok:
            return ACCEPTED, ""
        return TEMP_REJECTED, f"{what} refused: {why}"

    def _alt_rel(self, cmd: Cmd) -> float:
        """The command's altitude above home (NaN when not given)."""
        if _nan(cmd.alt):
            return math.nan
        return cmd.alt - self.s.ap.home[2] if cmd.amsl else cmd.alt

    # ------------------------------------------------------------------ flight
    def arm_disarm(self, link, cmd: Cmd) -> tuple[int, str]:
        # PX4 rounds param1 (lroundf): 1 arms, 0 disarms; anything else is UNSUPPORTED with a critical text
        action = round_half_away(cmd.p1)
        if action not in (0, 1):
            return UNSUPPORTED, f"Unsupported ARM_DISARM param: {cmd.p1:.3f}"
        force = round_half_away(cmd.p2) == FORCE_MAGIC
        ap = self.s.ap
        if action == 1:
            if not force:
                if not self.s.estimator_ok():
                    why = self.s.sim.estimator.status()["reason"] or "estimator not aligned yet"
                    return TEMP_REJECTED, f"arming refused: {why}"
                if self.s.battery.charge_state >= 3:
                    return TEMP_REJECTED, "arming refused: battery critical"
            return self._result(ap.arm(force=force), "arming")
        return self._result(ap.disarm(force=force, reason="killed" if force and not ap.landed else ""),
                            "disarming")

    def takeoff(self, link, cmd: Cmd) -> tuple[int, str]:
        ap = self.s.ap
        if not self.s.estimator_ok():
            return TEMP_REJECTED, "take-off refused: estimator not aligned yet"
        if ap.armed and not ap.landed and ap.mode == "TAKEOFF":
            return ACCEPTED, ""  # a retry of the take-off in progress
        alt = self._alt_rel(cmd)
        if math.isinf(alt):
            return TEMP_REJECTED, "take-off refused: altitude is not finite"
        return self._result(ap.takeoff(None if math.isnan(alt) else alt), "take-off")

    def land(self, link, cmd: Cmd) -> tuple[int, str]:
        ap = self.s.ap
        if ap.mode == "LAND" and ap.armed:
            return ACCEPTED, ""
        return self._result(ap.land(), "landing")

    def rtl(self, link, cmd: Cmd) -> tuple[int, str]:
        ap = self.s.ap
        if ap.mode == "RTL" and ap.armed:
            return ACCEPTED, ""
        return self._result(ap.return_to_launch(), "return")

    def loiter(self, link, cmd: Cmd) -> tuple[int, str]:
        return self.reposition(link, cmd)

    def reposition(self, link, cmd: Cmd) -> tuple[int, str]:
        ap = self.s.ap
        if not _finite(cmd.p2) or int(cmd.p2) != M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE:
            return UNSUPPORTED, ""  # PX4: only "switch to Hold and go there" (bit 0 set, nothing else)
        if not ap.armed or ap.landed:
            return self._result(ap.set_mode("HOLD"), "reposition")  # PX4: accepted, Hold on the ground
        alt = self._alt_rel(cmd)
        if _nan(cmd.lat) and _nan(cmd.lon) and math.isnan(alt):
            return self._result(ap.set_mode("HOLD"), "hold")  # all NaN: pause where it is
        here = ap.pos
        if _nan(cmd.lat) or _nan(cmd.lon):
            e, n = here[0], here[1]
        else:
            if not (-90.0 <= cmd.lat <= 90.0 and -180.0 <= cmd.lon <= 180.0):
                return DENIED, "reposition refused: position out of range"
            e, n = ap.frame.horizontal_enu(cmd.lat, cmd.lon)
        u = here[2] if math.isnan(alt) else alt
        # PX4 (and so MAVSDK) reads DO_REPOSITION's yaw in radians, clockwise from north
        yaw = None if _nan(cmd.p4) else frames.yaw_ned_to_enu(float(cmd.p4))
        speed = None if _nan(cmd.p1) or cmd.p1 <= 0 else float(cmd.p1)
        return self._result(ap.goto((e, n, u), yaw, speed), "reposition")

    def change_speed(self, link, cmd: Cmd) -> tuple[int, str]:
        kind = 1 if _nan(cmd.p1) else int(cmd.p1)
        if not _finite(cmd.p2):
            return DENIED, "speed change refused: no finite speed"
        return self._result(self.s.ap.set_speed(float(cmd.p2), kind), "speed change")

    def set_mission_current(self, link, cmd: Cmd) -> tuple[int, str]:
        ap = self.s.ap
        if _nan(cmd.p1) or cmd.p1 < 0:
            return ACCEPTED, ""  # -1: keep the current item (PX4)
        seq = int(cmd.p1)
        if not ap.set_mission_current(seq):
            return DENIED, f"mission current refused: no item {seq}"
        self.s.missions.mark_current()
        return ACCEPTED, ""

    def mission_start(self, link, cmd: Cmd) -> tuple[int, str]:
        ap = self.s.ap
        if not _nan(cmd.p1) and int(cmd.p1) > 0 and not ap.set_mission_current(int(cmd.p1)):
            return DENIED, f"mission start refused: no item {int(cmd.p1)}"
        return self._result(ap.set_mode("MISSION"), "mission start")

    def set_mode(self, link, cmd: Cmd) -> tuple[int, str]:
        mode, asked = mode_from_command(cmd.p1, cmd.p2, cmd.p3)
        if mode is None:
            return TEMP_REJECTED, f"mode {asked} is not available"  # PX4: "Unsupported auto mode", rejected
        return self.s.change_mode(mode)

    def terminate(self, link, cmd: Cmd) -> tuple[int, str]:
        if _nan(cmd.p1) or cmd.p1 < 0.5:
            return ACCEPTED, ""
        self.s.ap.disarm(force=True, reason="flight termination")
        return ACCEPTED, ""

    # ------------------------------------------------------------------ messages
    def request_message(self, link, cmd: Cmd) -> tuple[int, str]:
        if _nan(cmd.p1):
            return DENIED, ""
        msg_id = int(cmd.p1)
        out = self.s.requestable(msg_id, cmd)
        if out is None:
            return (DENIED if msg_id == M.MAVLINK_MSG_ID_AVAILABLE_MODES else UNSUPPORTED), ""
        self._after_ack.extend(out)
        return ACCEPTED, ""

    def capabilities(self, link, cmd: Cmd) -> tuple[int, str]:
        if not _nan(cmd.p1) and cmd.p1 >= 0.5:
            self._after_ack.append(autopilot_version_msg())
        return ACCEPTED, ""

    def get_home(self, link, cmd: Cmd) -> tuple[int, str]:
        self._after_ack.append(self.s.telemetry.home_position())
        return ACCEPTED, ""

    def set_message_interval(self, link, cmd: Cmd) -> tuple[int, str]:
        if not _finite(cmd.p1) or not _finite(cmd.p2) or cmd.p2 < -1.0:
            return DENIED, ""  # -1 off, 0 default, > 0 an interval in µs; nothing else
        ok = self.s.telemetry.set_interval(link, int(cmd.p1), float(cmd.p2))
        return (ACCEPTED, "") if ok else (UNSUPPORTED, "")

    def get_message_interval(self, link, cmd: Cmd) -> tuple[int, str]:
        if _nan(cmd.p1):
            return DENIED, ""
        msg_id = int(cmd.p1)
        tel = self.s.telemetry
        if not tel.streamable(msg_id):
            us = 0
        else:
            iv = tel.interval_s(link, msg_id)
            us = -1 if iv is None else int(iv * 1e6)
        self._after_ack.append(M.MAVLink_message_interval_message(msg_id, us))
        return ACCEPTED, ""
