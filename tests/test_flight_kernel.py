"""The compiled flight core (sitl/dynamics/flight_kernel.py, autopilot/control/compiled.py) against the readable
reference: the kernels keep the reference's arithmetic in its order, so the tolerance is zero (bit for bit):
the mixer, the PID cascade and the guidance sample call for call, the wind series sample for sample, and whole
headless pid flights (Table III wind seeds 2 and 5, Table IV seed 1) sample for sample with the same events; the
hover rotor speed that k_f gives; whole pid-mpc flights (compiled upper level) through the kernel's stretches
between solves equal to the per-period loop; and the configurations the kernels do not cover keep the
per-period loop."""

from __future__ import annotations

import math
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from autopilot.control import compiled as C
from autopilot.control.base import Airframe
from autopilot.control.mixer import mix
from autopilot.control.pid import PidCascade
from autopilot.guidance.segments import Hold, Segment
from autopilot.mission.model import NAV_LAND, NAV_LOITER_TIME, NAV_TAKEOFF, Mission, MissionItem
from autopilot.mission.qgc import load_mission
from autopilot.params import ParamStore
from autopilot.types import RefSample, SensorReading
from sitl.dynamics.flight_kernel import FlightKernel
from sitl.dynamics.period import step_periods
from sitl.dynamics.quadrotor import quat_to_euler
from sitl.faults import parse_inject
from sitl.sim import (
    DEFAULT_HOME,
    SampleCollector,
    SimConfig,
    Simulation,
    fly_headless,
    load_wind_model,
    run_metrics,
)

ROOT = Path(__file__).resolve().parent.parent


def test_mixer_equals_the_reference_inside_and_beyond_saturation():
    af = Airframe()
    pp = C.pack_pid(PidCascade(ParamStore(), af))
    rng = np.random.default_rng(3)
    f, out = np.zeros(4), np.zeros(14)
    hover = af.mass_kg * af.g_mps2
    saturated = 0
    for scale in (0.01, 0.1, 1.0, 5.0):  # from inside the range to far beyond it on every axis
        for _ in range(500):
            u = (hover * (0.2 + 2.5 * rng.random()), *(scale * rng.standard_normal(3)))
            w, u_out = mix(*u, af)
            C.mix(pp, *u, f, out)
            assert tuple(out[:4]) == w and tuple(out[4:8]) == u_out
            saturated += max(w) >= af.w_max_radps or min(w) <= af.w_min_radps
    assert saturated > 100  # the desaturation paths ran


def _reading(rng, on_ground=False) -> SensorReading:
    q = rng.standard_normal(4) * (0.1, 0.1, 0.1, 1.0) + (1.0, 0.0, 0.0, 0.0)
    q = tuple(float(v) for v in q / np.linalg.norm(q))
    v3 = lambda s: tuple(float(x) for x in s * rng.standard_normal(3))  # noqa: E731
    return SensorReading(0.0, v3(5.0), v3(2.0), q, quat_to_euler(q), v3(1.0), v3(1.0), on_ground)


def test_pid_cascade_equals_the_reference_call_for_call():
    """Random readings and references, integrators and saturation flags carried from call to call."""
    params = ParamStore()
    ref_ctrl, fast = PidCascade(params), PidCascade(params)
    pp = C.pack_pid(fast)
    ps = C.pid_state(fast)
    rng = np.random.default_rng(7)
    f, out, rd, rf = np.zeros(4), np.zeros(14), np.zeros(16), np.zeros(11)
    for i in range(3000):
        s = _reading(rng, on_ground=i % 97 == 0)
        v3 = lambda sd: tuple(float(x) for x in sd * rng.standard_normal(3))  # noqa: E731
        r = RefSample(v3(5.0), v3(1.0), v3(3.0), float(rng.uniform(-4, 4)), float(rng.standard_normal()))
        o = ref_ctrl.update(s, r, 0.002, s.on_ground)
        rd[:] = (*s.pos_m, *s.vel_mps, *s.quat, *s.euler_rad, *s.omega_radps)
        rf[:] = (*r.pos_m, *r.vel_mps, *r.acc_mps2, r.yaw_rad, r.yaw_rate_radps)
        C.pid_update(pp, ps, rd, rf, 0.002, s.on_ground, f, out)
        assert tuple(out[:4]) == o.rotor_cmd_radps and tuple(out[4:8]) == o.u
        assert tuple(out[8:11]) == o.att_sp_rad and tuple(out[11:14]) == o.internals["a_cmd"]
        C.set_pid_state(fast, ps)
        assert (fast.ix, fast.iy, fast.iz, fast.iroll, fast.ipitch, fast.iyaw, fast.sat) == \
               (ref_ctrl.ix, ref_ctrl.iy, ref_ctrl.iz, ref_ctrl.iroll, ref_ctrl.ipitch, ref_ctrl.iyaw, ref_ctrl.sat)
    assert any(any(a) for a in ref_ctrl.sat) or ref_ctrl.iroll != 0.0


