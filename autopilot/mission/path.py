"""The planned path of a mission as ENU poses (for logs and maps): home, then every positioned item."""

from __future__ import annotations

import math

from autopilot.mission.geo import LocalFrame
from autopilot.mission.model import AMSL_FRAMES, NAV_LAND, NAV_RETURN_TO_LAUNCH, POSITION_COMMANDS, Mission
from autopilot.params import PARAMS_BY_NAME


def land_approach(here: tuple[float, float, float], land: tuple[float, float, float],
                  acc_radius_m: float | None = None) -> list[tuple[float, float, float]]:
    """The points a NAV_LAND leg flies through from `here` (ENU m) to `land`: straight down to it (the paper's
    stage III, P4 -> P5) when the approach is at least 45 degrees steep or within the acceptance radius, else
    level to above the point first (PX4's MOVE_TO_LAND). The navigator, the ground's planned path and the
    log's path all take it from here. acc_radius_m: NAV_ACC_RAD (default: the parameter table's)."""
    if acc_radius_m is None:
        acc_radius_m = float(PARAMS_BY_NAME["NAV_ACC_RAD"].default)
    d_h = math.hypot(land[0] - here[0], land[1] - here[1])
    if d_h <= max(acc_radius_m, here[2] - land[2]):
        return [land]
    return [(land[0], land[1], here[2]), land]


def planned_path_enu(mission: Mission, home: tuple[float, float, float]) -> list[tuple[float, float, float, float]]:
    """(x, y, z, yaw) poses: home on the ground, each positioned item in order (NaN position = previous),
    home again for a return item. Yaw is the heading of the leg into the point (eq. 19)."""
    frame = LocalFrame(home)
    pts = [(0.0, 0.0, 0.0)]
    for it in mission.items:
        x, y, z = pts[-1]
        if it.command == NAV_RETURN_TO_LAUNCH:
            pts.append((0.0, 0.0, 0.0))
            continue
        if it.command not in POSITION_COMMANDS:
            continue
        if not (math.isnan(it.x) or math.isnan(it.y)):
            x, y = frame.horizontal_enu(it.x, it.y)
        if it.command == NAV_LAND and (math.isnan(it.z) or it.frame not in AMSL_FRAMES):
            z = 0.0 if math.isnan(it.z) else it.z
        elif not math.isnan(it.z):
            z = it.z - frame.alt0 if it.frame in AMSL_FRAMES else it.z
        if it.command == NAV_LAND:
            pts.extend(land_approach(pts[-1], (x, y, z)))
        else:
            pts.append((x, y, z))
    poses = []
    yaw = 0.0
    for k, p in enumerate(pts):
        if k and math.hypot(p[0] - pts[k - 1][0], p[1] - pts[k - 1][1]) > 0.5:
            yaw = math.atan2(p[1] - pts[k - 1][1], p[0] - pts[k - 1][0])
        poses.append((p[0], p[1], p[2], yaw))
    return poses
