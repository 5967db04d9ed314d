"""Mission items as the navigator flies them: order, holds, jumps, speed changes, return to launch."""

from __future__ import annotations

import math

import pymap3d
import pytest

from autopilot.mission.model import (
    DO_CHANGE_SPEED,
    DO_JUMP,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_MISSION,
    NAV_DELAY,
    NAV_LAND,
    NAV_LOITER_TIME,
    NAV_RETURN_TO_LAUNCH,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
    Mission,
    MissionItem,
)
from sitl.sim import SampleCollector, SimConfig, Simulation, fly_headless

HOME = (-0.9536, -80.7276, 3.0)  # Manta


def at(e: float, n: float, alt: float, cmd: int = NAV_WAYPOINT, p1: float = 0.0, p2: float = 0.0) -> MissionItem:
    lat, lon, _ = pymap3d.enu2geodetic(e, n, 0.0, *HOME)
    return MissionItem(cmd, FRAME_GLOBAL_RELATIVE_ALT, p1, p2, 0.0, math.nan, float(lat), float(lon), alt)


def do(cmd: int, p1: float = 0.0, p2: float = 0.0) -> MissionItem:
    return MissionItem(cmd, FRAME_MISSION, p1, p2, 0.0, 0.0, 0.0, 0.0, 0.0)


def fly(items: list[MissionItem], max_s: float = 300.0):
    sim = Simulation(SimConfig(mission=Mission(items, home=HOME), controller="pid"))
    col = SampleCollector()
    sim.sinks.append(col)
    reached: list[tuple[float, int]] = []
    sim.autopilot.listeners_reached.append(lambda seq: reached.append((sim.t_s, seq)))
    fly_headless(sim, max_sim_s=max_s)
    return sim, col, reached


def test_items_reached_in_order_with_hold_and_land():
    items = [at(0, 0, 10, NAV_TAKEOFF), at(20, 0, 10, p1=3.0), at(20, 20, 10), at(20, 20, 0, NAV_LAND)]
    sim, col, reached = fly(items)
    assert [s for _, s in reached] == [0, 1, 2, 3]
    assert sim.autopilot.landed and math.dist(sim.quad.pos_m, (20, 20, 0)) < 0.2
    # the 3 s hold at item 1: the reference stands still there for 3 s
    still = [s.t_s for s in col.samples if s.stage == "hold" and math.dist(s.ref_pos_m, (20, 0, 10)) < 1e-6]
    assert max(still) - min(still) == pytest.approx(3.0, abs=0.02)


def test_do_jump_repeats_the_loop():
    items = [at(0, 0, 8, NAV_TAKEOFF), at(10, 0, 8), at(10, 10, 8), do(DO_JUMP, 1, 2), at(0, 0, 0, NAV_LAND)]
    _, _, reached = fly(items)
    seqs = [s for _, s in reached]
    assert seqs.count(1) == 3 and seqs.count(2) == 3  # once, plus two repeats
    assert seqs[-1] == 4


def test_speed_change_sets_leg_time():
    items = [at(0, 0, 10, NAV_TAKEOFF), do(DO_CHANGE_SPEED, 1, 2.0), at(30, 0, 10), at(30, 0, 0, NAV_LAND)]
    sim, col, reached = fly(items)
    t = dict((s, t) for t, s in reached)
    # 30 m rest-to-rest at 2 m/s peak: 15/8 * 30 / 2 = 28.1 s
    assert t[2] - t[0] == pytest.approx(15 / 8 * 30 / 2.0, abs=0.2)


def test_loiter_time_and_delay_hold():
    items = [at(0, 0, 6, NAV_TAKEOFF), at(5, 0, 6, NAV_LOITER_TIME, p1=4.0), do(NAV_DELAY, 2.0),
             at(5, 0, 0, NAV_LAND)]
    _, col, reached = fly(items)
    t = dict((s, t) for t, s in reached)
    assert t[2] - t[1] == pytest.approx(4.0 + 2.0, abs=0.1)


def test_return_to_launch_item_lands_home():
    items = [at(0, 0, 5, NAV_TAKEOFF), at(25, 15, 5), MissionItem(NAV_RETURN_TO_LAUNCH, FRAME_MISSION)]
    sim, col, _ = fly(items)
    assert sim.autopilot.landed
    assert math.hypot(sim.quad.pos_m[0], sim.quad.pos_m[1]) < 0.3
    # it climbed to RTL_RETURN_ALT (10 m) before flying home
    assert max(s.pos_m[2] for s in col.samples) > 9.5


def test_mission_without_land_ends_in_hold():
    items = [at(0, 0, 5, NAV_TAKEOFF), at(10, 0, 5)]
    sim, _, reached = fly(items, max_s=60)
    # PX4 keeps hovering at the last item once the mission is finished
    assert sim.autopilot.mission_finished and not sim.autopilot.landed
    assert math.dist(sim.quad.pos_m, (10, 0, 5)) < 0.2


