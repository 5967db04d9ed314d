"""The MAVLink services behind one interface: each registers its own handlers, streams and requests, and
reaches the autopilot only through its public API."""

from __future__ import annotations

import re
from pathlib import Path

from mavlink_inproc import M, Vehicle

from sitl.mavlink.telemetry import DEFAULT_INTERVALS_S, STREAMS

MAVLINK_DIR = Path(__file__).resolve().parents[1] / "sitl" / "mavlink"


def test_services_register_their_own_handlers():
    v = Vehicle()
    s = v.server
    owners = {t: {type(h.__self__).__name__ for h in hs} for t, hs in s.handlers.items()}
    assert owners["MISSION_COUNT"] == {"MissionService"}
    assert owners["PARAM_SET"] == {"ParamService"}
    assert owners["COMMAND_LONG"] == {"CommandService"}
    assert owners["SET_POSITION_TARGET_LOCAL_NED"] == {"OffboardService"}
    assert M.MAVLINK_MSG_ID_MISSION_CURRENT in s.telemetry.builders
    assert M.MAVLINK_MSG_ID_AUTOPILOT_VERSION in s.requests


def test_one_stream_table():
    ids = [i for i, _, _ in STREAMS]
    assert len(ids) == len(set(ids))
    v = Vehicle()
    assert set(DEFAULT_INTERVALS_S) == set(v.server.telemetry.defaults_s)


def test_services_use_only_the_public_autopilot_api():
    private = re.compile(r"\bap\.(_\w+)|\bap\.nav\.\w+\s*=[^=]|\bap\.\w+\s*=[^=]")
    for path in MAVLINK_DIR.glob("*.py"):
        for n, line in enumerate(path.read_text().splitlines(), 1):
            assert not private.search(line), f"{path.name}:{n}: {line.strip()}"
