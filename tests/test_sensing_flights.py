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


def test_gps_off_in_the_cruise_descends_on_baro_height_and_touches_down_at_the_crawl():
    """`sitl fly missions/paper_table1.plan --inject 22:gps:off --wind table4`: the EKF reports the loss, then
    the invalid position after EKF2_NOAID_TOUT; the commander descends COM_POS_FS_DELAY later (PX4's Descend)
    and the land detector lands it with no position at all. The descent's last phase crawls at MPC_LAND_CRWL
    on the baro height, so the vehicle touches the ground slower than a normal landing's final creep
    (0.5 x MPC_LAND_SPEED), and far slower than Descend at MPC_LAND_SPEED all the way would."""
    from sitl.faults import parse_inject
    from sitl.sim import SampleCollector, SimConfig, Simulation, fly_headless

    sim = Simulation(SimConfig(mission=load_mission(PAPER), controller="pid", wind="table4", seed=1,
                               sensors="realistic", params={"CTRL_TYPE": 0}, faults=[parse_inject("22:gps:off")]))
    col = SampleCollector()
    sim.sinks.append(col)
    fly_headless(sim)
    ev = [(t, text) for t, _, text in col.events]

    def first(prefix: str) -> float:
        return next(t for t, text in ev if text.startswith(prefix))

    p = sim.params
    t_inj, t_bad = first("failure injected: gps off"), first("EKF2: horizontal position estimate invalid")
    assert abs(t_inj - 22.0) < 0.003 and t_inj < first("EKF2: GPS data stopped") < t_bad
    t_desc = first("mode: DESCEND")
    assert first("no position estimate: descending") == t_desc
    assert p["COM_POS_FS_DELAY"] <= t_desc - t_bad <= p["COM_POS_FS_DELAY"] + 0.005
    assert first("landed") > t_desc and sim.quad.on_ground and sim.autopilot.landed
    reading = sim.autopilot.last_reading
    assert not reading.pos_valid  # landed and detected with no position estimate
    contact = next(i for i, s in enumerate(col.samples) if s.t_s > t_desc and s.pos_m[2] <= 1e-9)  # first contact
    sink = -min(s.vel_mps[2] for s in col.samples[contact - 10:contact])  # the last 0.1 s before contact
    assert sink < 0.5 * p["MPC_LAND_SPEED"]