def test_guidance_sample_equals_the_reference():
    seg = Segment(3.0, 7.3, (0.0, 1.0, 5.0), (20.0, -4.0, 9.0), (0.5, 0.1, 0.0), (2.0, -1.0, 0.3),
                  yaw0=0.2, yaw_rate=math.radians(30.0))
    hold = Hold(10.0, (1.0, 2.0, 3.0), 0.7, 4.0)
    ref = np.zeros(11)
    for el in (seg, hold):
        v = C.pack_element(el)
        for t in np.linspace(0.0, 14.0, 2801):
            C.element_sample(v, float(t), 2.0, ref)
            r = el.sample(float(t))
            assert tuple(ref) == (*r.pos_m, *r.vel_mps, *r.acc_mps2, r.yaw_rad, r.yaw_rate_radps)


@pytest.mark.parametrize("spec", ["table3", "table4", "gust-1cos"])
def test_wind_series_equals_the_per_call_wind(spec):
    wind = load_wind_model(spec, 4)
    assert wind.position_free
    t = np.arange(0, 60000, 3) * 0.001
    for stage, leg in (("takeoff", 1), ("cruise", 2), ("cruise", 3), ("cruise", 4), ("landing", 5)):
        ref = RefSample((0.0, 0.0, 0.0), stage=stage, leg=leg, stage_t0_s=3.0, stage_duration_s=17.0, leg_t0_s=5.0,
                        leg_duration_s=9.0)
        series = wind.series_mps(t, ref)
        assert all(tuple(series[i]) == wind.velocity_mps(k * 0.003, (0.0, 0.0, 0.0), ref)
                   for i, k in enumerate(range(len(t))))


def test_wind_over_steps_equals_the_series_over_their_times(tmp_path):
    """Scenario.series_steps_mps (one compiled pass per random sinusoid) against series_mps on
    np.arange(k0, k0 + n) * dt: the same numbers, also where a window opens inside the block (a leg starting
    there, a start_s / end_s window), and the same state after (the next calls agree too)."""
    path = tmp_path / "timed.toml"
    path.write_text('[[component]]\nmodel = "random-sinusoid"\nrange_mps = [[0, 2], [0, 1], [-1, 1]]\n'
                    'start_s = 4.25\nend_s = 9.5\n[[component]]\nmodel = "random-sinusoid"\n'
                    'range_mps = [[0, 1], [0, 1], [0, 0]]\n')
    for spec in ("table3", "table4", str(path)):
        a, b = load_wind_model(spec, 7), load_wind_model(spec, 7)
        for stage, leg, k0, n in (("takeoff", 1, 0, 9000), ("cruise", 2, 3000, 20000), ("cruise", 2, 23000, 4000),
                                  ("cruise", 3, 1000, 6), ("landing", 5, 40000, 15000), ("ground", 0, 0, 2000)):
            ref = RefSample((0.0, 0.0, 0.0), stage=stage, leg=leg, stage_t0_s=3.0, stage_duration_s=17.0,
                            leg_t0_s=5.0, leg_duration_s=9.0)
            assert np.array_equal(a.series_steps_mps(k0, n, 0.001, ref),
                                  b.series_mps(np.arange(k0, k0 + n) * 0.001, ref))


def _flight(core: str, wind: str, seed: int, **cfg):
    sim = Simulation(SimConfig(mission=load_mission(ROOT / "missions" / "paper_table1.plan"), core=core,
                               wind=wind, controller="pid", seed=seed, **cfg))
    col = SampleCollector()
    sim.sinks.append(col)
    fly_headless(sim)
    return sim, col


