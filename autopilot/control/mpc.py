"""Adaptive PID-based MPC (paper §II.C, eq. 13-17): an MPC upper level over the PID cascade of eq. 13.

Hierarchy (paper Fig. 4-6), per control step (CTRL_RATE_HZ):
  1. rotor model + disturbance observer (observer.py): d_hat, the wind load as an acceleration, from the
     measured specific force and the thrust the autopilot knows it commanded;
  2. the PID outer loop (eq. 13) gives a^PID = a_ref + K_p e + K_d e_dot + K_i int(e);
  3. every MPC period (MPC_RATE_HZ) the QP (mpc_qp.py) predicts y = [x, y, z, psi] over MPC_HORIZON steps
     with the PID in closed loop around the hover-linearised vehicle and inner loops (mpc_model.py, eq. 14-15),
     fed with d_hat, and chooses the bounded correction delta minimising eq. 17 plus effort terms under the
     thrust and tilt limits; its first move is held until the next solve;
  4. U^MPC: the PID's attitude setpoints, inner loops and mixer run on a^PID + delta (and on the yaw-rate
     setpoint plus delta_psi).
With MPC_QP_SOLVER 1 the same steps 1 and 3 run compiled (mpc_compiled.py: numba kernels over arrays, the
QP by a dual active-set method, qp_dual.py, where OSQP runs here): the same controller, bit-identical while no
constraint binds, and the QP's exact solution where OSQP's is within its eps when one does.
"Adaptive": the prediction model adapts online through d_hat (and the correction delta re-shapes the PID
output within MPC_DA_MAX each step, the paper's bounded controller parameters tau(k)); with MPC_DOB_ENABLE 0
the upper level only previews the reference and enforces the constraints.

If the QP fails (not solved within its iteration limit), that control step falls back to the plain PID output
(delta = 0) and the fallback is counted (`solve_stats`). In real time (`realtime = True`, set by the MAVLink
vehicle `sitl run`) an MPC step that overruns MPC_BUDGET_MS of wall time falls back too; a late but valid
solution applies from the next control step (as an asynchronous solver's would). Headless flights (`sitl fly`,
campaigns) have no wall-time budget, so a flight stays a pure function of plan, wind, controller, seed and
parameters whatever the machine's load; their solve times are still measured and reported.
"""

from __future__ import annotations

import gc
import math
import time

import numpy as np

from autopilot.control.base import Airframe
from autopilot.control.mpc_model import horizontal_channel, vertical_channel, yaw_channel
from autopilot.control.mpc_qp import MpcQp, QpConfig
from autopilot.control.observer import DisturbanceObserver, RotorModel, rotate
from autopilot.control.pid import PidCascade
from autopilot.guidance.quintic import wrap_pi
from autopilot.types import ControlOutput, RefSample, SensorReading

JERK_MAX_MPS3 = 10.0  # clip of the reference jerk estimate (finite difference between solves)
TAU_M_MIN_S = 0.005  # the model needs a positive rotor lag (Euler sub-step 1 ms)


