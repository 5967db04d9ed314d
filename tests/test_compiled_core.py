"""The compiled dynamics core (sitl/dynamics/kernels.py, numba) against the readable reference
(sitl/dynamics/quadrotor.py): the same arithmetic in the same order, so the tolerance is zero (bit-for-bit),
step by step (both integrators, lift-off, flight, touchdown) and over whole headless flights, which with the
compiled core run one control period per call (sitl/dynamics/period.py) against the reference's
`Simulation.step`."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from autopilot.mission.qgc import load_mission
from sitl.dynamics.period import position_free
from sitl.dynamics.quadrotor import QuadParams, Quadrotor
from sitl.dynamics.quadrotor_compiled import CompiledQuadrotor, make_quadrotor
from sitl.faults import parse_inject
from sitl.sim import SampleCollector, SimConfig, Simulation, fly_headless, load_wind_model

ROOT = Path(__file__).resolve().parent.parent

STATE = ("pos_m", "vel_mps", "quat", "omega_radps", "rotor_radps", "last_force_n", "last_accel_body", "last_u",
         "on_ground", "t_s", "thrust_factor")


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_step_equals_the_reference_bit_for_bit(integrator):
    rng = np.random.default_rng(11)
    p = QuadParams()
    hover = p.hover_radps()
    ref, fast = Quadrotor(p, integrator), CompiledQuadrotor(p, integrator)
    phases = [(300, 0.9), (1500, 1.06), (1500, 1.0), (2000, 0.93)]  # rest, climb, fly, descend to touchdown
    seen = set()
    for n, level in phases:
        for _ in range(n):
            cmd = tuple(float(v) for v in hover * level + 8.0 * rng.standard_normal(4))
            wind = tuple(float(v) for v in 4.0 * rng.standard_normal(3))
            ref.step(0.001, cmd, wind)
            fast.step(0.001, cmd, wind)
            for name in STATE:
                assert getattr(fast, name) == getattr(ref, name), name
            seen.add(ref.on_ground)
    assert seen == {True, False}  # it rested, lifted off and touched down again
    assert fast.euler_rad() == ref.euler_rad()


def test_state_written_through_the_interface_is_the_state_stepped():
    p = QuadParams()
    ref, fast = Quadrotor(p, pos_m=(0.0, 0.0, 30.0)), CompiledQuadrotor(p, pos_m=(0.0, 0.0, 30.0))
    for q in (ref, fast):
        q.thrust_factor = (1.0, 0.5, 1.0, 1.0)  # a failed motor (sitl/faults.py)
        q.on_ground = False
        q.vel_mps = (1.0, -2.0, 0.5)
        q.omega_radps = (0.5, -0.4, 0.8)
        q.rotor_radps = (650.0, 660.0, 655.0, 645.0)
    for _ in range(500):
        ref.step(0.002, (650.0, 660.0, 655.0, 645.0), (0.0, 3.0, 0.0))
        fast.step(0.002, (650.0, 660.0, 655.0, 645.0), (0.0, 3.0, 0.0))
    assert all(getattr(fast, n) == getattr(ref, n) for n in STATE)
    with pytest.raises(ValueError):
        make_quadrotor("fortran", p, "euler")


def _flight(core: str, max_sim_s: float | None = None, **cfg):
    opts = {"wind": "table3", "controller": "pid", "seed": 5, **cfg}
    sim = Simulation(SimConfig(mission=load_mission(ROOT / "missions" / "paper_table1.plan"), core=core, **opts))
    col = SampleCollector()
    sim.sinks.append(col)
    fly_headless(sim, max_sim_s=max_sim_s)
    return sim, col


@pytest.mark.slow
def test_whole_flight_equals_the_reference_bit_for_bit():
    (sa, ca), (sb, cb) = _flight("python"), _flight("numba")
    assert type(sb.quad) is CompiledQuadrotor and type(sa.quad) is Quadrotor
    assert sb._period_step is not None and sa._period_step is None  # flight_kernel.py stretches
    assert sb.flight_kernel.stretches > 0
    assert sa.autopilot.landed and sb.autopilot.landed
    assert len(ca.samples) == len(cb.samples) > 1000
    for x, y in zip(ca.samples, cb.samples, strict=True):
        assert (x.t_s, x.pos_m, x.vel_mps, x.quat, x.omega_radps, x.rotor_radps, x.u) == \
               (y.t_s, y.pos_m, y.vel_mps, y.quat, y.omega_radps, y.rotor_radps, y.u)
    assert (sa.touchdown_t, sa.t_s, sa.events) == (sb.touchdown_t, sb.t_s, sb.events)


def test_period_loop_holds_a_realistic_mpc_flight_with_a_motor_fault_bit_for_bit():
    """Realistic sensors and EKF, the MPC, Table IV wind, motor 2 at 60 % from 12 s: the first 25 s."""
    cfg = {"controller": "pid-mpc", "sensors": "realistic", "wind": "table4", "faults": [parse_inject("12:motor2:0.6")]}
    (sa, ca), (sb, cb) = _flight("python", 25.0, **cfg), _flight("numba", 25.0, **cfg)
    assert sb._period_step is not None
    assert len(ca.samples) == len(cb.samples) > 1000
    for x, y in zip(ca.samples, cb.samples, strict=True):
        assert (x.t_s, x.pos_m, x.vel_mps, x.quat, x.omega_radps, x.rotor_radps, x.u, x.wind_mps, x.stage) == \
               (y.t_s, y.pos_m, y.vel_mps, y.quat, y.omega_radps, y.rotor_radps, y.u, y.wind_mps, y.stage)
    assert sa.events == sb.events and sb.quad.thrust_factor == (1.0, 0.6, 1.0, 1.0)


def test_position_dependent_wind_keeps_the_reference_loop():
    """Dryden turbulence reads the altitude: the period loop, which evaluates the wind before the physics
    steps of a period, is not used for it."""
    assert position_free(load_wind_model("table3", 0)) and position_free(load_wind_model("none", 0))
    assert not position_free(load_wind_model("dryden-moderate", 0))
    sim = Simulation(SimConfig(wind="dryden-moderate", controller="pid", core="numba"))
    assert type(sim.quad) is CompiledQuadrotor and sim._period_step is None


def test_compiled_angle_wrap_is_pythons_modulo():
    """wrap_pi's shortcut (no library fmod when a + pi already lies in [0, 2 pi)) returns Python's
    `(a + pi) % (2 pi) - pi` bit for bit, at the edges and signed zeros included (the controller's, which the
    MPC kernels import)."""
    import math

    from autopilot.control import compiled as C
    from autopilot.control import mpc_compiled as mc

    rng = np.random.default_rng(4)
    edges = [math.pi, -math.pi, 0.0, -0.0, 2 * math.pi, -2 * math.pi, 1e-300, -1e-300, 7.0 * math.pi]
    edges += [math.nextafter(e, d) for e in (math.pi, -math.pi) for d in (-10.0, 10.0)]
    for a in [*edges, *rng.uniform(-20.0, 20.0, 20000), *rng.uniform(-3.2, 3.2, 20000)]:
        want = (a + math.pi) % (2.0 * math.pi) - math.pi
        for got in (C.wrap_pi(a), mc.wrap_pi(a)):
            assert got == want and math.copysign(1.0, got) == math.copysign(1.0, want)
