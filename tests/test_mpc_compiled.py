"""The compiled upper level (MPC_QP_SOLVER 1: autopilot/control/mpc_compiled.py, qp_dual.py) against the Python
reference (MPC_QP_SOLVER 0: observer.py, AdaptivePidMpc.state, MpcQp.vectors_theta, OSQP).

Stated tolerances:
- observer, rotor model, prediction state, theta, q/l/u and the unconstrained solution: bit for bit (the kernels
  do the same operations in the same order; matrix products go to the same BLAS);
- a QP where constraints bind: |x - x_osqp|_inf <= 1e-6 against OSQP at eps 1e-9, KKT residuals <= 1e-9, and
  the first move within 1e-3 of the flight's own OSQP answer (eps 1e-5, the reference's setting);
- whole flights: identical until the first binding QP; after it every position within 1e-3 m of the OSQP
  flight (the difference is OSQP's eps, carried by the closed loop).
QPs are recorded by flying the paper plan in Table III and Table IV wind with limits tightened so that the
correction bound, the tilt rows and the thrust rows bind.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from autopilot.control import mpc_compiled as mc
from autopilot.control.base import Airframe
from autopilot.control.mpc import AdaptivePidMpc
from autopilot.control.mpc_qp import TILT_SIDES, MpcQp
from autopilot.mission.qgc import load_mission
from autopilot.params import ParamStore
from autopilot.types import RefSample, SensorReading
from sitl.sim import SampleCollector, SimConfig, Simulation, fly_headless, run_metrics

PAPER = Path(__file__).resolve().parent.parent / "missions" / "paper_table1.plan"

T3_PARAMS = {"MPC_DA_MAX": 0.3}  # the correction bound binds (OSQP converges on every QP of this flight)
T3_THRUST = {"MPC_DA_MAX": 0.3, "AP_MOT_WMAX": 750.0}  # + thrust rows bind from take-off, some QPs infeasible
T4_PARAMS = {"MPC_TILTMAX_AIR": 5.0}  # tilt rows bind at 10-18 s
X_TOL, KKT_TOL, D0_TOL, FLIGHT_TOL_M = 1e-6, 1e-9, 1e-3, 1e-3


def fly(wind: str, params: dict, solver: int, max_sim_s: float | None = None):
    """A headless flight recording every QP: (theta, q, l, u, delta0, iters) for the reference, theta for the
    compiled path."""
    sim = Simulation(SimConfig(mission=load_mission(PAPER), wind=wind, controller="pid-mpc", seed=1,
                               params={**params, "MPC_QP_SOLVER": solver},
                               core="python" if solver else "numba"))  # (solver 1: every step's QP through
    # CompiledUpperLevel.step, where this records it; the flight kernel's own solves: test_flight_kernel)
    ctrl = sim.autopilot.controller
    rec: list = []
    if solver == 0:
        qp = ctrl.qp
        inner = qp.solve_exact

        def solve_exact(q, lo, hi):
            res = inner(q, lo, hi)
            rec.append((qp.theta.copy(), q.copy(), lo.copy(), hi.copy(), res.delta0.copy(), res.iters, res.status))
            return res

        qp.solve_exact = solve_exact
    else:
        c = ctrl.compiled
        step = c.step

        def recorded_step(s, ref, pid, dt_s, on_ground):
            status = step(s, ref, pid, dt_s, on_ground)
            if status != mc.NO_SOLVE:
                rec.append((c.ws[0].copy(), status))
            return status

        c.step = recorded_step
    col = SampleCollector()
    sim.sinks.append(col)
    wall = fly_headless(sim, max_sim_s=max_sim_s)
    return run_metrics(sim, col, wall, PAPER.name), col, rec, ctrl


@pytest.fixture(scope="module")
def t3_ref():
    return fly("table3", T3_PARAMS, 0)


@pytest.fixture(scope="module")
def t3_thrust():
    return fly("table3", T3_THRUST, 0, max_sim_s=25.0)


@pytest.fixture(scope="module")
def t4_ref():
    return fly("table4", T4_PARAMS, 0, max_sim_s=20.0)


def _kkt(qp: MpcQp, ws, x, q, lo, hi) -> tuple[float, float, float]:
    """(stationarity, primal violation, complementarity) of the dual solver's answer; multipliers >= 0."""
    lam, act, n_act = ws[11], ws[12], int(ws[13].sum())
    m = qp.n_con
    grad = qp.P_dense @ x + q
    for j in range(n_act):
        k = int(act[j])
        grad -= lam[j] * (qp.A_dense[k] if k < m else -qp.A_dense[k - m])
        assert lam[j] >= 0.0
    ax = qp.A_dense @ x
    comp = max((abs(ax[k] - lo[k]) if k < m else abs(hi[k - m] - ax[k - m])) for k in act[:n_act])
    return float(np.abs(grad).max()), float(max(np.max(lo - ax), np.max(ax - hi), 0.0)), float(comp)


