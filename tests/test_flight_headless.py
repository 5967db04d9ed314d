"""Headless flights of the paper's Table I mission (contracts: `sitl fly`)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from autopilot.control.base import Airframe
from autopilot.mission.qgc import load_mission
from sitl.sim import SampleCollector, SimConfig, Simulation, fly_headless, run_metrics

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "missions" / "paper_table1.plan"
METRIC_KEYS = {"mission", "wind", "controller", "seed", "sim_time_s", "wall_time_s", "real_time_factor",
               "deviation_m", "path_deviation_m", "attitude_deviation_rad", "u_mean_abs", "u1_mean_n",
               "rotor_rpm", "segments", "recovery_time_s", "landed", "final_position_error_m", "mpc"}


def fly(controller="pid", wind="none", seed=0, **kw):
    m = load_mission(PAPER)
    sim = Simulation(SimConfig(mission=m, wind=wind, controller=controller, seed=seed, **kw))
    col = SampleCollector()
    sim.sinks.append(col)
    wall = fly_headless(sim)
    return sim, run_metrics(sim, col, wall, PAPER.name)


@pytest.fixture(scope="module")
def calm_pid():
    return fly("pid")


def test_paper_flight_stage_times(calm_pid):
    _, m = calm_pid
    names = [s["name"] for s in m["segments"]]
    assert names == ["takeoff", "cruise", "landing"]
    ends = [s["t_end"] for s in m["segments"]]
    assert ends == pytest.approx([10.0, 40.0, 50.0], abs=0.5)
    assert m["segments"][0]["t_start"] == pytest.approx(0.0, abs=0.02)


def test_paper_flight_lands_on_p5(calm_pid):
    sim, m = calm_pid
    assert m["landed"]
    # P5 = (16, 0, 0) in the paper's local frame
    assert math.dist(sim.quad.pos_m, (16.0, 0.0, 0.0)) < 0.1
    assert m["final_position_error_m"] < 0.1
    assert not sim.autopilot.armed or sim.autopilot.landed


def test_paper_flight_accuracy_and_rotor_range(calm_pid):
    _, m = calm_pid
    paper_mean = (0.025, 0.01, 0.043)
    for got, paper in zip(m["deviation_m"]["mean_abs"], paper_mean, strict=True):
        assert got <= paper
    hover_rpm = Airframe().hover_radps * 60 / (2 * math.pi)
    assert m["rotor_rpm"]["min"] < hover_rpm < m["rotor_rpm"]["max"]
    # the mean collective carries the weight (m g) over a flight that starts and ends at rest
    assert m["u1_mean_n"] == pytest.approx(1.5 * 9.81, rel=0.01)
    assert set(m) == METRIC_KEYS


def test_rk4_flight_also_lands():
    sim, m = fly("pid", integrator="rk4")
    assert m["landed"] and m["final_position_error_m"] < 0.1


def test_same_seed_same_flight_bit_for_bit(calm_pid):
    _, m1 = calm_pid
    _, m2 = fly("pid")
    for k in ("deviation_m", "path_deviation_m", "attitude_deviation_rad", "rotor_rpm", "segments"):
        assert m1[k] == m2[k]


def test_cli_fly_writes_metrics(tmp_path):
    out = tmp_path / "m.json"
    r = subprocess.run([sys.executable, "-m", "sitl.cli", "fly", str(PAPER), "--wind", "none", "--controller",
                        "pid", "--metrics", str(out)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    m = json.loads(out.read_text())
    # realistic sensing (the CLI default) adds the estimator's figures to the contract's keys
    assert set(m) == METRIC_KEYS | {"sensors", "estimation_error"} and m["landed"] and m["controller"] == "pid"
    assert m["sensors"] == "realistic" and set(m["estimation_error"]) >= {"position_m", "attitude_rad"}
    assert "landed" in r.stdout


@pytest.mark.parametrize("args,needle", [
    (["fly", "missing.plan", "--controller", "pid"], "missing.plan: no such file"),
    (["fly", str(PAPER), "--controller", "pid", "--param", "SIM_MASS=-1"], "SIM_MASS"),
    (["fly", str(PAPER), "--controller", "pid", "--param", "NOPE=1"], "unknown parameter"),
    (["fly", str(PAPER), "--controller", "pid", "--wind", "no-such-wind"], "no-such-wind"),
    (["fly", str(PAPER), "--controller", "pid", "--log", f"{PAPER}/x.mcap"], "x.mcap: cannot write"),
])
def test_cli_bad_input_one_line_no_traceback(args, needle):
    r = subprocess.run([sys.executable, "-m", "sitl.cli", *args], capture_output=True, text=True, timeout=60)
    assert r.returncode != 0
    assert "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0], r.stderr


@pytest.mark.slow
def test_pid_mpc_headless_flight_is_deterministic():
    """No wall-time budget in headless runs: the same inputs give the same flight whatever the machine load."""
    _, m1 = fly("pid-mpc", wind="table3", seed=4)
    _, m2 = fly("pid-mpc", wind="table3", seed=4)
    assert m1["landed"]
    assert m1["deviation_m"] == m2["deviation_m"] and m1["attitude_deviation_rad"] == m2["attitude_deviation_rad"]
    assert m1["mpc"]["fallbacks"] == 0


def test_negative_home_value_is_not_taken_for_an_option():
    from sitl.cli import _join_negative_values

    assert _join_negative_values(["run", "--home", "-2.2,-80.9,2", "--speed", "5"]) == \
        ["run", "--home=-2.2,-80.9,2", "--speed", "5"]
    assert _join_negative_values(["run", "--home", "1.0,2.0,3"]) == ["run", "--home=1.0,2.0,3"]
