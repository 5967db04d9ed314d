"""The planned flight as straight legs (the paper's piecewise-linear trajectory, Fig. 7) seen from the ground.

Positions are local ENU metres around the vehicle's home (x east, y north, z up). The legs follow the way the
flight software flies a plan: take-off climbs to its item, waypoints and loiters are joined by straight lines,
a land item descends in a straight line to its point on the ground, and a return to launch climbs to the
return altitude (if lower), flies home at that height and descends. DO_JUMP repeats are unrolled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pymap3d

from autopilot.mission.model import (
    AMSL_FRAMES,
    DO_JUMP,
    NAV_LAND,
    NAV_LOITER_TIME,
    NAV_LOITER_UNLIM,
    NAV_RETURN_TO_LAUNCH,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
    Mission,
    MissionItem,
)
from autopilot.mission.path import land_approach

Vec3 = tuple[float, float, float]
POSITION_ITEMS = (NAV_TAKEOFF, NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LOITER_UNLIM, NAV_LAND)


def to_enu(lat_deg: float, lon_deg: float, alt_amsl_m: float, home: Vec3) -> Vec3:
    e, n, u = pymap3d.geodetic2enu(lat_deg, lon_deg, alt_amsl_m, home[0], home[1], home[2])
    return (float(e), float(n), float(u))


def horizontal_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """Ground distance between two nearby points (local tangent plane), metres."""
    e, n, _ = pymap3d.geodetic2enu(lat2, lon2, 0.0, lat1, lon1, 0.0)
    return math.hypot(float(e), float(n))


def _has_position(it: MissionItem) -> bool:
    return not (math.isnan(it.x) or math.isnan(it.y)) and not (it.x == 0.0 and it.y == 0.0)


def item_enu(it: MissionItem, here: Vec3, home: Vec3) -> Vec3:
    """Where an item puts the vehicle: NaN (or 0, 0) latitude/longitude = here; altitude per frame."""
    if _has_position(it):
        e, n, _ = to_enu(it.x, it.y, home[2], home)
    else:
        e, n = here[0], here[1]
    if math.isnan(it.z):
        u = 0.0 if it.command == NAV_LAND else here[2]
    elif it.frame in AMSL_FRAMES:
        u = it.z - home[2]
    else:
        u = it.z
    return (e, n, u)


def ending(m: Mission) -> str:
    """How the plan ends: 'land' (its last nav item lands), 'rtl' (returns to launch), 'loiter' (loiters for
    good) or 'none' (it just stops: the ground station then commands a return to launch)."""
    for it in reversed(m.items):
        if it.command == NAV_LAND:
            return "land"
        if it.command == NAV_RETURN_TO_LAUNCH:
            return "rtl"
        if it.command == NAV_LOITER_UNLIM:
            return "loiter"
        if it.command in POSITION_ITEMS:
            return "none"
    return "none"


@dataclass
class PlannedPath:
    points: list[Vec3]  # the polyline's vertices, ENU metres around home
    end: Vec3  # where the vehicle should end: the land point, or home for a return

    def deviation_m(self, p: Vec3) -> float:
        """Distance from p to the nearest point of the legs (eq. 20's cross-track and vertical error together)."""
        if len(self.points) == 1:
            return math.dist(p, self.points[0])
        return min(_point_segment_m(p, a, b) for a, b in zip(self.points, self.points[1:], strict=False))


def planned_path(m: Mission, home: Vec3, rtl_alt_m: float = 10.0, returns: bool | None = None) -> PlannedPath:
    """The legs of `m` flown from `home` (lat, lon deg, alt AMSL m). `returns` adds a return to launch at the
    end (default: when the plan does not end with a landing)."""
    here: Vec3 = (0.0, 0.0, 0.0)
    pts: list[Vec3] = [here]
    items = m.items
    jumps: dict[int, int] = {}
    seq, steps = 0, 0
    landed = False
    while seq < len(items) and steps < 50 * len(items) + 100:
        steps += 1
        it = items[seq]
        if it.command == DO_JUMP:
            target = int(it.param1)
            repeat = 1 if math.isnan(it.param2) or it.param2 < 0 else int(it.param2)  # unroll a forever-loop once
            done = jumps.get(seq, 0)
            if done < repeat:
                jumps[seq] = done + 1
                seq = target
                continue
        elif it.command == NAV_RETURN_TO_LAUNCH:
            here = _return(pts, here, rtl_alt_m)
            landed = True
        elif it.command in POSITION_ITEMS:
            nxt = item_enu(it, here, home)
            if it.command == NAV_LAND:
                pts.extend(land_approach(here, nxt))  # as the navigator flies it (NAV_ACC_RAD default)
            else:
                pts.append(nxt)
            here = nxt
            landed = it.command == NAV_LAND
        seq += 1
    if returns is None:
        returns = ending(m) not in ("land", "rtl")
    if returns and not landed:
        here = _return(pts, here, rtl_alt_m)
    return PlannedPath(pts, here)


def _return(pts: list[Vec3], here: Vec3, rtl_alt_m: float) -> Vec3:
    alt = max(here[2], rtl_alt_m)
    for p in ((here[0], here[1], alt), (0.0, 0.0, alt), (0.0, 0.0, 0.0)):
        if math.dist(p, pts[-1]) > 1e-6:
            pts.append(p)
    return (0.0, 0.0, 0.0)


def _point_segment_m(p: Vec3, a: Vec3, b: Vec3) -> float:
    ab = (b[0] - a[0], b[1] - a[1], b[2] - a[2])
    ap = (p[0] - a[0], p[1] - a[1], p[2] - a[2])
    den = ab[0] ** 2 + ab[1] ** 2 + ab[2] ** 2
    s = 0.0 if den == 0.0 else max(0.0, min(1.0, (ap[0] * ab[0] + ap[1] * ab[1] + ap[2] * ab[2]) / den))
    q = (a[0] + s * ab[0], a[1] + s * ab[1], a[2] + s * ab[2])
    return math.dist(p, q)


