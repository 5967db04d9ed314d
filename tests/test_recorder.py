"""MCAP recorder: topics, schemas, rates, metadata, exact sample round trip, MAVLink JSON safety."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader
from pymavlink.dialects.v20 import common as mavlink2

from gcs_scripts.mcap_read import parse_metadata, read_log, sample_records
from logformat import schema as log_schema
from sitl.log_tools import synthetic_samples
from sitl.recorder import McapRecorder, dumps
from sitl.sample import FlightSample

EPOCH_NS = 1_700_000_000_000_000_000
HOME = (-2.2, -80.9, 10.0)
META = {"mission": "table1", "wind": "table3", "controller": "pid-mpc", "seed": 7,
        "plan": {"items": [[0, 0, 5], [2, 0, 5]], "name": "table1"}, "params": {"mass_kg": 1.5}, "version": "0.1.0"}

PROTO_TOPICS = {"/truth/pose": "foxglove.PoseInFrame", "/tf": "foxglove.FrameTransform",
                "/truth/gps": "foxglove.LocationFix", "/reference/path": "foxglove.PosesInFrame",
                "/events": "foxglove.Log"}
JSON_REQUIRED = {"/reference/setpoint": {"ref_pos_m", "ref_vel_mps", "stage", "mode"},
                 "/wind": {"velocity_mps", "force_n"},
                 "/control": {"u", "rotor_rpm", "internals"},
                 "/truth/state": {"pos_m", "vel_mps", "quat", "euler_rad", "omega_radps", "lla", "on_ground"}}


def _as_record(s: FlightSample) -> dict:
    return {f.name: getattr(s, f.name) for f in dataclasses.fields(FlightSample)}


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    """A 10 s synthetic flight logged with events, a reference path and MAVLink traffic."""
    path = str(tmp_path_factory.mktemp("rec") / "flight.mcap")
    samples = list(synthetic_samples(10.0, seed=3))
    rec = McapRecorder(path, META, HOME, EPOCH_NS)
    rec.reference_path(0.0, [(0.0, 0.0, 0.0, 0.0), (2.0, 0.0, 5.0, 0.0), (6.0, 4.0, 5.0, math.pi / 4)])
    for i, s in enumerate(samples):
        rec.on_sample(s)
        if i % 250 == 0:
            rec.on_event(s.t_s, "info", f"item {i // 250} reached")
        if i % 10 == 0:
            att = mavlink2.MAVLink_attitude_message(int(s.t_s * 1000), *s.euler_rad, *s.omega_radps)
            rec.mavlink(s.t_s, "out", att)
    rec.on_event(9.99, "warning", "low battery")
    summary = {"deviation_m": {"rms_3d": 0.1}, "wall_time_s": 1.25, "landed": True}
    rec.close(summary)
    return path, samples, summary


def test_the_schema_carries_every_flight_sample_field_once():
    names = {f.name for f in dataclasses.fields(FlightSample)}
    assert sorted(log_schema.sample_fields()) == sorted(names)


def test_the_log_has_exactly_the_schemas_topics(flight):
    with open(flight[0], "rb") as f:
        summary = make_reader(f).get_summary()
    topics = {c.topic for c in summary.channels.values() if not c.topic.startswith("/mavlink/")}
    assert topics == {t.topic for t in log_schema.SAMPLE_TOPICS} | {t.topic for t in log_schema.PROTO_TOPICS}


def test_schemas_and_encodings(flight):
    path = flight[0]
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    by_topic = {c.topic: (c, summary.schemas[c.schema_id]) for c in summary.channels.values()}
    for topic, name in PROTO_TOPICS.items():
        ch, schema = by_topic[topic]
        assert (schema.name, schema.encoding, ch.message_encoding) == (name, "protobuf", "protobuf")
        # schema data is a FileDescriptorSet from which the message type can be built (what Foxglove does)
        fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
        pool = descriptor_pool.DescriptorPool()
        for file_proto in fds.file:
            pool.Add(file_proto)  # fails unless dependencies come first
        message_factory.GetMessageClass(pool.FindMessageTypeByName(name))
    for topic, required in JSON_REQUIRED.items():
        ch, schema = by_topic[topic]
        assert (schema.encoding, ch.message_encoding) == ("jsonschema", "json")
        doc = json.loads(schema.data)
        assert required <= set(doc["properties"]) and required <= set(doc["required"])
    ch, schema = by_topic["/mavlink/out/ATTITUDE"]
    assert (schema.encoding, ch.message_encoding) == ("jsonschema", "json")
    assert {"roll", "pitch", "yaw"} <= set(json.loads(schema.data)["properties"])
    assert all(ci.compression == "zstd" for ci in summary.chunk_indexes)


def test_messages_decode_with_schema_built_classes_and_required_fields(flight):
    path = flight[0]
    classes = {}
    seen = set()
    with open(path, "rb") as f:
        for schema, channel, msg in make_reader(f, validate_crcs=True).iter_messages():
            if channel.message_encoding == "protobuf":
                if schema.name not in classes:
                    pool = descriptor_pool.DescriptorPool()
                    for fp in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
                        pool.Add(fp)
                    classes[schema.name] = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
                m = classes[schema.name].FromString(msg.data)
                assert m.timestamp.seconds * 10**9 + m.timestamp.nanos == msg.log_time
                if channel.topic == "/tf":
                    assert (m.parent_frame_id, m.child_frame_id) == ("world", "base_link")
                if channel.topic in ("/truth/pose", "/reference/path"):
                    assert m.frame_id == "world"
            else:
                doc = json.loads(msg.data)
                if channel.topic in JSON_REQUIRED:
                    assert JSON_REQUIRED[channel.topic] <= set(doc)
            seen.add(channel.topic)
    assert set(PROTO_TOPICS) | set(JSON_REQUIRED) <= seen


def test_topic_rates(flight):
    path, samples, _ = flight
    log = read_log(path)
    minimum = {"/truth/pose": 50, "/tf": 20, "/truth/gps": 5, "/reference/setpoint": 50, "/wind": 50,
               "/control": 50, "/truth/state": 100}
    for topic, hz in minimum.items():
        times = [m.log_time_ns for m in log.messages(topic)]
        rate = (len(times) - 1) / ((times[-1] - times[0]) / 1e9)
        assert rate >= hz * 0.999, (topic, rate)
    assert len(log.messages("/truth/state")) == len(samples)
    assert [m.data.message for m in log.messages("/events")][-1] == "low battery"
    assert log.messages("/events")[-1].data.level == 3  # foxglove.Log WARNING


def test_log_time_is_start_epoch_plus_sim_time(flight):
    path, samples, _ = flight
    log = read_log(path)
    for m, s in zip(log.messages("/truth/state"), samples, strict=True):
        assert m.log_time_ns == EPOCH_NS + round(s.t_s * 1e9)
        assert m.data["t_s"] == s.t_s


def test_sample_series_round_trips_exactly(flight):
    path, samples, _ = flight
    records = sample_records(read_log(path))
    assert records == [_as_record(s) for s in samples]


def test_a_log_cut_inside_its_last_sample_drops_that_sample_only(tmp_path):
    samples = list(synthetic_samples(0.5))  # realistic sensing: /estimate/state and /sensors/raw (optional topics)
    path = str(tmp_path / "est.mcap")
    rec = McapRecorder(path, {}, HOME, 0)
    for s in samples:
        rec.on_sample(s)
    rec.close()
    log = read_log(path)
    assert sample_records(log) == [_as_record(s) for s in samples] and log.complete
    last = round(samples[-1].t_s * 1e9)
    log.topics["/estimate/state"] = [m for m in log.messages("/estimate/state") if m.log_time_ns != last]
    assert len(sample_records(log)) == len(samples)  # a closed log says the last sample had no estimate
    del log.metadata["summary"]  # a log its writer never closed (killed, truncated, recovered)
    records = sample_records(log)
    assert records == [_as_record(s) for s in samples[:-1]]


def test_non_finite_sample_values_become_null_and_back_to_nan(tmp_path):
    s = next(synthetic_samples(1.0))
    s.wind_mps = (math.nan, 1.0, math.inf)
    s.heading_rad = math.nan
    s.internals = {"solve_ms": math.nan, "gains": (1.0, 2.0), "raw": b"\x01\x02"}
    path = str(tmp_path / "nan.mcap")
    rec = McapRecorder(path, {}, HOME, 0)
    rec.on_sample(s)
    rec.close()
    log = read_log(path)
    wind = json.loads(json.dumps(log.messages("/wind")[0].data))
    assert wind["velocity_mps"] == [None, 1.0, None]
    assert log.messages("/control")[0].data["internals"] == {"solve_ms": None, "gains": [1.0, 2.0], "raw": [1, 2]}
    (r,) = sample_records(log)
    assert math.isnan(r["wind_mps"][0]) and r["wind_mps"][1] == 1.0 and math.isnan(r["heading_rad"])


def _strict_json(data: bytes):
    def bad(name):
        raise ValueError(f"non-JSON constant {name}")
    return json.loads(data, parse_constant=bad)


def test_mavlink_messages_are_valid_json_with_nan_and_bytes(tmp_path):
    path = str(tmp_path / "mav.mcap")
    rec = McapRecorder(path, {}, HOME, 0)
    cmd = mavlink2.MAVLink_command_long_message(1, 1, 22, 0, math.nan, math.nan, math.nan, math.nan,
                                                math.nan, math.nan, 10.0)
    rec.mavlink(1.0, "in", cmd)
    pv = mavlink2.MAVLink_param_value_message(b"MIS_TAKEOFF_ALT", 2.5, 9, 10, 0)
    pv.param_id = b"MIS\xffALT"  # not UTF-8: pymavlink's to_dict gives it backslash-escaped
    rec.mavlink(1.5, "out", pv)
    with pytest.raises(ValueError):
        rec.mavlink(2.0, "sideways", pv)
    rec.close()
    with open(path, "rb") as f:
        got = {ch.topic: _strict_json(m.data) for _, ch, m in make_reader(f).iter_messages()}
    assert got["/mavlink/in/COMMAND_LONG"]["param1"] is None
    assert got["/mavlink/in/COMMAND_LONG"]["param7"] == 10.0
    assert got["/mavlink/out/PARAM_VALUE"]["param_id"] == "MIS\\xffALT"
    assert got["/mavlink/out/PARAM_VALUE"]["mavpackettype"] == "PARAM_VALUE"


def test_json_encoding_of_bytes_nan_and_numpy_values():
    import numpy as np

    doc = _strict_json(dumps({"b": b"\x00\xff", "ba": bytearray(b"\x01"), "f": math.inf, "n": np.float32(0.5),
                              "a": np.array([1.0, np.nan]), "t": (1, 2.5), "x": 0.1 + 0.2}))
    assert doc == {"b": [0, 255], "ba": [1], "f": None, "n": 0.5, "a": [1.0, None], "t": [1, 2.5], "x": 0.1 + 0.2}


def test_run_config_metadata_and_summary(flight):
    path, samples, summary = flight
    with open(path, "rb") as f:
        reader = make_reader(f)
        records = {m.name: m.metadata for m in reader.iter_metadata()}
        attachments = {a.name: a for a in reader.iter_attachments()}
    cfg = records["run_config"]
    assert all(isinstance(v, str) for v in cfg.values())
    parsed = parse_metadata(cfg)
    for key, value in META.items():
        assert parsed[key] == value
    assert int(parsed["log_start_epoch_ns"]) == EPOCH_NS
    assert parsed["log_home_lla"] == list(HOME)
    got = parse_metadata(records["summary"])
    assert {k: got[k] for k in summary} == summary
    assert got["log_samples"] == len(samples)
    doc = json.loads(attachments["summary.json"].data)
    assert doc["deviation_m"] == summary["deviation_m"] and attachments["summary.json"].media_type == \
        "application/json"


def test_statistics_match_the_messages(flight):
    path = flight[0]
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        counts: dict[int, int] = {}
        for _, ch, _ in reader.iter_messages():
            counts[ch.id] = counts.get(ch.id, 0) + 1
    assert summary.statistics.channel_message_counts == counts
    assert summary.statistics.message_count == sum(counts.values())
    assert summary.statistics.chunk_count == len(summary.chunk_indexes)


def test_close_is_idempotent_and_later_samples_are_ignored(tmp_path):
    path = str(tmp_path / "c.mcap")
    samples = list(synthetic_samples(0.2))
    with McapRecorder(path, {}, HOME, 0) as rec:
        for s in samples:
            rec.on_sample(s)
    rec.close()
    rec.on_sample(samples[0])
    assert len(sample_records(read_log(path))) == len(samples)


def test_writer_process_and_direct_write_the_same_messages(tmp_path):
    samples = list(synthetic_samples(3.0, seed=5))
    att = mavlink2.MAVLink_attitude_message(10, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0)
    got = {}
    for writer in ("process", "direct"):
        path = str(tmp_path / f"{writer}.mcap")
        rec = McapRecorder(path, META, HOME, EPOCH_NS, writer=writer)
        rec.reference_path(0.0, [(0.0, 0.0, 0.0, 0.0), (1.0, 2.0, 3.0, 0.5)])
        for i, s in enumerate(samples):
            rec.on_sample(s)
            if i % 50 == 0:
                rec.on_event(s.t_s, "error" if i == 100 else "info", f"event {i}")
                rec.mavlink(s.t_s, "in", att)
        rec.close({"wall_time_s": 0.5})
        assert rec.failed is None
        with open(path, "rb") as f:
            got[writer] = [(ch.topic, m.log_time, m.sequence, m.data)
                           for _, ch, m in make_reader(f).iter_messages(log_time_order=False)]
    assert got["process"] == got["direct"] and len(got["direct"]) > len(samples) * 4


def test_bad_log_path_fails_in_the_caller(tmp_path):
    with pytest.raises(OSError):
        McapRecorder(str(tmp_path / "no" / "such" / "dir.mcap"), {}, HOME, 0)


def test_foxglove_layout_plots_fields_the_schema_has():
    import pathlib
    import re

    layout = json.loads((pathlib.Path(__file__).parent.parent / "docs" / "foxglove" / "coastal-sitl.json").read_text())
    keys = {t.topic: {f.key for f in t.fields} for t in log_schema.SAMPLE_TOPICS}
    paths = [p["value"] for cfg in layout["configById"].values() for p in cfg.get("paths", [])]
    assert paths
    for path in paths:
        topic, field = re.fullmatch(r"(/[\w/]+)\.(\w+)(\[\d\])?", path).group(1, 2)
        assert field in keys[topic], path
    topics = set(layout["configById"]["3D!scene"]["topics"])
    assert topics <= {t.topic for t in (*log_schema.PROTO_TOPICS, *log_schema.LIVE_TOPICS)}


def test_a_writer_started_ahead_writes_the_same_log_or_ends_unused(tmp_path):
    from sitl.logs.process import WriterProcess

    samples = list(synthetic_samples(0.5))
    paths = []
    for name, process in (("now.mcap", None), ("ahead.mcap", WriterProcess())):
        path = str(tmp_path / name)
        rec = McapRecorder(path, {"seed": 1}, HOME, 0, process=process)
        for s in samples:
            rec.on_sample(s)
        rec.close({"landed": True})
        assert rec.failed is None
        paths.append(path)
    now, ahead = (read_log(p) for p in paths)
    assert ahead.complete and sample_records(ahead) == sample_records(now) == [_as_record(s) for s in samples]
    unused = WriterProcess()
    unused.discard()
    assert unused.proc.returncode == 0 and sorted(p.name for p in tmp_path.iterdir()) == ["ahead.mcap", "now.mcap"]
    bad = WriterProcess()  # a log that cannot be opened ends the writer it was given
    with pytest.raises(OSError):
        McapRecorder(str(tmp_path / "no" / "such" / "x.mcap"), {}, HOME, 0, process=bad)
    assert bad.proc.returncode == 0
