"""PX4's exact state reporting, checked against `sitl run` with pymavlink and the native MAVSDK binding.

What PX4 does (its code: EXTENDED_SYS_STATE stream, Commander::handle_command, UserModeIntention,
MavlinkMissionManager::send_mission_current, navigator/geofence.cpp):
- landed_state is ON_GROUND while the land detector says landed, so arming alone never shows TAKEOFF;
  TAKEOFF / LANDING only while airborne on a take-off / landing setpoint in an auto mode, IN_AIR otherwise;
- a freshly booted vehicle is in Hold; after a landing it disarms (COM_DISARM_LAND) and returns to the last
  mode the user chose that allows arming (never Takeoff, Land or Return);
- refused arm / mode changes are TEMPORARILY_REJECTED, an ARM_DISARM param1 that rounds to neither 0 nor 1 is
  UNSUPPORTED; Land on the ground is accepted;
- MISSION_CURRENT: total = count (UINT16_MAX without a mission), mission_state UNKNOWN without a mission,
  NOT_STARTED until an item is reached, COMPLETE at the end; mission_mode is left 0;
- a zero-radius inclusion circle (MAVSDK's geofence example sends one) is accepted; PX4 leaves a zone that does
  not contain home out of the active fence and says so. (MAVSDK 4.x's own Geofence plugin refuses that circle
  before sending anything: INVALID_ARGUMENT comes from the client, not from the vehicle.)
"""

from __future__ import annotations

import asyncio
import math

import pytest
from mavsdk.asyncio.plugins.action import ActionError
from mavsdk.asyncio.plugins.geofence import (
    Circle,
    FenceType,
    GeofenceAsync,
    GeofenceData,
    GeofenceError,
    Point,
    Polygon,
)
from mavsdk.asyncio.plugins.mission import MissionPlan
from mavsdk.asyncio.plugins.mission_raw import MissionItem as RawItem
from test_mavlink_mavsdk import HOME, connect, first, mav_item, offset, run
from vehicle_fixtures import PyGcs, mavlink, vehicle_starter

M = mavlink
HOLD, LAND = 50593792, 100925440
NAMES = {M.MAV_LANDED_STATE_ON_GROUND: "ON_GROUND", M.MAV_LANDED_STATE_TAKEOFF: "TAKEOFF",
         M.MAV_LANDED_STATE_IN_AIR: "IN_AIR", M.MAV_LANDED_STATE_LANDING: "LANDING"}


@pytest.fixture
def vehicles(tmp_path):
    yield from vehicle_starter(tmp_path)


def collapse(seq: list) -> list:
    out: list = []
    for s in seq:
        if not out or out[-1] != s:
            out.append(s)
    return out


def test_landed_state_sequence_modes_and_result_codes(vehicles):
    v = vehicles("--param", "COM_DISARM_LAND=1", speed=10.0)
    gcs = PyGcs(v.port)
    try:
        hb = gcs.connect(15.0)
        assert hb is not None and hb.custom_mode == HOLD  # PX4 boots in Hold
        assert gcs.wait("SYS_STATUS", 5.0, lambda m: m.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK)
        # result codes as PX4's commander gives them
        assert gcs.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 2).result == M.MAV_RESULT_UNSUPPORTED
        assert gcs.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, -1).result == M.MAV_RESULT_UNSUPPORTED
        assert gcs.command_long(M.MAV_CMD_DO_SET_MODE, 1, 6, 0).result == M.MAV_RESULT_TEMPORARILY_REJECTED
        assert gcs.command_long(M.MAV_CMD_NAV_LAND).result == M.MAV_RESULT_ACCEPTED  # harmless on the ground
        assert gcs.wait("HEARTBEAT", 2.0, lambda m: m.get_srcComponent() == 1 and m.custom_mode == LAND)
        ack = gcs.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert ack.result == M.MAV_RESULT_TEMPORARILY_REJECTED  # Land prevents arming
        assert gcs.command_long(M.MAV_CMD_DO_SET_MODE, 1, 4, 3).result == M.MAV_RESULT_ACCEPTED
        # arming alone: ON_GROUND throughout (the bug was a 0.2 s TAKEOFF at the ARM ack)
        gcs.received.clear()
        assert gcs.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 0.6).result == M.MAV_RESULT_ACCEPTED  # rounds to 1
        gcs.pump(1.5)
        states = [m.landed_state for m in gcs.received if m.get_type() == "EXTENDED_SYS_STATE"]
        assert states and set(states) == {M.MAV_LANDED_STATE_ON_GROUND}
        assert gcs.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == M.MAV_RESULT_ACCEPTED
        assert gcs.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
        # take-off, hold, land, disarm: the sequence MAVSDK's in_air is built on
        gcs.received.clear()
        assert gcs.command_long(M.MAV_CMD_NAV_TAKEOFF, math.nan, 0, 0, math.nan, math.nan, math.nan,
                                HOME[2] + 4.0).result == M.MAV_RESULT_ACCEPTED
        assert gcs.wait("HEARTBEAT", 20.0, lambda m: m.get_srcComponent() == 1 and m.custom_mode == HOLD)
        assert gcs.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == M.MAV_RESULT_TEMPORARILY_REJECTED
        gcs.pump(1.0)
        assert gcs.command_long(M.MAV_CMD_NAV_LAND).result == M.MAV_RESULT_ACCEPTED
        off = gcs.wait("HEARTBEAT", 30.0, lambda m: m.get_srcComponent() == 1 and not m.base_mode & 128)
        assert off is not None and off.custom_mode == HOLD  # back to Hold after the auto-disarm
        gcs.pump(1.0)
        seq = collapse([NAMES[m.landed_state] for m in gcs.received if m.get_type() == "EXTENDED_SYS_STATE"])
        assert seq == ["ON_GROUND", "TAKEOFF", "IN_AIR", "LANDING", "ON_GROUND"], seq
        texts = [m.text for m in gcs.received if m.get_type() == "STATUSTEXT"]
        assert any("disarm" in t.lower() for t in texts)
    finally:
        gcs.close()


