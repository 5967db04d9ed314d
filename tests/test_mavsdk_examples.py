"""The flows of MAVSDK-Python's own example scripts, through the real MAVSDK (native 4.x binding), on the
vehicle's own default home: do_orbit, follow_me_example, manual_control, offboard_attitude (the examples are
not part of this tree; this is what they do, with waits on the vehicle's state instead of fixed sleeps).
The other examples' flows (take-off and land, missions, geofence, goto, offboard position / velocity, log and
FTP listing, firmware version, all parameters) are in test_mavlink_mavsdk.py and test_mavlink_files.py."""

from __future__ import annotations

import asyncio
import math

import pymap3d
import pytest
from mavsdk.asyncio.plugins.action import OrbitYawBehavior
from mavsdk.asyncio.plugins.follow_me import Config, FollowMeAsync, TargetLocation
from mavsdk.asyncio.plugins.info import InfoAsync
from mavsdk.asyncio.plugins.manual_control import ManualControlAsync
from mavsdk.asyncio.plugins.offboard import Attitude, OffboardAsync
from mavsdk.asyncio.plugins.telemetry import FlightMode
from test_mavlink_mavsdk import HOME, connect, first
from vehicle_fixtures import vehicle_starter

SPEED = 10.0


@pytest.fixture
def vehicles(tmp_path):
    yield from vehicle_starter(tmp_path)


def enu(lat, lon, alt):
    e, n, u = pymap3d.geodetic2enu(lat, lon, alt, HOME[0], HOME[1], HOME[2])
    return float(e), float(n), float(u)


def geo(e, n):
    lat, lon, _ = pymap3d.enu2geodetic(e, n, 0.0, HOME[0], HOME[1], HOME[2])
    return float(lat), float(lon)


async def position(d):
    p = await d.tel.position()
    return enu(p.latitude_deg, p.longitude_deg, p.absolute_altitude_m)


async def until(pred, timeout_s: float, step_s: float = 0.1):
    end = asyncio.get_running_loop().time() + timeout_s
    while asyncio.get_running_loop().time() < end:
        v = await pred()
        if v:
            return v
        await asyncio.sleep(step_s)
    raise AssertionError(f"not within {timeout_s} s")


async def take_off(d, alt_m: float = 2.5):
    await d.action.arm()
    await d.action.takeoff()

    async def up():
        return (await position(d))[2] > alt_m - 0.3 and await d.tel.flight_mode() == FlightMode.HOLD

    await until(up, 30.0)


@pytest.mark.slow
def test_orbit_follow_me_and_manual_control(vehicles):
    v = vehicles(speed=SPEED)

    async def body():
        async with connect(v.mavsdk_url) as d:
            info = InfoAsync(d.system)
            assert (await info.get_version()).flight_sw_major == 1
            await take_off(d)
            # do_orbit: 10 m around a point 30 m north, 10 m up, front to the centre
            lat, lon = geo(0.0, 30.0)
            await d.action.do_orbit(10.0, 2.0, OrbitYawBehavior.HOLD_FRONT_TO_CIRCLE_CENTER, lat, lon,
                                    HOME[2] + 10.0)

            async def on_circle():
                e, n, u = await position(d)
                return abs(math.hypot(e, n - 30.0) - 10.0) < 1.0 and abs(u - 10.0) < 0.5

            await until(on_circle, 60.0)
            e0, n0, _ = await position(d)
            await asyncio.sleep(1.0)
            e1, n1, _ = await position(d)
            turn = math.remainder(math.atan2(n1 - 30.0, e1) - math.atan2(n0 - 30.0, e0), 2 * math.pi)
            assert turn < 0  # positive radius: clockwise
            # follow_me_example: its configuration (PX4's FLW_TGT_* parameters), then targets
            fm = FollowMeAsync(d.system)
            await fm.set_config(Config(8.0, 2.0, 0.02, Config.FollowAltitudeMode.TARGET_GPS, 10.0, 0.0))
            await fm.start()
            assert await until(lambda: _mode_is(d, FlightMode.FOLLOW_ME), 5.0)
            for de, dn in ((10.0, 40.0), (-25.0, 35.0), (-20.0, 10.0)):
                tlat, tlon = geo(de, dn)
                await fm.set_target_location(TargetLocation(tlat, tlon, HOME[2] - 8.0, 0.0, 0.0, 0.0))

                async def near(de=de, dn=dn):
                    e, n, _ = await position(d)
                    return math.hypot(e - de, n - dn) < 3.5  # FLW_TGT_DST 2 m from the target

                await until(near, 30.0)
            await fm.stop()
            assert await until(lambda: _mode_is(d, FlightMode.HOLD), 5.0)
            # manual_control: sticks first, then Position control
            mc = ManualControlAsync(d.system)
            sticks = [0.0, 0.0, 0.5, 0.0]

            async def keep_sending():  # the example's loop: sticks at 10 Hz, whatever else the script does
                while True:
                    await mc.set_manual_control_input(*sticks)
                    await asyncio.sleep(0.1)

            sender = asyncio.create_task(keep_sending())
            await mc.set_manual_control_input(*sticks)
            await mc.start_position_control()
            assert await until(lambda: _mode_is(d, FlightMode.POSCTL), 5.0)
            start = await position(d)
            sticks[0] = 1.0  # full pitch forward for 2 s of wall time
            await asyncio.sleep(2.0)
            moved = math.dist(start[:2], (await position(d))[:2])
            sender.cancel()
            assert moved > 5.0
            # the sticks stop: RC loss (COM_RC_LOSS_T, scaled by the speed factor) -> Return, then disarm
            assert await until(lambda: _mode_is(d, FlightMode.RETURN_TO_LAUNCH), 10.0)
            await first(d.tel.subscribe_armed(), lambda a: not a)

    asyncio.run(asyncio.wait_for(body(), 240.0))


async def _mode_is(d, mode) -> bool:
    return await d.tel.flight_mode() == mode


def test_offboard_attitude_example_flow(vehicles):
    v = vehicles(speed=SPEED)

    async def body():
        async with connect(v.mavsdk_url) as d:
            off = OffboardAsync(d.system)
            await d.action.arm()
            await off.set_attitude(Attitude(0.0, 0.0, 0.0, 0.0))
            await off.start()
            assert await until(lambda: _mode_is(d, FlightMode.OFFBOARD), 5.0)
            await off.set_attitude(Attitude(0.0, 0.0, 0.0, 0.7))  # "Go up at 70% thrust"
            await until(lambda: _above(d, 2.0), 20.0)
            await off.set_attitude(Attitude(30.0, 0.0, 0.0, 0.7))  # roll right, nose north: goes east
            e0 = (await position(d))[0]
            await asyncio.sleep(0.3)
            assert (await position(d))[0] > e0
            await off.set_attitude(Attitude(0.0, 0.0, 0.0, 0.6))
            await off.stop()
            assert await until(lambda: _mode_is(d, FlightMode.HOLD), 5.0)
            await d.action.land()
            await first(d.tel.subscribe_armed(), lambda a: not a)

    asyncio.run(asyncio.wait_for(body(), 180.0))


async def _above(d, alt_m: float) -> bool:
    return (await position(d))[2] > alt_m
