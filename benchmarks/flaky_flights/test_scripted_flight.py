"""One scripted MAVSDK mission through the `sitl_vehicle` fixture, repeated FLAKY_N times (benchmarks/flakiness.py).

Each flight: a fresh vehicle (`sitl run` at --speed 10, the fixture), `gcs fly` (the project's MAVSDK
script: upload, wait healthy, arm, start, watch, land, disarm) on a short coastal mission with a land item;
it passes only if gcs fly exits 0, i.e. the mission ran to the end and the vehicle came down within 1.5 m of
the land point and disarmed.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import pymap3d
import pytest

from autopilot.mission.model import FRAME_GLOBAL_RELATIVE_ALT, NAV_LAND, NAV_TAKEOFF, NAV_WAYPOINT, Mission, MissionItem
from autopilot.mission.qgc import save_plan

ROOT = Path(__file__).resolve().parents[2]
HOME = (-2.2108, -80.9594, 2.0)  # Salinas
N = int(os.environ.get("FLAKY_N", "10"))
LAND_TOLERANCE_M = 1.5


def plan(path: Path, k: int) -> Path:
    lat0, lon0, _ = HOME

    def at(e, n):
        la, lo, _ = pymap3d.enu2geodetic(e, n, 0.0, lat0, lon0, 0.0)
        return round(float(la), 7), round(float(lo), 7)

    r = 30.0 + (k % 5) * 5.0  # a few shapes
    R = FRAME_GLOBAL_RELATIVE_ALT
    items = [MissionItem(NAV_TAKEOFF, R, 0, 0, 0, math.nan, lat0, lon0, 10.0),
             MissionItem(NAV_WAYPOINT, R, 0, 0, 0, math.nan, *at(r, 0), 10.0),
             MissionItem(NAV_WAYPOINT, R, 0, 0, 0, math.nan, *at(r, r), 12.0),
             MissionItem(NAV_LAND, R, 0, 0, 0, math.nan, *at(0, r), 0.0)]
    save_plan(Mission(items, home=HOME), path)
    return path


@pytest.fixture
def sitl_vehicle_options(request):
    k = request.node.callspec.params["k"]
    return {"speed": 10, "controller": "pid", "home": HOME, "seed": k, "startup_timeout_s": 60}


@pytest.mark.parametrize("k", range(N))
def test_scripted_flight(sitl_vehicle, tmp_path, k):
    p = plan(tmp_path / "flight.plan", k)
    r = subprocess.run([sys.executable, "-m", "gcs_scripts.cli", "fly", str(p), "--url", sitl_vehicle.mavsdk_url,
                        "--timeout", "150", "-q", "--land-tolerance", str(LAND_TOLERANCE_M)],
                       capture_output=True, text=True, timeout=240, cwd=ROOT)
    if r.returncode != 0:  # the whole story in the report (benchmarks/flakiness.py keeps it)
        print(f"--- gcs fly exit {r.returncode}\n--- its stdout\n{r.stdout}\n--- its stderr\n{r.stderr}\n"
              f"--- the vehicle's output\n{sitl_vehicle.output()}")
    assert r.returncode == 0, (r.returncode, r.stderr[-1500:], sitl_vehicle.output()[-1500:])