def test_repeated_same_speed_items_do_not_stop_a_fly_through_chain():
    """MAVSDK's Mission plugin sends a DO_CHANGE_SPEED after every waypoint that has a speed."""
    items = [at(0, 0, 10, NAV_TAKEOFF), do(DO_CHANGE_SPEED, 1, 4.0),
             at(30, 0, 10), do(DO_CHANGE_SPEED, 1, 4.0), at(60, 0, 10), do(DO_CHANGE_SPEED, 1, 4.0),
             at(90, 0, 10), at(90, 0, 0, NAV_LAND)]
    sim, col, reached = fly(items)
    assert [s for _, s in reached] == list(range(len(items)))
    # at the via points (items 2 and 4) the vehicle is still moving
    for seq in (2, 4):
        t = next(t for t, s in reached if s == seq)
        v = next(s.vel_mps for s in col.samples if s.t_s >= t)
        assert math.hypot(v[0], v[1]) > 1.0


def test_a_landing_item_is_reached_when_the_land_detector_says_landed():
    """The vehicle may touch down before the landing leg's reference ends (it descends slower near the ground):
    the LAND item is reached at the land detector's landing, as in PX4, not when the reference gets there, and
    so before the auto-disarm (COM_DISARM_LAND later). Found by benchmarks/flakiness.py: with the reference's
    timing, 2 of the first 270 linked flights (both of this shape) disarmed before reporting the item."""
    r = 50.0
    items = [at(0, 0, 10, NAV_TAKEOFF), at(r, 0, 10), at(r, r, 12), at(0, r, 0, NAV_LAND)]
    sim = Simulation(SimConfig(mission=Mission(items, home=HOME), controller="pid", seed=139, sensors="realistic"))
    reached: list[tuple[float, int]] = []
    events: list[tuple[float, str]] = []
    sim.autopilot.listeners_reached.append(lambda seq: reached.append((sim.t_s, seq)))
    sim.autopilot.listeners_event.append(lambda _lvl, text: events.append((sim.t_s, text)))
    fly_headless(sim, max_sim_s=120.0, after_landing_s=3.0)
    landed = [t for t, text in events if text == "landed"]
    disarmed = [t for t, text in events if text.startswith("disarmed")]
    assert landed and disarmed and [s for _, s in reached][-1] == 3
    assert reached[-1][0] <= landed[0] < disarmed[0]


def test_a_shallow_landing_approach_flies_level_to_above_the_point_then_descends():
    """NAV_LAND 200 m away at 10 m height (PX4's MOVE_TO_LAND): the reference keeps its height until it is above
    the land point, then descends vertically; the item is reported only once, on the ground. A steep approach
    (the paper's P4 -> P5: 2 m across, 5 m down) stays a single descending leg."""
    land = (200.0, 0.0, 0.0)
    items = [at(0, 0, 10, NAV_TAKEOFF), at(*land, NAV_LAND)]
    sim, col, reached = fly(items)
    assert [s for _, s in reached] == [0, 1] and sim.autopilot.landed
    landing = [s for s in col.samples if s.stage == "landing"]
    descending = [s for s in landing if s.ref_pos_m[2] < 10.0 - 1e-6]
    assert descending and all(math.hypot(s.ref_pos_m[0] - land[0], s.ref_pos_m[1] - land[1]) < 1e-6
                              for s in descending)
    assert math.hypot(sim.quad.pos_m[0] - land[0], sim.quad.pos_m[1] - land[1]) < 0.5
    steep = [at(0, 0, 5, NAV_TAKEOFF), at(2, 0, 0, NAV_LAND)]
    _, col2, _ = fly(steep)
    legs = {s.leg for s in col2.samples if s.stage == "landing"}
    moving_down_and_across = [s for s in col2.samples if s.stage == "landing" and 0.05 < s.ref_pos_m[0] < 1.95
                              and s.ref_pos_m[2] < 4.9]
    assert len(legs) == 1 and moving_down_and_across


def test_corner_check_finds_the_via_point_whose_reference_leaves_the_polyline():
    """first_cutting_via against the reference sampled densely: a chain through a right-angle corner bulges out
    by some distance; a tolerance ten times that finds no cut, a tenth of it the corner (via point 1), and a
    straight chain through the same number of points never cuts."""
    from autopilot.guidance.segments import Limits, plan_chain
    from autopilot.navigator import first_cutting_via

    def off_polyline(p, pts):
        best = math.inf
        for a, b in zip(pts, pts[1:], strict=False):
            d = [b[i] - a[i] for i in range(3)]
            u = max(0.0, min(1.0, sum((p[i] - a[i]) * d[i] for i in range(3)) / sum(x * x for x in d)))
            best = min(best, math.dist(p, [a[i] + u * d[i] for i in range(3)]))
        return best

    corner = [(0.0, 0.0, 20.0), (100.0, 0.0, 20.0), (100.0, 100.0, 20.0)]
    segs = plan_chain(0.0, corner, Limits(), 0.0, "cruise", 1)
    bulge = max(off_polyline(s.position_m(s.t0 + s.T * k / 500), corner) for s in segs for k in range(501))
    assert bulge > 0.5
    assert first_cutting_via(segs, corner, 10.0 * bulge) is None
    assert first_cutting_via(segs, corner, 0.1 * bulge) == 1
    line = [(0.0, 0.0, 20.0), (100.0, 0.0, 20.0), (200.0, 0.0, 20.0)]
    assert first_cutting_via(plan_chain(0.0, line, Limits(), 0.0, "cruise", 1), line, 1e-6) is None
