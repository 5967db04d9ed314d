"""The commander's failsafes on sim time (autopilot/commander.py), headless (the flight loop alone) and linked
(`sitl run` with a pymavlink ground station): the same triggers give PX4's same actions."""

from __future__ import annotations

import math

import pytest
from vehicle_fixtures import PyGcs, mavlink, vehicle_starter

from autopilot.types import SensorReading
from sitl.faults import inject_failure, parse_inject
from sitl.sim import SimConfig, Simulation

M = mavlink
HOLD, RTL, LAND = 50593792, 84148224, 100925440
BATTERY = {"BAT1_CAPACITY": 100.0, "COM_LOW_BAT_ACT": 3, "CTRL_TYPE": 0}


@pytest.fixture
def vehicles(tmp_path):
    yield from vehicle_starter(tmp_path)


def headless(params: dict) -> Simulation:
    sim = Simulation(SimConfig(controller="pid", params=params))
    sim.modes = []
    sim.autopilot.listeners_mode.append(lambda m: sim.modes.append((sim.t_s, m)))
    sim.autopilot.last_reading = sim.sensors.read(sim.quad)
    assert sim.autopilot.arm() == (True, "")
    assert sim.autopilot.takeoff(5.0) == (True, "")
    return sim


def step_until(sim: Simulation, cond, limit_s: float, every=None) -> bool:
    end = sim.t_s + limit_s
    while sim.t_s < end:
        sim.step(50)
        if every is not None:
            every(sim)
        if cond(sim):
            return True
    return False


def test_headless_data_link_loss_returns_after_the_timeout_on_sim_time():
    sim = headless({"NAV_DLL_ACT": 2, "COM_DL_LOSS_T": 5.0, "CTRL_TYPE": 0})
    ap = sim.autopilot
    last = []

    def gcs(s):
        if s.t_s < 8.0:
            ap.gcs_heartbeat()
            last.append(s.t_s)

    assert step_until(sim, lambda s: ap.mode == "RTL", 30.0, gcs)
    t_rtl = next(t for t, m in sim.modes if m == "RTL")
    assert last[-1] + 5.0 <= t_rtl <= last[-1] + 5.0 + 0.06  # COM_DL_LOSS_T x 1 (no speed factor headless)
    assert any(text == "data link lost" and abs(t - t_rtl) < 0.06 for t, _, text in sim.events)
    ap.gcs_heartbeat()
    assert any(text == "data link regained" for _, _, text in sim.events)


def test_headless_battery_critical_returns_and_emergency_lands():
    sim = headless(BATTERY)
    ap = sim.autopilot
    assert step_until(sim, lambda s: not ap.armed, 120.0)
    modes = [m for _, m in sim.modes]
    assert modes[modes.index("RTL"):][:2] == ["RTL", "LAND"], modes
    texts = [text for _, _, text in sim.events]
    for word in ("low", "critical", "emergency"):
        assert any(t.startswith(f"battery {word}") for t in texts), word
    i_crit = next(i for i, t in enumerate(texts) if t.startswith("battery critical"))
    i_rtl = texts.index("mode: RTL")
    assert i_crit < i_rtl
    # the autopilot's own estimate (coulomb counting of the measured current) drove it, not the world's pack
    assert ap.battery.remaining < 0.05 and abs(ap.battery.consumed_mah - sim.battery.consumed_mah) < 1.0
    assert sim.quad.on_ground


def test_position_loss_descends_and_lands():
    sim = headless({"CTRL_TYPE": 0})
    ap = sim.autopilot
    assert step_until(sim, lambda s: ap.mode == "HOLD" and s.t_s > 8.0, 20.0)
    read = sim.sensors.read

    def no_position(q):
        r: SensorReading = read(q)
        r.pos_valid = False
        return r

    sim.sensors.read = no_position
    t0 = sim.t_s
    assert step_until(sim, lambda s: ap.mode == "DESCEND", 3.0)
    assert sim.t_s - t0 >= 1.0  # COM_POS_FS_DELAY
    assert any("no position estimate" in text for _, _, text in sim.events)
    assert step_until(sim, lambda s: not ap.armed, 40.0)
    assert sim.quad.on_ground and max(abs(v) for v in sim.quad.vel_mps) < 0.5


def test_linked_battery_critical_returns_and_emergency_lands(vehicles):
    v = vehicles(*[f"--param={k}={val}" for k, val in BATTERY.items()], speed=10.0)
    gcs = PyGcs(v.port)
    try:
        assert gcs.connect(15.0)
        assert gcs.wait("SYS_STATUS", 5.0, lambda m: m.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK)
        assert gcs.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
        ack = gcs.command_long(M.MAV_CMD_NAV_TAKEOFF, math.nan, 0, 0, math.nan, math.nan, math.nan, 7.0)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        crit = gcs.wait("STATUSTEXT", 30.0, lambda m: m.text.startswith("battery critical"))
        assert crit is not None and crit.severity <= M.MAV_SEVERITY_CRITICAL
        assert gcs.wait("HEARTBEAT", 3.0, lambda m: m.get_srcComponent() == 1 and m.custom_mode == RTL)
        assert gcs.wait("STATUSTEXT", 20.0, lambda m: m.text.startswith("battery emergency")) is not None
        assert gcs.wait("HEARTBEAT", 3.0, lambda m: m.get_srcComponent() == 1 and m.custom_mode == LAND)
        hb = gcs.wait("HEARTBEAT", 30.0, lambda m: m.get_srcComponent() == 1 and not m.base_mode & 128)
        assert hb is not None
        bat = gcs.wait("BATTERY_STATUS", 2.0)
        assert bat.charge_state == M.MAV_BATTERY_CHARGE_STATE_EMERGENCY
    finally:
        gcs.close()


