"""PX4's geofence (navigator/geofence.cpp) in local ENU: uploaded polygons and circles, GF_MAX_HOR_DIST and
GF_MAX_VER_DIST.

Every active zone must pass: inside each inclusion zone, outside each exclusion zone. As PX4's
Geofence::_updateFence, a zone that does not contain home (e.g. the zero-radius circle at 0, 0 that MAVSDK's
geofence example sends beside its polygon) is left out of the active fence with a critical message; the upload
itself is accepted.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from autopilot.mission.geo import LocalFrame
from autopilot.mission.model import (
    NAV_FENCE_CIRCLE_INCLUSION,
    NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    NAV_FENCE_POLYGON_VERTEX_INCLUSION,
)
from autopilot.types import Vec3

GF_ACTIONS = {2: "HOLD", 3: "RTL", 5: "LAND"}  # GF_ACTION: 1 warning only, 4 terminate


def inside(zone, pos: Vec3) -> bool:
    """Is pos inside the zone (inclusion, "circle" | "polygon", geometry)? Polygons by the even-odd rule."""
    _, kind, geo = zone
    x, y = pos[0], pos[1]
    if kind == "circle":
        return math.hypot(x - geo[0], y - geo[1]) <= geo[2]
    result = False
    n = len(geo)
    for i in range(n):
        (x1, y1), (x2, y2) = geo[i], geo[(i + 1) % n]
        if (y1 > y) != (y2 > y) and x < x1 + (y - y1) * (x2 - x1) / (y2 - y1):
            result = not result
    return result


class Geofence:
    def __init__(self, frame: LocalFrame, params, emit: Callable[[str, str], None]) -> None:
        self.frame = frame
        self.params = params
        self.emit = emit
        self._cache: tuple[tuple[int, int], list] | None = None

    def zones(self, fence: list) -> list:
        """The active zones of the fence items: (inclusion, "polygon", [(e, n), ...]) or (inclusion, "circle",
        (e, n, radius)). Rebuilt when the fence list changes."""
        key = id(fence), len(fence)
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        zones = []
        k = 0
        while k < len(fence):
            it = fence[k]
            if it.command in (NAV_FENCE_POLYGON_VERTEX_INCLUSION, NAV_FENCE_POLYGON_VERTEX_EXCLUSION):
                n = max(int(it.param1) if not math.isnan(it.param1) else 0, 1)
                verts = [self.frame.horizontal_enu(v.x, v.y) for v in fence[k:k + n]]
                zone = (it.command == NAV_FENCE_POLYGON_VERTEX_INCLUSION, "polygon", verts)
                k += n
                if len(verts) < 3:
                    continue
            else:
                e, n_ = self.frame.horizontal_enu(it.x, it.y)
                zone = (it.command == NAV_FENCE_CIRCLE_INCLUSION, "circle", (e, n_, it.param1))
                k += 1
            if inside(zone, (0.0, 0.0, 0.0)) != zone[0]:
                self.emit("critical", "Geofence invalid, doesn't contain Home position")
                continue
            zones.append(zone)
        self._cache = (key, zones)
        return zones

    def violation(self, fence: list, pos: Vec3) -> str:
        """Why pos breaks the geofence, or ""."""
        p = self.params
        if p["GF_MAX_HOR_DIST"] > 0 and math.hypot(pos[0], pos[1]) > p["GF_MAX_HOR_DIST"]:
            return f"more than {p['GF_MAX_HOR_DIST']:g} m from home"
        if p["GF_MAX_VER_DIST"] > 0 and pos[2] > p["GF_MAX_VER_DIST"]:
            return f"above {p['GF_MAX_VER_DIST']:g} m"
        for z in self.zones(fence):
            if inside(z, pos) != z[0]:
                return "outside the inclusion fence" if z[0] else "inside an exclusion zone"
        return ""
