"""Campaign flights in worker processes equal the same flights flown here (a flight is a pure function)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from sitl.campaign import fly_one

PLAN = Path(__file__).resolve().parent.parent / "missions" / "paper_table1.plan"


@pytest.mark.slow
def test_campaign_runs_match_local_flights(tmp_path):
    r = subprocess.run([sys.executable, "-m", "sitl.cli", "campaign", str(PLAN), "--wind", "table3",
                        "--controller", "pid", "--runs", "2", "--workers", "2", "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    data = json.loads((tmp_path / "campaign.json").read_text())
    assert [m["seed"] for m in data["runs"]] == [1, 2]
    assert data["aggregate"]["runs"] == 2
    local = fly_one(str(PLAN), "table3", "pid", 2, {})
    assert data["runs"][1]["deviation_m"] == local["deviation_m"]
    assert data["runs"][0]["deviation_m"] != data["runs"][1]["deviation_m"]


def test_campaign_refuses_bad_plan(tmp_path):
    r = subprocess.run([sys.executable, "-m", "sitl.cli", "campaign", str(tmp_path / "nope.plan"), "--runs", "1",
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert r.returncode != 0 and "Traceback" not in r.stderr and "no such file" in r.stderr
