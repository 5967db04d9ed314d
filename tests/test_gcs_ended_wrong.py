"""`gcs fly` exits 8 ("ended wrong") when the vehicle is killed in the air before the mission ends: a second
ground station (pymavlink, QGC's kill switch: COMPONENT_ARM_DISARM with param2 = 21196) disarms it mid-flight."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402
from test_gcs_fly import ROOT, _short_plan  # noqa: E402

from gcs_scripts import errors  # noqa: E402
from sitl.testing import vehicle  # noqa: E402


def test_vehicle_killed_in_flight_exits_ended_wrong(tmp_path: Path):
    home = (-2.2100, -80.9610, 2.0)
    plan = _short_plan(tmp_path, home, land=True)
    with vehicle(speed=2, controller="pid", home=home, startup_timeout_s=60, core="python") as v:
        gcs = subprocess.Popen([sys.executable, "-m", "gcs_scripts.cli", "fly", str(plan), "--url", v.mavsdk_url,
                                "--timeout", "120", "-q"], cwd=ROOT, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
        mav = mavutil.mavlink_connection(v.pymavlink_url, source_system=254, source_component=190)
        try:
            airborne = False
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and not airborne:
                m = mav.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=1.0)
                airborne = m is not None and m.relative_alt > 3000  # 3 m up, on the take-off leg
            assert airborne, "the mission did not take off"
            mav.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196, 0, 0, 0, 0, 0)
            out, err = gcs.communicate(timeout=60)
        finally:
            if gcs.poll() is None:
                gcs.kill()
                gcs.wait(timeout=10)
            mav.close()
    assert gcs.returncode == errors.EXIT_ENDED_WRONG, (gcs.returncode, err[-1500:])
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err
