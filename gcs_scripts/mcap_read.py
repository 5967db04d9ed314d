"""Reading flight logs on the ground side (no `sitl` import): MCAP -> decoded messages -> sample records.

Reads any MCAP file front to back with the mcap library's stream reader, so a log whose writer was killed
(no summary section, partial last chunk) reads up to its last complete chunk. Protobuf channels with Foxglove
schemas are decoded with the foxglove_schemas_protobuf classes, JSON channels with orjson.loads.

:func:`sample_records` rebuilds the FlightSample series (one dict per sample, FlightSample field names) from
the four JSON topics the vehicle's recorder writes with a shared log_time: exact, since floats are written
shortest-round-trip (orjson; `%.17g` in logs before 2026-12-21). Topics and fields come from the one log
schema, logformat.schema (a wire contract importing nothing of the project; see docs/logging.md).
"""

from __future__ import annotations

import importlib
import json
import math
import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import orjson
from mcap.records import Attachment, Channel, Chunk, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from logformat.schema import FLOAT, FLOAT_KINDS, SAMPLE_TOPICS, SUMMARY

# topic -> {FlightSample field: JSON key}, from the one schema (only the fields that carry a sample attribute)
_CARRIED: dict[str, dict[str, tuple[str, str]]] = {
    t.topic: {f.attr: (f.key, f.kind) for f in t.fields if f.attr is not None} for t in SAMPLE_TOPICS}
_REQUIRED = [t.topic for t in SAMPLE_TOPICS if not t.optional]


class LogReadError(Exception):
    """The file cannot be read at all (missing, not MCAP). One line for the user."""


@dataclass
class LogMessage:
    log_time_ns: int
    data: Any  # decoded: dict (json), protobuf message (foxglove.*), or bytes (unknown encoding)
    order: int = 0  # position among all messages read, in file order


@dataclass
class FlightLog:
    path: str
    topics: dict[str, list[LogMessage]] = field(default_factory=dict)
    schema_of: dict[str, str] = field(default_factory=dict)  # topic -> schema name
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)  # name -> record (last one wins)
    attachments: dict[str, bytes] = field(default_factory=dict)
    complete: bool = False  # footer reached
    stop_reason: str | None = None  # why reading stopped before the footer

    def messages(self, topic: str) -> list[LogMessage]:
        return self.topics.get(topic, [])

    def topics_with_schema(self, schema_name: str) -> list[str]:
        return sorted(t for t, s in self.schema_of.items() if s == schema_name and self.topics.get(t))

    def first_time_ns(self) -> int | None:
        times = [m[0].log_time_ns for m in self.topics.values() if m]
        return min(times) if times else None


def _foxglove_class(schema_name: str) -> Any:
    if not schema_name.startswith("foxglove."):
        return None
    name = schema_name.split(".", 1)[1]
    try:
        module = importlib.import_module(f"foxglove_schemas_protobuf.{name}_pb2")
    except ImportError:
        return None
    return getattr(module, name, None)


def _records(path: str, log: FlightLog) -> Iterator[Any]:
    with open(path, "rb") as f:
        if f.read(8) != b"\x89MCAP0\r\n":
            raise LogReadError(f"{path}: not an MCAP file (bad magic)")
        f.seek(0)
        it = StreamReader(f, emit_chunks=True, record_size_limit=1 << 31).records
        while True:
            try:
                rec = next(it)
            except StopIteration:
                return
            except Exception as exc:  # truncated or corrupt tail
                log.stop_reason = f"{type(exc).__name__}: {exc}".strip().rstrip(":")
                return
            if isinstance(rec, Chunk):
                try:
                    yield from breakup_chunk(rec, validate_crc=True)
                except Exception:
                    continue  # a corrupt chunk; the ones after it may be fine
            else:
                if isinstance(rec, Footer):
                    log.complete = True
                yield rec


