"""Through the real vehicle (`sitl run`) and MAVSDK: every plan uploads and downloads equal, the downloaded
file is a plan this project loads back equal, a refusal names the MAV_MISSION_RESULT, and the other commands
(params, watch, record) talk to the vehicle."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from autopilot.mission.model import FRAME_GLOBAL_RELATIVE_ALT, NAV_TAKEOFF, NAV_WAYPOINT, Mission, MissionItem
from autopilot.mission.qgc import load_mission, save_plan
from gcs_scripts import errors
from gcs_scripts.convert import quantize
from sitl.testing import vehicle

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = sorted((ROOT / "missions").glob("*.plan"))
HOME = (-0.9385, -80.7389, 3.0)


@pytest.fixture(scope="module")
def sitl():
    # on its pad throughout (transfers, parameters, watch, record: all on wall-clock timeouts), so real time:
    # at --speed 10 the idle vehicle's loop alone cost ~25 s of CPU over this module
    with vehicle(speed=1, controller="pid", home=HOME, startup_timeout_s=60, core="python") as v:
        yield v


def gcs(*args: str, timeout_s: float = 90.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gcs_scripts.cli", *args], capture_output=True, text=True,
                          timeout=timeout_s, cwd=ROOT)


def _ok(r: subprocess.CompletedProcess) -> subprocess.CompletedProcess:
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    return r


@pytest.mark.parametrize("plan", MISSIONS, ids=[p.name for p in MISSIONS])
def test_upload_then_download_is_equal(sitl, plan, tmp_path):
    original = load_mission(plan)
    _ok(gcs("upload", str(plan), "--url", sitl.mavsdk_url))
    out = tmp_path / "down.plan"
    r = _ok(gcs("download", str(out), "--url", sitl.mavsdk_url))
    assert str(out) in r.stdout
    back = load_mission(out)  # the project's own parser takes it
    assert not back.warnings
    assert back.same_as(quantize(original)), "download differs from what MAVLink can carry of the upload"
    if plan.name.startswith("ecuador_"):
        assert back.same_as(original)
    assert back.home is not None and abs(back.home[0] - HOME[0]) < 1e-6 and abs(back.home[1] - HOME[1]) < 1e-6
    # the file is a QGroundControl plan: a second save/load changes nothing
    again = tmp_path / "again.plan"
    save_plan(back, again)
    assert load_mission(again).same_as(back)
    data = json.loads(out.read_text())
    assert data["fileType"] == "Plan" and data["groundStation"] == "QGroundControl"
    assert data["mission"]["firmwareType"] == 12 and data["mission"]["vehicleType"] == 2


def test_refused_upload_names_the_mission_result(sitl, tmp_path):
    """More items than the vehicle stores: it answers MISSION_COUNT with MAV_MISSION_NO_SPACE."""
    lat0, lon0, _ = HOME
    items = [MissionItem(NAV_TAKEOFF, FRAME_GLOBAL_RELATIVE_ALT, 0, 0, 0, math.nan, lat0, lon0, 10.0)]
    items += [MissionItem(NAV_WAYPOINT, FRAME_GLOBAL_RELATIVE_ALT, 0, 0, 0, math.nan,
                          round(lat0 + 1e-5 * (k % 50), 7), round(lon0 + 1e-5 * (k // 50), 7), 10.0)
              for k in range(10_001)]
    big = tmp_path / "too_big.plan"
    save_plan(Mission(items, home=HOME), big)
    r = gcs("upload", str(big), "--url", sitl.mavsdk_url)
    assert r.returncode == errors.EXIT_TRANSFER, r.stderr
    err = r.stderr.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in r.stderr
    assert "MAV_MISSION_NO_SPACE" in err and "mission upload" in err


def test_params_get_set_list(sitl):
    r = _ok(gcs("params", "get", "MIS_TAKEOFF_ALT", "--url", sitl.mavsdk_url))
    assert r.stdout.startswith("MIS_TAKEOFF_ALT = ")
    r = _ok(gcs("params", "set", "MIS_TAKEOFF_ALT", "4.5", "--url", sitl.mavsdk_url))
    assert r.stdout.strip() == "MIS_TAKEOFF_ALT = 4.5"
    r = _ok(gcs("params", "get", "MIS_TAKEOFF_ALT", "--url", sitl.mavsdk_url))
    assert r.stdout.strip() == "MIS_TAKEOFF_ALT = 4.5"
    r = _ok(gcs("params", "list", "--url", sitl.mavsdk_url))
    names = [ln.split()[0] for ln in r.stdout.splitlines() if ln.strip()]
    assert "MIS_TAKEOFF_ALT" in names and "RTL_RETURN_ALT" in names and len(names) == len(set(names))
    r = gcs("params", "get", "NO_SUCH_PARAM", "--url", sitl.mavsdk_url)
    assert r.returncode == errors.EXIT_REFUSED and "NO_SUCH_PARAM" in r.stderr


def test_watch_once_shows_the_vehicle(sitl):
    r = _ok(gcs("watch", "--once", "--url", sitl.mavsdk_url))
    for word in ("mode", "armed", "position", "altitude", "ground speed", "battery", "GPS", "health"):
        assert word in r.stdout
    assert "disarmed" in r.stdout
    assert f"{HOME[0]:.4f}"[:6] in r.stdout


def test_record_writes_location_fixes_and_raw_mavlink(sitl, tmp_path):
    from mcap.reader import make_reader

    out = tmp_path / "ground.mcap"
    _ok(gcs("record", str(out), "--duration", "2", "--url", sitl.mavsdk_url))
    with open(out, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        schemas = {s.id: s for s in summary.schemas.values()}
        topics = {c.topic: schemas[c.schema_id] for c in summary.channels.values()}
        assert topics["/gcs/location"].name == "foxglove.LocationFix"
        assert topics["/gcs/location"].encoding == "protobuf"
        assert "/mavlink/in/HEARTBEAT" in topics and "/mavlink/in/GLOBAL_POSITION_INT" in topics
        from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix

        fixes, beats = [], []
        for _schema, channel, message in reader.iter_messages(topics=["/gcs/location", "/mavlink/in/HEARTBEAT"]):
            if channel.topic == "/gcs/location":
                fixes.append(LocationFix.FromString(message.data))
            else:
                beats.append(json.loads(message.data))
    assert fixes and abs(fixes[-1].latitude - HOME[0]) < 1e-4 and abs(fixes[-1].longitude - HOME[1]) < 1e-4
    assert beats and beats[-1]["autopilot"] == 12 and beats[-1]["type"] == 2
