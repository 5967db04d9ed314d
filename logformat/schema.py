"""Every topic of a vehicle flight log, its fields, units and encodings: defined here once.

The MCAP writer (sitl/logs), the live Foxglove server (sitl/logs/live.py), the ground-side reader
(gcs_scripts/mcap_read.py), `gcs analyze`, the ULog export and the tests all derive from these tables.

**Adding a topic** (e.g. /estimate/pose from the estimator): add the FlightSample fields it carries
(sitl/sample.py) and one :class:`JsonTopic` to :data:`SAMPLE_TOPICS` below. The writer encodes it, the reader
rebuilds the fields, the schema and the docs table come from it. ``optional=True`` for a topic whose fields
may be ``None`` (not written for such samples; the reader leaves the fields out).

Log time of every message = ``log_start_epoch_ns + round(t_s * 1e9)``, t_s the sim time since the run's start.
Frames: ENU (x east, y north, z up) in ``world``; body FLU in ``base_link``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

LOG_FORMAT = "coastal-sitl-log/1"
WORLD_FRAME = "world"
BODY_FRAME = "base_link"
RADPS_TO_RPM = 60.0 / (2.0 * math.pi)

# Field kinds: how a value is encoded in JSON and read back.
FLOAT, VEC3, VEC4, INT, STR, BOOL, OBJECT = "float", "vec3", "vec4", "int", "str", "bool", "object"
FLOAT_KINDS = {FLOAT: 1, VEC3: 3, VEC4: 4}  # kind -> number of floats


@dataclass(frozen=True)
class Field:
    """One JSON key of a sample topic.

    ``sample``: the FlightSample attribute it carries (the reader restores it under that name), or ``None``
    for an extra computed from other fields by ``derive``: ``("sub", a, b)`` = a - b element-wise,
    ``("scale", a, k)`` = a * k element-wise.
    """

    key: str
    kind: str
    unit: str = ""
    sample: str | None = ""  # "" = same as key
    derive: tuple | None = None
    doc: str = ""

    @property
    def attr(self) -> str | None:
        return self.key if self.sample == "" else self.sample


@dataclass(frozen=True)
class JsonTopic:
    """A JSON topic written once per FlightSample (100 Hz sim time), all with the sample's log time."""

    topic: str
    schema_name: str
    fields: tuple[Field, ...]
    doc: str = ""
    optional: bool = False


@dataclass(frozen=True)
class ProtoTopic:
    """A Foxglove well-known protobuf topic. ``every``: one message per that many samples (None: on event)."""

    topic: str
    schema_name: str  # foxglove.NAME (foxglove_schemas_protobuf.NAME_pb2.NAME)
    every: int | None
    doc: str = ""

    @property
    def message_name(self) -> str:
        return self.schema_name.split(".", 1)[1]


def _f(key: str, kind: str, unit: str = "", doc: str = "", sample: str | None = "", derive: tuple | None = None):
    return Field(key, kind, unit, sample, derive, doc)


