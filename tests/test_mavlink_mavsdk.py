"""The vehicle against the real MAVSDK (4.x native binding): what PX4-SITL scripts rely on.

Each test starts `sitl run` on a free loopback port (`--mavlink udpout:127.0.0.1:PORT`, MAVSDK on
`udpin://127.0.0.1:PORT`) at --speed 10 and stops it in a fixture.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import struct
import time
from dataclasses import dataclass

import pymap3d
import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync, ActionError, ActionResult
from mavsdk.asyncio.plugins.geofence import Circle, FenceType, GeofenceAsync, GeofenceData, Point, Polygon
from mavsdk.asyncio.plugins.mission import MissionAsync, MissionError, MissionItem, MissionPlan
from mavsdk.asyncio.plugins.mission_raw import MissionItem as RawItem
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync, MissionRawError
from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw, VelocityBodyYawspeed
from mavsdk.asyncio.plugins.param import ParamAsync, ParamError
from mavsdk.asyncio.plugins.telemetry import FlightMode, LandedState, TelemetryAsync
from vehicle_fixtures import vehicle_starter

from autopilot.params import INT32, PARAM_TABLE, ParamStore
from sitl.sim import DEFAULT_HOME

SPEED = 10.0
HOME = DEFAULT_HOME
NAN = math.nan


@dataclass
class Drone:
    system: object
    tel: TelemetryAsync
    action: ActionAsync
    mission: MissionAsync
    raw: MissionRawAsync
    param: ParamAsync


@contextlib.asynccontextmanager
async def connect(url: str, healthy: bool = True):
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(cfg) as m:
        await m.add_any_connection(url)
        system = await m.first_autopilot(timeout_s=15.0)
        assert system is not None, "no autopilot within 15 s"
        d = Drone(system, TelemetryAsync(system), ActionAsync(system), MissionAsync(system),
                  MissionRawAsync(system), ParamAsync(system))
        if healthy:
            await asyncio.wait_for(first(d.tel.subscribe_health_all_ok(), lambda ok: ok), 10.0)
        yield d


async def first(gen, cond):
    async for v in gen:
        if cond(v):
            return v
    return None


def run(coro, timeout_s: float = 90.0):
    return asyncio.run(asyncio.wait_for(coro, timeout_s))


def mav_item(lat, lon, alt, speed=NAN, fly_through=True, yaw=NAN, hold=NAN):
    return MissionItem(lat, lon, alt, speed, fly_through, NAN, NAN, MissionItem.CameraAction.NONE, hold, NAN,
                       NAN, yaw, NAN, MissionItem.VehicleAction.NONE)


def enu(lat, lon, alt_rel):
    e, n, _ = pymap3d.geodetic2enu(lat, lon, HOME[2], HOME[0], HOME[1], HOME[2])
    return (float(e), float(n), float(alt_rel))


def offset(de, dn):
    lat, lon, _ = pymap3d.enu2geodetic(de, dn, 0.0, HOME[0], HOME[1], HOME[2])
    return float(lat), float(lon)


def f32(x):
    return struct.unpack("<f", struct.pack("<f", x))[0] if isinstance(x, float) else x


def same(a: float, b: float) -> bool:
    """Equal as MAVLink carries them (float32), NaN equal to NaN."""
    a, b = f32(a), f32(b)
    return a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))


def raw_fields(it):
    return (it.seq, it.frame, it.command, it.current, it.autocontinue, it.param1, it.param2, it.param3, it.param4,
            it.x, it.y, it.z, it.mission_type)


def dist_to_route(p, route) -> float:
    best = math.inf
    for a, b in zip(route, route[1:], strict=False):
        d = [b[i] - a[i] for i in range(3)]
        L2 = sum(c * c for c in d)
        u = 0.0 if L2 == 0 else max(0.0, min(1.0, sum((p[i] - a[i]) * d[i] for i in range(3)) / L2))
        best = min(best, math.dist(p, [a[i] + u * d[i] for i in range(3)]))
    return best


# ---------------------------------------------------------------------------------------------- tests
@pytest.fixture
def vehicles(tmp_path):
    yield from vehicle_starter(tmp_path)


def test_discovery_health_and_parameters(vehicles):
    v = vehicles(speed=SPEED)

    async def body():
        t0 = time.monotonic()
        async with connect(v.mavsdk_url) as d:
            assert time.monotonic() - t0 < 15.0
            health = await d.tel.health()
            assert health.is_gyrometer_calibration_ok and health.is_accelerometer_calibration_ok
            assert health.is_magnetometer_calibration_ok and health.is_home_position_ok
            assert health.is_local_position_ok and health.is_global_position_ok and health.is_armable
            home = await d.tel.home()
            assert home.latitude_deg == pytest.approx(HOME[0], abs=1e-7)
            assert home.absolute_altitude_m == pytest.approx(HOME[2], abs=0.01)
            # every parameter of the table, with its type and value
            allp = await d.param.get_all_params()
            ints = {p.name: p.value for p in allp.int_params}
            floats = {p.name: p.value for p in allp.float_params}
            assert len(ints) + len(floats) == len(PARAM_TABLE)
            want = ParamStore({"CTRL_TYPE": 0})  # --controller pid
            for p in PARAM_TABLE:
                if p.type == INT32:
                    assert ints[p.name] == want[p.name], p.name
                else:
                    assert floats[p.name] == pytest.approx(want[p.name], rel=1e-6), p.name
            # MIS_TAKEOFF_ALT round trip, through the param and the action plugins
            assert await d.param.get_param_float("MIS_TAKEOFF_ALT") == pytest.approx(2.5)
            await d.action.set_takeoff_altitude(7.5)
            assert await d.param.get_param_float("MIS_TAKEOFF_ALT") == 7.5
            assert await d.action.get_takeoff_altitude() == 7.5
            await d.param.set_param_int("COM_FLTMODE3", 6)
            assert await d.param.get_param_int("COM_FLTMODE3") == 6
            # refused: out of range, wrong type; the value stays
            with pytest.raises(ParamError):
                await d.param.set_param_float("MIS_TAKEOFF_ALT", 1000.0)
            assert await d.param.get_param_float("MIS_TAKEOFF_ALT") == 7.5
            with pytest.raises(ParamError):
                await d.param.set_param_float("COM_FLTMODE3", 2.0)
            assert await d.param.get_param_int("COM_FLTMODE3") == 6

    run(body(), 60)
    assert v.alive()


def test_mission_round_trips_bit_exact_and_bad_uploads_keep_the_good_one(vehicles):
    v = vehicles(speed=SPEED)

    async def body():
        async with connect(v.mavsdk_url, healthy=False) as d:
            lat, lon = offset(20.0, 30.0)
            raw = [
                RawItem(0, 6, 22, 1, 1, 0.0, NAN, NAN, NAN, int(round(HOME[0] * 1e7)), int(round(HOME[1] * 1e7)),
                        12.5, 0),
                RawItem(1, 2, 178, 0, 1, 1.0, 4.25, -1.0, NAN, 0, 0, NAN, 0),
                RawItem(2, 6, 16, 0, 1, 0.0, 2.0, NAN, 123.4, int(round(lat * 1e7)), int(round(lon * 1e7)), 15.0, 0),
                RawItem(3, 6, 16, 0, 1, 1.5, 0.3, 0.0, NAN, int(round(lat * 1e7)) + 1, int(round(lon * 1e7)) - 7,
                        16.75, 0),
                RawItem(4, 6, 21, 0, 1, 0.0, 0.0, 0.0, NAN, int(round(lat * 1e7)), int(round(lon * 1e7)), 0.0, 0),
            ]
            await d.raw.upload_mission(raw)
            back = await d.raw.download_mission()
            assert len(back) == len(raw)
            for a, b in zip(raw, back, strict=True):
                assert all(same(x, y) for x, y in zip(raw_fields(a), raw_fields(b), strict=True)), (
                    raw_fields(a), raw_fields(b))
            # a refused upload (unsupported command) and the good mission is still there
            bad = [RawItem(0, 6, 16, 1, 1, 0, 0, 0, NAN, int(lat * 1e7), int(lon * 1e7), 10.0, 0),
                   RawItem(1, 2, 31337, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0)]
            with pytest.raises(MissionRawError):
                await d.raw.upload_mission(bad)
            again = await d.raw.download_mission()
            assert len(again) == len(back)
            for a, b in zip(back, again, strict=True):
                assert all(same(x, y) for x, y in zip(raw_fields(a), raw_fields(b), strict=True)), (a, b)
            # the high-level Mission plugin: what it uploads comes back as the same plan
            items = [mav_item(*offset(10, 0), 10.0, speed=6.0), mav_item(*offset(10, 20), 12.0, fly_through=False),
                     mav_item(*offset(-5, 20), 12.0, yaw=90.0)]
            await d.mission.upload_mission(MissionPlan(items))
            plan = await d.mission.download_mission()
            assert len(plan.mission_items) == len(items)
            for a, b in zip(items, plan.mission_items, strict=True):
                assert b.latitude_deg == pytest.approx(a.latitude_deg, abs=1e-7)
                assert b.longitude_deg == pytest.approx(a.longitude_deg, abs=1e-7)
                assert b.relative_altitude_m == a.relative_altitude_m
                assert b.is_fly_through == a.is_fly_through
                assert same(b.yaw_deg, a.yaw_deg)
            assert plan.mission_items[0].speed_m_s == 6.0
            # geofence and rally points
            g = GeofenceAsync(d.system)
            poly = Polygon([Point(*offset(-50, -50)), Point(*offset(50, -50)), Point(*offset(50, 50)),
                            Point(*offset(-50, 50))], FenceType.INCLUSION)
            circ = Circle(Point(*offset(30, 30)), 5.0, FenceType.EXCLUSION)
            await g.upload_geofence(GeofenceData([poly], [circ]))
            fence = await d.raw.download_geofence()
            assert [f.command for f in fence] == [5001] * 4 + [5004]
            assert all(f.param1 == 4 for f in fence[:4]) and fence[4].param1 == 5.0
            assert all(f.mission_type == 1 for f in fence)
            rally = [RawItem(0, 6, 5100, 0, 1, 0, 0, 0, 0, int(lat * 1e7), int(lon * 1e7), 20.0, 2)]
            await d.raw.upload_rally_points(rally)
            rp = await d.raw.download_rallypoints()
            assert len(rp) == 1 and rp[0].x == int(lat * 1e7) and rp[0].z == 20.0
            # the mission survived the fence and rally uploads
            assert len(await d.raw.download_mission()) == 3 + 1  # MAVSDK: WP, speed, WP, WP
            with pytest.raises(MissionError):
                await d.mission.upload_mission(MissionPlan([mav_item(0.0, 0.0, 10.0)]))  # waypoint at 0, 0
            assert len((await d.mission.download_mission()).mission_items) == 3

    run(body(), 60)
    assert v.alive()


def test_arm_takeoff_hold_land_autodisarm_and_modes(vehicles):
    v = vehicles(speed=SPEED)

    async def body():
        async with connect(v.mavsdk_url) as d:
            modes: list = []

            async def watch():
                async for m in d.tel.subscribe_flight_mode():
                    if not modes or modes[-1] != m:
                        modes.append(m)

            task = asyncio.ensure_future(watch())
            await d.action.set_takeoff_altitude(4.0)
            await d.action.arm()
            assert await first(d.tel.subscribe_armed(), lambda a: a)
            await d.action.takeoff()
            await asyncio.wait_for(first(d.tel.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD), 20)
            await asyncio.sleep(0.5)
            pos = await d.tel.position()
            assert pos.relative_altitude_m == pytest.approx(4.0, abs=0.3)
            assert await d.tel.in_air()
            vel = await d.tel.velocity_ned()
            assert math.hypot(vel.north_m_s, vel.east_m_s, vel.down_m_s) < 0.3
            await d.action.land()
            await asyncio.wait_for(first(d.tel.subscribe_armed(), lambda a: not a), 30)
            assert await first(d.tel.subscribe_landed_state(), lambda s: True) == LandedState.ON_GROUND
            await asyncio.sleep(0.3)
            task.cancel()
            seq = [m for m in modes if m != FlightMode.UNKNOWN]
            want = [FlightMode.TAKEOFF, FlightMode.HOLD, FlightMode.LAND]
            it = iter(seq)
            assert all(any(m == w for m in it) for w in want), seq
            # back in Hold after the auto-disarm (PX4's UserModeIntention); Land on the ground is accepted as
            # PX4 does, and then arming is refused (Land prevents arming): MAVSDK shows COMMAND_DENIED
            assert await d.tel.flight_mode() == FlightMode.HOLD
            await d.action.land()
            with pytest.raises(ActionError) as err:
                await d.action.arm()
            assert err.value.result == ActionResult.COMMAND_DENIED

    run(body(), 90)


@pytest.mark.slow
def test_mission_example_style_pause_resume_finish_and_return(vehicles):
    """MAVSDK's mission example, on a 9-item coastal mission at --speed 10 with the default controller."""
    speed = 10.0  # (20 holds too, but position telemetry, capped at 50 Hz wall, would sample the legs every 4 m)
    v = vehicles(speed=speed, controller="pid-mpc", core="numba")  # (a long flight: the compiled core costs less)
    wps = [(20, 10, 15), (60, 10, 15), (80, 40, 20), (60, 70, 20), (20, 70, 18), (0, 40, 15), (30, 30, 15),
           (50, 20, 12), (10, 5, 10)]

    async def body():
        async with connect(v.mavsdk_url) as d:
            items = [mav_item(*offset(e, n), float(z), speed=10.0) for e, n, z in wps]
            await d.mission.set_return_to_launch_after_mission(False)
            await d.mission.upload_mission(MissionPlan(items))
            back = (await d.mission.download_mission()).mission_items
            assert len(back) == len(items)
            for a, b in zip(items, back, strict=True):
                assert round(a.latitude_deg * 1e7) == round(b.latitude_deg * 1e7)
                assert round(a.longitude_deg * 1e7) == round(b.longitude_deg * 1e7)
                assert (a.relative_altitude_m, a.speed_m_s, a.is_fly_through) == (
                    b.relative_altitude_m, b.speed_m_s, b.is_fly_through)
            progress: list[tuple[int, int]] = []
            track: list[tuple[float, float, float]] = []
            recording = {"on": True}

            async def watch_progress():
                async for p in d.mission.subscribe_mission_progress():
                    progress.append((p.current, p.total))

            async def watch_position():
                async for p in d.tel.subscribe_position():
                    if recording["on"]:
                        track.append(enu(p.latitude_deg, p.longitude_deg, p.relative_altitude_m))

            tasks = [asyncio.ensure_future(watch_progress()), asyncio.ensure_future(watch_position())]
            await d.action.arm()
            await d.mission.start_mission()
            await asyncio.wait_for(first(d.mission.subscribe_mission_progress(), lambda p: p.current >= 2), 60)
            await d.mission.pause_mission()
            await asyncio.wait_for(first(d.tel.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD), 5)
            await asyncio.sleep(12.5 / speed)  # 12.5 s of flight time to brake and settle
            vel = await d.tel.velocity_ned()
            assert math.hypot(vel.north_m_s, vel.east_m_s, vel.down_m_s) < 0.5
            p1 = await d.tel.position()
            await asyncio.sleep(3.0 / speed)
            p2 = await d.tel.position()
            assert math.dist(enu(p1.latitude_deg, p1.longitude_deg, p1.relative_altitude_m),
                             enu(p2.latitude_deg, p2.longitude_deg, p2.relative_altitude_m)) < 0.5
            assert (await d.mission.mission_progress()).current == 2
            await d.mission.start_mission()
            end = time.monotonic() + 90
            while not await d.mission.is_mission_finished():
                assert time.monotonic() < end, "mission did not finish"
                await asyncio.sleep(0.1)
            await asyncio.sleep(0.2)
            recording["on"] = False
            currents = [c for c, _ in progress]
            assert currents == sorted(currents), progress
            assert progress[-1] == (len(items), len(items))
            route = [(0.0, 0.0, 0.0), (0.0, 0.0, 15.0)] + [(float(e), float(n), float(z)) for e, n, z in wps]
            worst = max(dist_to_route(p, route) for p in track)
            assert worst < 1.0, worst
            await d.action.return_to_launch()
            await asyncio.wait_for(first(d.tel.subscribe_armed(), lambda a: not a), 90)
            pos = await d.tel.position()
            e, n, _ = enu(pos.latitude_deg, pos.longitude_deg, 0.0)
            assert math.hypot(e, n) < 1.0
            assert pos.relative_altitude_m < 0.2
            for t in tasks:
                t.cancel()

    run(body(), 180)


