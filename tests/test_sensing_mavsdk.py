"""GPS off in the cruise through MAVSDK's Failure plugin on `sitl run`, against the same fault given headless.

The linked vehicle (realistic sensing, the paper mission) gets MAV_CMD_INJECT_FAILURE from MAVSDK once the
mission is in its cruise legs; the estimator must report the loss (STATUSTEXT), GPS_RAW_INT must lose its fix,
and the log's events must show the same sequence, with the same delays after the injection, as a headless
flight given `--inject` at that sim time.
"""

from __future__ import annotations

import asyncio
import contextlib

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.failure import FailureAsync, FailureError, FailureType, FailureUnit
from mavsdk.asyncio.plugins.mission import MissionAsync
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import FixType, TelemetryAsync
from vehicle_fixtures import ROOT, vehicle_starter

from autopilot.mission.qgc import load_mission
from gcs_scripts.mcap_read import read_log
from sitl.faults import TYPES, UNITS, FaultSpec
from sitl.sim import SimConfig, Simulation, fly_headless

PLAN = ROOT / "missions" / "paper_table1.plan"
MARKS = ("failure injected: gps off", "EKF2: GPS data stopped", "EKF2: horizontal position estimate invalid")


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
    v = vehicles("--mission", str(PLAN), speed=8.0)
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
            # plan items 4-6 are the cruise waypoints: item 5 is current on the second cruise leg (~21-31 s)
            raw = MissionRawAsync(system)
            await asyncio.wait_for(_first(raw.subscribe_mission_progress(), lambda p: p.current >= 5), 30.0)
            try:
                await failure.inject(FailureUnit.SENSOR_GPS, FailureType.OFF, 0)
            except FailureError as exc:  # MAVSDK may read SYS_FAILURE_EN before our set reached its cache
                if "DISABLED" not in str(exc).upper():
                    raise
                await asyncio.sleep(0.5)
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
    assert any("horizontal position estimate invalid" in t for t in texts), texts
    assert v.stop() == 0
    log = read_log(str(v.log_path), topics={"/events"})
    events = [(m.log_time_ns * 1e-9, m.data.message) for m in log.messages("/events")]
    linked = _marks(events)

    # the same fault headless, at the sim time the linked vehicle applied it
    t_inj = linked[0] - _marks_origin(log)
    sim = Simulation(SimConfig(mission=load_mission(str(PLAN)), controller="pid", sensors="realistic",
                               params={"CTRL_TYPE": 0},
                               faults=[FaultSpec(t_inj, UNITS["gps"], TYPES["off"])]))
    fly_headless(sim)
    headless = _marks([(t, text) for t, _, text in sim.events])
    assert headless[0] == pytest.approx(t_inj, abs=0.003)  # applied at the first control step after t
    for a in (1, 2):  # the estimator's reactions come the same time after the fault
        assert linked[a] - linked[0] == pytest.approx(headless[a] - headless[0], abs=0.15)


def _marks_origin(log) -> float:
    """The log's t = 0 (its first sample is taken at sim time 0)."""
    from gcs_scripts.mcap_read import read_log as _read

    full = _read(log.path, topics={"/truth/state"})
    first = full.messages("/truth/state")[0]
    return first.log_time_ns * 1e-9 - first.data["t_s"]
