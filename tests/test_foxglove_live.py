"""`sitl run --foxglove`: Foxglove WebSocket clients (tests/foxglove_client.py, the `websockets` package) watch a
mission that MAVSDK (`gcs fly`) flies: advertised channels with the log's schemas, then 5 s of sim time of
poses, scene and wind, decoded, at the log's rates and in sim-time order; a client joining late gets the same.
Without a log file, samples are handed on only while a client watches."""

from __future__ import annotations

import base64
import json
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from google.protobuf import descriptor_pb2

from logformat.schema import LIVE_TOPICS, PROTO_TOPICS, SAMPLE_TOPICS
from sitl.log_tools import synthetic_samples
from sitl.recorder import McapRecorder
from sitl.testing import vehicle

pytest.importorskip("websockets", reason="the test client needs the websockets package (pip install -e '.[dev]')")
from foxglove_client import collect  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
PLAN = ROOT / "missions" / "ecuador_manta_closed.plan"  # has a geofence polygon and a rally point
TOPICS = ["/truth/pose", "/scene", "/wind", "/reference/setpoint"]
WINDOW_NS = 5_000_000_000
every_scene = LIVE_TOPICS[0].every


def _free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class ArmedFor:
    """done() of a session: the vehicle has been armed for ``span_ns`` of sim time (looks at the newest
    message only, so the client keeps up with the stream)."""

    def __init__(self, span_ns: int) -> None:
        self.span_ns, self.first = span_ns, None

    def __call__(self, session) -> bool:
        topic, ts, data = session.messages[-1]
        if topic != "/reference/setpoint" or not json.loads(data)["armed"]:
            return False
        if self.first is None:
            self.first = ts
        return ts - self.first >= self.span_ns


@pytest.fixture(scope="module")
def sessions():
    port = _free_tcp_port()
    with vehicle(plan=PLAN, wind="table3", speed=4, controller="pid", core="numba",  # (the cheaper core here)
                 extra_args=["--foxglove", f"127.0.0.1:{port}"], startup_timeout_s=60) as v:
        fly = subprocess.Popen([sys.executable, "-m", "gcs_scripts.cli", "fly", str(PLAN), "--url", v.mavsdk_url,
                                "--quiet"], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            url = f"ws://127.0.0.1:{port}"
            first = collect(url, TOPICS, ArmedFor(WINDOW_NS), timeout_s=150)
            late = collect(url, TOPICS, ArmedFor(WINDOW_NS), timeout_s=90)
        finally:
            fly.terminate()
            fly.wait(timeout=20)
    return [first, late]


def _window(session) -> list[tuple[str, int, bytes]]:
    armed = [ts for topic, ts, data in session.messages
             if topic == "/reference/setpoint" and json.loads(data)["armed"]]
    t0 = armed[0]
    return [m for m in session.messages if t0 <= m[1] <= t0 + WINDOW_NS]


@pytest.mark.parametrize("which", [0, 1], ids=["first", "late"])
def test_channels_are_advertised_with_the_logs_schemas(sessions, which):
    channels = sessions[which].channels
    for t in SAMPLE_TOPICS:
        ch = channels[t.topic]
        assert (ch["encoding"], ch["schemaName"], ch["schemaEncoding"]) == ("json", t.schema_name, "jsonschema")
        assert {f.key for f in t.fields} == set(json.loads(ch["schema"])["properties"])
    for t in (*PROTO_TOPICS, *LIVE_TOPICS):
        ch = channels[t.topic]
        assert (ch["encoding"], ch["schemaName"], ch["schemaEncoding"]) == ("protobuf", t.schema_name, "protobuf")
        fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(ch["schema"]))
        assert any(m.name == t.message_name for f in fds.file for m in f.message_type)