def test_mavsdk_in_air_mission_progress_and_zero_radius_fence(vehicles):
    v = vehicles(speed=10.0)

    async def body():
        async with connect(v.mavsdk_url) as d:
            # MAVSDK's geofence example sends a polygon around home plus Circle(Point(0, 0), 0, INCLUSION).
            # MAVSDK 4.x's Geofence plugin refuses that circle itself (INVALID_ARGUMENT, no MISSION_COUNT
            # leaves it), so the same items go up through MissionRaw: the vehicle takes them, as PX4 does.
            lat, lon = int(HOME[0] * 1e7), int(HOME[1] * 1e7)
            corners = [(-10000, -10000), (10000, -10000), (10000, 10000), (-10000, 10000)]
            fence = [RawItem(i, 5, 5001, int(i == 0), 0, 4.0, 0, 0, 0, lat + a, lon + b, 0.0, 1)
                     for i, (a, b) in enumerate(corners)]
            fence.append(RawItem(4, 5, 5003, 0, 0, 0.0, 0, 0, 0, 0, 0, 0.0, 1))
            texts: list = []

            async def watch_text():
                async for t in d.tel.subscribe_status_text():
                    texts.append(t.text)

            ttask = asyncio.ensure_future(watch_text())
            await d.raw.upload_geofence(fence)
            got = await d.raw.download_geofence()
            assert [f.command for f in got] == [5001] * 4 + [5003] and got[4].param1 == 0.0
            assert (got[4].x, got[4].y) == (0, 0)
            await asyncio.sleep(0.5)
            assert any("doesn't contain Home" in t for t in texts), texts  # PX4 drops that zone, says so
            with pytest.raises(GeofenceError):
                await GeofenceAsync(d.system).upload_geofence(
                    GeofenceData([Polygon([Point(HOME[0], HOME[1])] * 3, FenceType.INCLUSION)],
                                 [Circle(Point(0, 0), 0, FenceType.INCLUSION)]))
            ttask.cancel()
            # a two-waypoint mission: MISSION_CURRENT (and ITEM_REACHED) drive MAVSDK's progress
            p1, p2 = offset(0.0, 8.0), offset(8.0, 8.0)
            await d.mission.upload_mission(MissionPlan([mav_item(*p1, 4.0), mav_item(*p2, 4.0)]))
            in_air: list = []

            async def watch():
                async for a in d.tel.subscribe_in_air():
                    in_air.append(a)

            task = asyncio.ensure_future(watch())
            await d.action.arm()
            await asyncio.sleep(0.5)  # 5 s of sim time at --speed 10, inside COM_DISARM_PRFLT (sim time)
            assert in_air and not any(in_air)  # arming alone: still on the ground
            progress: list = []

            async def watch_progress():
                async for p in d.mission.subscribe_mission_progress():
                    progress.append((p.current, p.total))

            ptask = asyncio.ensure_future(watch_progress())
            await d.mission.start_mission()
            await asyncio.wait_for(first(d.tel.subscribe_in_air(), lambda a: a), 20)
            await asyncio.wait_for(first(d.mission.subscribe_mission_progress(), lambda p: p.current == p.total),
                                   60)
            assert await d.mission.is_mission_finished()
            assert await d.tel.in_air()  # finished and loitering at the last waypoint
            task.cancel()
            ptask.cancel()
            assert progress[-1] == (2, 2) and all(t == 2 for _, t in progress)
            currents = [c for c, _ in progress]
            assert currents == sorted(currents)
            with pytest.raises(ActionError):  # disarming in the air: refused (CommandDenied)
                await d.action.disarm()

    run(body(), 120)


def test_mission_current_fields_as_px4_fills_them(vehicles):
    v = vehicles(speed=10.0)
    gcs = PyGcs(v.port)
    try:
        assert gcs.connect(15.0)
        mc = gcs.wait("MISSION_CURRENT", 3.0)
        assert mc.total == 65535 and mc.mission_state == M.MISSION_STATE_UNKNOWN and mc.mission_mode == 0
        lat, lon = int(HOME[0] * 1e7), int(HOME[1] * 1e7)
        gcs.send(M.MAVLink_mission_count_message(1, 1, 1, 0))
        req = gcs.wait("MISSION_REQUEST_INT", 1.0)
        assert req is not None
        gcs.send(M.MAVLink_mission_item_int_message(1, 1, 0, 6, 16, 1, 1, 0, 0, 0, 0, lat + 900, lon, 5.0, 0))
        assert gcs.wait("MISSION_ACK", 1.0).type == M.MAV_MISSION_ACCEPTED
        mc = gcs.wait("MISSION_CURRENT", 3.0, lambda m: m.total == 1)
        assert mc.mission_state == M.MISSION_STATE_NOT_STARTED and mc.mission_mode == 0
    finally:
        gcs.close()
