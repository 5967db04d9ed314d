"""The adaptive PID-based MPC (eq. 13-17): the model, the QP against its analytic solution, constraints, warm
start, the disturbance observer against the simulated wind load, the fallback path, and flights."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from autopilot.autopilot import make_controller
from autopilot.control.base import Airframe
from autopilot.control.mpc import AdaptivePidMpc
from autopilot.control.mpc_model import (
    block_matrix,
    condense,
    discretise,
    horizontal_channel,
    simulate_discrete,
    vertical_channel,
    yaw_channel,
)
from autopilot.control.mpc_qp import MpcQp, QpConfig
from autopilot.mission.qgc import load_mission
from autopilot.params import ParamStore
from autopilot.types import RefSample, SensorReading
from sitl.sim import SampleCollector, SimConfig, Simulation, fly_headless, run_metrics

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "missions" / "paper_table1.plan"
G = 9.81


def models(p: ParamStore | None = None) -> dict:
    p = p or ParamStore()
    tau = p["SIM_MOT_TAU"]
    return {
        "x": horizontal_channel("x", p["CTRL_POS_P"], p["CTRL_POS_D"], p["CTRL_POS_I"], p["CTRL_ATT_P"],
                                p["CTRL_ATT_D"], tau),
        "y": horizontal_channel("y", p["CTRL_POS_P"], p["CTRL_POS_D"], p["CTRL_POS_I"], p["CTRL_ATT_P"],
                                p["CTRL_ATT_D"], tau),
        "z": vertical_channel(p["CTRL_Z_P"], p["CTRL_Z_D"], p["CTRL_Z_I"], tau),
        "yaw": yaw_channel(p["CTRL_YAW_P"], p["CTRL_YAW_D"], p["CTRL_YAW_I"], tau),
    }


def qp_config(**kw) -> QpConfig:
    base = dict(horizon=20, moves=8, ts_s=0.02, w_pos=1.0, w_yaw=0.5, w_u=0.01, w_du=0.1, da_max_mps2=6.0,
                dyaw_max_rad=0.5, tilt_max_rad=math.radians(35.0), az_max_mps2=8.0, g_mps2=G, eps=1e-9,
                max_iter=20000, budget_s=10.0)
    base.update(kw)
    return QpConfig(**base)


def state(ex=0.0, ey=0.0, ez=0.0, eyaw=0.0, vx=0.0):
    return {"x": np.array([ex, vx, 0, 0, 0, 0.0]), "y": np.array([ey, 0, 0, 0, 0, 0.0]),
            "z": np.array([ez, 0, 0, 0.0]), "yaw": np.array([eyaw, 0, 0, 0.0])}


def zeros_w():
    return {c: np.zeros(2) for c in ("x", "y", "z", "yaw")}


def predicted_accel(qp: MpcQp, z0, w, x, a_ref, j_ref):
    """Commanded accelerations over the horizon for the QP solution x (per translational channel)."""
    nu = qp.nu
    out = []
    for i, c in enumerate(("x", "y", "z")):
        cc = qp.cc[c]
        out.append(cc.Tx @ z0[c] + cc.Tu @ x[i * nu:(i + 1) * nu] + cc.Tw @ w[c] + a_ref[i] + j_ref[i] * qp.t_k)
    return out


# ---------------------------------------------------------------- the model
def test_condensed_prediction_equals_stepping_the_discrete_model():
    M = block_matrix(20, 8)
    assert M.sum(axis=1).tolist() == [1.0] * 20  # every step belongs to exactly one block
    rng = np.random.default_rng(3)
    for ch in models().values():
        cc = condense(ch, 0.02, M)
        z0 = rng.normal(size=ch.n)
        u = rng.normal(size=M.shape[1])
        w = rng.normal(size=2)
        z = simulate_discrete(cc, z0, M @ u, w)
        np.testing.assert_allclose(cc.Sx @ z0 + cc.Su @ u + cc.Sw @ w, z[1:, 0], atol=1e-9)
        a = (ch.K @ z[:-1].T) + M @ u
        np.testing.assert_allclose(cc.Tx @ z0 + cc.Tu @ u + cc.Tw @ w, a, atol=1e-9)


def test_euler_discretisation_matches_the_matrix_exponential():
    """Eq. 14's explicit Euler at 1 ms sub-steps is close to the exact zero-order-hold discretisation."""
    from scipy.linalg import expm

    for ch in models().values():
        Ad, Bd, _ = discretise(ch, 0.02)
        n = ch.n
        big = np.zeros((n + 1, n + 1))
        big[:n, :n] = ch.A * 0.02
        big[:n, n] = ch.B * 0.02
        ex = expm(big)
        assert np.abs(Ad - ex[:n, :n]).max() < 0.05 * max(1.0, np.abs(ex[:n, :n]).max())
        np.testing.assert_allclose(Bd, ex[:n, n], atol=0.05 * np.abs(ex[:n, n]).max() + 1e-9)