@pytest.mark.parametrize("which", [0, 1], ids=["first", "late"])
def test_five_seconds_of_poses_scene_and_wind_in_sim_time_order(sessions, which):
    msgs = _window(sessions[which])
    stamps = [ts for _, ts, _ in msgs]
    assert stamps == sorted(stamps)  # one stream, in sim-time order
    by = {t: [(ts, d) for topic, ts, d in msgs if topic == t] for t in TOPICS}
    every = {t.topic: t.every for t in (*PROTO_TOPICS, *LIVE_TOPICS)}
    for topic, step_ns in (("/truth/pose", every["/truth/pose"] * 10_000_000), ("/wind", 10_000_000),
                           ("/scene", every["/scene"] * 10_000_000)):
        ts = [t for t, _ in by[topic]]
        assert ts[-1] - ts[0] >= WINDOW_NS - step_ns, topic
        # the log's rate, nothing dropped
        assert all(b - a == step_ns for a, b in zip(ts[:-1], ts[1:], strict=True)), topic
    for ts, data in by["/truth/pose"]:
        pose = PoseInFrame.FromString(data)
        assert pose.frame_id == "world" and pose.timestamp.seconds * 10**9 + pose.timestamp.nanos == ts
    offsets = {ts - round(json.loads(d)["t_s"] * 1e9) for ts, d in by["/wind"]}
    assert len(offsets) == 1  # log time = start epoch + sim time
    assert any(abs(v) > 0 for _, d in by["/wind"] for v in json.loads(d)["velocity_mps"])  # table3 blows
    scenes = [SceneUpdate.FromString(d) for _, d in by["/scene"]]
    last = {e.id: e for e in scenes[-1].entities}
    assert {"vehicle", "planned_path", "flown_track", "reference", "geofence", "rally_points", "wind"} <= set(last)
    assert len(last["planned_path"].lines[0].points) >= 3 and last["geofence"].lines
    assert len(last["rally_points"].spheres) == 1 and last["vehicle"].cubes
    assert len(last["flown_track"].lines[0].points) >= 2


def test_the_late_client_joined_later_and_got_the_same_channels(sessions):
    first, late = sessions
    assert late.messages[0][1] > first.messages[0][1]
    assert set(late.channels) >= {t.topic for t in (*SAMPLE_TOPICS, *PROTO_TOPICS, *LIVE_TOPICS)}
    assert {k: (v["schemaName"], v["encoding"]) for k, v in first.channels.items() if k in late.channels} == \
        {k: (v["schemaName"], v["encoding"]) for k, v in late.channels.items() if k in first.channels}


def _wait_for(cond, timeout_s: float = 20.0) -> bool:
    end = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > end:
            return False
        time.sleep(0.02)
    return True


@pytest.mark.parametrize("writer", ["process", "direct"])
def test_without_a_file_samples_flow_only_while_a_client_watches(writer):
    """`sitl fly --foxglove` without --log: no client, no samples handed on (only 10 Hz track points); a client
    gets every pose from its subscription on, at the log's rate and times, and the whole flown track."""
    epoch_ns = 1_700_000_000_000_000_000
    samples = list(synthetic_samples(6.0, seed=1))
    port = _free_tcp_port()
    rec = McapRecorder(None, {"mission": "live"}, (-2.2, -80.9, 10.0), epoch_ns, writer=writer)
    last_ns = epoch_ns + round(samples[-1].t_s * 1e9)
    got: dict = {}
    try:
        rec.start_live("127.0.0.1", port)
        for s in samples[:200]:
            rec.on_sample(s)
        assert not rec.wants_data
        client = threading.Thread(target=lambda: got.update(session=collect(
            f"ws://127.0.0.1:{port}", ["/truth/pose", "/scene"], lambda se: se.messages[-1][1] >= last_ns,
            timeout_s=60)), daemon=True)
        client.start()
        assert _wait_for(lambda: rec.wants_data), "the subscription did not reach the flight process"
        for s in samples[200:]:
            rec.on_sample(s)
        rec.flush()
        client.join(timeout=60)
        assert _wait_for(lambda: not rec.wants_data), "the client left, yet samples still flow"
    finally:
        rec.close()
    msgs = got["session"].messages
    poses = [ts for topic, ts, _ in msgs if topic == "/truth/pose"]
    assert poses[0] >= epoch_ns + round(samples[200].t_s * 1e9)  # nothing was handed on before it came
    assert poses[-1] == last_ns and all(b - a == 10_000_000 for a, b in zip(poses[:-1], poses[1:], strict=True))
    scenes = [(ts, SceneUpdate.FromString(d)) for topic, ts, d in msgs if topic == "/scene"]
    assert scenes and all(round((ts - epoch_ns) / 1e7) % every_scene == 0 for ts, _ in scenes)
    track = next(e for e in scenes[-1][1].entities if e.id == "flown_track").lines[0].points
    assert (track[0].x, track[0].y, track[0].z) == tuple(samples[0].pos_m)  # from before the client came
    assert len(track) == len(samples) // every_scene
