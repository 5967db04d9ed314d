"""The internal mission model: one representation for `.plan` files, `.waypoints` files and MAVLink uploads.

An item mirrors MAVLink's MISSION_ITEM_INT: command, frame, param1-4, x/y as latitude/longitude in degrees
(global frames; converted to degE7 only at the MAVLink boundary), z altitude. NaN is kept as NaN (a JSON
`null` in a plan), so round trips are exact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

# MAV_CMD values the flight software flies
NAV_WAYPOINT = 16
NAV_LOITER_UNLIM = 17
NAV_LOITER_TIME = 19
NAV_RETURN_TO_LAUNCH = 20
NAV_LAND = 21
NAV_TAKEOFF = 22
NAV_DELAY = 93
DO_JUMP = 177
DO_CHANGE_SPEED = 178
DO_LAND_START = 189
NAV_FENCE_POLYGON_VERTEX_INCLUSION = 5001
NAV_FENCE_POLYGON_VERTEX_EXCLUSION = 5002
NAV_FENCE_CIRCLE_INCLUSION = 5003
NAV_FENCE_CIRCLE_EXCLUSION = 5004
NAV_RALLY_POINT = 5100

COMMAND_NAMES = {
    NAV_WAYPOINT: "NAV_WAYPOINT", NAV_LOITER_UNLIM: "NAV_LOITER_UNLIM", NAV_LOITER_TIME: "NAV_LOITER_TIME",
    NAV_RETURN_TO_LAUNCH: "NAV_RETURN_TO_LAUNCH", NAV_LAND: "NAV_LAND", NAV_TAKEOFF: "NAV_TAKEOFF",
    NAV_DELAY: "NAV_DELAY", DO_JUMP: "DO_JUMP", DO_CHANGE_SPEED: "DO_CHANGE_SPEED",
    DO_LAND_START: "DO_LAND_START",
}
POSITION_COMMANDS = frozenset({NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_LAND, NAV_TAKEOFF})
SUPPORTED_COMMANDS = frozenset(COMMAND_NAMES)
# camera, gimbal and region-of-interest items: accepted and ignored with a warning, as PX4 SITL does
IGNORED_COMMANDS = {
    112: "CONDITION_DELAY", 115: "CONDITION_YAW", 195: "DO_SET_ROI_LOCATION", 196: "DO_SET_ROI_WPNEXT_OFFSET",
    197: "DO_SET_ROI_NONE", 201: "DO_SET_ROI", 202: "DO_DIGICAM_CONFIGURE", 203: "DO_DIGICAM_CONTROL",
    204: "DO_MOUNT_CONFIGURE", 205: "DO_MOUNT_CONTROL", 206: "DO_SET_CAM_TRIGG_DIST",
    214: "DO_SET_CAM_TRIGG_INTERVAL", 530: "SET_CAMERA_MODE", 531: "SET_CAMERA_ZOOM", 532: "SET_CAMERA_FOCUS",
    1000: "DO_GIMBAL_MANAGER_PITCHYAW", 1001: "DO_GIMBAL_MANAGER_CONFIGURE", 2000: "IMAGE_START_CAPTURE",
    2001: "IMAGE_STOP_CAPTURE", 2003: "DO_TRIGGER_CONTROL", 2500: "VIDEO_START_CAPTURE",
    2501: "VIDEO_STOP_CAPTURE",
}
FENCE_COMMANDS = frozenset({NAV_FENCE_POLYGON_VERTEX_INCLUSION, NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
                            NAV_FENCE_CIRCLE_INCLUSION, NAV_FENCE_CIRCLE_EXCLUSION})
RALLY_COMMANDS = frozenset({NAV_RALLY_POINT})

# MAV_FRAME values
FRAME_GLOBAL = 0
FRAME_MISSION = 2
FRAME_GLOBAL_RELATIVE_ALT = 3
FRAME_GLOBAL_INT = 5
FRAME_GLOBAL_RELATIVE_ALT_INT = 6
FRAME_GLOBAL_TERRAIN_ALT = 10
FRAME_GLOBAL_TERRAIN_ALT_INT = 11
GLOBAL_FRAMES = frozenset({FRAME_GLOBAL, FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT,
                           FRAME_GLOBAL_RELATIVE_ALT_INT, FRAME_GLOBAL_TERRAIN_ALT,
                           FRAME_GLOBAL_TERRAIN_ALT_INT})
AMSL_FRAMES = frozenset({FRAME_GLOBAL, FRAME_GLOBAL_INT})
KNOWN_FRAMES = GLOBAL_FRAMES | {FRAME_MISSION}

MISSION_TYPE_MISSION = 0
MISSION_TYPE_FENCE = 1
MISSION_TYPE_RALLY = 2


class PlanError(ValueError):
    """A mission that cannot be accepted; str() is one line naming the source, item and field."""


@dataclass(frozen=True, slots=True)
class MissionItem:
    command: int
    frame: int = FRAME_GLOBAL_RELATIVE_ALT
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: float = 0.0  # latitude (deg) in global frames
    y: float = 0.0  # longitude (deg) in global frames
    z: float = 0.0  # altitude (m): relative to home or AMSL, per frame
    autocontinue: int = 1

    @property
    def lat_deg(self) -> float:
        return self.x

    @property
    def lon_deg(self) -> float:
        return self.y

    @property
    def name(self) -> str:
        return COMMAND_NAMES.get(self.command) or IGNORED_COMMANDS.get(self.command) or f"MAV_CMD {self.command}"

    def same_as(self, other: MissionItem) -> bool:
        """Field-by-field equality where NaN equals NaN (MAVSDK's round-trip comparison)."""
        for a, b in zip(_fields(self), _fields(other), strict=True):
            if a != b and not (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b)):
                return False
        return True


