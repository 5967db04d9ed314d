"""HEARTBEAT and flight modes: PX4's custom_mode encoding (main << 16 | sub << 24) for the Autopilot's modes.

Mode changes arrive two ways: MAVSDK's COMMAND_LONG MAV_CMD_DO_SET_MODE (p1 base mode flags, p2 main mode,
p3 sub mode; answered with COMMAND_ACK by the command service) and QGroundControl's SET_MODE message (no ACK;
it watches the next heartbeats). A heartbeat goes out at once after any arm or mode change.
"""

from __future__ import annotations

import math

from sitl.mavlink.links import mavlink

# PX4 main modes and AUTO sub modes
MAIN_MANUAL, MAIN_ALTCTL, MAIN_POSCTL, MAIN_AUTO, MAIN_ACRO, MAIN_OFFBOARD, MAIN_STABILIZED = 1, 2, 3, 4, 5, 6, 7
SUB_READY, SUB_TAKEOFF, SUB_LOITER, SUB_MISSION, SUB_RTL, SUB_LAND = 1, 2, 3, 4, 5, 6
SUB_FOLLOW_TARGET = 8
SUB_POSCTL_ORBIT = 1

MODE_TO_PX4: dict[str, tuple[int, int]] = {
    "POSCTL": (MAIN_POSCTL, 0),
    "OFFBOARD": (MAIN_OFFBOARD, 0),
    "READY": (MAIN_AUTO, SUB_READY),
    "TAKEOFF": (MAIN_AUTO, SUB_TAKEOFF),
    "HOLD": (MAIN_AUTO, SUB_LOITER),
    "MISSION": (MAIN_AUTO, SUB_MISSION),
    "RTL": (MAIN_AUTO, SUB_RTL),
    "LAND": (MAIN_AUTO, SUB_LAND),
    "ORBIT": (MAIN_POSCTL, SUB_POSCTL_ORBIT),
    "FOLLOW": (MAIN_AUTO, SUB_FOLLOW_TARGET),
    "MANUAL": (MAIN_MANUAL, 0),
    "ALTCTL": (MAIN_ALTCTL, 0),
    "STABILIZED": (MAIN_STABILIZED, 0),
    "ACRO": (MAIN_ACRO, 0),
}
PX4_TO_MODE: dict[tuple[int, int], str] = {v: k for k, v in MODE_TO_PX4.items()}
PX4_MODE_NAMES = {  # for refusals that name what was asked
    (MAIN_MANUAL, 0): "Manual", (MAIN_ALTCTL, 0): "Altitude", (MAIN_ACRO, 0): "Acro",
    (MAIN_STABILIZED, 0): "Stabilized", (MAIN_AUTO, 7): "Follow Me (legacy)", (MAIN_AUTO, 8): "Follow Target",
    (MAIN_AUTO, 9): "Precision Land", (8, 0): "Rattitude", (MAIN_AUTO, 10): "VTOL Takeoff",
}
AUTO_FLAGS = (mavlink.MAV_MODE_FLAG_AUTO_ENABLED | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
              | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED)
POSCTL_FLAGS = (mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
                | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED)
MANUAL_FLAGS = {  # PX4's base_mode for the stick modes
    "MANUAL": mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED,
    "ACRO": mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED,
    "STABILIZED": mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED,
    "ALTCTL": mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED,
}


def custom_mode(mode: str) -> int:
    """PX4's custom_mode of a mode; Descend (landing without a position estimate) shows as AUTO.LAND, as
    PX4 reports NAVIGATION_STATE_DESCEND."""
    main, sub = MODE_TO_PX4["LAND" if mode == "DESCEND" else mode]
    return (main << 16) | (sub << 24)


def decode_custom_mode(value: int) -> tuple[int, int]:
    """custom_mode -> (main, sub)."""
    v = int(value) & 0xFFFFFFFF
    return (v >> 16) & 0xFF, (v >> 24) & 0xFF


def mode_from_main_sub(main: int, sub: int) -> str | None:
    """PX4 (main, sub) -> Autopilot mode, or None when the vehicle has no such mode. AUTO with sub 0 is Mission
    (Commander::handle_command: a bare AUTO request selects AUTO_MISSION)."""
    if main == MAIN_AUTO and sub == 0:
        return "MISSION"
    if main == MAIN_OFFBOARD or (main == MAIN_POSCTL and sub != SUB_POSCTL_ORBIT):
        sub = 0
    return PX4_TO_MODE.get((main, sub))


