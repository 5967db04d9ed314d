"""The one place where the vehicle's ENU/FLU world meets MAVLink's NED/FRD and integer encodings.

Inside the project everything is ENU (x east, y north, z up) with an FLU body (x forward, y left, z up) and yaw
counter-clockwise from east; MAVLink speaks NED (x north, y east, z down) with an FRD body and yaw clockwise
from north. Latitude and longitude travel as degrees * 1e7 in int32 fields (degE7), altitudes as mm.

Mission items: in global frames x/y are degE7 on the wire and degrees in the model; INT32_MAX on the wire is
"unset" and becomes NaN in the model (and back), so a download returns exactly what was uploaded. In other
frames (MAV_FRAME_MISSION: DO_* items) x/y are raw integers (param5/param6) and are kept as such.
"""

from __future__ import annotations

import math

from autopilot.mission.model import GLOBAL_FRAMES

INT32_MAX = 2**31 - 1
INT32_MIN = -(2**31)
_S = math.sqrt(0.5)
TWO_PI = 2.0 * math.pi


# ---------------------------------------------------------------------------------------------- vectors
def enu_to_ned(v: tuple[float, float, float]) -> tuple[float, float, float]:
    """(east, north, up) -> (north, east, down)."""
    return (v[1], v[0], -v[2])


def ned_to_enu(v: tuple[float, float, float]) -> tuple[float, float, float]:
    """(north, east, down) -> (east, north, up)."""
    return (v[1], v[0], -v[2])


def flu_to_frd(v: tuple[float, float, float]) -> tuple[float, float, float]:
    """Body vector forward-left-up -> forward-right-down (rates, accelerations)."""
    return (v[0], -v[1], -v[2])


# ---------------------------------------------------------------------------------------------- attitude
def wrap_2pi(a: float) -> float:
    a = math.fmod(a, TWO_PI)
    return a + TWO_PI if a < 0.0 else a


def wrap_pi(a: float) -> float:
    return (a + math.pi) % TWO_PI - math.pi


def yaw_enu_to_ned(yaw_enu_rad: float) -> float:
    """Heading counter-clockwise from east -> clockwise from north, in (-pi, pi]."""
    return wrap_pi(0.5 * math.pi - yaw_enu_rad)


def yaw_ned_to_enu(yaw_ned_rad: float) -> float:
    return wrap_pi(0.5 * math.pi - yaw_ned_rad)


def euler_enu_to_ned(euler_rad: tuple[float, float, float]) -> tuple[float, float, float]:
    """(roll, pitch, yaw) of body FLU in ENU -> (roll, pitch, yaw) of body FRD in NED (ZYX both)."""
    return (euler_rad[0], -euler_rad[1], yaw_enu_to_ned(euler_rad[2]))


def euler_ned_to_enu(euler_rad: tuple[float, float, float]) -> tuple[float, float, float]:
    """Inverse of euler_enu_to_ned."""
    return (euler_rad[0], -euler_rad[1], yaw_ned_to_enu(euler_rad[2]))


def quat_to_euler(q: tuple[float, float, float, float]) -> tuple[float, float, float]:
    """(w, x, y, z) -> ZYX (roll, pitch, yaw) in the same frames."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def frd_to_flu(v: tuple[float, float, float]) -> tuple[float, float, float]:
    return (v[0], -v[1], -v[2])


def quat_enu_to_ned(q: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    """Body FLU -> world ENU quaternion (w, x, y, z) into body FRD -> world NED (w, x, y, z).

    q_ned = q(ENU->NED) * q * q(FRD->FLU): a 180 deg turn about (1, 1, 0)/sqrt(2) on the world side and
    a 180 deg turn about x on the body side; the closed form below is that product, sign fixed so w >= 0.
    """
    w, x, y, z = q
    out = (_S * (w + z), _S * (x + y), _S * (x - y), _S * (w - z))
    return out if out[0] >= 0.0 else (-out[0], -out[1], -out[2], -out[3])


# ---------------------------------------------------------------------------------------------- integers
def deg_to_e7(deg: float) -> int:
    """Degrees -> degE7 (int32); NaN -> INT32_MAX ("unset")."""
    if math.isnan(deg):
        return INT32_MAX
    v = int(round(deg * 1e7))
    return INT32_MIN if v < INT32_MIN else (INT32_MAX if v > INT32_MAX else v)


def e7_to_deg(v: int) -> float:
    """degE7 -> degrees; INT32_MAX -> NaN."""
    if v == INT32_MAX:
        return math.nan
    return v / 1e7  # division: the stored degrees equal the plan's when the plan has <= 7 decimals


def m_to_mm(m: float) -> int:
    return int(round(m * 1000.0)) if math.isfinite(m) else 0


def mps_to_cmps(v: float) -> int:
    c = int(round(v * 100.0)) if math.isfinite(v) else 0
    return -32768 if c < -32768 else (32767 if c > 32767 else c)


def clamp_int(v: int, lo: int, hi: int) -> int:
    return lo if v < lo else (hi if v > hi else v)


# ---------------------------------------------------------------------------------------------- mission items
def wire_xy_to_model(frame: int, x: int, y: int) -> tuple[float, float]:
    """MISSION_ITEM_INT x/y -> the model's x/y (degrees in global frames, raw numbers otherwise)."""
    if frame in GLOBAL_FRAMES:
        return e7_to_deg(x), e7_to_deg(y)
    return float(x), float(y)


def model_xy_to_wire(frame: int, x: float, y: float) -> tuple[int, int]:
    """The model's x/y -> MISSION_ITEM_INT x/y (inverse of wire_xy_to_model, bit exact)."""
    if frame in GLOBAL_FRAMES:
        return deg_to_e7(x), deg_to_e7(y)
    return _raw_int(x), _raw_int(y)


def _raw_int(v: float) -> int:
    if math.isnan(v):
        return INT32_MAX
    return clamp_int(int(round(v)), INT32_MIN, INT32_MAX)


def float_xy_to_model(frame: int, x: float, y: float) -> tuple[float, float]:
    """Legacy MISSION_ITEM (float x/y): degrees as they come, so nothing to convert but the type."""
    return float(x), float(y)
