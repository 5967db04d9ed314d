"""The flight loop one control period at a time, with the compiled core (`--core numba`); where the whole
flight software of a stretch is covered, many periods per call (sitl/dynamics/flight_kernel.py).

`Simulation.step` (sitl/sim.py, the readable reference) calls the dynamics once per 1 ms physics step; here,
when the core is compiled and the wind does not depend on the position, the physics steps between two
control updates (CTRL_RATE_HZ: 2 at 500 Hz) run in one numba call (`kernels.quad_period`: motors, eq. 1-5,
the wind drag of eq. 4-5). Everything else is the reference's, in the same order: faults, sensors,
estimator and autopilot at a control step, battery and the sample at a sample step, the wind evaluated for
each physics step at its own time (before the call, since it does not read the position), the touchdown
check after each step. The flight is therefore the reference's, step for step (tests/test_compiled_core.py
compares whole flights).

Dryden turbulence reads the altitude (sitl/wind/dryden.py), so a scenario with it, or any wind model that does
not declare `position_free`, keeps the reference loop.
"""

from __future__ import annotations

import numpy as np


def position_free(wind) -> bool:
    """Whether the wind model declares that its velocity never reads the position (base default: no)."""
    return bool(getattr(wind, "position_free", False))


def period_stepper(sim):
    """`step_periods` if this simulation can use it (compiled core, position-free wind), else None."""
    if not hasattr(sim.quad, "run_period") or not position_free(sim.wind):
        return None
    from sitl.dynamics.flight_kernel import flight_kernel_for  # (it imports this module)

    fk = flight_kernel_for(sim)
    return fk.step if fk is not None else step_periods


def step_periods(sim, n: int) -> None:
    """Advance n physics steps, as `Simulation.step` does, one control period per compiled call."""
    quad, dt = sim.quad, sim.dt_s
    ctrl_div, sample_div = sim.ctrl_div, sim.sample_div
    wind = sim.wind
    winds, grounded = _buffers(sim, ctrl_div)
    end = sim.step_index + n
    while sim.step_index < end:
        k = sim.step_index
        t = k * dt
        sim.t_s = t
        sim.control_and_sample(k, t)
        # up to the next control step, the next sample step or the end, whichever comes first
        m = min(ctrl_div - k % ctrl_div, sample_div - k % sample_div, end - k)
        pos, ref, scale = quad.pos_m, sim.ref, sim.wind_scale
        w = sim.wind_mps
        for j in range(m):
            w = wind.velocity_mps((k + j) * dt, pos, ref)
            if scale != 1.0:
                w = (w[0] * scale, w[1] * scale, w[2] * scale)
            winds[j, 0], winds[j, 1], winds[j, 2] = w
        sim.wind_mps = w
        quad.run_period(m, dt, sim.rotor_cmd, winds, grounded)
        for j in range(m):
            if grounded[j] == 0.0:
                sim.airborne_seen = True
            elif sim.airborne_seen and sim.touchdown_t is None and sim.ref.stage == "landing":
                sim.touchdown_t = (k + j) * dt + dt
        sim.step_index = k + m
    sim.t_s = sim.step_index * dt


def _buffers(sim, ctrl_div: int) -> tuple[np.ndarray, np.ndarray]:
    bufs = getattr(sim, "_period_buffers", None)
    if bufs is None or len(bufs[1]) < ctrl_div:
        bufs = (np.zeros((ctrl_div, 3)), np.zeros(ctrl_div))
        sim._period_buffers = bufs
    return bufs
