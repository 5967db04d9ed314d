"""The log of a real headless flight (table4, pid-mpc): CRCs, Foxglove schemas at their rates, JSON payloads,
MAVLink topics, the metadata record."""

from __future__ import annotations

import json
import subprocess
import sys
from collections import Counter, defaultdict
from pathlib import Path

import pytest
from mcap.reader import make_reader

PLAN = Path(__file__).resolve().parent.parent / "missions" / "paper_table1.plan"
FOXGLOVE = {"/truth/pose": ("foxglove.PoseInFrame", 50.0), "/tf": ("foxglove.FrameTransform", 20.0),
            "/truth/gps": ("foxglove.LocationFix", 5.0), "/reference/path": ("foxglove.PosesInFrame", None),
            "/events": ("foxglove.Log", None)}
JSON_RATES = {"/reference/setpoint": 50.0, "/wind": 50.0, "/control": 50.0}


@pytest.fixture(scope="module")
def flight_log(tmp_path_factory):
    d = tmp_path_factory.mktemp("log")
    log, met = d / "t4.mcap", d / "t4.json"
    r = subprocess.run([sys.executable, "-m", "sitl.cli", "fly", str(PLAN), "--wind", "table4", "--controller",
                        "pid-mpc", "--seed", "1", "--log", str(log), "--metrics", str(met), "--quiet"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return log, json.loads(met.read_text())


def test_log_is_valid_and_complete(flight_log):
    log, metrics = flight_log
    times = defaultdict(list)
    schemas = {}
    encodings = {}
    payloads = {}
    with open(log, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        for schema, channel, message in reader.iter_messages():
            times[channel.topic].append(message.log_time)
            schemas[channel.topic] = schema.name if schema else None
            encodings[channel.topic] = channel.message_encoding
            payloads.setdefault(channel.topic, message.data)
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    for topic, (schema, rate) in FOXGLOVE.items():
        assert schemas.get(topic) == schema, topic
        assert encodings[topic] == "protobuf"
        if rate:
            t = times[topic]
            hz = (len(t) - 1) / ((t[-1] - t[0]) * 1e-9)
            assert hz >= rate, (topic, hz)
    for topic, rate in JSON_RATES.items():
        assert encodings[topic] == "json"
        json.loads(payloads[topic])
        t = times[topic]
        assert (len(t) - 1) / ((t[-1] - t[0]) * 1e-9) >= rate
    mav = Counter(t.split("/")[3] for t in times if t.startswith("/mavlink/out/"))
    assert {"HEARTBEAT", "GLOBAL_POSITION_INT", "ATTITUDE", "SYS_STATUS"} <= set(mav)
    hb = json.loads(payloads["/mavlink/out/HEARTBEAT"])
    assert hb["autopilot"] == 12 and hb["type"] == 2
    cfg = meta["run_config"]
    assert cfg["wind"] == "table4" and cfg["controller"] == "pid-mpc" and cfg["seed"] == "1"
    assert "MPC_HORIZON" in json.loads(cfg["params"])
    # log times are sim time: the pose stream spans the flight's simulated duration
    span = (times["/truth/pose"][-1] - times["/truth/pose"][0]) * 1e-9
    assert span == pytest.approx(metrics["sim_time_s"], abs=0.05)


@pytest.mark.slow
def test_logging_does_not_change_the_flight(tmp_path):
    out = {}
    for name, extra in (("plain", []), ("logged", ["--log", str(tmp_path / "f.mcap")])):
        m = tmp_path / f"{name}.json"
        r = subprocess.run([sys.executable, "-m", "sitl.cli", "fly", str(PLAN), "--wind", "table3", "--seed", "2",
                            "--controller", "pid", "--metrics", str(m), "--quiet", *extra],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
        out[name] = json.loads(m.read_text())
    for k in out["plain"]:
        if k not in ("wall_time_s", "real_time_factor"):
            assert out["plain"][k] == out["logged"][k], k
