"""The commander's failsafes on sim time (autopilot/commander.py), headless (the flight loop alone) and linked
(`sitl run` with a pymavlink ground station): the same triggers give PX4's same actions."""

from __future__ import annotations

import math

import pytest
from vehicle_fixtures import PyGcs, mavlink, vehicle_starter

from autopilot.types import SensorReading
from sitl.faults import parse_inject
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


def _arm_and_take_off(gcs: PyGcs, alt_m: float) -> None:
    """Connect, wait for the pre-arm checks, arm and take off to alt_m: each step must be ACCEPTED."""
    assert gcs.connect(15.0)
    assert gcs.wait("SYS_STATUS", 5.0, lambda m: m.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK)
    assert gcs.command_long(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    ack = gcs.command_long(M.MAV_CMD_NAV_TAKEOFF, math.nan, 0, 0, math.nan, math.nan, math.nan, alt_m)
    assert ack.result == M.MAV_RESULT_ACCEPTED


def test_linked_battery_critical_returns_and_emergency_lands(vehicles):
    v = vehicles(*[f"--param={k}={val}" for k, val in BATTERY.items()], speed=10.0)
    gcs = PyGcs(v.port)
    try:
        _arm_and_take_off(gcs, 7.0)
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


def test_headless_battery_off_reads_empty_and_lands_at_the_emergency_level():
    """`--inject 8:battery:off` (PX4's battery_simulator: the pack is forced empty): the world's pack now reads
    an empty pack's voltage; the flight software sees only that voltage and the current, its estimate falls to
    BAT_EMERGEN_THR through PX4's voltage/coulomb fusion, and COM_LOW_BAT_ACT 3 lands. The pack itself still
    holds its charge: the action came from what the flight software measured."""
    sim = Simulation(SimConfig(controller="pid", params={"COM_LOW_BAT_ACT": 3, "CTRL_TYPE": 0},
                               faults=[parse_inject("8:battery:off")]))
    modes: list[tuple[float, str]] = []
    ap = sim.autopilot
    ap.listeners_mode.append(lambda m: modes.append((sim.t_s, m)))
    ap.last_reading = sim.sensors.read(sim.quad)
    assert ap.arm() == (True, "") and ap.takeoff(5.0) == (True, "")
    assert step_until(sim, lambda s: not ap.armed, 60.0)
    ev = [(t, text) for t, _, text in sim.events]
    t_inj = next(t for t, text in ev if text == "failure injected: battery off")
    t_em = next(t for t, text in ev if text.startswith("battery emergency"))
    assert 8.0 <= t_inj < 8.01 and t_em > t_inj
    assert [m for t, m in modes if t >= t_em][:1] == ["LAND"]
    assert ap.battery.charge_state == 4 and sim.quad.on_ground
    assert sim.battery.remaining > 0.5  # the world's pack: the fault is in what it reads, not in its charge


def test_linked_battery_off_injected_over_mavlink_lands(vehicles):
    """The same fault through MAV_CMD_INJECT_FAILURE (FAILURE_UNIT_SYSTEM_BATTERY, FAILURE_TYPE_OFF) on
    `sitl run`: ACCEPTED, then STATUSTEXT "battery emergency", LAND, and the vehicle disarms on the ground."""
    v = vehicles("--param=COM_LOW_BAT_ACT=3", "--param=SYS_FAILURE_EN=1", "--param=CTRL_TYPE=0", speed=10.0)
    gcs = PyGcs(v.port)
    try:
        _arm_and_take_off(gcs, 5.0)
        assert gcs.wait("HEARTBEAT", 30.0, lambda m: m.get_srcComponent() == 1 and m.custom_mode == HOLD)
        ack = gcs.command_long(M.MAV_CMD_INJECT_FAILURE, M.FAILURE_UNIT_SYSTEM_BATTERY, M.FAILURE_TYPE_OFF, 0)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        em = gcs.wait("STATUSTEXT", 20.0, lambda m: m.text.startswith("battery emergency"))
        assert em is not None and em.severity <= M.MAV_SEVERITY_CRITICAL
        assert gcs.wait("HEARTBEAT", 3.0, lambda m: m.get_srcComponent() == 1 and m.custom_mode == LAND)
        assert gcs.wait("HEARTBEAT", 40.0, lambda m: m.get_srcComponent() == 1 and not m.base_mode & 128)
        bat = gcs.wait("BATTERY_STATUS", 2.0)
        assert bat.charge_state == M.MAV_BATTERY_CHARGE_STATE_EMERGENCY
    finally:
        gcs.close()


@pytest.mark.parametrize("breaker", [121212, 0])
def test_failure_detector_trips_on_roll_beyond_its_limit_for_its_time_as_px4(breaker):
    """PX4's failure detector: roll beyond FD_FAIL_R for FD_FAIL_R_TTRI (a hysteresis: a shorter excursion does
    not count). The commander of a hovering vehicle is given attitude estimates with 70 deg of roll, first for
    0.2 s, then for good: only the second trips it, FD_FAIL_R_TTRI after it began. With the flight-termination
    circuit breaker engaged (PX4's default 121212) it only warns; released, it terminates (disarms)."""
    import dataclasses

    sim = headless({"CTRL_TYPE": 0, "CBRK_FLIGHTTERM": breaker})
    ap = sim.autopilot
    assert step_until(sim, lambda s: ap.mode == "HOLD" and s.t_s > 6.0, 20.0)
    level = ap.last_reading
    rolled = dataclasses.replace(level, euler_rad=(math.radians(70.0), *level.euler_rad[1:]))
    dt, t = 0.002, sim.t_s
    for k in range(500):  # 0.2 s rolled, 0.8 s level
        t += dt
        ap.commander.step(t, rolled if k < 100 else level)
    assert not ap.commander.fd_tripped
    t0 = t
    while not ap.commander.fd_tripped and t < t0 + 2.0:
        t += dt
        ap.commander.step(t, rolled)
    trip = [tt for tt, _, text in sim.events if text.startswith("Critical failure detected")]
    ttri = sim.params["FD_FAIL_R_TTRI"]
    assert len(trip) == 1 and t0 + ttri <= t <= t0 + ttri + 2 * dt
    assert ap.armed == (breaker == 121212)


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


@pytest.mark.parametrize("wind", ["table4"])
def test_motor_at_half_thrust_in_the_paper_cruise_flies_on_and_lands(wind):
    """`sitl fly missions/paper_table1.plan --inject 22:motor1:0.5` (realistic sensing, Table IV wind): one
    rotor at half thrust still gives 1.3 times its share of the hover thrust (k_f w_max^2 / 2 against m g / 4),
    so the attitude integrators can learn the missing roll, pitch and yaw torque and the mixer can give it
    (PX4 flies on in the same way). The vehicle stays upright (roll and pitch never beyond the failure
    detector's limits, which therefore never trip), finishes the mission and lands; the fault is in the
    flight's event log (the MCAP /events topic) at its sim time."""
    from autopilot.mission.qgc import load_mission
    from sitl.sim import SampleCollector, fly_headless

    plan = load_mission("missions/paper_table1.plan")
    sim = Simulation(SimConfig(mission=plan, controller="pid", wind=wind, sensors="realistic", seed=1,
                               params={"CTRL_TYPE": 0}, faults=[parse_inject("22:motor1:0.5")]))
    col = SampleCollector()
    sim.sinks.append(col)
    fly_headless(sim)
    injected = [t for t, _, text in col.events if text.startswith("failure injected: motor1")]
    assert injected and abs(injected[0] - 22.0) < 0.01
    assert any(s.t_s >= 22.0 and s.stage == "cruise" for s in col.samples)  # it hit in the cruise
    after = [s for s in col.samples if s.t_s >= 22.0]
    p = sim.params
    assert max(abs(s.euler_rad[0]) for s in after) < math.radians(p["FD_FAIL_R"])
    assert max(abs(s.euler_rad[1]) for s in after) < math.radians(p["FD_FAIL_P"])
    assert not sim.autopilot.commander.fd_tripped
    assert not any(text.startswith("Critical failure detected") for _, _, text in col.events)
    assert sim.touchdown_t is not None and sim.quad.on_ground and sim.autopilot.landed  # the landing leg
    last = next(i for i in reversed(plan.items) if i.x != 0.0)  # P5
    ex, ey = sim.autopilot.frame.horizontal_enu(last.x, last.y)
    assert math.hypot(sim.quad.pos_m[0] - ex, sim.quad.pos_m[1] - ey) < 1.0  # GPS-class landing (issue 10)
