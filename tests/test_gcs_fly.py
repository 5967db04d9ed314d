"""`gcs fly` end to end against `sitl run --speed 60` (the default, compiled core): the open pattern lands at its
control point, the closed pattern comes back home, a plan without a landing is brought home by the ground station,
and a flight that outlasts --timeout exits 7. Where the vehicle ended is checked in the vehicle's own log (truth),
not only in what the ground station saw."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pymap3d
import pytest

from autopilot.mission.model import FRAME_GLOBAL_RELATIVE_ALT, NAV_LAND, NAV_TAKEOFF, NAV_WAYPOINT, Mission, MissionItem
from autopilot.mission.qgc import load_mission, save_plan
from gcs_scripts import errors
from sitl.testing import vehicle

ROOT = Path(__file__).resolve().parent.parent
LAND_TOLERANCE_M = 1.5
FLY_SPEED = 60.0  # the compiled core's pid vehicle holds it with MAVSDK flying; what is checked is in sim time or
# the log


def gcs(*args: str, timeout_s: float) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gcs_scripts.cli", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout_s, cwd=ROOT)


def truth_final_fix(log: Path) -> tuple[float, float, float]:
    """The vehicle's last true position (lat, lon, alt) from its MCAP log (/truth/gps, foxglove.LocationFix)."""
    from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
    from mcap.reader import make_reader

    last = None
    with open(log, "rb") as f:
        for _s, _c, msg in make_reader(f).iter_messages(topics=["/truth/gps"]):
            last = msg
    assert last is not None, "no /truth/gps in the vehicle log"
    fix = LocationFix.FromString(last.data)
    return fix.latitude, fix.longitude, fix.altitude


def longest_stay_s(log: Path, point: tuple[float, float], radius_m: float) -> float:
    """Longest stretch of vehicle (sim) time the true position stayed within radius_m of a point."""
    from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
    from mcap.reader import make_reader

    best, start = 0.0, None
    with open(log, "rb") as f:
        for _s, _c, msg in make_reader(f).iter_messages(topics=["/truth/gps"]):
            fix = LocationFix.FromString(msg.data)
            t = msg.log_time / 1e9
            if ground_m(point, (fix.latitude, fix.longitude)) <= radius_m:
                start = t if start is None else start
                best = max(best, t - start)
            else:
                start = None
    return best


def ground_m(a: tuple[float, float], b: tuple[float, float]) -> float:
    e, n, _ = pymap3d.geodetic2enu(b[0], b[1], 0.0, a[0], a[1], 0.0)
    return math.hypot(float(e), float(n))


def fly(plan: Path, tmp_path: Path, home, timeout_s: float, speed: float = FLY_SPEED):
    log, summary = tmp_path / "vehicle.mcap", tmp_path / "summary.json"
    # ideal sensing: these checks (loiter within 0.5 m, landing tolerance) are of the ground script, at the
    # precision of the true state; GPS-class positioning would add its own ~0.3 m wander (docs/sensing.md)
    with vehicle(speed=speed, controller="pid", home=home, log_path=log, startup_timeout_s=60,
                 extra_args=("--sensors", "ideal")) as v:
        r = gcs("fly", plan, "--url", v.mavsdk_url, "--timeout", timeout_s, "--summary-json", summary,
                "--land-tolerance", LAND_TOLERANCE_M, timeout_s=timeout_s + 60)
    s = json.loads(summary.read_text()) if summary.exists() else None
    return r, s, log


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ecuador_salinas_open.plan", "ecuador_manta_closed.plan"])
def test_fly_coastline_pattern_ends_where_the_plan_says(name, tmp_path):
    plan = ROOT / "missions" / name
    m = load_mission(plan)
    r, s, log = fly(plan, tmp_path, m.home, timeout_s=150)
    assert r.returncode == 0, r.stderr + r.stdout[-2000:]
    assert "Traceback" not in r.stderr
    assert s["mission_done"] and s["armed"] is False and s["landed_state"] == "ON_GROUND"
    assert s["items_reached"] == len(m.items)
    last = m.items[-1]
    end = (last.x, last.y) if last.command == NAV_LAND else m.home[:2]
    assert s["landing_error_m"] <= LAND_TOLERANCE_M
    lat, lon, _ = truth_final_fix(log)
    assert ground_m(end, (lat, lon)) <= LAND_TOLERANCE_M
    # it really flew the legs: most of their length, never far from them
    assert s["distance_m"] >= 0.9 * s["planned_length_m"]
    assert s["max_deviation_m"] < 10.0
    assert "items reached" in r.stdout and "from the" in r.stdout


