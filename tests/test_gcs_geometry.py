"""The planned legs the ground station measures deviation against (straight segments, paper Fig. 7)."""

from __future__ import annotations

import math

import pytest

from autopilot.mission.model import (
    DO_CHANGE_SPEED,
    DO_JUMP,
    FRAME_GLOBAL,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_MISSION,
    NAV_LAND,
    NAV_LOITER_UNLIM,
    NAV_RETURN_TO_LAUNCH,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
    Mission,
    MissionItem,
)
from gcs_scripts.geometry import ending, horizontal_m, planned_path, to_enu

HOME = (-2.2100, -80.9610, 2.0)
R = FRAME_GLOBAL_RELATIVE_ALT


def _pt(e_m: float, n_m: float) -> tuple[float, float]:
    import pymap3d

    lat, lon, _ = pymap3d.enu2geodetic(e_m, n_m, HOME[2], *HOME)
    return float(lat), float(lon)


def _wp(e, n, alt, cmd=NAV_WAYPOINT, frame=R):
    lat, lon = _pt(e, n)
    return MissionItem(cmd, frame, 0.0, 0.0, 0.0, math.nan, lat, lon, alt)


def test_open_pattern_legs_end_at_the_land_point():
    m = Mission([_wp(0, 0, 10, NAV_TAKEOFF), MissionItem(DO_CHANGE_SPEED, FRAME_MISSION, 1, 5, -1, 0, 0, 0, 0),
                 _wp(100, 0, 10), _wp(100, 50, 10), _wp(150, 50, 0, NAV_LAND)])
    p = planned_path(m, HOME)
    assert ending(m) == "land"
    assert len(p.points) == 6  # home, take-off, 2 waypoints, above the land point (50 m across, 10 m down), land
    assert math.dist(p.points[-2], (150, 50, 10)) < 0.01
    assert math.dist(p.end, (150, 50, 0)) < 0.01
    assert p.deviation_m((125.0, 50.0, 10.0)) < 0.01  # the level leg to above the land point
    assert p.deviation_m((50.0, 0.0, 10.0)) < 0.01  # on the first cruise leg
    assert abs(p.deviation_m((50.0, -3.0, 14.0)) - 5.0) < 0.01  # 3 m south, 4 m up: 5 m off
    assert abs(p.deviation_m((0.0, 0.0, 5.0))) < 0.01  # on the take-off climb


def test_plan_without_landing_returns_home_at_the_return_altitude():
    m = Mission([_wp(0, 0, 5, NAV_TAKEOFF), _wp(200, 0, 5)])
    assert ending(m) == "none"
    p = planned_path(m, HOME, rtl_alt_m=12.0)
    assert p.end == (0.0, 0.0, 0.0)
    ups = [pt for pt in p.points if abs(pt[2] - 12.0) < 1e-6]
    assert len(ups) == 2  # climb over the last point, then fly home at 12 m
    assert p.deviation_m((100.0, 0.0, 12.0)) < 0.01


def test_rtl_item_and_loiter_forever_endings():
    assert ending(Mission([_wp(0, 0, 5, NAV_TAKEOFF), MissionItem(NAV_RETURN_TO_LAUNCH, FRAME_MISSION)])) == "rtl"
    loiter = _wp(10, 0, 5, NAV_LOITER_UNLIM)
    assert ending(Mission([_wp(0, 0, 5, NAV_TAKEOFF), loiter])) == "loiter"


def test_amsl_altitudes_are_taken_relative_to_home():
    m = Mission([_wp(0, 0, 12.0, NAV_TAKEOFF, FRAME_GLOBAL)])
    p = planned_path(m, HOME, returns=False)
    assert abs(p.points[-1][2] - 10.0) < 0.01  # 12 m AMSL over a 2 m home


def test_do_jump_legs_are_unrolled():
    m = Mission([_wp(0, 0, 5, NAV_TAKEOFF), _wp(100, 0, 5), _wp(100, 100, 5),
                 MissionItem(DO_JUMP, FRAME_MISSION, 1.0, 1.0, 0, 0, 0, 0, 0), _wp(0, 0, 0, NAV_LAND)])
    p = planned_path(m, HOME)
    # home, 3 items, the repeat of items 1-2, land (141 m across, 5 m down: level to above home, then down)
    assert len(p.points) == 1 + 3 + 2 + 2 and math.dist(p.points[-2], (0.0, 0.0, 5.0)) < 0.01
    # the jump's leg back from (100, 100) to (100, 0) is one of the legs
    assert p.deviation_m((100.0, 50.0, 5.0)) < 0.01


def test_land_here_lands_below_the_last_point():
    nan = math.nan
    land = MissionItem(NAV_LAND, R, 0.0, 0.0, 0.0, nan, nan, nan, nan)
    p = planned_path(Mission([_wp(0, 0, 5, NAV_TAKEOFF), _wp(30, 40, 8), land]), HOME)
    assert math.dist(p.end, (30.0, 40.0, 0.0)) < 0.01


@pytest.mark.parametrize("d_m", [1.0, 50.0, 700.0])
def test_horizontal_distance(d_m):
    lat, lon = _pt(d_m * 0.6, d_m * 0.8)
    assert abs(horizontal_m(HOME[0], HOME[1], lat, lon) - d_m) < 1e-3 * d_m
    e, n, u = to_enu(lat, lon, HOME[2] + 3.0, HOME)
    drop_m = d_m**2 / (2 * 6.371e6)  # the tangent plane leaves the curved Earth
    assert abs(math.hypot(e, n) - d_m) < 1e-3 * d_m and abs(u - (3.0 - drop_m)) < 0.005