def read_log(path: str, topics: set[str] | None = None) -> FlightLog:
    """Read and decode a whole log (or only ``topics``). LogReadError for a missing or non-MCAP file."""
    if not os.path.isfile(path):
        raise LogReadError(f"{path}: no such file")
    log = FlightLog(path=path)
    schemas: dict[int, Schema] = {}
    channels: dict[int, tuple[str, str, Any]] = {}  # id -> (topic, encoding, decoder class)
    order = 0
    for rec in _records(path, log):
        if isinstance(rec, Schema):
            schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            if rec.id in channels:
                continue
            schema = schemas.get(rec.schema_id)
            sname = schema.name if schema else ""
            cls = _foxglove_class(sname) if rec.message_encoding == "protobuf" else None
            channels[rec.id] = (rec.topic, rec.message_encoding, cls)
            log.schema_of[rec.topic] = sname
        elif isinstance(rec, Message):
            ch = channels.get(rec.channel_id)
            if ch is None:
                continue
            topic, enc, cls = ch
            if topics is not None and topic not in topics:
                continue
            try:
                if enc == "json":
                    data: Any = orjson.loads(rec.data)
                elif cls is not None:
                    data = cls.FromString(rec.data)
                else:
                    data = rec.data
            except Exception:
                continue  # one undecodable message does not spoil the log
            log.topics.setdefault(topic, []).append(LogMessage(rec.log_time, data, order))
            order += 1
        elif isinstance(rec, Metadata):
            log.metadata[rec.name] = dict(rec.metadata)
        elif isinstance(rec, Attachment):
            log.attachments[rec.name] = bytes(rec.data)
    return log


def parse_metadata(record: dict[str, str] | None) -> dict[str, Any]:
    """Undo the recorder's string encoding: keys listed in "log_json_keys" are JSON, others plain strings."""
    if not record:
        return {}
    try:
        json_keys = set(json.loads(record.get("log_json_keys", "[]")))
    except ValueError:
        json_keys = set()
    out: dict[str, Any] = {}
    for key, value in record.items():
        if key == "log_json_keys":
            continue
        if key in json_keys:
            try:
                out[key] = json.loads(value)
                continue
            except ValueError:
                pass
        out[key] = value
    return out


def _fix(kind: str, value: Any) -> Any:
    # numbers may come back as ints (logs written before orjson printed floats with %.17g: 10.0 -> 10)
    if kind == FLOAT:
        return math.nan if value is None else float(value)
    if kind in FLOAT_KINDS:
        return tuple(math.nan if v is None else float(v) for v in value)
    return value


def sample_records(log: FlightLog) -> list[dict[str, Any]]:
    """FlightSample-like dicts (field names as in sitl.sample.FlightSample, tuples for vectors, NaN where the
    log has null), one per sample present on all required sample topics, in log-time order. Fields of an
    optional topic (logformat.schema) are present only in the samples that have it. A log its writer never closed
    (no "summary" record: killed, truncated, or recovered from such a file) may end inside a sample: a last record
    with fewer topics than the one before it is dropped."""
    by_topic: dict[str, dict[int, list[dict]]] = {}
    for topic in _CARRIED:
        slots: dict[int, list[dict]] = {}
        for m in log.messages(topic):
            if isinstance(m.data, dict):
                slots.setdefault(m.log_time_ns, []).append(m.data)
        by_topic[topic] = slots
    first_topic = _REQUIRED[0]
    first = by_topic[first_topic]
    records: list[dict[str, Any]] = []
    for t_ns in sorted(first):
        for k in range(len(first[t_ns])):
            rec: dict[str, Any] = {}
            try:
                for topic, fields in _CARRIED.items():
                    group = by_topic[topic].get(t_ns, [])
                    if k >= len(group):
                        if topic in _REQUIRED:
                            raise KeyError(topic)
                        continue
                    part = group[k]
                    for name, (key, kind) in fields.items():
                        rec[name] = _fix(kind, part[key])
            except (KeyError, TypeError):
                continue
            records.append(rec)
    if SUMMARY not in log.metadata and len(records) >= 2 and records[-1].keys() < records[-2].keys():
        records.pop()  # a log its writer never closed, cut inside its last sample: the topics after the cut
    return records


def is_vehicle_log(log: FlightLog) -> bool:
    """True when the log carries the vehicle's sample topics (a `sitl fly/run --log` file)."""
    return all(log.messages(t) for t in _REQUIRED)
