"""PX4's failsafes in the vehicle: geofence breach (GF_ACTION), data-link loss (NAV_DLL_ACT after
COM_DL_LOSS_T without a ground-station heartbeat: sim time x the speed factor, as PX4 SITL scales it),
pre-flight auto-disarm (COM_DISARM_PRFLT), offboard setpoint loss, and battery warnings as the pack drains."""

from __future__ import annotations

import math
import time

import pytest
from vehicle_fixtures import PyGcs, mavlink, vehicle_starter

M = mavlink
HOLD, RTL, OFFBOARD = 50593792, 84148224, 393216
LAT0, LON0, ALT0 = -22128000, -809563000, 2.0  # sitl.sim.DEFAULT_HOME


@pytest.fixture
def vehicles(tmp_path):
    yield from vehicle_starter(tmp_path)


def mode_is(value):
    return lambda m: m.get_srcComponent() == 1 and m.custom_mode == value


def take_off(gcs: PyGcs, alt: float = 5.0) -> None:
    ready = gcs.wait("SYS_STATUS", 5.0, lambda m: m.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK)
    assert ready is not None
    assert gcs.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    ack = gcs.command_long(M.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, math.nan, math.nan, math.nan, ALT0 + alt)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert gcs.wait("HEARTBEAT", 20.0, mode_is(HOLD)) is not None


def test_geofence_breach_holds(vehicles):
    v = vehicles("--param", "GF_ACTION=2", speed=10.0)
    gcs = PyGcs(v.port)
    try:
        assert gcs.connect(15.0)
        fence = [M.MAVLink_mission_item_int_message(1, 1, 0, 5, 5003, 0, 1, 20.0, 0, 0, 0, LAT0, LON0, 0.0, 1)]
        gcs.send(M.MAVLink_mission_count_message(1, 1, 1, 1))
        req = gcs.wait("MISSION_REQUEST_INT", 1.0)
        assert req is not None and req.mission_type == 1
        gcs.send(fence[0])
        assert gcs.wait("MISSION_ACK", 1.0).type == M.MAV_MISSION_ACCEPTED
        take_off(gcs)
        # fly 60 m north: the 20 m inclusion circle around home stops it
        ack = gcs.command_int(M.MAV_CMD_DO_REPOSITION, M.MAV_FRAME_GLOBAL_INT, -1, 1, 0, math.nan,
                              LAT0 + 5400, LON0, ALT0 + 5.0)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        text = gcs.wait("STATUSTEXT", 20.0, lambda m: "geofence" in m.text)
        assert text is not None and text.severity <= M.MAV_SEVERITY_CRITICAL
        gcs.pump(2.0)
        pos = gcs.wait("LOCAL_POSITION_NED", 1.0)
        assert 15.0 < math.hypot(pos.x, pos.y) < 35.0 and math.hypot(pos.vx, pos.vy) < 0.5
        assert gcs.wait("HEARTBEAT", 2.0, mode_is(HOLD)) is not None
    finally:
        gcs.close()


def test_data_link_loss_returns(vehicles):
    v = vehicles("--param", "NAV_DLL_ACT=2", "--param", "COM_DL_LOSS_T=5", speed=5.0)
    gcs = PyGcs(v.port)
    try:
        assert gcs.connect(15.0)
        gcs.pump(1.2)
        take_off(gcs)
        t_hb = gcs.wait("GLOBAL_POSITION_INT", 2.0).time_boot_ms  # sim time; heartbeats stop now
        gcs.heartbeats = False
        t0 = time.monotonic()
        lost = gcs.wait("STATUSTEXT", 30.0, lambda m: "data link lost" in m.text)
        assert lost is not None and time.monotonic() - t0 >= 4.0  # PX4 SITL: the timeout is wall time
        t_lost = gcs.wait("GLOBAL_POSITION_INT", 2.0).time_boot_ms
        # on the commander's sim-time clock: COM_DL_LOSS_T x speed (5 x 5 s) after the last heartbeat, which
        # went out at most 1 s of wall time (5 s of sim time) before t_hb
        assert 20_000 <= t_lost - t_hb <= 30_000, t_lost - t_hb
        assert gcs.wait("HEARTBEAT", 3.0, mode_is(RTL)) is not None
        gcs.heartbeats = True
        assert gcs.wait("STATUSTEXT", 3.0, lambda m: "regained" in m.text) is not None
    finally:
        gcs.close()


def test_preflight_auto_disarm_and_offboard_loss(vehicles):
    v = vehicles("--param", "COM_DISARM_PRFLT=1", speed=5.0)
    gcs = PyGcs(v.port)
    try:
        assert gcs.connect(15.0)
        assert gcs.wait("SYS_STATUS", 5.0, lambda m: m.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK)
        assert gcs.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
        assert gcs.wait("HEARTBEAT", 1.0, lambda m: m.base_mode & 128) is not None
        t_armed = gcs.wait("GLOBAL_POSITION_INT", 1.0).time_boot_ms  # sim time, at most 0.1 s after arming
        off = gcs.wait("HEARTBEAT", 4.0, lambda m: m.get_srcComponent() == 1 and not m.base_mode & 128)
        assert off is not None
        # COM_DISARM_PRFLT runs on the commander's sim-time clock (PX4: lockstep time)
        assert gcs.wait("GLOBAL_POSITION_INT", 1.0).time_boot_ms - t_armed >= 800
        # offboard: refused without a setpoint, accepted with one, falls back to Hold when they stop
        take_off(gcs)
        ack = gcs.command_long(M.MAV_CMD_DO_SET_MODE, 1, 6, 0)
        assert ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED  # PX4: a refused mode change
        sp = M.MAVLink_set_position_target_local_ned_message(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b110111111000,
                                                             3.0, 0.0, -5.0, 0, 0, 0, 0, 0, 0, 0, 0)
        gcs.send(sp)
        assert gcs.command_long(M.MAV_CMD_DO_SET_MODE, 1, 6, 0).result == M.MAV_RESULT_ACCEPTED
        end = time.monotonic() + 2.0
        while time.monotonic() < end:
            gcs.send(sp)
            gcs.pump(0.1)
        pos = gcs.wait("LOCAL_POSITION_NED", 1.0)
        assert abs(pos.x - 3.0) < 0.5 and abs(pos.z + 5.0) < 0.5
        assert gcs.wait("HEARTBEAT", 1.0, mode_is(OFFBOARD)) is not None
        assert gcs.wait("HEARTBEAT", 10.0, mode_is(HOLD)) is not None  # setpoints stopped (COM_OF_LOSS_T x speed)
    finally:
        gcs.close()


def test_battery_drains_and_warns(vehicles):
    v = vehicles("--param", "BAT1_CAPACITY=100", speed=10.0)
    gcs = PyGcs(v.port)
    try:
        assert gcs.connect(15.0)
        first = gcs.wait("BATTERY_STATUS", 2.0)
        take_off(gcs)
        low = gcs.wait("STATUSTEXT", 20.0, lambda m: "battery low" in m.text)
        assert low is not None
        later = gcs.wait("BATTERY_STATUS", 2.0)
        assert later.battery_remaining < first.battery_remaining
        assert later.current_consumed > first.current_consumed and later.current_battery > 1000
        assert later.charge_state >= M.MAV_BATTERY_CHARGE_STATE_LOW
        assert sum(x for x in later.voltages if x != 65535) < sum(x for x in first.voltages if x != 65535)
        st = gcs.wait("SYS_STATUS", 2.0)
        assert st.battery_remaining < first.battery_remaining and st.voltage_battery > 0
    finally:
        gcs.close()
