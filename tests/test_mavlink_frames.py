"""Conversions at the MAVLink boundary: ENU/FLU <-> NED/FRD, degE7, mission-item and parameter encodings,
PX4 mode numbers, stream pacing, the battery model."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from autopilot.mission.model import FRAME_GLOBAL_RELATIVE_ALT_INT, FRAME_MISSION
from autopilot.params import INT32, PARAM_TABLE, REAL32, ParamStore
from sitl.battery import Battery
from sitl.dynamics.quadrotor import euler_to_quat
from sitl.mavlink import frames
from sitl.mavlink.heartbeat_modes import (
    MODE_TO_PX4,
    base_mode,
    custom_mode,
    decode_custom_mode,
    mode_from_command,
    mode_from_main_sub,
)
from sitl.mavlink.params import decode_value, encode_value
from sitl.mavlink.telemetry import WALL_RATE_CAP_HZ, effective_interval_s

RNG = np.random.default_rng(5)


def _quat_rotate(q, v):
    w, x, y, z = q
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    return r @ np.asarray(v)


def _euler_zyx(q):
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def test_quaternion_maps_body_axes_like_the_frames_do():
    """A body FRD axis rotated by q_ned must be the NED image of the body FLU axis rotated by q_enu."""
    for _ in range(200):
        roll, pitch, yaw = RNG.uniform(-1.2, 1.2), RNG.uniform(-1.2, 1.2), RNG.uniform(-math.pi, math.pi)
        q_enu = euler_to_quat(roll, pitch, yaw)
        q_ned = frames.quat_enu_to_ned(q_enu)
        assert abs(sum(c * c for c in q_ned) - 1.0) < 1e-12
        for v_flu in ((1, 0, 0), (0, 1, 0), (0, 0, 1)):
            world_enu = _quat_rotate(q_enu, v_flu)
            world_ned = _quat_rotate(q_ned, frames.flu_to_frd(v_flu))
            assert np.allclose(world_ned, frames.enu_to_ned(tuple(world_enu)), atol=1e-12)


def test_euler_conversion_agrees_with_the_quaternion():
    for _ in range(200):
        e = (RNG.uniform(-1.2, 1.2), RNG.uniform(-1.2, 1.2), RNG.uniform(-math.pi, math.pi))
        got = frames.euler_enu_to_ned(e)
        want = _euler_zyx(frames.quat_enu_to_ned(euler_to_quat(*e)))
        assert got[0] == pytest.approx(want[0], abs=1e-9)
        assert got[1] == pytest.approx(want[1], abs=1e-9)
        assert abs(frames.wrap_pi(got[2] - want[2])) < 1e-9


def test_headings():
    assert frames.yaw_enu_to_ned(0.0) == pytest.approx(math.pi / 2)  # facing east
    assert frames.yaw_enu_to_ned(math.pi / 2) == pytest.approx(0.0)  # facing north
    for a in RNG.uniform(-math.pi, math.pi, 50):
        assert abs(frames.wrap_pi(frames.yaw_ned_to_enu(frames.yaw_enu_to_ned(a)) - a)) < 1e-12


def test_vectors_round_trip():
    v = (1.5, -2.0, 3.25)
    assert frames.enu_to_ned(v) == (-2.0, 1.5, -3.25)
    assert frames.ned_to_enu(frames.enu_to_ned(v)) == v


def test_degE7_round_trip_is_bit_exact():
    ints = RNG.integers(-1_800_000_000, 1_800_000_000, 20000)
    for i in map(int, ints):
        assert frames.deg_to_e7(frames.e7_to_deg(i)) == i
    assert math.isnan(frames.e7_to_deg(frames.INT32_MAX))
    assert frames.deg_to_e7(math.nan) == frames.INT32_MAX


def test_mission_item_xy_round_trip():
    for frame in (FRAME_GLOBAL_RELATIVE_ALT_INT, FRAME_MISSION, 0, 5):
        for x, y in ((-22128000, -809563000), (0, 0), (frames.INT32_MAX, 12), (-5, 7), (2**31 - 2, -(2**31))):
            mx, my = frames.wire_xy_to_model(frame, x, y)
            assert frames.model_xy_to_wire(frame, mx, my) == (x, y)


def test_param_encoding_bytewise():
    for v in (0, 1, -1, 2, 10016, 9999999, -(2**31), 2**31 - 1, 123456):
        w = encode_value(INT32, v)
        assert struct.pack("<f", w) == struct.pack("<i", v)
        assert decode_value(INT32, w) == v
    f32 = struct.unpack("<f", struct.pack("<f", 0.1))[0]
    assert decode_value(REAL32, encode_value(REAL32, f32)) == f32


def test_param_table_fits_mavlink():
    names = [p.name for p in PARAM_TABLE]
    assert len(names) == len(set(names))
    assert all(len(n) <= 16 and n.isascii() for n in names)
    store = ParamStore()
    for p in PARAM_TABLE:
        v = store[p.name]
        assert decode_value(p.type, encode_value(p.type, v)) == pytest.approx(v, rel=1e-6)


def test_px4_custom_modes():
    expected = {"POSCTL": 196608, "OFFBOARD": 393216, "READY": 17039360, "TAKEOFF": 33816576,
                "HOLD": 50593792, "MISSION": 67371008, "RTL": 84148224, "LAND": 100925440}
    for mode, value in expected.items():
        assert custom_mode(mode) == value
        assert mode_from_main_sub(*decode_custom_mode(value)) == mode
    for mode in MODE_TO_PX4:
        main, sub = MODE_TO_PX4[mode]
        assert mode_from_command(1.0, float(main), float(sub))[0] == mode
    assert mode_from_command(0.0, 4.0, 3.0)[0] is None  # no custom-mode flag
    assert mode_from_command(1.0, 8.0, 0.0)[0] is None  # Rattitude: not in this vehicle
    assert custom_mode("ORBIT") == (3 << 16) | (1 << 24) and custom_mode("FOLLOW") == (4 << 16) | (8 << 24)
    assert base_mode("MISSION", True) & 128 and base_mode("MISSION", True) & 1
    assert not base_mode("HOLD", False) & 128


def test_stream_pacing():
    for nominal in (1.0, 0.2, 0.05, 0.01):
        assert effective_interval_s(nominal, 1.0) == pytest.approx(nominal)
        for speed in (0.25, 0.5):
            assert effective_interval_s(nominal, speed) == pytest.approx(nominal)  # never slower than nominal
        for speed in (2.0, 10.0, 100.0):
            iv = effective_interval_s(nominal, speed)
            assert iv <= nominal
            assert iv >= min(nominal, 1.0 / WALL_RATE_CAP_HZ) - 1e-12


def test_battery_drains_with_rotor_power():
    p = ParamStore()
    idle, hover = Battery(p), Battery(p)
    w_hover = math.sqrt(p["SIM_MASS"] * p["SIM_GRAVITY"] / (4 * p["SIM_KF"]))
    for k in range(6001):
        t = k * 0.01
        idle.update(t, (0.0, 0.0, 0.0, 0.0))
        hover.update(t, (w_hover,) * 4)
    assert 0.0 < idle.consumed_mah < hover.consumed_mah
    assert hover.remaining < idle.remaining <= 1.0
    n = p["BAT1_N_CELLS"]
    assert n * p["BAT1_V_EMPTY"] * 0.8 < hover.voltage_v < idle.voltage_v <= n * p["BAT1_V_CHARGED"]
    # charge is the integral of current: at constant draw, twice the time is twice the charge
    b1, b2 = Battery(p), Battery(p)
    for k in range(101):
        b1.update(k * 0.1, (w_hover,) * 4)
    for k in range(201):
        b2.update(k * 0.1, (w_hover,) * 4)
    assert b2.consumed_mah == pytest.approx(2 * b1.consumed_mah, rel=0.01)