def test_closed_loop_model_is_stable_and_offset_free():
    """The PID with integral action inside the model: stable, and a constant disturbance leaves no steady
    position error (eq. 13's integrator), so the MPC's prediction agrees with the PID's known behaviour."""
    for name, ch in models().items():
        Ad, Bd, Ed = discretise(ch, 0.02)
        assert max(abs(np.linalg.eigvals(Ad))) < 1.0, name
        if name == "yaw":  # eq. 2 has no disturbance torque in the yaw model (E = 0)
            continue
        z_ss = np.linalg.solve(np.eye(ch.n) - Ad, Ed @ np.array([0.7, 0.0]))
        assert abs(z_ss[0]) < 1e-9, name


# ---------------------------------------------------------------- the QP
def test_qp_without_active_constraints_equals_the_unconstrained_minimiser():
    qp = MpcQp(models(), qp_config())
    z0, w = state(ex=0.01, ey=-0.02, ez=0.015, eyaw=0.01), zeros_w()
    w["x"] = np.array([0.2, 0.0])
    q, lo, hi = qp.vectors(z0, w, np.array([-0.2, 0.0, 0.0, 0.0]), np.zeros(4), np.zeros(3), np.zeros(3))
    res = qp.solve(q, lo, hi)
    assert res.ok
    x = qp.solver.solve(raise_error=False).x
    ref = qp.unconstrained(q)
    # constraints really are inactive at the analytic solution
    Ax = qp.A_dense @ ref
    assert np.all(Ax < hi - 1e-6) and np.all(Ax > lo + 1e-6)
    np.testing.assert_allclose(x, ref, atol=1e-6)
    np.testing.assert_allclose(res.delta0, [ref[0], ref[qp.nu], ref[2 * qp.nu], ref[3 * qp.nu]], atol=1e-6)


def _solve_checked(qp: MpcQp, z0, w, dss, a_ref):
    j_ref = np.zeros(3)
    q, lo, hi = qp.vectors(z0, w, dss, np.zeros(4), a_ref, j_ref)
    free = qp.unconstrained(q)
    Af = qp.A_dense @ free
    binding = (Af > hi + 1e-3) | (Af < lo - 1e-3)
    assert binding.any()  # the unconstrained optimum violates something: constraints are active
    res = qp.solve(q, lo, hi)
    assert res.ok, res.status
    x = qp.solver.solve(raise_error=False).x
    return x, predicted_accel(qp, z0, w, x, a_ref, j_ref)