@pytest.mark.slow
@pytest.mark.parametrize(("wind", "seed"), [("table3", 2), ("table4", 1)])
def test_whole_pid_flight_equals_the_reference_bit_for_bit(wind, seed):
    """(tests/test_compiled_core.py flies a third seed, Table III seed 5, through the same path.)"""
    (sa, ca), (sb, cb) = _flight("python", wind, seed), _flight("numba", wind, seed)
    ma, mb = (run_metrics(sim, col, 0.0, "paper") for sim, col in ((sa, ca), (sb, cb)))  # blocks, then objects
    xa, xb = ca.series(), cb.series()  # objects only; blocks and the objects of the uncovered steps
    for f in fields(xa):
        a, b = getattr(xa, f.name), getattr(xb, f.name)
        assert a == b if f.name == "stage" else (a.dtype == b.dtype and np.array_equal(a, b)), f.name
    fk = sb.flight_kernel
    assert isinstance(fk, FlightKernel) and sa._period_step is None
    assert fk.steps > 0.99 * sb.step_index  # nearly all of the flight ran in compiled stretches
    assert sa.autopilot.landed and sb.autopilot.landed
    assert len(ca.samples) == len(cb.samples) > 4000
    names = [f.name for f in fields(ca.samples[0])]
    for x, y in zip(ca.samples, cb.samples, strict=True):
        assert [getattr(x, n) for n in names] == [getattr(y, n) for n in names]
    assert (sa.touchdown_t, sa.t_s, sa.events) == (sb.touchdown_t, sb.t_s, sb.events)
    assert sa.battery.state() == sb.battery.state() and sa.autopilot.battery.state() == sb.autopilot.battery.state()
    assert ma == mb  # the metrics from the compiled core's sample blocks are the reference's


def test_compiled_hover_rotor_speed_is_the_one_k_f_gives():
    """Take off to 5 m and hold in still air: the rotors settle at sqrt(m g / (4 k_f)) (eq. 1-2)."""
    items = [MissionItem(NAV_TAKEOFF, z=5.0, x=DEFAULT_HOME[0], y=DEFAULT_HOME[1]),
             MissionItem(NAV_LOITER_TIME, param1=60.0, x=DEFAULT_HOME[0], y=DEFAULT_HOME[1], z=5.0),
             MissionItem(NAV_LAND, x=DEFAULT_HOME[0], y=DEFAULT_HOME[1], z=0.0)]
    sim = Simulation(SimConfig(mission=Mission(items), core="numba", controller="pid"))
    fk = sim.flight_kernel
    fly_headless(sim, max_sim_s=25.0)
    assert type(sim.autopilot.nav.active[0]) is Hold and fk.stretches > 0
    p = sim.quad.p
    hover = math.sqrt(p.mass_kg * p.g_mps2 / (4.0 * p.kf))
    assert all(abs(w - hover) < 1e-6 * hover for w in sim.quad.rotor_radps)
    assert abs(sim.quad.pos_m[2] - 5.0) < 1e-6


MPC1 = {"MPC_QP_SOLVER": 1}  # pid-mpc's compiled upper level (autopilot/control/mpc_compiled.py)


MPC0 = {"MPC_QP_SOLVER": 0}  # pid-mpc's reference upper level (Python + OSQP)


@pytest.mark.parametrize("cfg", [{"controller": "pid-mpc", "params": MPC0},
                                 {"controller": "pid-mpc", "params": MPC0, "sensors": "realistic"},
                                 {"wind": "dryden-moderate"}, {"params": {"SIM_GPS_NOISE": 0.3}},
                                 {"controller": "pid-mpc", "params": {**MPC1, "SIM_GPS_NOISE": 0.3}}])
def test_uncovered_configurations_keep_the_per_step_loops(cfg):
    """pid-mpc with MPC_QP_SOLVER 0 (Python + OSQP), ideal sensing with noise, or wind that reads the position:
    the per-step loops fly every step. (Realistic sensing is covered: tests/test_flight_kernel_sensing.py; a
    real-time pid-mpc too: below.)"""
    opts = {"controller": "pid", "wind": "table4", **cfg}
    sim = Simulation(SimConfig(mission=load_mission(ROOT / "missions" / "paper_table1.plan"), core="numba", **opts))
    step = sim._period_step
    fk = sim.flight_kernel
    if isinstance(fk, FlightKernel):  # a configuration that can change in flight: checked at every stretch
        fly_headless(sim, max_sim_s=2.0)
        assert fk.stretches == 0 and sim.t_s >= 2.0
    else:
        assert step in (step_periods, None)


