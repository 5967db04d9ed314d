"""End to end: `sitl fly --log` then `gcs analyze`: the metrics recomputed from the log alone equal the run's."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PLAN = os.path.join(REPO, "missions", "paper_table1.plan")
# wall-clock figures cannot come from sim-time data: the analysis takes them from the run's summary record
WALL_KEYS: set[str] = set()


def _close(a, b, path=""):
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), path
        for k in a:
            if not (path == "" and k in WALL_KEYS):
                _close(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _close(x, y, f"{path}[{i}]")
    elif isinstance(a, float):
        assert math.isclose(a, b, rel_tol=1e-3, abs_tol=1e-9), (path, a, b)
    else:
        assert a == b, (path, a, b)


def _run(args: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", *args], cwd=REPO, capture_output=True, text=True, timeout=300,
                          env={**os.environ, "PYTHONPATH": REPO})


@pytest.mark.slow
@pytest.mark.parametrize("controller,wind", [("pid-mpc", "none"), ("pid", "table4")])
def test_fly_log_analyze_metrics_agree(tmp_path, controller, wind):
    log, run_json, out = tmp_path / "f.mcap", tmp_path / "run.json", tmp_path / "report"
    fly = _run(["sitl.cli", "fly", PLAN, "--controller", controller, "--wind", wind, "--seed", "3",
                "--log", str(log), "--metrics", str(run_json), "--quiet"])
    assert fly.returncode == 0, fly.stderr
    ana = _run(["gcs_scripts.cli", "analyze", str(log), "--out", str(out)])
    assert ana.returncode == 0, ana.stderr
    run = json.loads(run_json.read_text())
    got = json.loads((out / "metrics.json").read_text())
    _close(run, got)
    assert (out / "fig09_position_deviation.png").is_file() and (out / "index.md").is_file()
    assert (out / "estimate_vs_truth.png").is_file()  # realistic sensing, the CLI default
