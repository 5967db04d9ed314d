"""PX4's extra quad modes through the MAVLink services, in process (real Simulation and server, sim time):
Orbit, Follow Me, manual sticks, attitude offboard, DO_SET_HOME, DO_SET_ROI_LOCATION, PLAY_TUNE.

Truths that do not depend on tuning: which side the vehicle goes, the sense of rotation, where the circle's
centre is, which mode follows which event, what the result codes are."""

from __future__ import annotations

import math
import struct

import pytest
from mavlink_inproc import M, Vehicle, airborne, command, fly

NAN = math.nan


def f32(x: float) -> float:
    """COMMAND_LONG carries degrees as float32."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


@pytest.fixture
def v():
    return Vehicle()


def test_orbit_circles_clockwise_around_its_centre(v):
    ap = v.server.ap
    on_ground = command(v, M.MAV_CMD_DO_ORBIT, 10, 2, 0, NAN, NAN, NAN, NAN)
    assert on_ground == M.MAV_RESULT_TEMPORARILY_REJECTED  # PX4: Orbit's requirements (armed, flying) fail
    airborne(v)
    lat, lon, _ = ap.frame.to_geodetic((15.0, 0.0, 0.0))
    assert command(v, M.MAV_CMD_DO_ORBIT, 8, 2, 0, NAN, lat, lon, ap.home[2] + 6) == M.MAV_RESULT_ACCEPTED
    assert ap.mode == "ORBIT"
    v.link.intervals.pop(M.MAVLINK_MSG_ID_ORBIT_EXECUTION_STATUS)  # its default rate (the helper mutes streams)
    fly(v, 25.0)
    angles, radii = [], []
    for _ in range(8):
        sent = fly(v, 1.0)
        p = ap.pos
        radii.append(math.hypot(p[0] - 15.0, p[1]))
        angles.append(math.atan2(p[1], p[0] - 15.0))
        assert abs(p[2] - 6.0) < 0.3
    assert all(abs(r - 8.0) < 1.0 for r in radii)
    steps = [math.remainder(b - a, 2 * math.pi) for a, b in zip(angles, angles[1:], strict=False)]
    assert all(s < 0 for s in steps)  # positive radius: clockwise seen from above
    st = [m for m in sent if m.get_type() == "ORBIT_EXECUTION_STATUS"]
    assert st and st[-1].radius == pytest.approx(8.0) and st[-1].frame == M.MAV_FRAME_GLOBAL
    assert (st[-1].x, st[-1].y) == (round(f32(lat) * 1e7), round(f32(lon) * 1e7))
    hb = v.server.heartbeat_msg()
    assert hb.custom_mode == (3 << 16) | (1 << 24)  # PX4 POSCTL sub ORBIT
    # negative radius: counter-clockwise about the same centre (NaN keeps it)
    assert command(v, M.MAV_CMD_DO_ORBIT, -8, 2, 0, NAN, NAN, NAN, NAN) == M.MAV_RESULT_ACCEPTED
    fly(v, 6.0)
    a0 = math.atan2(ap.pos[1], ap.pos[0] - 15.0)
    fly(v, 2.0)
    assert math.remainder(math.atan2(ap.pos[1], ap.pos[0] - 15.0) - a0, 2 * math.pi) > 0


def test_follow_me_keeps_behind_the_target(v):
    ap = v.server.ap
    airborne(v)
    assert command(v, M.MAV_CMD_DO_SET_MODE, 1, 4, 8) == M.MAV_RESULT_ACCEPTED and ap.mode == "FOLLOW"
    state = {"e": 0.0}

    def target():
        state["e"] += 0.05  # 1 m/s eastwards
        lat, lon, _ = ap.frame.to_geodetic((state["e"], 0.0, 0.0))
        return M.MAVLink_follow_target_message(0, 3, round(lat * 1e7), round(lon * 1e7), ap.home[2], [0.0, 1.0, 0.0],
                                               [0, 0, 0], [1, 0, 0, 0], [0, 0, 0], [0, 0, 0], 0)

    fly(v, 30.0, target)
    p = ap.pos
    behind = state["e"] - p[0]  # FLW_TGT_FA 180: behind the target's course, FLW_TGT_DST 8 m
    assert 6.0 < behind < 10.0 and abs(p[1]) < 1.0
    assert abs(p[2] - v.sim.params["FLW_TGT_HT"]) < 0.5
    assert abs(math.remainder(ap.yaw, 2 * math.pi)) < 0.2  # nose at the target (east)


def sticks(x=0.0, y=0.0, z=0.5, r=0.0):
    return lambda: M.MAVLink_manual_control_message(1, round(x * 1000), round(y * 1000), round(z * 1000),
                                                    round(r * 1000), 0)


def test_manual_modes_and_rc_loss(v):
    ap = v.server.ap
    no_sticks = command(v, M.MAV_CMD_DO_SET_MODE, 1, 2, 0)  # Altitude without manual control input
    assert no_sticks == M.MAV_RESULT_TEMPORARILY_REJECTED
    airborne(v)
    yaw0 = ap.yaw
    fly(v, 0.5, sticks())
    assert command(v, M.MAV_CMD_DO_SET_MODE, 1, 3, 0) == M.MAV_RESULT_ACCEPTED  # Position
    p0 = ap.pos
    fly(v, 3.0, sticks(x=1.0))  # pitch forward: along the heading
    d = (ap.pos[0] - p0[0], ap.pos[1] - p0[1])
    assert d[0] * math.cos(yaw0) + d[1] * math.sin(yaw0) > 5.0 and abs(ap.pos[2] - p0[2]) < 0.5
    fly(v, 3.0, sticks())
    here = ap.pos
    fly(v, 2.0, sticks())
    assert math.dist(here, ap.pos) < 0.5  # centred sticks hold
    assert command(v, M.MAV_CMD_DO_SET_MODE, 1, 2, 0) == M.MAV_RESULT_ACCEPTED  # Altitude
    z0 = ap.pos[2]
    fly(v, 2.0, sticks(y=0.3))  # roll right: moves to the right of the heading, altitude held
    right = (math.sin(yaw0), -math.cos(yaw0))
    assert ap.last_reading.vel_mps[0] * right[0] + ap.last_reading.vel_mps[1] * right[1] > 1.0
    assert abs(ap.pos[2] - z0) < 0.5
    assert command(v, M.MAV_CMD_DO_SET_MODE, 1, 7, 0) == M.MAV_RESULT_ACCEPTED  # Stabilized
    fly(v, 1.0, sticks(z=1.0))
    assert ap.last_reading.vel_mps[2] > 1.0  # full throttle climbs
    assert command(v, M.MAV_CMD_DO_SET_MODE, 1, 5, 0) == M.MAV_RESULT_ACCEPTED  # Acro
    fly(v, 0.2, sticks(r=0.5))
    assert ap.last_reading.omega_radps[2] < -1.0  # yaw stick right: clockwise (FLU z rate < 0)
    fly(v, 2.0)  # the sticks stop: RC loss after COM_RC_LOSS_T -> NAV_RCL_ACT 2 (Return)
    assert ap.mode == "RTL"


def attitude(roll_deg: float, thrust: float):
    r = math.radians(roll_deg) / 2
    return lambda: M.MAVLink_set_attitude_target_message(0, 1, 1, 7, [math.cos(r), math.sin(r), 0, 0], 0, 0, 0,
                                                         thrust)


def test_offboard_attitude(v):
    ap = v.server.ap
    fly(v, 1.5)
    assert command(v, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    v.request(attitude(0, 0.0)())
    assert command(v, M.MAV_CMD_DO_SET_MODE, 1, 6, 0) == M.MAV_RESULT_ACCEPTED
    fly(v, 1.0, attitude(0, 0.0))
    assert ap.landed and ap.pos[2] < 0.05  # zero thrust: stays on the ground
    fly(v, 2.0, attitude(0, 0.75))
    assert ap.pos[2] > 1.0 and ap.last_reading.vel_mps[2] > 0.5  # 0.75 is above hover: climbs
    fly(v, 1.5, attitude(20, 0.7))
    # roll right (NED roll > 0) with the nose north (yaw 0): accelerates east
    assert ap.last_reading.euler_rad[0] == pytest.approx(math.radians(20), abs=0.05)
    assert ap.last_reading.vel_mps[0] > 1.0
    fly(v, 1.5)  # setpoints stop: offboard loss -> Hold
    assert ap.mode == "HOLD"


def test_set_home_roi_and_tune(v):
    ap, s = v.server.ap, v.server
    airborne(v)
    lat, lon, _ = ap.frame.to_geodetic((6.0, -4.0, 0.0))
    assert command(v, M.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, lat, lon, ap.home[2]) == M.MAV_RESULT_ACCEPTED
    hp = s.telemetry.home_position()
    assert (hp.latitude, hp.longitude) == (round(f32(lat) * 1e7), round(f32(lon) * 1e7))
    rlat, rlon, _ = ap.frame.to_geodetic((0.0, 20.0, 0.0))  # due north
    assert command(v, M.MAV_CMD_DO_SET_ROI_LOCATION, 0, 0, 0, 0, rlat, rlon, ap.home[2]) == M.MAV_RESULT_ACCEPTED
    fly(v, 4.0)
    assert abs(math.remainder(ap.yaw - math.pi / 2, 2 * math.pi)) < 0.1  # Hold points the nose at the ROI
    assert command(v, M.MAV_CMD_DO_SET_ROI_NONE) == M.MAV_RESULT_ACCEPTED
    v.request(M.MAVLink_play_tune_message(1, 1, b"MFT240L8 O4aO5dc O4aO5dc", b""))
    assert s.actions.tunes == 1
    assert command(v, M.MAV_CMD_NAV_RETURN_TO_LAUNCH) == M.MAV_RESULT_ACCEPTED
    fly(v, 25.0)
    assert ap.landed and math.hypot(ap.pos[0] - 6.0, ap.pos[1] + 4.0) < 0.5  # Return lands at the new home
    assert command(v, M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED  # Land on the ground: accepted (PX4)


def test_ground_station_statustext_is_logged(tmp_path):
    from mcap.reader import make_reader

    from sitl.cli import open_recorder

    v = Vehicle()
    rec = open_recorder(str(tmp_path / "gcs.mcap"), v.sim, "")
    v.server.recorder = rec
    v.request(M.MAVLink_statustext_message(M.MAV_SEVERITY_INFO, b"operator: wind picking up", 0, 0))
    rec.close()
    with open(tmp_path / "gcs.mcap", "rb") as f:
        texts = [m.data for _, _, m in make_reader(f).iter_messages(topics=["/events"])]
    assert any(b"operator: wind picking up" in t for t in texts)