@pytest.mark.parametrize(("which", "groups"), [("t3_thrust", {"box", "thrust", "infeasible"}), ("t4_ref", {"tilt"})])
def test_recorded_qps_equal_osqp_and_the_exact_path(which, groups, request):
    """Every sampled QP: the exact path bit for bit; else OSQP at eps 1e-9 decides: infeasible for both, or the
    same solution within X_TOL with small KKT residuals."""
    _, _, rec, ctrl = request.getfixturevalue(which)
    qp = ctrl.qp
    qpd, ws = mc.pack_qp(qp), mc.workspace(qp)
    tight = MpcQp(qp.models, dataclasses.replace(qp.cfg, eps=1e-9, max_iter=20000, budget_s=0.0))
    binding = [r for r in rec if r[5] > 0]
    exact = [r for r in rec if r[5] == 0]
    assert len(binding) >= 20 and len(exact) >= 20
    sample = binding[:: max(1, len(binding) // 40)] + exact[:: max(1, len(exact) // 10)]
    nt = qp.N * TILT_SIDES
    bound: set[str] = set()
    for theta, q, lo, hi, d0, iters, osqp_status in sample:
        ws[0][:] = theta
        status, _ = mc.solve_theta(qpd, ws)
        assert np.array_equal(ws[1], q) and np.array_equal(ws[2], lo) and np.array_equal(ws[3], hi)
        x = ws[4]
        d0_c = x[[0, qp.nu, 2 * qp.nu, 3 * qp.nu]]
        if iters == 0:  # the reference's exact path: bit for bit
            assert status == mc.SOLVED_EXACT
            assert np.array_equal(x, -(qp.P_inv @ q)) and np.array_equal(d0_c, d0)
            continue
        ref = tight.solve(q, lo, hi)
        if "infeasible" in ref.status:
            assert status == mc.FAILED_INFEASIBLE
            bound.add("infeasible")
            continue
        assert ref.ok and status == mc.SOLVED_ACTIVE
        np.testing.assert_allclose(x, tight.solver.solve(raise_error=False).x, rtol=0.0, atol=X_TOL)
        for k in ws[12][:int(ws[13].sum())] % qp.n_con:
            bound.add("box" if k < qp.n_var else ("tilt" if k < qp.n_var + nt else "thrust"))
        stat, prim, comp = _kkt(qp, ws, x, q, lo, hi)
        assert stat <= KKT_TOL * max(1.0, float(np.abs(q).max())) and prim <= KKT_TOL and comp <= KKT_TOL
        if osqp_status == "solved":  # the flight's OSQP (eps 1e-5, at most 400 iterations) may have stopped short
            np.testing.assert_allclose(d0_c, d0, rtol=0.0, atol=D0_TOL)
    assert bound >= groups  # the recorded QPs made these rows bind


def test_compiled_flight_lands_on_p5_and_follows_the_osqp_flight(t3_ref):
    m_ref, col_ref, rec_ref, _ = t3_ref
    m, col, rec, ctrl = fly("table3", T3_PARAMS, 1)
    assert m["landed"] and m_ref["landed"]
    assert m["final_position_error_m"] < 0.1 and m["mpc"]["fallbacks"] == 0
    first = next(i for i, r in enumerate(rec_ref) if r[5] > 0)  # the first QP where a constraint binds
    for (th_ref, *_), (th, _) in zip(rec_ref[:first + 1], rec[:first + 1], strict=True):
        assert np.array_equal(th, th_ref)  # observer, rotor model, state and theta: bit for bit
    assert rec[first][1] == mc.SOLVED_ACTIVE and any(r[1] == mc.SOLVED_EXACT for r in rec)
    p_ref = np.array([s.pos_m for s in col_ref.samples])
    p = np.array([s.pos_m for s in col.samples])
    n = min(len(p), len(p_ref))
    assert abs(len(p) - len(p_ref)) <= 1
    assert float(np.abs(p[:n] - p_ref[:n]).max()) <= FLIGHT_TOL_M


# ---------------------------------------------------------------- the controller, step by step
def _reading(k: int, dt: float) -> SensorReading:
    t = k * dt
    a = 0.05 * math.sin(3.0 * t)
    q = (math.cos(a / 2), math.sin(a / 2) * 0.6, math.sin(a / 2) * 0.8, 0.0)
    return SensorReading(t, (0.1 * math.sin(t), 0.05 * t, 5.0 + 0.02 * math.cos(2 * t)),
                         (0.1 * math.cos(t), 0.05, -0.04 * math.sin(2 * t)), q, (0.6 * a, 0.8 * a, 0.01 * t),
                         (0.3 * math.cos(3 * t), 0.2, -0.1), (0.2 * math.sin(t), -0.1, 9.7 + 0.1 * math.cos(t)),
                         False)


def _ref(k: int, dt: float) -> RefSample:
    t = k * dt
    return RefSample((0.1, 0.06 * t, 5.0), (0.0, 0.06, 0.0), (0.2 * math.sin(2 * t), 0.0, 0.1), 0.02, 0.01,
                     "cruise" if k < 120 else "landing")


def test_controller_steps_equal_the_reference_bit_for_bit():
    """Ground steps, a stage change (jerk restart), a live gain change (rebuild), and a live switch of
    MPC_QP_SOLVER from 0 to 1 halfway: every output equals the Python reference's exactly (nothing binds)."""
    dt = 0.002
    ctrls = []
    for solver in (0, 1, 0):
        p = ParamStore({"MPC_QP_SOLVER": solver})
        ctrls.append((p, AdaptivePidMpc(p, Airframe.from_params(p))))
    for k in range(240):
        if k == 90:
            for p, _ in ctrls:
                p.set("CTRL_POS_P", 2.5)
        if k == 150:
            ctrls[2][0].set("MPC_QP_SOLVER", 1)
        s, ref, ground = _reading(k, dt), _ref(k, dt), k < 10
        outs = [c.update(s, ref, dt, ground) for _, c in ctrls]
        for out in outs[1:]:
            assert out.rotor_cmd_radps == outs[0].rotor_cmd_radps and out.u == outs[0].u
            for key in ("a_cmd", "a_pid", "delta", "d_hat", "status", "fallback"):
                assert out.internals[key] == outs[0].internals[key], (k, key)
    assert ctrls[2][1].compiled is not None and ctrls[1][1].solve_stats()["solves"] > 20


def test_compiled_failures_fall_back_to_the_pid():
    """An infeasible QP (tilt far out, no correction allowed) and an over-budget solve in real time: PID output,
    counted; the late solution applies from the next step."""
    p = ParamStore({"MPC_DA_MAX": 0.0, "MPC_BUDGET_MS": 1000.0, "MPC_QP_SOLVER": 1})
    ctrl = AdaptivePidMpc(p, Airframe.from_params(p))
    out = ctrl.update(_reading(0, 0.002), RefSample((30.0, 0.0, 5.0)), 0.002, False)
    assert out.internals["fallback"] and "infeasible" in out.internals["status"]
    assert out.internals["delta"] == (0.0, 0.0, 0.0, 0.0) and ctrl.solve_stats()["fallbacks"] == 1
    p = ParamStore({"MPC_BUDGET_MS": 1000.0, "MPC_QP_SOLVER": 1})
    ctrl = AdaptivePidMpc(p, Airframe.from_params(p))
    ctrl.set_realtime(True)
    ctrl._ensure_qp(0.002)
    ctrl.qp.cfg.budget_s = 1e-12  # every solve overruns
    outs = [ctrl.update(_reading(k, 0.002), RefSample((0.3, -0.2, 5.1)), 0.002, False) for k in range(2)]
    assert outs[0].internals["status"] == "over budget" and outs[0].internals["delta"] == (0.0, 0.0, 0.0, 0.0)
    assert outs[1].internals["delta"] != (0.0, 0.0, 0.0, 0.0) and ctrl.solve_stats()["fallbacks"] == 1


def test_mpc_step_is_its_two_halves():
    """The driver's single entry point `mpc_step` over packed arrays equals `CompiledUpperLevel.step` (the two
    halves the Python controller calls), which the tests above hold to the reference."""
    p = ParamStore()
    ctrl = AdaptivePidMpc(p, Airframe.from_params(p))
    a, b = mc.CompiledUpperLevel(), mc.CompiledUpperLevel()
    for u in (a, b):
        u.cfg = mc.pack_cfg(ctrl.af, p, ctrl.div, ctrl.div * ctrl._dt_s)
        u.configure_qp(ctrl.qp)

    class Integrators:
        ix = iy = iz = iyaw = 0.0

    pid = Integrators()
    statuses = set()
    for k in range(60):
        s, ref, dt = _reading(k, 0.002), _ref(k, 0.002), 0.002
        pid.ix, pid.iy, pid.iz, pid.iyaw = 0.01 * k, -0.005 * k, 0.002 * k, 0.001 * k
        cmd = (600.0 + k, 610.0, 620.0 - k, 630.0)
        a.mem[mc.CMD:mc.CMD + 4] = cmd
        b.mem[mc.CMD:mc.CMD + 4] = cmd
        statuses.add(a.step(s, ref, pid, dt, k < 5))
        b.sens[:] = s.pos_m + s.vel_mps + s.quat + s.euler_rad + s.omega_radps + s.accel_mps2
        b.ref[:] = ref.pos_m + ref.vel_mps + ref.acc_mps2 + (ref.yaw_rad, ref.yaw_rate_radps)
        b.pid_i[:] = (pid.ix, pid.iy, pid.iz, pid.iyaw)
        mc.mpc_step(b.mem, b.cfg, b.qpd, b.ws, b.sens, b.ref, b.pid_i, b.stage_code(ref.stage), dt, k < 5)
        assert np.array_equal(a.mem, b.mem), k
    assert {mc.NO_SOLVE, mc.SOLVED_EXACT} <= statuses