class AdaptivePidMpc:
    """The `pid-mpc` controller."""

    name = "pid-mpc"

    def __init__(self, params, airframe: Airframe | None = None) -> None:
        self.params = params
        self.af = airframe or Airframe.from_params(params)
        self.pid = PidCascade(params, self.af)
        self.rotors = RotorModel(self.af)
        self.dob = DisturbanceObserver(self.af, float(params["MPC_DOB_TAU"]))
        self.qp: MpcQp | None = None
        self._dirty = True
        self._dt_s = 0.0
        self.solve_ms: list[float] = []
        self.iters: list[int] = []
        self.fallbacks = 0
        self.realtime = False
        self.compiled = None  # mpc_compiled.CompiledUpperLevel with MPC_QP_SOLVER 1 (numba imported only then)
        self._mc = None  # the mpc_compiled module, once loaded
        self.div = 1
        params.subscribe(self._on_param)
        self.reset()
        # set the QP up now (not at lift-off) for the nominal control period; rebuilt in place if it differs
        self._ensure_qp(1.0 / float(params["CTRL_RATE_HZ"]))
        self._select_solver()

    # ------------------------------------------------------------------ configuration
    def set_realtime(self, on: bool) -> None:
        """Enable the MPC_BUDGET_MS wall-time budget (the real-time vehicle); headless runs leave it off."""
        self.realtime = bool(on)
        self._dirty = True

    def _on_param(self, name: str, value) -> None:
        if name.startswith("AP_"):
            self.af = Airframe.from_params(self.params)
            self.rotors.af = self.af
            self.dob.af = self.af
            self.pid.af = self.af
        if name.startswith(("CTRL_", "MPC_", "AP_")):
            self._dirty = True
            self.dob.tau_s = float(self.params["MPC_DOB_TAU"])
            if name == "MPC_QP_SOLVER":
                self._select_solver()
            elif self.compiled is not None:
                self.compiled.cfg = self._mc.pack_cfg(self.af, self.params, self.div, self.div * self._dt_s)

    def _config(self, dt_s: float) -> tuple[dict, QpConfig]:
        p, af = self.params, self.af
        self.div = max(1, int(round(1.0 / (float(p["MPC_RATE_HZ"]) * dt_s))))
        ts = self.div * dt_s
        tau_m = max(af.motor_tau_s, TAU_M_MIN_S)
        models = {
            "x": horizontal_channel("x", p["CTRL_POS_P"], p["CTRL_POS_D"], p["CTRL_POS_I"], p["CTRL_ATT_P"],
                                    p["CTRL_ATT_D"], tau_m),
            "y": horizontal_channel("y", p["CTRL_POS_P"], p["CTRL_POS_D"], p["CTRL_POS_I"], p["CTRL_ATT_P"],
                                    p["CTRL_ATT_D"], tau_m),
            "z": vertical_channel(p["CTRL_Z_P"], p["CTRL_Z_D"], p["CTRL_Z_I"], tau_m),
            "yaw": yaw_channel(p["CTRL_YAW_P"], p["CTRL_YAW_D"], p["CTRL_YAW_I"], tau_m),
        }
        tilt = math.radians(p["MPC_TILTMAX_AIR"])
        az_max = 4.0 * af.f_max_n * math.cos(tilt) / af.mass_kg - af.g_mps2
        cfg = QpConfig(horizon=int(p["MPC_HORIZON"]), moves=int(p["MPC_MOVES"]), ts_s=ts, w_pos=p["MPC_W_POS"],
                       w_yaw=p["MPC_W_YAW"], w_u=p["MPC_W_U"], w_du=p["MPC_W_DU"], da_max_mps2=p["MPC_DA_MAX"],
                       dyaw_max_rad=p["MPC_DYAW_MAX"], tilt_max_rad=tilt, az_max_mps2=az_max, g_mps2=af.g_mps2,
                       budget_s=float(p["MPC_BUDGET_MS"]) * 1e-3 if self.realtime else 0.0)
        return models, cfg

    def _ensure_qp(self, dt_s: float) -> None:
        if self.qp is not None and not self._dirty and dt_s == self._dt_s:
            return
        models, cfg = self._config(dt_s)
        if self.qp is None:
            self.qp = MpcQp(models, cfg)
        else:
            self.qp.rebuild(models, cfg)
        self._dirty = False
        self._dt_s = dt_s
        if self.compiled is not None:
            self.compiled.cfg = self._mc.pack_cfg(self.af, self.params, self.div, self.div * dt_s)
            self.compiled.configure_qp(self.qp)

    def _select_solver(self) -> None:
        """MPC_QP_SOLVER: move the per-step state to the compiled arrays (1) or back to the Python objects (0)."""
        want = bool(self.params["MPC_QP_SOLVER"])
        if want == (self.compiled is not None):
            return
        if want:
            from autopilot.control import mpc_compiled as mc

            self._mc = mc
            self.compiled = mc.CompiledUpperLevel()
            self._state_to_mem()
            self.compiled.cfg = mc.pack_cfg(self.af, self.params, self.div, self.div * self._dt_s)
            self.compiled.configure_qp(self.qp)
        else:
            self._state_from_mem()
            self.compiled = None

    def _state_to_mem(self) -> None:
        mc = self._mc
        c = self.compiled
        m = c.mem
        m[mc.W:mc.W + 4], m[mc.CMD:mc.CMD + 4] = self.rotors.w, self.rotors.cmd
        m[mc.D:mc.D + 3], m[mc.RAW:mc.RAW + 3] = self.dob.d, self.dob.raw
        m[mc.DELTA:mc.DELTA + 4] = self.delta
        m[mc.HAS_PENDING] = float(self._pending is not None)
        m[mc.PENDING:mc.PENDING + 4] = self._pending or (0.0, 0.0, 0.0, 0.0)
        m[mc.DSS_LAST:mc.DSS_LAST + 4] = self._dss_last
        m[mc.HAS_AREF] = float(self._aref_last is not None)
        m[mc.AREF_LAST:mc.AREF_LAST + 3] = self._aref_last or (0.0, 0.0, 0.0)
        m[mc.STAGE_LAST] = c.stage_code(self._stage_last)
        m[mc.SINCE] = min(self._since_solve, mc.NEVER)

    def _state_from_mem(self) -> None:
        mc = self._mc
        c = self.compiled
        m = c.mem.tolist()
        self.rotors.w, self.rotors.cmd = m[mc.W:mc.W + 4], tuple(m[mc.CMD:mc.CMD + 4])
        self.dob.d, self.dob.raw = m[mc.D:mc.D + 3], tuple(m[mc.RAW:mc.RAW + 3])
        self.delta = tuple(m[mc.DELTA:mc.DELTA + 4])
        self._pending = tuple(m[mc.PENDING:mc.PENDING + 4]) if m[mc.HAS_PENDING] else None
        self._dss_last = np.array(m[mc.DSS_LAST:mc.DSS_LAST + 4])
        self._aref_last = tuple(m[mc.AREF_LAST:mc.AREF_LAST + 3]) if m[mc.HAS_AREF] else None
        names = {v: k for k, v in c.stages.items()}
        self._stage_last = names.get(int(m[mc.STAGE_LAST]), "")
        self._since_solve = int(m[mc.SINCE]) if m[mc.SINCE] < mc.NEVER else 10 ** 9

    # ------------------------------------------------------------------ Controller
    def reset(self) -> None:
        self.pid.reset()
        self.dob.reset()
        self.rotors.reset()
        self.delta = (0.0, 0.0, 0.0, 0.0)
        self._dss_last = np.zeros(4)
        self._pending: tuple[float, float, float, float] | None = None
        self._since_solve = 10 ** 9
        self._aref_last: tuple[float, float, float] | None = None
        self._stage_last = ""
        self._last = {"solve_ms": 0.0, "status": "idle", "fallback": False, "iters": 0}
        if self.compiled is not None:
            self.compiled.mem[:] = self._mc.new_mem()
        self._at_reset = True

    @property
    def at_reset(self) -> bool:
        """True while nothing has stepped the controller since `reset()`: another reset would change nothing
        (a compiled driver may then take an idle step on the ground itself, with no reset to run)."""
        return self._at_reset

    def update(self, s: SensorReading, ref: RefSample, dt_s: float, on_ground: bool) -> ControlOutput:
        self._at_reset = False
        if self.compiled is not None:
            return self._update_compiled(s, ref, dt_s, on_ground)
        self.rotors.advance(dt_s)
        u_est = self.rotors.u()
        if self.params["MPC_DOB_ENABLE"]:
            d = self.dob.update(s, u_est[0], dt_s, on_ground)
        else:
            d = (0.0, 0.0, 0.0)
        a_pid = self.pid.acceleration_command(s, ref, dt_s, on_ground)
        if on_ground:
            self.delta = (0.0, 0.0, 0.0, 0.0)
            self._since_solve = 10 ** 9
        else:
            self._ensure_qp(dt_s)
            self._since_solve += 1
            if self._since_solve >= self.div:
                self._since_solve = 0
                self._pending = None
                self._solve(s, ref, d, u_est)
            elif self._pending is not None:
                self.delta, self._pending = self._pending, None
        return self._apply(s, ref, dt_s, on_ground, a_pid, d)

    def _update_compiled(self, s: SensorReading, ref: RefSample, dt_s: float, on_ground: bool) -> ControlOutput:
        """Steps 1 and 3 by `mpc_compiled.mpc_step` (the same controller; the wall-time budget applied here)."""
        mc = self._mc
        a_pid = self.pid.acceleration_command(s, ref, dt_s, on_ground)
        if not on_ground:
            self._ensure_qp(dt_s)
        c = self.compiled
        t0 = time.perf_counter()
        status = c.step(s, ref, self.pid, dt_s, on_ground)
        elapsed = time.perf_counter() - t0
        m = c.mem
        if status != mc.NO_SOLVE:
            over = mc.apply_budget(m, self.qp.cfg.budget_s, status, elapsed)  # (as _solve)
            self._count_solve(elapsed, status, m[mc.ITERS], over)
        self.delta = tuple(m[mc.DELTA:mc.DELTA + 4].tolist())
        return self._apply(s, ref, dt_s, on_ground, a_pid, tuple(m[mc.D_HAT:mc.D_HAT + 3].tolist()))

    def _apply(self, s: SensorReading, ref: RefSample, dt_s: float, on_ground: bool, a_pid, d) -> ControlOutput:
        """Step 4: the PID's inner loops and mixer on a_PID + delta (and the yaw-rate setpoint + delta_psi)."""
        dx, dy, dz, dr = self.delta
        if dr != 0.0:
            ref = RefSample(ref.pos_m, ref.vel_mps, ref.acc_mps2, ref.yaw_rad, ref.yaw_rate_radps + dr, ref.stage,
                            ref.leg, ref.stage_t0_s, ref.stage_duration_s, ref.heading_rad, ref.leg_t0_s,
                            ref.leg_duration_s)
        out = self.pid.from_acceleration(s, ref, a_pid[0] + dx, a_pid[1] + dy, a_pid[2] + dz, dt_s, on_ground)
        if self.compiled is not None:
            self.compiled.mem[self._mc.CMD:self._mc.CMD + 4] = out.rotor_cmd_radps
        else:
            self.rotors.cmd = out.rotor_cmd_radps
        last = self._last
        out.internals = {"a_cmd": out.internals["a_cmd"], "a_pid": a_pid, "delta": self.delta, "d_hat": d,
                         "solve_ms": last["solve_ms"], "status": last["status"], "fallback": last["fallback"],
                         "iters": last["iters"], "gains": self.pid_gains()}
        return out

    # -------------------------------------------------------- compiled stretches (sitl/dynamics/flight_kernel.py)
    def stretch_ready(self, dt_s: float) -> bool:
        """Whether a compiled flight driver may run this controller's control steps through
        `mpc_compiled.mpc_observe`, `mpc_solve` and the PID kernels (then `stretch_solved` counts its solves):
        the compiled upper level on, its QP set up for dt_s and no late correction pending (a driver applies
        the wall-time budget of a real-time vehicle as `_update_compiled` does)."""
        c = self.compiled
        return (c is not None and self.qp is not None and not self._dirty and dt_s == self._dt_s
                and c.mem[self._mc.HAS_PENDING] == 0.0)

    def stretch_done(self, still_reset: bool = False) -> None:
        """After a compiled stretch (it worked on the compiled arrays): the held correction as they left it;
        still_reset: the stretch took only idle steps on the ground (the controller is as `reset()` left it)."""
        self._at_reset = self._at_reset and still_reset
        m = self._mc
        self.delta = tuple(self.compiled.mem[m.DELTA:m.DELTA + 4].tolist())

    def stretch_solved(self, solves) -> None:
        """The solves a compiled stretch took (rows: wall s around the compiled step, status, iterations, over
        budget) into the statistics, the fallbacks and the log internals' last solve; `_update_compiled`
        counts its own solves here too, one row at a time."""
        if len(solves) == 0:
            return
        over = solves[:, 3] != 0.0
        fallback = ~(solves[:, 1] > 0) | over
        self.fallbacks += int(fallback.sum())
        self.solve_ms.extend((solves[:, 0] * 1e3).tolist())
        self.iters.extend(solves[:, 2].astype(np.int64).tolist())
        self._last = {"solve_ms": self.solve_ms[-1],
                      "status": "over budget" if over[-1] else self._mc.STATUS_TEXT[int(solves[-1, 1])],
                      "fallback": bool(fallback[-1]), "iters": self.iters[-1]}

    def _count_solve(self, elapsed_s: float, status, iters, over: bool) -> None:
        """One compiled solve of `_update_compiled`, counted as a stretch's are."""
        self.stretch_solved(np.array([[elapsed_s, float(status), float(iters), 1.0 if over else 0.0]]))

    def stretch_internals(self) -> dict:
        """The log internals that stay as they are between two solves (status of the last solve, gains)."""
        return {**self._last, "gains": self.pid_gains()}

    def pid_gains(self) -> tuple[float, ...]:
        g = self.pid.gains
        return (g.pos_p, g.pos_d, g.pos_i, g.z_p, g.z_d, g.z_i)

    # ------------------------------------------------------------------ the upper level
    def state(self, s: SensorReading, ref: RefSample, u_est: tuple[float, float, float, float]
              ) -> tuple[dict, np.ndarray]:
        """Initial prediction state per channel (mpc_model's error coordinates) and the reference jerk."""
        af, pid = self.af, self.pid
        q = s.quat
        f_m = u_est[0] / af.mass_kg
        wx, wy, wz = s.omega_radps
        b3 = rotate(q, (0.0, 0.0, 1.0))
        da = rotate(q, (f_m * wy, -f_m * wx, 0.0))  # d/dt of (U1/m) R e3 = (U1/m) R (w x e3)
        dwx = (u_est[1] + wy * wz * (af.iyy - af.izz)) / af.ixx
        dwy = (u_est[2] + wx * wz * (af.izz - af.ixx)) / af.iyy
        dda = rotate(q, (f_m * dwy, -f_m * dwx, 0.0))
        ar = ref.acc_mps2
        j = (0.0, 0.0, 0.0)
        if self._aref_last is not None and ref.stage == self._stage_last:
            k = 1.0 / (self.div * self._dt_s)
            j = tuple(min(JERK_MAX_MPS3, max(-JERK_MAX_MPS3, (ar[i] - self._aref_last[i]) * k)) for i in range(3))
        self._aref_last = ar
        self._stage_last = ref.stage
        p, v, rp, rv = s.pos_m, s.vel_mps, ref.pos_m, ref.vel_mps
        roll, pitch, yaw = s.euler_rad
        cp = math.cos(pitch)
        yaw_rate = (math.sin(roll) * wy + math.cos(roll) * wz) / cp if abs(cp) > 1e-3 else wz
        z0 = {
            "x": np.array([p[0] - rp[0], v[0] - rv[0], f_m * b3[0] - ar[0], da[0] - j[0], dda[0], pid.ix]),
            "y": np.array([p[1] - rp[1], v[1] - rv[1], f_m * b3[1] - ar[1], da[1] - j[1], dda[1], pid.iy]),
            "z": np.array([p[2] - rp[2], v[2] - rv[2], f_m * b3[2] - af.g_mps2 - ar[2], pid.iz]),
            "yaw": np.array([wrap_pi(yaw - ref.yaw_rad), yaw_rate - ref.yaw_rate_radps, u_est[3] / af.izz,
                             pid.iyaw]),
        }
        return z0, np.array(j)

    def _solve(self, s: SensorReading, ref: RefSample, d: tuple[float, float, float],
               u_est: tuple[float, float, float, float]) -> None:
        gc_was_on = gc.isenabled()
        gc.disable()  # the QP step is the real-time section: no cyclic-GC pause inside it
        t0 = time.perf_counter()
        qp = self.qp
        z0, j = self.state(s, ref, u_est)
        w = {"x": np.array([d[0], j[0]]), "y": np.array([d[1], j[1]]), "z": np.array([d[2], j[2]]),
             "yaw": np.zeros(2)}
        dss = np.array([-d[0], -d[1], -d[2], 0.0])
        # the change penalty acts on the MPC's own action: the last correction is taken relative to the
        # steady-state target it was computed for, so following a change of d_hat is not penalised
        prev = np.array(self.delta) + (dss - self._dss_last)
        self._dss_last = dss
        q, lo, hi = qp.vectors(z0, w, dss, prev, np.array(ref.acc_mps2), j)
        res = qp.solve_exact(q, lo, hi) if self.params["MPC_QP_EXACT"] else qp.solve(q, lo, hi)
        elapsed = time.perf_counter() - t0
        if gc_was_on:
            gc.enable()
        budget = qp.cfg.budget_s
        over = budget > 0.0 and elapsed > budget
        fallback = (not res.ok) or over
        d0 = res.delta0
        solution = (float(d0[0]), float(d0[1]), float(d0[2]), float(d0[3]))
        if fallback:
            self.fallbacks += 1
            self.delta = (0.0, 0.0, 0.0, 0.0)
            # a late but valid solution is the newest one there is: it applies from the next control step
            self._pending = solution if res.ok else None
        else:
            self.delta = solution
        ms = elapsed * 1e3
        self.solve_ms.append(ms)
        self.iters.append(res.iters)
        self._last = {"solve_ms": ms, "status": "over budget" if over else res.status,
                      "fallback": fallback, "iters": res.iters}

    def solve_stats(self) -> dict:
        """{"solves", "fallbacks", "solve_time_ms": {"median", "p99"}, "iterations": {"median", "max"}}."""
        if not self.solve_ms:
            return {"solves": 0, "fallbacks": self.fallbacks, "solve_time_ms": {"median": None, "p99": None},
                    "iterations": {"median": None, "max": None}}
        t = np.asarray(self.solve_ms)
        it = np.asarray(self.iters)
        return {"solves": len(t), "fallbacks": self.fallbacks,
                "solve_time_ms": {"median": float(np.median(t)), "p99": float(np.percentile(t, 99))},
                "iterations": {"median": float(np.median(it)), "max": int(it.max())}}
