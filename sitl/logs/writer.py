"""The log writer in the calling process: FlightSample stream -> foxglove-sdk channels -> MCAP file.

Topics, fields and encodings come from logformat.schema; the bytes from sitl.logs.encode. The MCAP file is
written by foxglove-sdk's MCAP writer (mcap-rust) on its own Context, so the same channels can also feed the
live Foxglove WebSocket server (sitl.logs.live) without a second encoding.

Crash safety: chunks of ``chunk_size`` bytes (256 KiB), and the chunk in progress is finished and handed to
the OS (``MCAPWriter.flush``) at least every ``flush_wall_s`` (0.5 s) of wall time and after every error
event, so a process killed with SIGKILL loses at most that much (``sitl log recover`` rebuilds the index).
"""

from __future__ import annotations

import math
import time
from typing import Any

import foxglove
from foxglove.mcap import MCAPCompression, MCAPWriteOptions
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.PosesInFrame_pb2 import PosesInFrame

from logformat.schema import (
    BODY_FRAME,
    LIVE_TOPICS,
    LOG_FORMAT,
    MAVLINK_SCHEMA,
    MAVLINK_TOPIC,
    PROTO_TOPICS,
    RUN_CONFIG,
    SAMPLE_TOPICS,
    SUMMARY,
    SUMMARY_ATTACHMENT,
    WORLD_FRAME,
    json_schema,
)
from sitl.logs.encode import (
    ENCODERS,
    dumps,
    file_descriptor_set,
    foxglove_class,
    mavlink_schema,
    metadata_strings,
    topic_schema,
)
from sitl.sample import SAMPLE_RATE_HZ, FlightSample

LEVELS = {"debug": Log.DEBUG, "info": Log.INFO, "warning": Log.WARNING, "warn": Log.WARNING,
          "error": Log.ERROR, "fatal": Log.FATAL, "critical": Log.FATAL}
_LIVE_ONLY = {t.topic for t in LIVE_TOPICS}
_EVERY = {t.topic: t.every for t in PROTO_TOPICS}
_SCENE_EVERY = LIVE_TOPICS[0].every


def _native_log(channel: Any) -> Any:
    """log(data: bytes, log_time_ns) of a foxglove.Channel: its native channel's, when it has one."""
    base = getattr(channel, "base", None)
    if base is not None and hasattr(base, "log"):
        return base.log
    return lambda data, t_ns: channel.log(data, log_time=t_ns)


def default_epoch_ns() -> int:
    return time.time_ns() // 1_000_000_000 * 1_000_000_000