# Order inside a topic: float fields first (in this order), then the others; the JSON keys come out so.
SAMPLE_TOPICS: tuple[JsonTopic, ...] = (
    JsonTopic("/truth/state", "sitl.TruthState", (
        _f("t_s", FLOAT, "s", "sim time since the run's start"),
        _f("pos_m", VEC3, "m", "true position, ENU about home"),
        _f("vel_mps", VEC3, "m/s", "true velocity, ENU"),
        _f("quat", VEC4, "", "attitude (w, x, y, z), body FLU -> world ENU"),
        _f("euler_rad", VEC3, "rad", "roll, pitch, yaw"),
        _f("omega_radps", VEC3, "rad/s", "body rates"),
        _f("lla", VEC3, "deg, deg, m", "latitude, longitude, altitude AMSL"),
        _f("on_ground", BOOL, "", "touching the ground"),
    ), "the world's truth"),
    JsonTopic("/reference/setpoint", "sitl.ReferenceSetpoint", (
        _f("t_s", FLOAT, "s", sample=None),
        _f("ref_pos_m", VEC3, "m", "reference position (eq. 18)"),
        _f("ref_vel_mps", VEC3, "m/s", "reference velocity"),
        _f("ref_acc_mps2", VEC3, "m/s^2", "reference acceleration"),
        _f("ref_yaw_rad", FLOAT, "rad", "reference yaw"),
        _f("att_sp_rad", VEC3, "rad", "roll, pitch, yaw setpoints of the inner loop"),
        _f("heading_rad", FLOAT, "rad", "chi of the current segment (eq. 19)"),
        _f("deviation_m", VEC3, "m", "pos_m - ref_pos_m (for plotting)", sample=None,
           derive=("sub", "pos_m", "ref_pos_m")),
        _f("leg", INT, "", "mission leg"),
        _f("stage", STR, "", "takeoff | cruise | landing | ..."),
        _f("mode", STR, "", "flight mode"),
        _f("armed", BOOL),
        _f("in_mission", BOOL, "", "the reference comes from the mission (metrics window)"),
    ), "reference trajectory and setpoints"),
    JsonTopic("/wind", "sitl.Wind", (
        _f("t_s", FLOAT, "s", sample=None),
        _f("velocity_mps", VEC3, "m/s", "wind velocity V_B, ENU", sample="wind_mps"),
        _f("force_n", VEC3, "N", "drag force Phi (eq. 4), world frame", sample="wind_force_n"),
    ), "wind and its load"),
    JsonTopic("/control", "sitl.Control", (
        _f("t_s", FLOAT, "s", sample=None),
        _f("u", VEC4, "N, N m, N m, N m", "U1..U4 (eq. 1)"),
        _f("rotor_rpm", VEC4, "rpm", "rotor speeds (for plotting)", sample=None,
           derive=("scale", "rotor_radps", RADPS_TO_RPM)),
        _f("rotor_radps", VEC4, "rad/s", "rotor speeds"),
        _f("rotor_cmd_radps", VEC4, "rad/s", "commanded rotor speeds"),
        _f("internals", OBJECT, "", "controller internals (gains, solve_ms, ...)"),
    ), "controller outputs"),
    # realistic sensing (`--sensors realistic`): the estimate and the raw sensors, beside /truth/*
    JsonTopic("/estimate/state", "sitl.EstimateState", (
        _f("t_s", FLOAT, "s", sample=None),
        _f("pos_m", VEC3, "m", "estimated position, ENU about home", sample="est_pos_m"),
        _f("vel_mps", VEC3, "m/s", "estimated velocity, ENU", sample="est_vel_mps"),
        _f("quat", VEC4, "", "estimated attitude (w, x, y, z), body FLU -> world ENU", sample="est_quat"),
        _f("euler_rad", VEC3, "rad", "estimated roll, pitch, yaw", sample="est_euler_rad"),
        _f("flags", INT, "", "ESTIMATOR_STATUS_FLAGS", sample="est_flags"),
    ), "the onboard EKF's estimate (what the flight software flies on)", optional=True),
    JsonTopic("/sensors/raw", "sitl.SensorsRaw", (
        _f("t_s", FLOAT, "s", sample=None),
        _f("imu_t_s", FLOAT, "s", "time of the IMU sample"),
        _f("gyro_radps", VEC3, "rad/s", "gyro, body FLU (noise, bias)", sample="imu_gyro_radps"),
        _f("accel_mps2", VEC3, "m/s^2", "specific force, body FLU (noise, bias)", sample="imu_accel_mps2"),
        _f("gps_t_s", FLOAT, "s", "delivery time of the latest GPS fix"),
        _f("gps_lla", VEC3, "deg, deg, m", "the receiver's latitude, longitude, altitude AMSL"),
        _f("gps_vel_mps", VEC3, "m/s", "the receiver's velocity, ENU"),
        _f("gps_eph_m", FLOAT, "m", "horizontal accuracy"),
        _f("gps_epv_m", FLOAT, "m", "vertical accuracy"),
        _f("baro_t_s", FLOAT, "s", "time of the latest baro sample"),
        _f("baro_pa", FLOAT, "Pa", "static pressure"),
        _f("baro_temp_c", FLOAT, "degC", "temperature"),
        _f("mag_t_s", FLOAT, "s", "time of the latest magnetometer sample"),
        _f("mag_gauss", VEC3, "gauss", "magnetic field, body FLU"),
        _f("gps_satellites", INT, "", "satellites used"),
        _f("gps_fix", INT, "", "GPS_FIX_TYPE"),
    ), "the latest raw sample of each sensor (slower sensors repeat; their own times tell)", optional=True),
)

