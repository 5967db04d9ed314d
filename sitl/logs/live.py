"""`--foxglove [HOST:PORT]`: the flight live over the Foxglove WebSocket protocol (foxglove-sdk's server).

The server shares the log writer's foxglove.Context, so it serves exactly the MCAP log's channels (same
topics, schemas, bytes and log times) plus the 3D scene on /scene (foxglove.SceneUpdate, 10 Hz of sim time):
the vehicle, the planned path, the flown track, the reference point, wind and drag arrows, the geofence and
the rally points. It broadcasts the sim time (Time capability). It runs in the log writer process, so the
flight loop pays only for handing the samples over; the scene is built only while a client subscribes to it.

It knows whether any client subscribes to anything (``wanted``, kept by a ServerListener) and reports each
change to ``on_wanted(bool)``: without a log file the flight process then sends samples only while a client
watches (sitl.logs.process), and the flown track from 10 Hz points (``add_track``) in between.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import foxglove
from foxglove.websocket import Capability, ChannelView, Client, ServerListener
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

from logformat.schema import LIVE_TOPICS, SCENE_TRACK_MAX, WORLD_FRAME
from sitl.logs.encode import file_descriptor_set

SCENE = LIVE_TOPICS[0]
TRACK_MAX = SCENE_TRACK_MAX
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


class _Subscriptions(ServerListener):
    """The (client, channel) subscriptions; ``on_change(bool)`` when the first one starts or the last one ends
    (the SDK calls on_unsubscribe for every subscription of a client that disconnects)."""

    def __init__(self, on_change: Callable[[bool], None]) -> None:
        self.active: set[tuple[int, int]] = set()
        self.on_change = on_change

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        was = bool(self.active)
        self.active.add((client.id, channel.id))
        if not was:
            self.on_change(True)

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        was = bool(self.active)
        self.active.discard((client.id, channel.id))
        if was and not self.active:
            self.on_change(False)


class LiveServer:
    """An extra sink of DirectMcapRecorder serving its Context. ``geometry``: see sitl.logs.scene.
    ``on_wanted(bool)``: called (on a server thread) when the first subscription starts / the last one ends.

    Every /scene message holds every entity (a client joining late sees the whole scene at once). The static
    ones (planned path, geofence, rally points) are built when they change and the flown track grows by one
    point per scene, so a scene costs the same Python work however long the flight (the copies are C)."""

    def __init__(self, rec: Any, host: str, port: int, geometry: dict | None = None,
                 on_wanted: Callable[[bool], None] | None = None) -> None:
        self.wanted = False
        self._on_wanted = on_wanted
        self.server = foxglove.start_server(name="coastal-sitl", host=host, port=port, context=rec.context,
                                            capabilities=[Capability.Time],
                                            server_listener=_Subscriptions(self._set_wanted))
        self.port = self.server.port
        self._scene = rec.channel(SCENE.topic, "protobuf", SCENE.schema_name, file_descriptor_set(SceneUpdate))
        self._n = 0
        self.track_points = 0
        self._track = _entity("flown_track")
        self._track_line = _new_line(self._track, "track")
        self._path = _entity("planned_path")
        self._fence, self._rally = _entity("geofence"), _entity("rally_points")
        self.on_geometry(geometry or {})

    def _set_wanted(self, wanted: bool) -> None:
        self.wanted = wanted
        if self._on_wanted is not None:
            self._on_wanted(wanted)

    def set_sample_index(self, n: int) -> None:
        """The index of the next sample (samples were left out while nobody watched)."""
        self._n = int(n)

    def add_track(self, pos: tuple) -> None:
        """A point of the flown track (one per SCENE.every samples; also while no sample is sent)."""
        if self.track_points < TRACK_MAX:
            self.track_points += 1
            p = self._track_line.points.add()
            p.x, p.y, p.z = pos

    # --------------------------------------------------------------------------------------- sink API
    def on_sample(self, s: Any, t_ns: int) -> None:
        n = self._n
        self._n = n + 1
        if n % SCENE.every:
            return
        self.add_track(s.pos_m)
        if not self.wanted:
            return
        self.server.broadcast_time(t_ns)
        if self._scene.has_sinks():
            self._scene.log(self.scene(s, t_ns).SerializeToString(), log_time=t_ns)

    def on_path(self, poses: list) -> None:
        self._path.ClearField("lines")
        _line(self._path, [(float(p[0]), float(p[1]), float(p[2])) for p in poses], "path")

    def on_geometry(self, geometry: dict) -> None:
        self._fence.ClearField("lines")
        for ring in geometry.get("fence_polygons", []):
            _line(self._fence, [*ring, ring[0]] if ring else [], "fence")
        for cx, cy, r in geometry.get("fence_circles", []):
            _line(self._fence, [(cx + r * math.cos(k * math.pi / 24), cy + r * math.sin(k * math.pi / 24), 0.0)
                                for k in range(49)], "fence")
        self._rally.ClearField("spheres")
        for x, y, z in geometry.get("rally", []):
            r = self._rally.spheres.add()
            r.pose.position.x, r.pose.position.y, r.pose.position.z = x, y, z
            r.pose.orientation.w = 1.0
            r.size.x = r.size.y = r.size.z = 0.4
            _color(r.color, "rally")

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

        def entity(eid: str | None, proto: SceneEntity | None = None) -> Any:
            e = up.entities.add()
            if proto is not None:
                e.CopyFrom(proto)
            else:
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
        for proto in (self._path, self._track, self._fence, self._rally):
            entity(None, proto)
        return up


def _entity(eid: str) -> SceneEntity:
    return SceneEntity(id=eid, frame_id=WORLD_FRAME)


def _new_line(e: Any, key: str) -> Any:
    line = e.lines.add()
    line.type = line.LINE_STRIP
    line.pose.orientation.w = 1.0
    line.thickness, line.scale_invariant = 3.0, True
    _color(line.color, key)
    return line


def _line(e: Any, points: list, key: str) -> None:
    if len(points) < 2:
        return
    line = _new_line(e, key)
    for x, y, z in points:
        p = line.points.add()
        p.x, p.y, p.z = x, y, z
