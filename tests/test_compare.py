"""`sitl compare`: both controllers over seeds, the markdown report, Fig. 11, and one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from sitl.cli import main
from sitl.compare import CONTROLLERS, markdown, ratios, summarize

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "missions" / "paper_table1.plan"


@pytest.mark.slow
def test_compare_writes_report_json_and_figure(tmp_path, capsys):
    rc = main(["compare", str(PAPER), "--wind", "table4", "--seeds", "1", "--out", str(tmp_path), "--workers", "2"])
    assert rc == 0
    printed = capsys.readouterr().out
    md = (tmp_path / "compare.md").read_text()
    assert md.strip() == printed.strip()
    for needle in ("deviation mean x / y / z", "deviation max", "deviation RMS", "attitude mean", "mean abs U1",
                   "rotor speed range", "recovery time", "QP solve median / p99", "Median rms_3d ratio"):
        assert needle in md
    data = json.loads((tmp_path / "compare.json").read_text())
    assert set(data) == set(CONTROLLERS)
    assert [m["controller"] for m in data["pid"]] == ["pid"] and [m["controller"] for m in data["pid-mpc"]] == \
        ["pid-mpc"]
    assert data["pid"][0]["mpc"] is None and data["pid-mpc"][0]["mpc"]["solves"] > 0
    assert data["pid"][0]["seed"] == data["pid-mpc"][0]["seed"] == 1
    assert (tmp_path / "fig11_track.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_summary_aggregates_are_consistent():
    def run(seed, rms, mx):
        return {"metrics": {
            "seed": seed, "landed": True, "recovery_time_s": None, "mpc": None,
            "deviation_m": {"mean_abs": [1.0, 2.0, 3.0], "max_abs": mx, "rms": [rms] * 3, "rms_3d": rms},
            "attitude_deviation_rad": {"mean_abs": [0.1, 0.1, 0.1], "max_abs": [0.2, 0.2, 0.2]},
            "u_mean_abs": [14.7, 0.0, 0.0, 0.0], "rotor_rpm": {"min": 6000.0 + seed, "max": 6500.0 + seed}}}

    res = {"pid": [run(1, 2.0, [1, 1, 1]), run(2, 4.0, [3, 1, 1])],
           "pid-mpc": [run(1, 1.0, [1, 2, 1]), run(2, 1.0, [1, 1, 5])]}
    s = summarize(res["pid"])
    assert s["max_abs"] == [3, 1, 1]
    assert abs(s["rms"][0] - (10.0 ** 0.5)) < 1e-12  # RMS of the RMS values: sqrt((4 + 16) / 2)
    assert s["rpm"] == [6001.0, 6502.0]
    assert ratios(res) == [0.5, 0.25]
    assert "**0.375**" in markdown("p.plan", "w", res)


def test_compare_errors_are_one_line():
    def run(*args):
        return subprocess.run([sys.executable, "-m", "sitl.cli", "compare", *args], capture_output=True, text=True,
                              timeout=120, cwd=ROOT)

    r = run("no/such.plan", "--wind", "table3", "--seeds", "1")
    assert r.returncode == 3 and "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert "no/such.plan" in r.stderr
    r = run(str(PAPER), "--wind", "no-such-wind", "--seeds", "1")
    assert r.returncode == 3 and "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = run(str(PAPER), "--seeds", "0")
    assert r.returncode == 2 and "Traceback" not in r.stderr and "--seeds" in r.stderr