@pytest.mark.parametrize("breaker", [121212, 0])
def test_motor_at_half_thrust_failure_detector_as_px4(breaker):
    """Motor 1 at 50 % thrust in flight: PX4's failure detector trips when roll or pitch stays beyond 60 deg for
    0.3 s; with the flight-termination circuit breaker engaged (PX4's default) it only warns, released it
    terminates (disarms). Either way the event is in the log; without a trip the vehicle flies on."""
    sim = headless({"CTRL_TYPE": 0, "CBRK_FLIGHTTERM": breaker})
    ap = sim.autopilot
    assert step_until(sim, lambda s: ap.mode == "HOLD" and s.t_s > 6.0, 20.0)
    sim.params.set("SYS_FAILURE_EN", 1)
    spec = parse_inject("0:motor1:0.5")  # sitl/faults.py: the world's per-motor thrust factor
    assert inject_failure(sim, spec.unit, spec.ftype, spec.instance, spec.value) == M.MAV_RESULT_ACCEPTED
    tilt = {"over_s": 0.0, "max": 0.0}

    def watch(s):
        r, p, _ = s.quad.euler_rad()
        big = max(abs(r), abs(p))
        tilt["max"] = max(tilt["max"], big)
        tilt["over_s"] = tilt["over_s"] + 0.05 if big > math.radians(60.0) else 0.0
        tilt.setdefault("tripped_truth", False)
        tilt["tripped_truth"] = tilt["tripped_truth"] or tilt["over_s"] >= 0.35

    step_until(sim, lambda s: ap.commander.fd_tripped, 20.0, watch)
    events = [text for _, level, text in sim.events if level == "critical"]
    tripped = any(t.startswith("Critical failure detected") for t in events)
    assert tripped == ap.commander.fd_tripped
    if tilt["tripped_truth"]:
        assert tripped
    if tripped:
        assert ap.armed == (breaker == 121212)  # terminate only with the breaker released
    else:
        assert tilt["max"] < math.radians(60.0) + 0.1 and ap.armed  # flies on with the thrust it has


def test_prearm_refuses_while_the_estimator_is_not_ready():
    sim = Simulation(SimConfig(controller="pid", params={"CTRL_TYPE": 0}))
    ap = sim.autopilot
    r = sim.sensors.read(sim.quad)
    r.estimator_ready = False
    ap.update(0.0, r, 0.002)
    assert ap.arm() == (False, "estimator not ready") and not ap.armed
    r.estimator_ready = True
    ap.update(0.002, r, 0.002)
    assert ap.arm() == (True, "") and ap.armed


def test_motor_at_half_thrust_in_the_paper_cruise_is_logged():
    """`sitl fly missions/paper_table1.plan --inject 22:motor1:0.5`: the fault and the failure detector's
    verdict reach the flight's event stream (the MCAP /events topic), at sim times."""
    from autopilot.mission.qgc import load_mission
    from sitl.sim import SampleCollector, fly_headless

    plan = load_mission("missions/paper_table1.plan")
    sim = Simulation(SimConfig(mission=plan, controller="pid", params={"CTRL_TYPE": 0},
                               faults=[parse_inject("22:motor1:0.5")]))
    col = SampleCollector()
    sim.sinks.append(col)
    fly_headless(sim, max_sim_s=45.0)
    injected = [t for t, _, text in col.events if text.startswith("failure injected: motor1")]
    assert injected and abs(injected[0] - 22.0) < 0.01
    cruise = [s for s in col.samples if s.t_s >= 22.0 and s.stage == "cruise"]
    assert cruise  # the fault hit in the cruise
    fd = [t for t, level, text in col.events if text.startswith("Critical failure detected")]
    run = longest = 0
    for s in col.samples:  # 10 ms apart
        run = run + 1 if max(abs(s.euler_rad[0]), abs(s.euler_rad[1])) > math.radians(61.0) else 0
        longest = max(longest, run)
    if longest >= 35:  # beyond FD_FAIL_R/P for more than FD_FAIL_R_TTRI: PX4's detector trips
        assert fd
    if not fd:
        assert longest < 35
    if fd:
        assert fd[0] > 22.0 and sim.autopilot.armed  # CBRK_FLIGHTTERM engaged (PX4 default): warn only
