"""A process stall mid-mission (SIGSTOP for 3 s at --speed 10, then SIGCONT): the vehicle drops the lost wall
time instead of flying 30 s unobserved (sitl/vehicle.py, docs/links.md), says so on STATUSTEXT and stderr, and
the mission (flown by `gcs fly`, MAVSDK) goes on to land on its point."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402
from test_gcs_fly import ROOT, _short_plan  # noqa: E402

from sitl.testing import vehicle  # noqa: E402

STOP_S = 3.0
LAND_TOLERANCE_M = 1.0


@pytest.mark.slow
def test_sigstop_mid_mission_is_reported_and_the_flight_lands_on_its_point(tmp_path: Path):
    home = (-2.2100, -80.9610, 2.0)
    plan = _short_plan(tmp_path, home, land=True)
    summary = tmp_path / "summary.json"
    with vehicle(speed=10, controller="pid", home=home, startup_timeout_s=60, core="python") as v:
        gcs = subprocess.Popen([sys.executable, "-m", "gcs_scripts.cli", "fly", str(plan), "--url", v.mavsdk_url,
                                "--timeout", "120", "-q", "--summary-json", str(summary),
                                "--land-tolerance", str(LAND_TOLERANCE_M)],
                               cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        mav = mavutil.mavlink_connection(v.pymavlink_url, source_system=253, source_component=190)
        texts: list[str] = []
        try:
            airborne = False
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and not airborne:
                m = mav.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=1.0)
                airborne = m is not None and m.relative_alt > 5000  # 5 m up, on the take-off leg
            assert airborne, "the mission did not take off"
            os.kill(v.pid, signal.SIGSTOP)
            try:
                time.sleep(STOP_S)
            finally:
                os.kill(v.pid, signal.SIGCONT)
            end = time.monotonic() + 90
            while time.monotonic() < end and gcs.poll() is None:
                m = mav.recv_match(type="STATUSTEXT", blocking=True, timeout=0.5)
                if m is not None:
                    texts.append(str(m.text))
            out, err = gcs.communicate(timeout=30)
        finally:
            if gcs.poll() is None:
                gcs.kill()
                gcs.wait(timeout=10)
            mav.close()
        vehicle_out = v.output()
    assert gcs.returncode == 0, (gcs.returncode, err[-2000:])
    s = json.loads(summary.read_text())
    assert s["landing_error_m"] is not None and s["landing_error_m"] <= LAND_TOLERANCE_M
    assert any(t.startswith("stall:") for t in texts), texts
    line = next(ln for ln in vehicle_out.splitlines() if "stall:" in ln)
    lost_s = float(line.split("stall:")[1].split("s wall")[0])
    assert lost_s >= STOP_S - 0.1  # the whole stop was seen, and dropped (not flown: the flight stayed whole)