def test_realtime_pid_mpc_runs_in_the_kernel_between_solves():
    """`sitl run`'s wall-time budget (realtime) acts only on a step with a solve, which AdaptivePidMpc takes: the
    kernel flies the steps between solves. With a budget no solve of this small QP comes near (1 s; none fell
    back, which is checked), the first 20 s are the headless flight's, bit for bit but for solve_ms."""
    runs = []
    for realtime in (False, True):
        sim = Simulation(SimConfig(mission=load_mission(ROOT / "missions" / "paper_table1.plan"), core="numba",
                                   wind="table4", controller="pid-mpc", seed=1,
                                   params={**MPC1, "MPC_BUDGET_MS": 1000.0}))
        sim.autopilot.controller.set_realtime(realtime)
        col = SampleCollector()
        sim.sinks.append(col)
        fly_headless(sim, max_sim_s=20.0)
        runs.append((sim, col.samples))
    (sa, xa), (sb, xb) = runs
    fk = sb.flight_kernel
    assert sb.autopilot.controller.realtime and fk.steps > 0.9 * sb.step_index
    assert sb.autopilot.controller.solve_stats()["fallbacks"] == 0
    assert sa.events == sb.events and len(xa) == len(xb) > 1500
    names = [f.name for f in fields(xa[0]) if f.name != "internals"]
    for x, y in zip(xa, xb, strict=True):
        assert [getattr(x, n) for n in names] == [getattr(y, n) for n in names]
        assert _without_wall_time(x.internals) == _without_wall_time(y.internals)


def test_flight_with_failsafe_thresholds_and_a_fault_equals_the_reference():
    """The kernel's exits: a motor fault due at 12 s, a fence that can act (checked every 0.1 s), a battery
    warning level crossed in flight, the failure detector's attitude threshold: the first 25 s bit for bit."""
    cfg = {"faults": [parse_inject("12:motor2:0.6")],
           "params": {"GF_ACTION": 1, "GF_MAX_HOR_DIST": 500.0, "BAT_LOW_THR": 0.5, "BAT1_CAPACITY": 300.0,
                      "FD_FAIL_R": 4.0}}
    runs = []
    for core in ("python", "numba"):
        sim = Simulation(SimConfig(mission=load_mission(ROOT / "missions" / "paper_table1.plan"), core=core,
                                   wind="table4", controller="pid", seed=3, **cfg))
        col = SampleCollector()
        sim.sinks.append(col)
        fly_headless(sim, max_sim_s=25.0)
        runs.append((sim, col.samples))
    (sa, xa), (sb, xb) = runs
    assert sb.flight_kernel.stretches > 10
    texts = [e[2] for e in sa.events]
    assert any("battery low" in t for t in texts) and any("Critical failure" in t for t in texts)
    assert sb.quad.thrust_factor == (1.0, 0.6, 1.0, 1.0)
    assert sa.events == sb.events and len(xa) == len(xb) > 2000
    names = [f.name for f in fields(xa[0])]
    for x, y in zip(xa, xb, strict=True):
        assert [getattr(x, n) for n in names] == [getattr(y, n) for n in names]


def _mpc_flight(wind: str, seed: int, kernel: bool):
    sim = Simulation(SimConfig(mission=load_mission(ROOT / "missions" / "paper_table1.plan"), core="numba",
                               wind=wind, controller="pid-mpc", seed=seed, params=MPC1))
    fk = sim.flight_kernel
    assert isinstance(fk, FlightKernel)
    if not kernel:
        sim.use_period_loop()  # the per-period loop: every control step through AdaptivePidMpc.update
    col = SampleCollector()
    sim.sinks.append(col)
    fly_headless(sim)
    return sim, col, fk


def _without_wall_time(internals: dict) -> dict:
    """solve_ms is the wall time a solve took (measured, not computed): it is the one field two runs of the same
    flight do not share."""
    return {k: v for k, v in internals.items() if k != "solve_ms"}