def test_active_constraints_hold():
    """Correction bound, tilt cone (|a_xy| <= tan(tilt) (g + a_z)) and thrust limit, each made to bind."""
    tol = 1e-4
    # 1. the correction bound: a disturbance larger than MPC_DA_MAX
    cfg = qp_config(da_max_mps2=1.5)
    qp = MpcQp(models(), cfg)
    w = zeros_w()
    w["x"] = np.array([2.5, 0.0])
    x, _ = _solve_checked(qp, state(), w, np.array([-2.5, 0.0, 0.0, 0.0]), np.zeros(3))
    assert np.all(np.abs(x[:3 * qp.nu]) <= cfg.da_max_mps2 + tol)
    assert x[:qp.nu].min() == pytest.approx(-cfg.da_max_mps2, abs=1e-3)
    # 2. the tilt cone: the PID alone would ask for more than the tilt limit
    cfg = qp_config()
    qp = MpcQp(models(), cfg)
    x, (ax, ay, az) = _solve_checked(qp, state(ex=-0.3, ey=0.3), zeros_w(), np.zeros(4), np.array([2.0, -2.0, 0.0]))
    tan_t = math.tan(cfg.tilt_max_rad)
    excess = [math.hypot(ax[k], ay[k]) - tan_t * (G + az[k]) for k in range(qp.N)]
    assert max(excess) <= tol  # inside the cone (the inscribed polygon is stricter still)
    assert max(excess) > -0.1 * tan_t * G  # and on its boundary where it binds
    # 3. the thrust limit: far below the reference, the climb demand is capped
    cfg = qp_config(az_max_mps2=3.0)
    qp = MpcQp(models(), cfg)
    x, (ax, ay, az) = _solve_checked(qp, state(ez=-0.4), zeros_w(), np.zeros(4), np.zeros(3))
    assert max(az) <= cfg.az_max_mps2 + tol and max(az) > cfg.az_max_mps2 - 0.05
    assert min(az) >= -0.9 * G - tol


def test_warm_start_cuts_iterations():
    qp = MpcQp(models(), qp_config(eps=1e-5, max_iter=4000))
    rng = np.random.default_rng(7)
    warm, cold = [], []
    base = np.array([0.05, -0.04, 0.03, 0.02])
    for k in range(30):
        e = base + 0.002 * np.sin(0.3 * k) + 0.0005 * rng.normal(size=4)
        z0 = state(*e)
        q, lo, hi = qp.vectors(z0, zeros_w(), np.zeros(4), np.zeros(4), np.array([1.0, 0.5, 0.0]), np.zeros(3))
        qp.cold_start()
        r_cold = qp.solve(q, lo, hi)
        qp.cold_start()
        qp.solve(q * 1.02, lo, hi)  # a neighbouring problem: the warm start's previous solution
        r_warm = qp.solve(q, lo, hi)
        assert r_cold.ok and r_warm.ok
        cold.append(r_cold.iters)
        warm.append(r_warm.iters)
    assert sum(warm) < 0.8 * sum(cold)


def test_linearisation_change_updates_matrices_in_place():
    p = ParamStore()
    qp = MpcQp(models(p), qp_config())
    q, lo, hi = qp.vectors(state(ex=0.02), zeros_w(), np.zeros(4), np.zeros(4), np.zeros(3), np.zeros(3))
    qp.solve(q, lo, hi)
    solver = qp.solver
    p.set("CTRL_POS_P", 6.0)
    qp.rebuild(models(p), qp_config())
    assert qp.solver is solver  # no new setup
    q, lo, hi = qp.vectors(state(ex=0.02), zeros_w(), np.zeros(4), np.zeros(4), np.zeros(3), np.zeros(3))
    res = qp.solve(q, lo, hi)
    assert res.ok
    np.testing.assert_allclose(qp.solver.solve(raise_error=False).x, qp.unconstrained(q), atol=1e-6)


# ---------------------------------------------------------------- the controller
def hover_reading(t: float, pos=(0.0, 0.0, 5.0)) -> SensorReading:
    return SensorReading(t, pos, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                         (0.0, 0.0, G), False)