PROTO_TOPICS: tuple[ProtoTopic, ...] = (
    ProtoTopic("/truth/pose", "foxglove.PoseInFrame", 1, "true position and attitude in world"),
    ProtoTopic("/tf", "foxglove.FrameTransform", 2, "world -> base_link"),
    ProtoTopic("/truth/gps", "foxglove.LocationFix", 10, "true latitude, longitude, altitude AMSL"),
    ProtoTopic("/reference/path", "foxglove.PosesInFrame", None, "planned trajectory (x, y, z, yaw), on change"),
    ProtoTopic("/events", "foxglove.Log", None, "mode changes, items reached, warnings"),
)

# Only on the live Foxglove server (not in the MCAP file): the 3D scene.
LIVE_TOPICS: tuple[ProtoTopic, ...] = (
    ProtoTopic("/scene", "foxglove.SceneUpdate", 10, "vehicle, planned path, flown track, home, wind, "
                                                     "geofence, rally points"),
)

SCENE_TRACK_MAX = 5000  # points of the flown track the live scene keeps (one a /scene message)

MAVLINK_TOPIC = "/mavlink/{direction}/{name}"  # json, schema "mavlink.NAME": msg.to_dict()
MAVLINK_SCHEMA = "mavlink.{name}"

# Metadata records: "run_config" (first), "summary" (at close) and attachment SUMMARY_ATTACHMENT.
RUN_CONFIG, SUMMARY, SUMMARY_ATTACHMENT = "run_config", "summary", "summary.json"
RESERVED_KEYS = ("log_format", "log_start_epoch_ns", "log_home_lla", "log_sample_rate_hz", "log_json_keys")

EVENT_LEVELS = ("debug", "info", "warning", "error", "fatal")


def sample_topic(topic: str) -> JsonTopic:
    for t in SAMPLE_TOPICS:
        if t.topic == topic:
            return t
    raise KeyError(topic)


def sample_fields() -> list[str]:
    """Every FlightSample attribute the sample topics carry, in topic order."""
    return [f.attr for t in SAMPLE_TOPICS for f in t.fields if f.attr is not None]


_JSON_KIND: dict[str, dict[str, Any]] = {
    FLOAT: {"type": ["number", "null"]},
    VEC3: {"type": "array", "items": {"type": ["number", "null"]}, "minItems": 3, "maxItems": 3},
    VEC4: {"type": "array", "items": {"type": ["number", "null"]}, "minItems": 4, "maxItems": 4},
    INT: {"type": "integer"}, STR: {"type": "string"}, BOOL: {"type": "boolean"}, OBJECT: {"type": "object"},
}


def json_schema(title: str, fields: tuple[Field, ...] | None = None) -> bytes:
    """JSON Schema (draft 2020-12) of a topic's messages; no fields: any object."""
    props: dict[str, Any] = {}
    for f in fields or ():
        p = dict(_JSON_KIND[f.kind])
        desc = ", ".join(x for x in (f.doc, f.unit and f"unit: {f.unit}") if x)
        if desc:
            p["description"] = desc
        props[f.key] = p
    doc: dict[str, Any] = {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title,
                           "type": "object", "properties": props}
    if fields:
        doc["required"] = [f.key for f in fields]
    return json.dumps(doc, separators=(",", ":")).encode()


def markdown_table() -> str:
    """The sample topics as a markdown table (for docs/logging.md)."""
    rows = ["| topic | schema | field | unit | meaning |", "|---|---|---|---|---|"]
    for t in SAMPLE_TOPICS:
        for f in t.fields:
            rows.append(f"| {t.topic} | {t.schema_name} | {f.key} | {f.unit} | {f.doc} |")
    return "\n".join(rows)
