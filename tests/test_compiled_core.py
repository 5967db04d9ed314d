"""The compiled dynamics core (sitl/dynamics/kernels.py, numba) against the readable reference
(sitl/dynamics/quadrotor.py): the same arithmetic in the same order, so the tolerance is zero (bit-for-bit),
step by step (both integrators, lift-off, flight, touchdown) and over a whole headless flight."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from autopilot.mission.qgc import load_mission
from sitl.dynamics.quadrotor import QuadParams, Quadrotor
from sitl.dynamics.quadrotor_compiled import CompiledQuadrotor, make_quadrotor
from sitl.sim import SampleCollector, SimConfig, Simulation, fly_headless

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


def _flight(core: str):
    sim = Simulation(SimConfig(mission=load_mission(ROOT / "missions" / "paper_table1.plan"), wind="table3",
                               controller="pid", seed=5, core=core))
    col = SampleCollector()
    sim.sinks.append(col)
    fly_headless(sim)
    return sim, col


@pytest.mark.slow
def test_whole_flight_equals_the_reference_bit_for_bit():
    (sa, ca), (sb, cb) = _flight("python"), _flight("numba")
    assert type(sb.quad) is CompiledQuadrotor and type(sa.quad) is Quadrotor
    assert sa.autopilot.landed and sb.autopilot.landed
    assert len(ca.samples) == len(cb.samples) > 1000
    for x, y in zip(ca.samples, cb.samples, strict=True):
        assert (x.t_s, x.pos_m, x.vel_mps, x.quat, x.omega_radps, x.rotor_radps, x.u) == \
               (y.t_s, y.pos_m, y.vel_mps, y.quat, y.omega_radps, y.rotor_radps, y.u)