def mode_from_command(p1: float, p2: float, p3: float) -> tuple[str | None, str]:
    """MAV_CMD_DO_SET_MODE params -> (mode or None, name asked for)."""
    if any(math.isnan(v) for v in (p1, p2)):
        return None, "?"
    base = int(p1)
    if not base & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return None, f"base mode {base} without custom mode"
    main = int(p2)
    sub = 0 if math.isnan(p3) else int(p3)
    mode = mode_from_main_sub(main, sub)
    return mode, mode or PX4_MODE_NAMES.get((main, sub), f"main {main} sub {sub}")


def base_mode(mode: str, armed: bool) -> int:
    b = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if armed:
        b |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    if mode in ("POSCTL", "ORBIT"):
        b |= POSCTL_FLAGS
    elif mode in MANUAL_FLAGS:
        b |= MANUAL_FLAGS[mode]
    else:
        b |= AUTO_FLAGS
    return b


def heartbeat(mode: str, armed: bool, failsafe: bool):
    if failsafe:
        status = mavlink.MAV_STATE_CRITICAL
    else:
        status = mavlink.MAV_STATE_ACTIVE if armed else mavlink.MAV_STATE_STANDBY
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, base_mode(mode, armed), custom_mode(mode), status, 3)


# AVAILABLE_MODES (MAVLink standard modes protocol): the modes a ground station may offer, in this order
_STD = mavlink
AVAILABLE = (
    ("POSCTL", "Position", _STD.MAV_STANDARD_MODE_POSITION_HOLD, 0),
    ("HOLD", "Hold", _STD.MAV_STANDARD_MODE_NON_STANDARD, 0),
    ("MISSION", "Mission", _STD.MAV_STANDARD_MODE_MISSION, 0),
    ("RTL", "Return", _STD.MAV_STANDARD_MODE_SAFE_RECOVERY, 0),
    ("LAND", "Land", _STD.MAV_STANDARD_MODE_LAND, 0),
    ("TAKEOFF", "Takeoff", _STD.MAV_STANDARD_MODE_TAKEOFF, 0),
    ("OFFBOARD", "Offboard", _STD.MAV_STANDARD_MODE_NON_STANDARD, _STD.MAV_MODE_PROPERTY_ADVANCED),
    ("READY", "Ready", _STD.MAV_STANDARD_MODE_NON_STANDARD, _STD.MAV_MODE_PROPERTY_NOT_USER_SELECTABLE),
    ("ORBIT", "Orbit", _STD.MAV_STANDARD_MODE_ORBIT, 0),
    ("FOLLOW", "Follow Me", _STD.MAV_STANDARD_MODE_NON_STANDARD, 0),
    ("ALTCTL", "Altitude", _STD.MAV_STANDARD_MODE_ALTITUDE_HOLD, 0),
    ("STABILIZED", "Stabilized", _STD.MAV_STANDARD_MODE_NON_STANDARD, 0),
    ("ACRO", "Acro", _STD.MAV_STANDARD_MODE_NON_STANDARD, _STD.MAV_MODE_PROPERTY_ADVANCED),
    ("MANUAL", "Manual", _STD.MAV_STANDARD_MODE_NON_STANDARD, 0),
)
STANDARD_OF = {mode: std for mode, _, std, _ in AVAILABLE}


def available_modes(index: int) -> list | None:
    """AVAILABLE_MODES for REQUEST_MESSAGE p2: 0 every mode, 1..N one of them; None if out of range."""
    n = len(AVAILABLE)
    if index == 0:
        picks = range(1, n + 1)
    elif 1 <= index <= n:
        picks = (index,)
    else:
        return None
    out = []
    for i in picks:
        mode, name, std, props = AVAILABLE[i - 1]
        out.append(mavlink.MAVLink_available_modes_message(n, i, std, custom_mode(mode), props, name.encode()))
    return out


def current_mode(mode: str):
    return mavlink.MAVLink_current_mode_message(STANDARD_OF.get(mode, 0), custom_mode(mode), custom_mode(mode))


def available_modes_monitor():
    return mavlink.MAVLink_available_modes_monitor_message(0)  # the set never changes
