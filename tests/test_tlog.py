"""Telemetry logs: `gcs record --tlog` against a real vehicle, read back by pymavlink's mavlogdump.py; MCAP
<-> tlog conversion round trips."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from gcs_scripts.mcap_read import read_log
from gcs_scripts.tlog import mcap_to_tlog, read_tlog, tlog_to_mcap
from sitl.testing import vehicle

ROOT = Path(__file__).resolve().parent.parent
MAVLOGDUMP = Path(sys.executable).parent / "mavlogdump.py"


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    d = tmp_path_factory.mktemp("tlog")
    mcap, tlog = d / "rec.mcap", d / "rec.tlog"
    with vehicle(speed=10, controller="pid", core="python", log_path=d / "vehicle.mcap") as v:
        r = subprocess.run([sys.executable, "-m", "gcs_scripts.cli", "record", str(mcap), "--tlog", str(tlog),
                            "--duration", "3", "--url", v.mavsdk_url], cwd=ROOT, capture_output=True, text=True,
                           timeout=90)
    assert r.returncode == 0, r.stderr
    log = read_log(str(mcap))
    mav = {t: m for t, m in log.topics.items() if t.startswith("/mavlink/in/")}
    return {"dir": d, "mcap": mcap, "tlog": tlog, "mavlink": mav, "vehicle_log": d / "vehicle.mcap"}


def test_a_stream_sent_on_both_links_is_logged_once_a_pass(session):
    """The vehicle has two links (sitl.testing: MAVSDK's and pymavlink's); a stream due on both in one pass of
    its loop is one message, logged once: no two entries of a stream share a log time."""
    log = read_log(str(session["vehicle_log"]))
    # (the premise: both links at the default intervals, so a stream falls due on both in the same pass)
    rerated = [m for m in log.topics.get("/mavlink/in/COMMAND_LONG", []) if m.data.get("command") == 511]
    assert not rerated and "/mavlink/in/SET_MESSAGE_INTERVAL" not in log.topics
    for name in ("HEARTBEAT", "SYS_STATUS", "ATTITUDE", "GLOBAL_POSITION_INT"):
        times = [m.log_time_ns for m in log.topics[f"/mavlink/out/{name}"]]
        assert len(times) > 5 and len(set(times)) == len(times), name


def test_mavlogdump_reads_every_message_of_the_session(session):
    assert MAVLOGDUMP.is_file(), "pymavlink's mavlogdump.py is not installed beside the interpreter"
    r = subprocess.run([sys.executable, str(MAVLOGDUMP), "--dialect", "development", "--format", "json",
                        str(session["tlog"])],
                       capture_output=True, text=True, timeout=120, env={**os.environ, "MAVLINK20": "1"})
    assert r.returncode == 0, r.stderr
    types = [json.loads(line)["meta"]["type"] for line in r.stdout.splitlines() if line.strip()]
    expected = sum(len(m) for m in session["mavlink"].values())
    assert expected > 100 and len(types) == expected and "BAD_DATA" not in types
    counts = {t: types.count(t) for t in set(types)}
    assert counts == {t.rsplit("/", 1)[1]: len(m) for t, m in session["mavlink"].items()}


def test_tlog_frames_carry_the_mcap_fields_exactly(session):
    frames = read_tlog(str(session["tlog"]))
    by_name: dict[str, list] = {}
    for t_us, msg in frames:
        by_name.setdefault(msg.get_type(), []).append((t_us, msg))
    for topic, msgs in session["mavlink"].items():
        got = by_name[topic.rsplit("/", 1)[1]]
        assert len(got) == len(msgs)
        for (t_us, msg), m in zip(got, msgs, strict=True):
            assert t_us == m.log_time_ns // 1000 and msg.get_srcSystem() == 1
            d = msg.to_dict()
            for key, value in m.data.items():
                # MAVSDK's own keys, and extension fields newer than pymavlink's dialect (no place in the frame)
                if key in ("message_id", "message_name") or key not in msg.fieldnames:
                    continue
                v = d[key]
                if isinstance(v, float) and math.isnan(v):
                    assert value is None, (topic, key)
                else:
                    assert v == value, (topic, key, v, value)


def test_tlog_to_mcap_to_tlog_is_byte_identical(session):
    d = session["dir"]
    n = tlog_to_mcap(str(session["tlog"]), str(d / "back.mcap"))
    assert n == sum(len(m) for m in session["mavlink"].values())
    res = mcap_to_tlog(str(d / "back.mcap"), str(d / "again.tlog"))
    assert res == {"messages": n, "failed": {}}
    assert (d / "again.tlog").read_bytes() == session["tlog"].read_bytes()


def test_cli_converts_an_mcap_and_rejects_a_missing_file(session, tmp_path):
    out = tmp_path / "conv.tlog"
    r = subprocess.run([sys.executable, "-m", "gcs_scripts.cli", "tlog", str(session["mcap"]), str(out)], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert len(read_tlog(str(out))) == sum(len(m) for m in session["mavlink"].values())
    r = subprocess.run([sys.executable, "-m", "gcs_scripts.cli", "tlog", str(tmp_path / "none.tlog"),
                        str(tmp_path / "x.mcap")], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode != 0 and len(r.stderr.strip().splitlines()) == 1 and "none.tlog" in r.stderr