class DirectMcapRecorder:
    """The recorder proper, in the calling process (McapRecorder runs one in a writer process by default).

    ``metadata`` is the run's configuration (plan, wind, controller, seed, parameters, version): it becomes
    the metadata record "run_config" (non-string values JSON-encoded, see ``metadata_strings``), with the
    reserved keys log_format, log_start_epoch_ns, log_home_lla, log_sample_rate_hz and log_json_keys.
    ``start_epoch_ns`` defaults to the wall clock at construction, whole seconds.
    ``path=None``: no file (e.g. only a live server, see :meth:`start_live`).
    """

    def __init__(self, path: str | None, metadata: dict, home_lla: tuple[float, float, float],
                 start_epoch_ns: int | None = None, *, chunk_size: int = 256 * 1024,
                 flush_wall_s: float = 0.5, pose_every: int | None = None, tf_every: int | None = None,
                 gps_every: int | None = None, ulog: str | None = None) -> None:
        self.path = None if path is None else str(path)
        self.start_epoch_ns = int(start_epoch_ns if start_epoch_ns is not None else default_epoch_ns())
        self.home_lla = tuple(float(v) for v in home_lla)
        self._flush_wall_s = float(flush_wall_s)
        self._pose_every = max(1, pose_every or _EVERY["/truth/pose"])
        self._tf_every = max(1, tf_every or _EVERY["/tf"])
        self._gps_every = max(1, gps_every or _EVERY["/truth/gps"])
        self.context = foxglove.Context()
        self.live: Any = None
        self._live_only = False  # no file, no ULog: a live server is the only consumer
        self._mcap = None
        if self.path is not None:
            opts = MCAPWriteOptions(chunk_size=int(chunk_size), compression=MCAPCompression.Zstd,
                                    compression_level=1, compression_threads=0, profile="")
            self._mcap = foxglove.open_mcap(self.path, allow_overwrite=True, context=self.context,
                                            writer_options=opts,
                                            channel_filter=lambda ch: ch.topic not in _LIVE_ONLY)
        self._closed = False
        self.failed: str | None = None
        self._n = 0
        self._wall0 = time.perf_counter()
        self._last_flush = time.monotonic()
        self._last_t_s = 0.0

        meta, encoded = metadata_strings(dict(metadata))
        meta.update({"log_format": LOG_FORMAT, "log_start_epoch_ns": str(self.start_epoch_ns),
                     "log_home_lla": dumps(list(self.home_lla)).decode(),
                     "log_sample_rate_hz": repr(SAMPLE_RATE_HZ)})
        meta["log_json_keys"] = dumps(encoded + ["log_home_lla"]).decode()
        self.run_config = meta
        if self._mcap is not None:
            self._mcap.write_metadata(RUN_CONFIG, meta)

        self.ch: dict[str, Any] = {}
        for t in PROTO_TOPICS:
            self.ch[t.topic] = self.channel(t.topic, "protobuf", t.schema_name,
                                            file_descriptor_set(foxglove_class(t.schema_name)))
        for t in SAMPLE_TOPICS:
            self.ch[t.topic] = self.channel(t.topic, "json", t.schema_name, topic_schema(t))
        # (channel, its log, encoder, presence check); bytes go straight to the native channel (foxglove.Channel.log
        # only type-checks and forwards them), a third of the writer's time per sample
        self._sample_ch = [(self.ch[t.topic], _native_log(self.ch[t.topic]), enc, present)
                           for t, enc, present in ENCODERS]
        self._mav_ch: dict[tuple[str, str], Any] = {}
        # Reused protobuf messages (only the changing fields are set per sample).
        self._pose = PoseInFrame(frame_id=WORLD_FRAME)
        self._tf = FrameTransform(parent_frame_id=WORLD_FRAME, child_frame_id=BODY_FRAME)
        self._gps = LocationFix(frame_id=BODY_FRAME,
                                position_covariance_type=LocationFix.PositionCovarianceType.UNKNOWN)
        self._log_pose, self._log_tf = _native_log(self.ch["/truth/pose"]), _native_log(self.ch["/tf"])
        self._log_gps = _native_log(self.ch["/truth/gps"])
        # objects with on_sample(s, t_ns), on_path(poses), on_event(t_s, level, text),
        # on_mavlink(t_s, direction, name, data), flush(), close(): the ULog export, the live server
        self.extra_sinks: list[Any] = []
        if ulog:
            from sitl.logs.ulog_sink import UlogSink

            self.extra_sinks.append(UlogSink(ulog, meta, self.home_lla, SAMPLE_RATE_HZ))

    def channel(self, topic: str, encoding: str, schema_name: str, schema_data: bytes) -> Any:
        schema_enc = "protobuf" if encoding == "protobuf" else "jsonschema"
        return foxglove.Channel(topic, message_encoding=encoding, context=self.context,
                                schema=foxglove.Schema(name=schema_name, encoding=schema_enc, data=schema_data))

    def start_live(self, host: str, port: int, geometry: dict | None = None,
                   on_wanted: Any = None) -> Any:
        """Serve these channels (and the 3D scene) over the Foxglove WebSocket protocol. Without a file or
        another sink, samples are then encoded only while a client subscribes (see :attr:`wants_data`);
        ``on_wanted(bool)`` hears of each change."""
        from sitl.logs.live import LiveServer

        self._live_only = self._mcap is None and not self.extra_sinks
        self.live = LiveServer(self, host, port, geometry, on_wanted)
        self.extra_sinks.append(self.live)
        return self.live

    def wait_ready(self, timeout_s: float = 30.0) -> bool:
        """Ready as soon as constructed (ProcessRecorder waits for its writer process)."""
        return True

    @property
    def wants_data(self) -> bool:
        """False while the samples go nowhere (no file, no ULog, no live subscriber): callers may skip work
        that only feeds the log (e.g. the headless MAVLink telemetry)."""
        return not self._live_only or self.live.wanted

    def set_sample_index(self, n: int) -> None:
        """The index of the next sample (the caller left samples out while nobody watched)."""
        self._n = int(n)
        if self.live is not None:
            self.live.set_sample_index(n)

    def track_point(self, pos: tuple) -> None:
        """The position of a sample left out while nobody watched (every /scene-th one), for the flown track."""
        if self.live is not None:
            self.live.add_track(pos)

    def plan_geometry(self, geometry: dict) -> None:
        """The plan's fence and rally points (sitl.logs.scene.plan_geometry) for the live scene."""
        for sink in self.extra_sinks:
            sink.on_geometry(geometry)

    # ----------------------------------------------------------------------------------------------- helpers
    def log_time_ns(self, t_s: float) -> int:
        return self.start_epoch_ns + round(t_s * 1e9)

    def flush(self) -> None:
        """Finish the chunk in progress and hand everything to the OS (survives SIGKILL of this process)."""
        if not self._closed:
            if self._mcap is not None:
                self._mcap.flush()
            for sink in self.extra_sinks:
                sink.flush()
        self._last_flush = time.monotonic()

    # ------------------------------------------------------------------------------------------- SampleSink
    def on_sample(self, s: FlightSample) -> None:
        if self._closed:
            return
        n = self._n
        self._n = n + 1
        self._last_t_s = s.t_s
        live_only = self._mcap is None  # no file: encode only what a live client subscribed to
        if self._live_only and not self.live.wanted:  # nobody watches: only the flown track
            if n % _SCENE_EVERY == 0:
                self.live.add_track(s.pos_m)
            self.live.set_sample_index(n + 1)
            return
        t_ns = self.start_epoch_ns + round(s.t_s * 1e9)
        for ch, log, enc, present in self._sample_ch:
            if (present is None or present(s)) and not (live_only and not ch.has_sinks()):
                log(enc(s), t_ns)
        pose_due, tf_due, gps_due = n % self._pose_every == 0, n % self._tf_every == 0, n % self._gps_every == 0
        if live_only:
            pose_due = pose_due and self.ch["/truth/pose"].has_sinks()
            tf_due = tf_due and self.ch["/tf"].has_sinks()
            gps_due = gps_due and self.ch["/truth/gps"].has_sinks()
        if pose_due or tf_due or gps_due:
            sec, nsec = divmod(t_ns, 1_000_000_000)
            pos, q = s.pos_m, s.quat
            if pose_due:
                m = self._pose
                m.timestamp.seconds, m.timestamp.nanos = sec, nsec
                p, o = m.pose.position, m.pose.orientation
                p.x, p.y, p.z = pos
                o.w, o.x, o.y, o.z = q
                self._log_pose(m.SerializeToString(), t_ns)
            if tf_due:
                m = self._tf
                m.timestamp.seconds, m.timestamp.nanos = sec, nsec
                tr, r = m.translation, m.rotation
                tr.x, tr.y, tr.z = pos
                r.w, r.x, r.y, r.z = q
                self._log_tf(m.SerializeToString(), t_ns)
            if gps_due:
                m = self._gps
                m.timestamp.seconds, m.timestamp.nanos = sec, nsec
                m.latitude, m.longitude, m.altitude = s.lla
                self._log_gps(m.SerializeToString(), t_ns)
        for sink in self.extra_sinks:
            sink.on_sample(s, t_ns)
        if time.monotonic() - self._last_flush >= self._flush_wall_s:
            self.flush()

    def on_event(self, t_s: float, level: str, text: str) -> None:
        if self._closed:
            return
        t_ns = self.log_time_ns(t_s)
        lvl = LEVELS.get(str(level).lower(), Log.UNKNOWN)
        m = Log(level=lvl, message=str(text), name="sitl")
        m.timestamp.seconds, m.timestamp.nanos = divmod(t_ns, 1_000_000_000)
        self.ch["/events"].log(m.SerializeToString(), log_time=t_ns)
        for sink in self.extra_sinks:
            sink.on_event(t_s, level, text)
        if lvl >= Log.ERROR:
            self.flush()

    def reference_path(self, t_s: float, poses: list[tuple[float, float, float, float]]) -> None:
        """The planned trajectory (ENU x, y, z, yaw rad), written when it changes."""
        if self._closed:
            return
        t_ns = self.log_time_ns(t_s)
        m = PosesInFrame(frame_id=WORLD_FRAME)
        m.timestamp.seconds, m.timestamp.nanos = divmod(t_ns, 1_000_000_000)
        for x, y, z, yaw in poses:
            p = m.poses.add()
            p.position.x, p.position.y, p.position.z = float(x), float(y), float(z)
            p.orientation.w, p.orientation.z = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
        self.ch["/reference/path"].log(m.SerializeToString(), log_time=t_ns)
        for sink in self.extra_sinks:
            sink.on_path(poses)

    def mavlink(self, t_s: float, direction: str, msg: Any) -> None:
        """A MAVLink message sent ('out') or received ('in') by the vehicle, as JSON of msg.to_dict().

        NaN/inf fields become null; bytes become lists of ints (to_dict already turns char arrays into str).
        """
        if direction not in ("in", "out"):
            raise ValueError(f"mavlink direction must be 'in' or 'out', not {direction!r}")
        if self._live_only and not self.live.wanted:
            return
        name = msg.get_type()
        schema = None if (direction, name) in self._mav_ch else mavlink_schema(msg)
        self.mavlink_dict(t_s, direction, name, msg.to_dict(), schema)

    def mavlink_dict(self, t_s: float, direction: str, name: str, data: dict, schema: bytes | None) -> None:
        """mavlink() for a message already turned into its dict (``schema``: JSON schema for a new channel)."""
        if self._closed:
            return
        key = (direction, name)
        ch = self._mav_ch.get(key)
        if ch is None:
            sname = MAVLINK_SCHEMA.format(name=name)
            ch = self._mav_ch[key] = self.channel(MAVLINK_TOPIC.format(direction=direction, name=name), "json",
                                                  sname, schema or json_schema(sname))
        ch.log(dumps(data), log_time=self.log_time_ns(t_s))
        for sink in self.extra_sinks:
            sink.on_mavlink(t_s, direction, name, data)

    def close(self, summary: dict | None = None) -> None:
        """Finish the log: metadata record "summary" (and attachment summary.json) with the run's summary
        (e.g. its metrics) plus the recorder's own counters, then the MCAP summary section. Idempotent."""
        if self._closed:
            return
        self._closed = True
        for sink in self.extra_sinks:
            sink.close()
        if self._mcap is None:
            return
        full = dict(summary or {})
        full.update({"log_samples": self._n, "log_sim_time_s": self._last_t_s,
                     "log_wall_time_s": time.perf_counter() - self._wall0})
        meta, encoded = metadata_strings(full)
        meta["log_json_keys"] = dumps(encoded).decode()
        self._mcap.flush()
        self._mcap.write_metadata(SUMMARY, meta)
        t_ns = self.log_time_ns(self._last_t_s)
        self._mcap.attach(log_time=t_ns, create_time=t_ns, name=SUMMARY_ATTACHMENT, media_type="application/json",
                          data=dumps(full))
        self._mcap.close()

    def __enter__(self) -> DirectMcapRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
