"""The paper mission on realistic sensing (sensor models + the onboard EKF): it lands within 1 m of P5, as
GPS-class positioning allows, and the metrics carry the estimation error beside the tracking error."""

from __future__ import annotations

import pytest
from vehicle_fixtures import ROOT

from autopilot.mission.qgc import load_mission
from sitl.compare import fly_one

PAPER = str(ROOT / "missions" / "paper_table1.plan")


@pytest.mark.parametrize("controller, wind", [("pid", "none"), ("pid-mpc", "table4")])
def test_paper_mission_on_realistic_sensing_lands_within_a_metre_of_p5(controller, wind):
    m = fly_one(PAPER, wind, controller, 2, {}, sensors="realistic")["metrics"]
    assert m["landed"] and m["final_position_error_m"] < 1.0
    assert m["sensors"] == "realistic"
    ee = m["estimation_error"]
    for key in ("position_m", "horizontal_m", "attitude_rad"):
        assert 0.0 < ee[key]["mean"] <= ee[key]["max"]
    # the vehicle follows its estimate: its tracking error cannot be far below the estimator's error
    assert m["deviation_m"]["rms_3d"] > 0.5 * ee["position_m"]["mean"]


def test_ideal_sensing_adds_no_estimation_error():
    m = fly_one(PAPER, "none", "pid", 1, {}, sensors="ideal")["metrics"]
    assert "estimation_error" not in m and m["final_position_error_m"] < 0.1
    assert load_mission(PAPER).items  # the plan is part of the tree