def test_fallback_uses_the_pid_output_and_is_counted():
    p = ParamStore({"MPC_BUDGET_MS": 1000.0})  # OSQP's own time limit stays generous: the solve completes
    ctrl = AdaptivePidMpc(p, Airframe.from_params(p))
    dt = 0.002
    ctrl.set_realtime(True)  # the wall-time budget applies only in real time (sitl run)
    ctrl._ensure_qp(dt)
    ctrl.qp.cfg.budget_s = 1e-12  # every solve overruns
    ref = RefSample((0.3, -0.2, 5.1))
    outs = [ctrl.update(hover_reading(k * dt), ref, dt, False) for k in range(3 * ctrl.div)]
    st = ctrl.solve_stats()
    assert st["solves"] == 3 and st["fallbacks"] == 3
    for k, out in enumerate(outs):
        i = out.internals
        if k % ctrl.div == 0:  # the solve step: plain PID
            assert i["fallback"] and i["status"] == "over budget"
            assert i["delta"] == (0.0, 0.0, 0.0, 0.0)
            assert i["a_cmd"] == pytest.approx(i["a_pid"], abs=1e-12)
    # the late solution is not thrown away: it applies from the next control step
    assert outs[1].internals["delta"] != (0.0, 0.0, 0.0, 0.0)
    assert set(st) >= {"solves", "fallbacks", "solve_time_ms"} and set(st["solve_time_ms"]) == {"median", "p99"}


def test_failed_solve_falls_back():
    """OSQP (MPC_QP_SOLVER 0) stops without a solution (iteration cap): PID output, counted, delta = 0 until the
    next solve."""
    p = ParamStore({"MPC_BUDGET_MS": 1000.0, "MPC_QP_SOLVER": 0})
    ctrl = AdaptivePidMpc(p, Airframe.from_params(p))
    ctrl._ensure_qp(0.002)
    ctrl.qp.solver.update_settings(max_iter=1)
    outs = [ctrl.update(hover_reading(k * 0.002), RefSample((0.5, 0.0, 5.0)), 0.002, False) for k in range(3)]
    i = outs[0].internals
    assert i["fallback"] and i["status"] != "solved" and i["a_cmd"] == pytest.approx(i["a_pid"], abs=1e-12)
    assert all(o.internals["delta"] == (0.0, 0.0, 0.0, 0.0) for o in outs)
    assert ctrl.solve_stats()["fallbacks"] == 1


def test_infeasible_qp_falls_back():
    """The PID alone far outside the tilt cone, the correction bounded at zero: no feasible point -> PID."""
    p = ParamStore({"MPC_DA_MAX": 0.0, "MPC_BUDGET_MS": 1000.0})
    ctrl = AdaptivePidMpc(p, Airframe.from_params(p))
    out = ctrl.update(hover_reading(0.0), RefSample((30.0, 0.0, 5.0)), 0.002, False)
    assert out.internals["fallback"] and "infeasible" in out.internals["status"]
    assert ctrl.solve_stats()["fallbacks"] == 1


def test_registry_and_interface():
    p = ParamStore()
    c = make_controller("pid-mpc", p, Airframe.from_params(p))
    assert isinstance(c, AdaptivePidMpc) and c.name == "pid-mpc"
    assert p["CTRL_TYPE"] == 1 and ParamStore.definitions()  # pid-mpc is the default


def test_flight_software_does_not_import_sitl():
    for f in (ROOT / "autopilot" / "control").glob("*.py"):
        assert not re.search(r"^\s*(from|import)\s+sitl", f.read_text(), re.M), f


# ---------------------------------------------------------------- flights
def fly(wind="none", seed=1, params=None, setup=None):
    sim = Simulation(SimConfig(mission=load_mission(PAPER), wind=wind, controller="pid-mpc", seed=seed,
                               params=params or {}))
    if setup:
        setup(sim)
    col = SampleCollector()
    sim.sinks.append(col)
    wall = fly_headless(sim)
    return sim, col, run_metrics(sim, col, wall, PAPER.name)


@pytest.fixture(scope="module")
def calm_flight():
    return fly(params={"MPC_BUDGET_MS": 1000.0})


