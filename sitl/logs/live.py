"""`--foxglove [HOST:PORT]`: the flight live over the Foxglove WebSocket protocol (foxglove-sdk's server).

The server shares the log writer's foxglove.Context, so it serves exactly the MCAP log's channels (same
topics, schemas, bytes and log times) plus the 3D scene on /scene (foxglove.SceneUpdate, 10 Hz of sim time):
the vehicle, the planned path, the flown track, the reference point, wind and drag arrows, the geofence and
the rally points. It broadcasts the sim time (Time capability). It runs in the log writer process, so the
flight loop pays only for handing the samples over; the scene is built only while a client subscribes to it.
"""

from __future__ import annotations

import math
from typing import Any

import foxglove
from foxglove.websocket import Capability
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

from logformat.schema import LIVE_TOPICS, WORLD_FRAME
from sitl.logs.encode import file_descriptor_set

SCENE = LIVE_TOPICS[0]
TRACK_MAX = 5000  # points of the flown track kept (one per SCENE.every samples)
_COLORS = {"vehicle": (0.9, 0.3, 0.1, 1.0), "path": (0.2, 0.6, 1.0, 0.8), "track": (1.0, 0.8, 0.1, 1.0),
           "ref": (0.1, 0.9, 0.3, 1.0), "wind": (0.3, 0.9, 0.9, 1.0), "force": (0.9, 0.2, 0.9, 1.0),
           "fence": (1.0, 0.2, 0.2, 0.9), "rally": (0.6, 0.4, 1.0, 1.0)}


def parse_address(text: str) -> tuple[str, int]:
    """'HOST:PORT', ':PORT', 'PORT' or 'HOST' -> (host, port); ValueError with a one-line reason."""
    host, _, port = text.rpartition(":") if ":" in text else ("", "", text)
    if not port.isdigit():
        host, port = text, "8765"
    n = int(port)
    if not 0 <= n <= 65535:
        raise ValueError(f"--foxglove {text}: port must be 0..65535")
    return host or "127.0.0.1", n


def _color(c: Any, key: str) -> None:
    c.r, c.g, c.b, c.a = _COLORS[key]


def _arrow_quat(v: tuple) -> tuple[float, float, float, float]:
    """Orientation taking +x to the direction of v (yaw, then pitch)."""
    yaw = math.atan2(v[1], v[0])
    pitch = -math.atan2(v[2], math.hypot(v[0], v[1]))
    cy, sy, cp, sp = math.cos(yaw / 2), math.sin(yaw / 2), math.cos(pitch / 2), math.sin(pitch / 2)
    return cp * cy, -sp * sy, sp * cy, cp * sy


class LiveServer:
    """An extra sink of DirectMcapRecorder serving its Context. ``geometry``: see sitl.logs.scene."""

    def __init__(self, rec: Any, host: str, port: int, geometry: dict | None = None) -> None:
        self.server = foxglove.start_server(name="coastal-sitl", host=host, port=port, context=rec.context,
                                            capabilities=[Capability.Time])
        self.port = self.server.port
        self._scene = rec.channel(SCENE.topic, "protobuf", SCENE.schema_name, file_descriptor_set(SceneUpdate))
        self.geometry: dict = dict(geometry or {})
        self.path: list[tuple[float, float, float]] = []
        self.track: list[tuple[float, float, float]] = []
        self._n = 0

    # --------------------------------------------------------------------------------------- sink API
    def on_sample(self, s: Any, t_ns: int) -> None:
        n = self._n
        self._n = n + 1
        if n % SCENE.every:
            return
        if len(self.track) < TRACK_MAX:
            self.track.append(tuple(s.pos_m))
        self.server.broadcast_time(t_ns)
        if self._scene.has_sinks():
            self._scene.log(self.scene(s, t_ns).SerializeToString(), log_time=t_ns)

    def on_path(self, poses: list) -> None:
        self.path = [(float(p[0]), float(p[1]), float(p[2])) for p in poses]

    def on_geometry(self, geometry: dict) -> None:
        self.geometry = dict(geometry)

    def on_event(self, t_s: float, level: str, text: str) -> None:
        pass

    def on_mavlink(self, t_s: float, direction: str, name: str, data: dict) -> None:
        pass

    def flush(self) -> None:
        pass

    def close(self) -> None:
        self.server.stop()

    # --------------------------------------------------------------------------------------- the scene
    def scene(self, s: Any, t_ns: int) -> SceneUpdate:
        up = SceneUpdate()
        sec, nsec = divmod(t_ns, 1_000_000_000)

        def entity(eid: str) -> Any:
            e = up.entities.add()
            e.id, e.frame_id = eid, WORLD_FRAME
            e.timestamp.seconds, e.timestamp.nanos = sec, nsec
            return e

        pos, q = s.pos_m, s.quat
        e = entity("vehicle")
        cube = e.cubes.add()
        cube.pose.position.x, cube.pose.position.y, cube.pose.position.z = pos
        o = cube.pose.orientation
        o.w, o.x, o.y, o.z = q
        cube.size.x, cube.size.y, cube.size.z = 0.45, 0.45, 0.1
        _color(cube.color, "vehicle")
        for key, vec, scale in (("wind", s.wind_mps, 0.5), ("force", s.wind_force_n, 1.0)):
            mag = math.sqrt(sum(v * v for v in vec))
            if mag > 1e-6:
                a = entity(key).arrows.add()
                a.pose.position.x, a.pose.position.y, a.pose.position.z = pos
                o = a.pose.orientation
                o.w, o.x, o.y, o.z = _arrow_quat(vec)
                a.shaft_length, a.shaft_diameter = scale * mag, 0.04
                a.head_length, a.head_diameter = 0.15, 0.1
                _color(a.color, key)
        sp = entity("reference").spheres.add()
        sp.pose.position.x, sp.pose.position.y, sp.pose.position.z = s.ref_pos_m
        sp.pose.orientation.w = 1.0
        sp.size.x = sp.size.y = sp.size.z = 0.15
        _color(sp.color, "ref")
        self._line(entity("planned_path"), self.path, "path")
        self._line(entity("flown_track"), self.track, "track")
        fence = entity("geofence")
        for ring in self.geometry.get("fence_polygons", []):
            self._line(fence, [*ring, ring[0]] if ring else [], "fence", e_new=False)
        for cx, cy, r in self.geometry.get("fence_circles", []):
            ring = [(cx + r * math.cos(k * math.pi / 24), cy + r * math.sin(k * math.pi / 24), 0.0)
                    for k in range(49)]
            self._line(fence, ring, "fence", e_new=False)
        rally = entity("rally_points")
        for x, y, z in self.geometry.get("rally", []):
            r = rally.spheres.add()
            r.pose.position.x, r.pose.position.y, r.pose.position.z = x, y, z
            r.pose.orientation.w = 1.0
            r.size.x = r.size.y = r.size.z = 0.4
            _color(r.color, "rally")
        return up

    @staticmethod
    def _line(e: Any, points: list, key: str, e_new: bool = True) -> None:
        if len(points) < 2:
            return
        line = e.lines.add()
        line.type = line.LINE_STRIP
        line.pose.orientation.w = 1.0
        line.thickness, line.scale_invariant = 3.0, True
        for x, y, z in points:
            p = line.points.add()
            p.x, p.y, p.z = x, y, z
        _color(line.color, key)