@pytest.mark.slow
@pytest.mark.parametrize(("wind", "seed"), [("table4", 1), ("table3", 2)])
def test_whole_pid_mpc_flight_through_the_kernel_equals_the_per_step_loop(wind, seed):
    """pid-mpc with MPC_QP_SOLVER 1, the paper plan, Table IV seed 1 and Table III seed 2 (random sinusoids),
    landed: the kernel's stretches, the MPC solves inside them (mpc_compiled.mpc_solve called by the kernel),
    give the per-period loop's flight bit for bit, every sample field (the log internals a_PID, delta, d_hat,
    the solve's status, fallback, iterations and the gains included; solve_ms is a wall time), the events, the
    batteries, the solves, their iterations and fallbacks."""
    (sa, ca, _), (sb, cb, fk) = _mpc_flight(wind, seed, False), _mpc_flight(wind, seed, True)
    ma, mb = (run_metrics(sim, col, 0.0, "paper") for sim, col in ((sa, ca), (sb, cb)))
    qa, qb = sa.autopilot.controller, sb.autopilot.controller
    # the solves ran in the kernel: far fewer stretches than solves, nearly every step inside one
    assert 0 < fk.stretches < 0.1 * qb.solve_stats()["solves"] and fk.steps > 0.97 * sb.step_index
    # idle on the ground after the touchdown: the first idle step resets the controller (AdaptivePidMpc's), the
    # kernel takes the next ones (nothing left to reset) rather than handing every one back
    assert qb.at_reset and fk.stalls < 20
    assert sa.autopilot.landed and sb.autopilot.landed
    assert len(ca.samples) == len(cb.samples) > 4000
    names = [f.name for f in fields(ca.samples[0]) if f.name != "internals"]
    airborne = 0
    for x, y in zip(ca.samples, cb.samples, strict=True):
        assert [getattr(x, n) for n in names] == [getattr(y, n) for n in names]
        assert _without_wall_time(x.internals) == _without_wall_time(y.internals)
        assert x.internals.keys() == y.internals.keys()
        airborne += "d_hat" in y.internals and y.internals["delta"] != (0.0, 0.0, 0.0, 0.0)
    assert airborne > len(cb.samples) // 2  # the correction acted: the MPC's columns were compared, not zeros
    assert (sa.touchdown_t, sa.t_s, sa.events) == (sb.touchdown_t, sb.t_s, sb.events)
    assert sa.battery.state() == sb.battery.state() and sa.autopilot.battery.state() == sb.autopilot.battery.state()
    assert (qa.iters, qa.fallbacks) == (qb.iters, qb.fallbacks) and len(qa.solve_ms) == len(qb.solve_ms)
    ma.pop("mpc"), mb.pop("mpc")  # (its solve times are wall times)
    assert ma == mb


def test_linked_flight_stops_before_the_data_link_timeout_and_equals_the_reference():
    """A ground station's heartbeats at 2 s and 6 s, then silence: the data-link timeout (COM_DL_LOSS_T 5 s,
    NAV_DLL_ACT 2: return) acts at the first control step more than 5 s after the last one. The kernel flies the
    linked stretches and stops before that step; the first 30 s (the loss, the return, the landing) equal the
    reference bit for bit."""
    runs = []
    for core in ("python", "numba"):
        sim = Simulation(SimConfig(mission=load_mission(ROOT / "missions" / "paper_table1.plan"), core=core,
                                   wind="table4", controller="pid", seed=2,
                                   params={"COM_DL_LOSS_T": 5.0, "NAV_DLL_ACT": 2}))
        col = SampleCollector()
        sim.sinks.append(col)
        fly_headless(sim, max_sim_s=2.0)
        for t_end in (6.0, 30.0):
            sim.autopilot.gcs_heartbeat()
            sim.step(int(round(t_end / sim.dt_s)) - sim.step_index)
        runs.append((sim, col.samples))
    (sa, xa), (sb, xb) = runs
    fk = sb.flight_kernel
    assert fk.stretches >= 3 and fk.steps > 0.2 * sb.step_index  # the mission legs until the loss (not RTL)
    lost = [e[0] for e in sa.events if e[2] == "data link lost"]
    assert len(lost) == 1 and 11.0 - 2 * sa.dt_s * sa.ctrl_div < lost[0] <= 11.0 + 2 * sa.dt_s * sa.ctrl_div
    assert any(e[2] == "mode: RTL" for e in sa.events) and sa.autopilot.landed
    assert sa.events == sb.events and len(xa) == len(xb) > 2500
    names = [f.name for f in fields(xa[0])]
    for x, y in zip(xa, xb, strict=True):
        assert [getattr(x, n) for n in names] == [getattr(y, n) for n in names]


def test_compiled_wall_clock_is_perf_counters_clock():
    """The kernel times its MPC steps on the clock time.perf_counter reads (autopilot/control/wall_clock.py)."""
    import time

    from numba import njit

    from autopilot.control.wall_clock import monotonic_s

    @njit
    def now():
        return monotonic_s()

    now()
    for _ in range(100):
        a = time.perf_counter()
        b = now()
        c = time.perf_counter()
        assert a <= b <= c