def _short_plan(tmp_path: Path, home, land: bool) -> Path:
    lat0, lon0, _ = home

    def at(e_m, n_m):
        la, lo, _ = pymap3d.enu2geodetic(e_m, n_m, 0.0, lat0, lon0, 0.0)
        return round(float(la), 7), round(float(lo), 7)

    R = FRAME_GLOBAL_RELATIVE_ALT
    items = [MissionItem(NAV_TAKEOFF, R, 0, 0, 0, math.nan, lat0, lon0, 10.0),
             MissionItem(NAV_WAYPOINT, R, 0, 0, 0, math.nan, *at(40, 0), 10.0),
             MissionItem(NAV_WAYPOINT, R, 0, 0, 0, math.nan, *at(40, 30), 12.0)]
    if land:
        items.append(MissionItem(NAV_LAND, R, 0, 0, 0, math.nan, *at(0, 30), 0.0))
    path = tmp_path / ("short_land.plan" if land else "short_no_land.plan")
    save_plan(Mission(items, home=home), path)
    return path


@pytest.mark.slow
def test_plan_without_landing_is_brought_home(tmp_path):
    home = (-2.2100, -80.9610, 2.0)
    plan = _short_plan(tmp_path, home, land=False)
    r, s, log = fly(plan, tmp_path, home, timeout_s=90)
    assert r.returncode == 0, r.stderr + r.stdout[-2000:]
    assert s["ending"] == "none" and "commanding return to launch" in r.stdout
    assert s["landing_error_m"] <= LAND_TOLERANCE_M
    lat, lon, _ = truth_final_fix(log)
    assert ground_m(home[:2], (lat, lon)) <= LAND_TOLERANCE_M


@pytest.mark.slow
def test_flight_longer_than_timeout_exits_7(tmp_path):
    home = (-2.2100, -80.9610, 2.0)
    plan = _short_plan(tmp_path, home, land=True)
    r, s, _log = fly(plan, tmp_path, home, timeout_s=6, speed=2)  # ~45 s of flight at twice real time
    assert r.returncode == errors.EXIT_TIMEOUT, r.stderr
    err = r.stderr.strip()
    assert len(err.splitlines()) == 1 and "--timeout" in err and "Traceback" not in r.stderr
    assert s is None  # no summary for a flight that did not end


@pytest.mark.slow
def test_fly_a_plan_as_qgroundcontrol_writes_it(tmp_path):
    """A plan this project never wrote: QGC's layout and extra fields, 8-decimal coordinates, a speed change,
    a timed loiter and a hold, ending in a land item."""

    def item(seq, cmd, frame, params, **extra):
        return {"AMSLAltAboveTerrain": None, "Altitude": params[6], "AltitudeMode": 1, "autoContinue": True,
                "command": cmd, "doJumpId": seq, "frame": frame, "params": params, "type": "SimpleItem", **extra}

    land_at = (-2.21452917, -80.95139581)
    plan = {
        "fileType": "Plan", "groundStation": "QGroundControl", "version": 1,
        "geoFence": {"circles": [], "polygons": [], "version": 2}, "rallyPoints": {"points": [], "version": 2},
        "mission": {
            "cruiseSpeed": 15, "firmwareType": 12, "globalPlanAltitudeMode": 1, "hoverSpeed": 5, "vehicleType": 2,
            "version": 2, "plannedHomePosition": [-2.2128, -80.9563, 2],
            "items": [
                item(1, 22, 3, [0, 0, 0, None, -2.21280000, -80.95630000, 12]),
                item(2, 178, 2, [1, 6, -1, 0, 0, 0, 0]),
                item(3, 16, 3, [0, 0, 0, None, -2.21339874, -80.95481263, 15]),
                item(4, 19, 3, [10, 0, 0, None, -2.21391337, -80.95338416, 15]),
                item(5, 178, 2, [1, 3.5, -1, 0, 0, 0, 0]),
                item(6, 16, 3, [4, 0, 0, None, -2.21428102, -80.95221874, 12]),
                item(7, 21, 3, [0, 0, 0, None, *land_at, 0]),
            ],
        },
    }
    path = tmp_path / "qgc_written.plan"
    path.write_text(json.dumps(plan, indent=4), encoding="utf-8")
    r, s, log = fly(path, tmp_path, (-2.2128, -80.9563, 2.0), timeout_s=120)
    assert r.returncode == 0, r.stderr + r.stdout[-2000:]
    assert s["items_reached"] == 7 and s["ending"] == "land"
    assert longest_stay_s(log, (-2.21391337, -80.95338416), 0.5) >= 10.0  # the 10 s loiter was flown
    assert longest_stay_s(log, (-2.21428102, -80.95221874), 0.5) >= 4.0  # and the 4 s hold
    lat, lon, _ = truth_final_fix(log)
    assert ground_m(land_at, (lat, lon)) <= LAND_TOLERANCE_M