def test_goto_offboard_and_speed(vehicles):
    v = vehicles(speed=SPEED)

    async def body():
        async with connect(v.mavsdk_url) as d:
            await d.action.arm()
            await d.action.takeoff()
            await asyncio.wait_for(first(d.tel.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD), 20)
            lat, lon = offset(15.0, -10.0)
            await d.action.set_current_speed(3.0)
            await d.action.goto_location(lat, lon, HOME[2] + 6.0, 45.0)

            def near(p):
                return math.dist(enu(p.latitude_deg, p.longitude_deg, p.relative_altitude_m), (15.0, -10.0, 6.0)) < 0.5

            await asyncio.wait_for(first(d.tel.subscribe_position(), near), 30)
            heading = await first(d.tel.subscribe_heading(), lambda h: True)
            assert abs((heading.heading_deg - 45.0 + 180.0) % 360.0 - 180.0) < 5.0
            assert await d.tel.flight_mode() == FlightMode.HOLD
            # offboard: a position setpoint in local NED
            off = OffboardAsync(d.system)
            await off.set_position_ned(PositionNedYaw(5.0, 5.0, -8.0, 0.0))
            await off.start()
            await asyncio.wait_for(first(d.tel.subscribe_flight_mode(), lambda m: m == FlightMode.OFFBOARD), 5)
            for _ in range(40):  # keep the setpoint stream alive, as MAVSDK users do
                await off.set_position_ned(PositionNedYaw(5.0, 5.0, -8.0, 0.0))
                await asyncio.sleep(0.05)

                pv = await d.tel.position_velocity_ned()
                if math.dist((pv.position.north_m, pv.position.east_m, pv.position.down_m), (5, 5, -8)) < 0.5:
                    break
            pv = await d.tel.position_velocity_ned()
            assert math.dist((pv.position.north_m, pv.position.east_m, pv.position.down_m), (5, 5, -8)) < 0.5
            # velocity setpoints in the body frame: 1.5 m/s forward while facing east (yaw 90 deg NED)
            for _ in range(30):
                await off.set_velocity_body(VelocityBodyYawspeed(1.5, 0.0, 0.0, 0.0))
                await asyncio.sleep(0.05)
            vel = await d.tel.velocity_ned()
            att = await d.tel.attitude_euler()
            psi = math.radians(att.yaw_deg)
            assert vel.north_m_s == pytest.approx(1.5 * math.cos(psi), abs=0.3)
            assert vel.east_m_s == pytest.approx(1.5 * math.sin(psi), abs=0.3)
            await off.stop()
            await asyncio.wait_for(first(d.tel.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD), 5)
            await d.action.land()
            await asyncio.wait_for(first(d.tel.subscribe_armed(), lambda a: not a), 40)

    run(body(), 90)