def test_pid_mpc_flies_the_paper_plan_and_lands(calm_flight):
    sim, col, m = calm_flight
    assert m["landed"] and m["controller"] == "pid-mpc"
    assert m["final_position_error_m"] < 0.1
    mpc = m["mpc"]
    assert mpc["solves"] >= 45.0 * sim.params["MPC_RATE_HZ"]  # one per MPC period over ~50 s airborne
    assert mpc["solve_time_ms"]["median"] > 0.0
    keys = {"solve_ms", "status", "fallback", "gains", "d_hat", "delta", "a_pid", "a_cmd", "iters"}
    airborne = [s for s in col.samples if s.in_mission and not s.on_ground]
    assert keys <= set(airborne[len(airborne) // 2].internals)


def test_pid_mpc_flight_is_deterministic_without_overruns(calm_flight):
    _, _, m1 = calm_flight
    _, _, m2 = fly(params={"MPC_BUDGET_MS": 1000.0})
    assert m1["mpc"]["fallbacks"] == 0 and m2["mpc"]["fallbacks"] == 0
    assert m1["deviation_m"] == m2["deviation_m"]


def test_observer_estimates_the_wind_load_without_reading_the_wind(tmp_path):
    """d_hat (from commands and the accelerometer) equals the simulator's -Phi/m (eq. 4-5) in steady wind."""
    f = tmp_path / "steady.toml"
    f.write_text('name = "steady"\n[[component]]\nmodel = "constant"\nvelocity_mps = [2.0, -1.5, 0.5]\n')
    sim, col, m = fly(wind=str(f), params={"MPC_BUDGET_MS": 1000.0})
    assert m["landed"]
    mass = sim.params["SIM_MASS"]
    errs, mags = [], []
    for s in col.samples:
        if s.in_mission and not s.on_ground and 12.0 < s.t_s < 38.0:
            true = -np.asarray(s.wind_force_n) / mass
            errs.append(np.linalg.norm(np.asarray(s.internals["d_hat"]) - true))
            mags.append(np.linalg.norm(true))
    assert np.median(mags) > 0.1
    assert np.median(errs) < 0.02 * np.median(mags) + 1e-3


def test_tiny_budget_flight_counts_every_solve_as_fallback_and_still_lands():
    def tiny(sim):
        ctrl = sim.autopilot.controller
        ctrl.set_realtime(True)
        ctrl._ensure_qp(sim.dt_s * sim.ctrl_div)
        ctrl.qp.cfg.budget_s = 1e-12

    _, col, m = fly(params={"MPC_BUDGET_MS": 1000.0}, setup=tiny)
    assert m["landed"]
    assert m["mpc"]["solves"] > 0 and m["mpc"]["fallbacks"] == m["mpc"]["solves"]
    assert any(s.internals.get("fallback") for s in col.samples)


def test_qp_matrices_are_built_once_per_configuration_and_never_shared():
    """MpcQp keeps the matrices it built per (models, configuration) in the process: a second controller with
    the same inputs gets equal matrices, in arrays of its own; other weights give other matrices."""
    import dataclasses

    from autopilot.control import mpc_qp

    models, cfg = AdaptivePidMpc(ParamStore({}))._config(0.002)
    mpc_qp._BUILT.clear()
    a = MpcQp(models, cfg)
    b = MpcQp(models, cfg)
    assert len(mpc_qp._BUILT) == 1
    arrays = [k for k, v in vars(a).items() if isinstance(v, np.ndarray)]
    assert {"P_dense", "A_dense", "l", "u", "theta"} <= set(arrays)
    for k in arrays:
        assert vars(b)[k] is not vars(a)[k] and np.array_equal(vars(b)[k], vars(a)[k])
    b.theta[:] = 1.0  # (a solve's buffer) another controller's is untouched
    assert not a.theta.any() and not mpc_qp._BUILT[next(iter(mpc_qp._BUILT))]["theta"].any()
    c = MpcQp(models, dataclasses.replace(cfg, w_pos=2.0 * cfg.w_pos))
    assert len(mpc_qp._BUILT) == 2 and not np.array_equal(c.P_dense, a.P_dense)