def _fields(it: MissionItem) -> tuple:
    return (it.command, it.frame, it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, it.autocontinue)


@dataclass(slots=True)
class Mission:
    """A mission with its geofence and rally points, as uploaded or read from a file."""

    items: list[MissionItem] = field(default_factory=list)
    fence: list[MissionItem] = field(default_factory=list)
    rally: list[MissionItem] = field(default_factory=list)
    home: tuple[float, float, float] | None = None  # planned home: lat, lon (deg), alt AMSL (m)
    source: str = "<mission>"
    warnings: list[str] = field(default_factory=list)

    def of_type(self, mission_type: int) -> list[MissionItem]:
        return (self.items, self.fence, self.rally)[mission_type]

    def copy(self) -> Mission:
        """A copy that shares nothing mutable (the items are frozen: new lists of the same items), as deepcopy's
        for this class at a fraction of its cost."""
        return replace(self, items=list(self.items), fence=list(self.fence), rally=list(self.rally),
                       warnings=list(self.warnings))

    def with_type(self, mission_type: int, items: list[MissionItem]) -> Mission:
        """A copy with one of the three lists replaced."""
        m = self.copy()
        if mission_type == MISSION_TYPE_MISSION:
            m.items = list(items)
        elif mission_type == MISSION_TYPE_FENCE:
            m.fence = list(items)
        else:
            m.rally = list(items)
        return m

    def same_as(self, other: Mission) -> bool:
        return all(len(a) == len(b) and all(x.same_as(y) for x, y in zip(a, b, strict=True))
                   for a, b in ((self.items, other.items), (self.fence, other.fence), (self.rally, other.rally)))


def validate_items(items: list[MissionItem], mission_type: int = MISSION_TYPE_MISSION,
                   source: str = "<mission>", require_nonempty: bool = True) -> list[str]:
    """Check items before they replace a stored set. Raise PlanError (one line) or return warnings."""
    warnings: list[str] = []
    if mission_type == MISSION_TYPE_MISSION and require_nonempty and not items:
        raise PlanError(f"{source}: mission is empty (no items)")
    for i, it in enumerate(items):
        where = f"{source}: item {i}"
        if mission_type == MISSION_TYPE_MISSION:
            if it.command in IGNORED_COMMANDS:
                warnings.append(f"{where}: {it.name} ignored (no camera or gimbal in SITL)")
                continue
            if it.command not in SUPPORTED_COMMANDS:
                raise PlanError(f"{where}: field 'command': unsupported command {it.command}")
        elif mission_type == MISSION_TYPE_FENCE and it.command not in FENCE_COMMANDS:
            raise PlanError(f"{where}: field 'command': {it.command} is not a fence item")
        elif mission_type == MISSION_TYPE_RALLY and it.command not in RALLY_COMMANDS:
            raise PlanError(f"{where}: field 'command': {it.command} is not a rally point")
        needs_position = it.command in POSITION_COMMANDS or mission_type != MISSION_TYPE_MISSION
        if needs_position:
            if it.frame not in GLOBAL_FRAMES:
                raise PlanError(f"{where}: field 'frame': unsupported frame {it.frame} for {it.name}")
            lat, lon = it.x, it.y
            if it.command not in (NAV_LAND, NAV_TAKEOFF, NAV_LOITER_TIME, NAV_LOITER_UNLIM) or not (
                    math.isnan(lat) and math.isnan(lon)):
                if not (isinstance(lat, (int, float)) and -90.0 <= lat <= 90.0):
                    raise PlanError(f"{where}: field 'latitude': {lat} out of range [-90, 90]")
                if not (isinstance(lon, (int, float)) and -180.0 <= lon <= 180.0):
                    raise PlanError(f"{where}: field 'longitude': {lon} out of range [-180, 180]")
                if lat == 0.0 and lon == 0.0 and it.command == NAV_WAYPOINT:
                    raise PlanError(f"{where}: field 'latitude': waypoint at 0, 0")
            if math.isnan(it.z) and it.command not in (NAV_LAND,):
                raise PlanError(f"{where}: field 'altitude': missing (NaN)")
        elif it.frame not in KNOWN_FRAMES:
            raise PlanError(f"{where}: field 'frame': unsupported frame {it.frame}")
        if it.command == DO_JUMP:
            target = it.param1
            if math.isnan(target) or not (0 <= int(target) < len(items)) or int(target) == i:
                raise PlanError(f"{where}: field 'param1': DO_JUMP target {target} is not another item")
        if it.command == DO_CHANGE_SPEED and not math.isnan(it.param2) and it.param2 < -2.0:
            raise PlanError(f"{where}: field 'param2': speed {it.param2} m/s is negative")
        if it.command in (NAV_WAYPOINT, NAV_LOITER_TIME, NAV_DELAY) and not math.isnan(it.param1) \
                and it.param1 < 0.0:
            raise PlanError(f"{where}: field 'param1': negative time {it.param1}")
    return warnings
