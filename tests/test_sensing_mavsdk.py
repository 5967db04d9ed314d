"""GPS off in the cruise through MAVSDK's Failure plugin on `sitl run`, against the same fault given headless.

The linked vehicle (realistic sensing, the paper mission, PID) gets MAV_CMD_INJECT_FAILURE from MAVSDK 20.9 s of
sim time after the mission started (where headless `sitl fly --inject 22:gps:off`, whose mission starts at
1.1 s, has it: in the cruise). The estimator must report the loss (STATUSTEXT), GPS_RAW_INT must lose its
fix, the commander must descend and land. Then a headless flight of the same plan, seed and fault, armed,
started and injected at the sim times the linked vehicle's log shows, must tell the same story: the same
events in the same order, each within two control periods of the linked one's (the commander runs on sim
time, so the link changes nothing but the log).
"""

from __future__ import annotations

import asyncio
import contextlib

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.failure import FailureAsync, FailureError, FailureType, FailureUnit
from mavsdk.asyncio.plugins.mission import MissionAsync
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import FixType, TelemetryAsync
from vehicle_fixtures import ROOT, vehicle_starter

from autopilot.mission.qgc import load_mission
from gcs_scripts.mcap_read import read_log
from sitl.faults import TYPES, UNITS, FaultSpec
from sitl.sim import SimConfig, Simulation

PLAN = ROOT / "missions" / "paper_table1.plan"
MARKS = ("failure injected: gps off", "EKF2: GPS data stopped", "EKF2: horizontal position estimate invalid",
         "EKF2: velocity estimate invalid", "no position estimate: descending", "mode: DESCEND", "landed",
         "disarmed")
AFTER_MISSION_S = 20.9  # headless --inject 22:gps:off: the mission starts at 1.1 s (estimator alignment)


@pytest.fixture
def vehicles(tmp_path):
    yield from vehicle_starter(tmp_path)


async def _first(gen, cond):
    async for v in gen:
        if cond(v):
            return v
    return None


def _marks(events: list[tuple[float, str]]) -> list[float]:
    out = []
    for mark in MARKS:
        times = [t for t, text in events if text.startswith(mark)]
        assert times, f"no event {mark!r} in {[e[1] for e in events]}"
        out.append(times[0])
    return out


def test_gps_off_via_mavsdk_failure_plugin_matches_the_headless_injection(vehicles):
    v = vehicles("--mission", str(PLAN), "--param", "CTRL_TYPE=0", speed=10.0)
    texts: list[str] = []

    async def body():
        cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(cfg) as m:
            await m.add_any_connection(v.mavsdk_url)
            system = await m.first_autopilot(timeout_s=15.0)
            assert system is not None
            tel, action = TelemetryAsync(system), ActionAsync(system)
            mission, param = MissionAsync(system), ParamAsync(system)
            await asyncio.wait_for(_first(tel.subscribe_health_all_ok(), lambda ok: ok), 20.0)

            async def collect():
                async for st in tel.subscribe_status_text():
                    texts.append(st.text)

            collector = asyncio.ensure_future(collect())
            await param.set_param_int("SYS_FAILURE_EN", 1)
            failure = FailureAsync(system)
            await action.arm()
            await mission.start_mission()
            await tel.set_rate_imu(20.0)  # HIGHRES_IMU is streamed on request
            t0 = (await asyncio.wait_for(_first(tel.subscribe_imu(), lambda i: True), 5.0)).timestamp_us
            # HIGHRES_IMU carries the vehicle's sim time: inject once it is AFTER_MISSION_S past the start
            await asyncio.wait_for(_first(tel.subscribe_imu(), lambda i: i.timestamp_us >= t0 + AFTER_MISSION_S * 1e6),
                                   30.0)
            try:
                await failure.inject(FailureUnit.SENSOR_GPS, FailureType.OFF, 0)
            except FailureError as exc:  # MAVSDK may read SYS_FAILURE_EN before our set reached its cache
                if "DISABLED" not in str(exc).upper():
                    raise
                await asyncio.sleep(0.2)
                await FailureAsync(system).inject(FailureUnit.SENSOR_GPS, FailureType.OFF, 0)
            info = await asyncio.wait_for(_first(tel.subscribe_gps_info(), lambda g: g.fix_type == FixType.NO_FIX),
                                          10.0)
            assert info.num_satellites == 0
            await asyncio.wait_for(_first(tel.subscribe_armed(), lambda a: not a), 60.0)
            collector.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await collector

    asyncio.run(asyncio.wait_for(body(), 120.0))
    assert any("GPS data stopped" in t for t in texts), texts
    assert any("no position estimate: descending" in t for t in texts), texts
    assert v.stop() == 0
    log = read_log(str(v.log_path), topics={"/events"})
    origin = _marks_origin(log)
    events = [(m.log_time_ns * 1e-9 - origin, m.data.message) for m in log.messages("/events")]
    linked = _marks([e for e in events if e[0] >= next(t for t, text in events if text == "armed")])

    # the same plan, seed and fault headless, armed, started and injected at the linked vehicle's sim times,
    # each on the physics step the log's time rounds to: the log's float seconds land up to ~1e-6 s off it, and
    # a time a hair past a step armed, started or injected the headless flight one step later than the linked one
    def on_step(t: float) -> float:
        return round(t / SimConfig.dt_s) * SimConfig.dt_s

    t_arm = on_step(next(t for t, text in events if text == "armed"))
    t_mission = on_step(next(t for t, text in events if text == "mode: MISSION" and t >= t_arm - 1e-3))
    t_fault = on_step(linked[0])
    sim = Simulation(SimConfig(mission=load_mission(str(PLAN)), controller="pid", sensors="realistic",
                               params={"CTRL_TYPE": 0}, faults=[FaultSpec(t_fault, UNITS["gps"], TYPES["off"])]))
    _step_to(sim, t_arm)
    assert sim.autopilot.arm() == (True, "")
    _step_to(sim, t_mission)
    assert sim.autopilot.set_mode("MISSION") == (True, "")
    while sim.autopilot.armed and sim.t_s < t_mission + 120.0:
        sim.step(100)
    headless = _marks([(t, text) for t, _, text in sim.events if t >= t_arm])
    period = 1.0 / sim.params["CTRL_RATE_HZ"]
    pairs = zip(MARKS, linked, headless, strict=True)
    print("linked t, headless - linked (s):", [(mark, round(a, 4), round(b - a, 4)) for mark, a, b in pairs])
    for mark, a, b in zip(MARKS, linked, headless, strict=True):  # the same events, in the same order, at once
        assert abs(a - b) <= 2 * period + 1e-6, (mark, a, b)
    assert linked == sorted(linked) and headless == sorted(headless)


def _step_to(sim: Simulation, t_s: float) -> None:
    """Step the headless flight one physics step at a time up to sim time t_s (as the linked chunks did)."""
    while sim.t_s < t_s - 1e-9:
        sim.step(1)


def _marks_origin(log) -> float:
    """The log's t = 0 (its first sample is taken at sim time 0)."""
    from gcs_scripts.mcap_read import read_log as _read

    full = _read(log.path, topics={"/truth/state"})
    first = full.messages("/truth/state")[0]
    return first.log_time_ns * 1e-9 - first.data["t_s"]
