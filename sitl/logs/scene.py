"""The plan's static geometry for the live 3D scene: geofence polygons and circles, rally points (ENU m)."""

from __future__ import annotations

from typing import Any

from autopilot.mission.geo import LocalFrame
from autopilot.mission.model import (
    NAV_FENCE_CIRCLE_EXCLUSION,
    NAV_FENCE_CIRCLE_INCLUSION,
    NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    NAV_FENCE_POLYGON_VERTEX_INCLUSION,
)

_POLY = (NAV_FENCE_POLYGON_VERTEX_INCLUSION, NAV_FENCE_POLYGON_VERTEX_EXCLUSION)
_CIRCLE = (NAV_FENCE_CIRCLE_INCLUSION, NAV_FENCE_CIRCLE_EXCLUSION)


def plan_geometry(mission: Any, home: tuple[float, float, float]) -> dict[str, list]:
    """{"fence_polygons": [[(x, y, 0), ...], ...], "fence_circles": [(x, y, r), ...], "rally": [(x, y, z)]}.
    Polygon vertices come in runs of param1 (the vertex count), as MAVLink and QGC store them."""
    frame = LocalFrame(home)
    polys: list[list[tuple[float, float, float]]] = []
    circles: list[tuple[float, float, float]] = []
    left = 0
    for it in getattr(mission, "fence", []) or []:
        x, y = frame.horizontal_enu(it.x, it.y)
        if it.command in _POLY:
            if left <= 0:
                polys.append([])
                left = max(1, int(it.param1))
            polys[-1].append((x, y, 0.0))
            left -= 1
        elif it.command in _CIRCLE:
            circles.append((x, y, float(it.param1)))
    rally = []
    for it in getattr(mission, "rally", []) or []:
        x, y = frame.horizontal_enu(it.x, it.y)
        rally.append((x, y, float(it.z)))
    return {"fence_polygons": polys, "fence_circles": circles, "rally": rally}
