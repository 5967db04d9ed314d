"""The adaptive PID-based MPC's per-step work compiled (numba): THE interface for a compiled flight driver.

`mpc_step` does, over plain float64 arrays, what `AdaptivePidMpc.update` (mpc.py) does between the PID's
outer loop (`a_pid`, eq. 13) and the correction `delta` it applies: the rotor model and the disturbance
observer (observer.py, eq. 1-5), and every MPC period the initial prediction state and reference jerk
(`AdaptivePidMpc.state`, eq. 14-15), the parameter vector theta and q, l, u (`MpcQp.vectors_theta`), the exact
unconstrained minimiser when it satisfies every row (`MpcQp.solve_exact`'s check, exact comparisons), and
otherwise the QP (eq. 17) by the dual active-set method of qp_dual.py instead of OSQP. Same operations in the
same order as the Python reference, so the observer and state are bit-identical and the solution is
bit-identical whenever no constraint binds (tests/test_mpc_compiled.py); when one binds it is the QP's
solution to rounding, where OSQP's is within its eps.

How a driver calls it, per control step (dt_s), after the PID's outer loop has updated its integrators
(from Python, `CompiledUpperLevel.step` calls its two halves `mpc_observe` and `mpc_solve` apart):

    status = mpc_step(mem, cfg, qpd, ws, sens, ref, pid_i, stage, dt_s, on_ground)
    a_cmd = a_pid + mem[DELTA:DELTA + 3]; yaw-rate setpoint + mem[DELTA + 3]   -> PID inner loops, mixer
    mem[CMD:CMD + 4] = the rotor-speed commands the mixer gave (read by the next step's rotor model)

  mem   (MEM_SIZE,) the controller's state; `new_mem()` gives a reset one (also on every controller reset)
  cfg   (CFG_SIZE,) airframe and timing constants: `pack_cfg(af, params, div, ts_s)`; repack on a parameter
        change (mpc.py does it when it rebuilds the QP)
  qpd   the QP's matrices: `pack_qp(qp)` of an `MpcQp` (same horizon/moves/linearisation)
  ws    `workspace(qp)`: preallocated vectors (theta, q, l, u, x) and the dual solver's arrays
  sens  (SENS_SIZE,) the sensor reading: pos_m 0:3, vel_mps 3:6, quat (w, x, y, z) 6:10, euler_rad 10:13,
        omega_radps 13:16, accel_mps2 (specific force, body) 16:19
  ref   (REF_SIZE,) the reference: pos_m 0:3, vel_mps 3:6, acc_mps2 6:9, yaw_rad 9, yaw_rate_radps 10
  pid_i (4,) the PID's integrators after this step's outer loop: ix, iy, iz, iyaw
  stage an integer code of the reference's stage (the jerk estimate restarts when it changes)

  status: NO_SOLVE (held or pending correction applied), SOLVED_EXACT (no row binds), SOLVED_ACTIVE (dual
  active set), or a failure FAILED_INFEASIBLE / FAILED_MAX_ITER (delta = 0 until the next solve: the PID's
  output, as the reference's fallback). mem[ITERS] holds the solver's iterations, mem[D_HAT:D_HAT + 3] the
  disturbance estimate used (zero with MPC_DOB_ENABLE 0).
The wall-time budget of `sitl run` is not in here (a kernel has no clock): mpc.py applies it around the call.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from autopilot.compiled_cache import track
from autopilot.control import compiled as _compiled
from autopilot.control import mpc_status as _mpc_status
from autopilot.control import qp_dual as _qp_dual
from autopilot.control.compiled import wrap_pi
from autopilot.control.mpc_status import (  # noqa: F401 (the codes, re-exported: mpc.py, the kernels, tests)
    FAILED_INFEASIBLE,
    FAILED_MAX_ITER,
    NO_SOLVE,
    OVER_BUDGET,
    SOLVED_ACTIVE,
    SOLVED_EXACT,
    STATUS_TEXT,
    status_code,
    status_text,
)
from autopilot.control.qp_dual import (
    DUAL_INFEASIBLE,
    DUAL_OPTIMAL,
    dual_solve,
    dual_workspace,
    inverse_cholesky,
)

JERK_MAX_MPS3 = 10.0  # as mpc.py
SOLVE_TOL = 1e-9  # dual solver: a row is satisfied when violated by at most this (per unit normal)
SOLVE_MAX_ITER = 200


# mem layout
W, CMD, D, RAW, DELTA, PENDING, HAS_PENDING, DSS_LAST, AREF_LAST, HAS_AREF, STAGE_LAST, SINCE, ITERS, D_HAT = (
    0, 4, 8, 11, 14, 18, 22, 23, 27, 30, 31, 32, 33, 34)
MEM_SIZE = 37
NEVER = 1e9  # `since` on the ground: the first airborne step solves
# cfg layout
(C_MASS, C_KF, C_KM, C_ARM, C_IXX, C_IYY, C_IZZ, C_WMIN, C_WMAX, C_G, C_MOT_TAU, C_DOB_TAU, C_DOB_ON, C_DIV,
 C_TS) = range(15)
CFG_SIZE = 15
SENS_SIZE = 19
REF_SIZE = 11
N_THETA = 42  # x, y: z0 (6) w (2) dss prev; z, yaw: z0 (4) w (2) dss prev; a_ref (3), j_ref (3)


def new_mem() -> np.ndarray:
    mem = np.zeros(MEM_SIZE)
    mem[SINCE] = NEVER
    return mem


def pack_cfg(af, params, div: int, ts_s: float) -> np.ndarray:
    """The constants of `mpc_step` from the autopilot's airframe (AP_*) and the MPC parameters."""
    c = np.zeros(CFG_SIZE)
    c[[C_MASS, C_KF, C_KM, C_ARM, C_IXX, C_IYY, C_IZZ, C_WMIN, C_WMAX, C_G, C_MOT_TAU]] = (
        af.mass_kg, af.kf, af.km, af.arm_m, af.ixx, af.iyy, af.izz, af.w_min_radps, af.w_max_radps, af.g_mps2,
        af.motor_tau_s)
    c[C_DOB_TAU] = float(params["MPC_DOB_TAU"])
    c[C_DOB_ON] = 1.0 if params["MPC_DOB_ENABLE"] else 0.0
    c[C_DIV] = float(div)
    c[C_TS] = ts_s
    return c


def pack_qp(qp) -> tuple:
    """(Q, B, P_inv, A, lo0, hi0, J0, anorm, scalars) of an `MpcQp`; scalars = [nu, N*TILT_SIDES, rho g,
    az_lo, az_hi]."""
    sl = qp.theta_slices
    layout = [(sl[c][0].start, sl[c][0].stop, sl[c][1].start, sl[c][2], sl[c][3]) for c in ("x", "y", "z", "yaw")]
    if layout != [(0, 6, 6, 8, 9), (10, 16, 16, 18, 19), (20, 24, 24, 26, 27), (28, 32, 32, 34, 35)] or (
            qp.o_aref, qp.o_jref, qp.theta.size) != (36, 39, N_THETA):
        raise ValueError("mpc_compiled: the QP's parameter layout is not the one the kernels know")
    nt = qp.N * 8
    scal = np.array([qp.nu, nt, qp.rho * qp.cfg.g_mps2, qp.az_lo, qp.az_hi], dtype=float)
    c = np.ascontiguousarray
    A = c(qp.A_dense)
    return (c(qp.Q), c(qp.B), c(qp.P_inv), A, c(qp.l), c(qp.u), inverse_cholesky(qp.P_dense),
            np.linalg.norm(A, axis=1), scal)


def workspace(qp) -> tuple:
    """(theta, q, l, u, x, bounds) and the dual solver's arrays, sized for `qp`."""
    return (np.zeros(N_THETA), np.zeros(qp.n_var), np.zeros(qp.n_con), np.zeros(qp.n_con), np.zeros(qp.n_var),
            np.zeros(qp.B.shape[0])) + dual_workspace(qp.n_var, qp.n_con)


# ---------------------------------------------------------------- observer.py
@njit(cache=True)
def rotate(qw, qx, qy, qz, x, y, z):
    """R(q) v (observer.rotate, same arithmetic)."""
    return ((1 - 2 * (qy * qy + qz * qz)) * x + 2 * (qx * qy - qw * qz) * y + 2 * (qx * qz + qw * qy) * z,
            2 * (qx * qy + qw * qz) * x + (1 - 2 * (qx * qx + qz * qz)) * y + 2 * (qy * qz - qw * qx) * z,
            2 * (qx * qz - qw * qy) * x + 2 * (qy * qz + qw * qx) * y + (1 - 2 * (qx * qx + qy * qy)) * z)


@njit(cache=True)
def rotor_advance(mem, cfg, dt_s: float) -> None:
    """RotorModel.advance: first-order lag toward the clipped command."""
    tau = cfg[C_MOT_TAU]
    a = 1.0 - math.exp(-dt_s / tau) if tau > 0.0 else 1.0
    lo, hi = cfg[C_WMIN], cfg[C_WMAX]
    for i in range(4):
        c = mem[CMD + i]
        c = lo if c < lo else (hi if c > hi else c)
        mem[W + i] += a * (c - mem[W + i])


@njit(cache=True)
def rotor_u(mem, cfg):
    """RotorModel.u: (U1, U2, U3, U4) of the estimated rotor speeds (eq. 1)."""
    w1, w2, w3, w4 = mem[W] * mem[W], mem[W + 1] * mem[W + 1], mem[W + 2] * mem[W + 2], mem[W + 3] * mem[W + 3]
    kf, arm = cfg[C_KF], cfg[C_ARM]
    return (kf * (w1 + w2 + w3 + w4), kf * arm * (w1 - w2 - w3 + w4), kf * arm * (-w1 - w2 + w3 + w4),
            cfg[C_KM] * (w1 - w2 + w3 - w4))


@njit(cache=True)
def observer_update(mem, cfg, qw, qx, qy, qz, fx, fy, fz, u1_n: float, dt_s: float, on_ground: bool) -> None:
    """DisturbanceObserver.update: d_hat = LPF(R (f - e3 U1 / m)), held at zero on the ground."""
    if on_ground:
        for i in range(3):
            mem[D + i] = 0.0
            mem[RAW + i] = 0.0
        return
    raw = rotate(qw, qx, qy, qz, fx, fy, fz - u1_n / cfg[C_MASS])
    tau = cfg[C_DOB_TAU]
    b = 1.0 - math.exp(-dt_s / tau) if tau > 0.0 else 1.0
    for i in range(3):
        mem[RAW + i] = raw[i]
        mem[D + i] += b * (raw[i] - mem[D + i])


# ---------------------------------------------------------------- mpc.py: state and theta
@njit(cache=True)
def _clip(da: float, k: float) -> float:
    """The jerk estimate's clip, as mpc.py's min(JERK_MAX, max(-JERK_MAX, da * k))."""
    v = da * k
    if v < -JERK_MAX_MPS3:
        v = -JERK_MAX_MPS3
    return JERK_MAX_MPS3 if v > JERK_MAX_MPS3 else v


@njit(cache=True)
def fill_theta(theta, mem, cfg, sens, ref, pid_i, stage: int, u) -> None:
    """AdaptivePidMpc.state and _solve's theta: initial states, w, delta_ss, delta_prev, a_ref, j_ref."""
    mass, g = cfg[C_MASS], cfg[C_G]
    qw, qx, qy, qz = sens[6], sens[7], sens[8], sens[9]
    f_m = u[0] / mass
    wx, wy, wz = sens[13], sens[14], sens[15]
    b3 = rotate(qw, qx, qy, qz, 0.0, 0.0, 1.0)
    da = rotate(qw, qx, qy, qz, f_m * wy, -f_m * wx, 0.0)
    ixx, iyy, izz = cfg[C_IXX], cfg[C_IYY], cfg[C_IZZ]
    dwx = (u[1] + wy * wz * (iyy - izz)) / ixx
    dwy = (u[2] + wx * wz * (izz - ixx)) / iyy
    dda = rotate(qw, qx, qy, qz, f_m * dwy, -f_m * dwx, 0.0)
    j0 = j1 = j2 = 0.0
    if mem[HAS_AREF] != 0.0 and mem[STAGE_LAST] == stage:
        k = 1.0 / cfg[C_TS]
        j0 = _clip(ref[6] - mem[AREF_LAST], k)
        j1 = _clip(ref[7] - mem[AREF_LAST + 1], k)
        j2 = _clip(ref[8] - mem[AREF_LAST + 2], k)
    j = (j0, j1, j2)
    for i in range(3):
        mem[AREF_LAST + i] = ref[6 + i]
    mem[HAS_AREF] = 1.0
    mem[STAGE_LAST] = stage
    roll, pitch, yaw = sens[10], sens[11], sens[12]
    cp = math.cos(pitch)
    yaw_rate = (math.sin(roll) * wy + math.cos(roll) * wz) / cp if abs(cp) > 1e-3 else wz
    on = cfg[C_DOB_ON] != 0.0
    d = (mem[D], mem[D + 1], mem[D + 2]) if on else (0.0, 0.0, 0.0)
    dss = (-d[0], -d[1], -d[2], 0.0)
    for c in range(2):  # x, y: [e, e_v, e_a, e_j, e_t, e_i], w, dss, prev
        o = 10 * c
        theta[o] = sens[c] - ref[c]
        theta[o + 1] = sens[3 + c] - ref[3 + c]
        theta[o + 2] = f_m * b3[c] - ref[6 + c]
        theta[o + 3] = da[c] - j[c]
        theta[o + 4] = dda[c]
        theta[o + 5] = pid_i[c]
    theta[20] = sens[2] - ref[2]
    theta[21] = sens[5] - ref[5]
    theta[22] = f_m * b3[2] - g - ref[8]
    theta[23] = pid_i[2]
    theta[28] = wrap_pi(yaw - ref[9])
    theta[29] = yaw_rate - ref[10]
    theta[30] = u[3] / izz
    theta[31] = pid_i[3]
    for c in range(3):  # w = [d, j_ref] at 6, 16, 24; yaw's (32, 33) is zero
        o = 6 + 10 * c if c < 2 else 24
        theta[o] = d[c]
        theta[o + 1] = j[c]
    theta[32] = 0.0
    theta[33] = 0.0
    for c in range(4):  # delta_ss, delta_prev at 8, 18, 26, 34
        o = 8 + 10 * c if c < 2 else 26 + 8 * (c - 2)
        theta[o] = dss[c]
        theta[o + 1] = mem[DELTA + c] + (dss[c] - mem[DSS_LAST + c])
        mem[DSS_LAST + c] = dss[c]
    for i in range(3):
        theta[36 + i] = ref[6 + i]
        theta[39 + i] = j[i]


@njit(cache=True, _nrt=True)  # (np.dot needs numba's runtime; unsaid, the flight kernel's _nrt=False is inherited)
def qp_vectors(qpd, theta, q, lo, hi, bounds) -> None:
    """MpcQp.vectors_theta: q = Q theta, the moving bounds B theta into the tilt and thrust rows."""
    Q, B, _, _, lo0, hi0, _, _, scal = qpd
    np.dot(Q, theta, q)
    np.dot(B, theta, bounds)
    nb, nt = Q.shape[0], int(scal[1])
    for i in range(lo.shape[0]):  # (explicit loops: numba compiles slice assignment slowly)
        lo[i] = lo0[i]
        hi[i] = hi0[i]
    for i in range(nt):
        hi[nb + i] = scal[2] - bounds[i]
    for i in range(bounds.shape[0] - nt):
        fz = bounds[nt + i]
        lo[nb + nt + i] = scal[3] - fz
        hi[nb + nt + i] = scal[4] - fz


@njit(cache=True, _nrt=True)  # (np.dot needs numba's runtime; unsaid, the flight kernel's _nrt=False is inherited)
def qp_solve(qpd, ws) -> tuple[int, int]:
    """The exact unconstrained minimiser if it satisfies every row (exact comparisons), else the dual
    active-set solution from it. Returns (status, iterations); the solution is in ws[4]."""
    _, _, P_inv, A, _, _, J0, anorm, _ = qpd
    _, q, lo, hi, x, _, J, R, d, z, r, lam, act, is_act, warm, ax = ws
    np.dot(P_inv, q, x)
    for i in range(x.shape[0]):
        x[i] = -x[i]
    np.dot(A, x, ax)
    feasible = True
    for i in range(ax.shape[0]):
        if not (ax[i] >= lo[i] and ax[i] <= hi[i]):
            feasible = False
            break
    if feasible:
        return SOLVED_EXACT, 0
    st, it, _ = dual_solve(J0, A, anorm, lo, hi, x, J, R, d, z, r, lam, act, is_act, warm, ax, SOLVE_TOL,
                           SOLVE_MAX_ITER)
    if st == DUAL_OPTIMAL:
        return SOLVED_ACTIVE, it
    return (FAILED_INFEASIBLE if st == DUAL_INFEASIBLE else FAILED_MAX_ITER), it


@njit(cache=True)
def solve_theta(qpd, ws) -> tuple[int, int]:
    """The QP of the parameter vector in ws[0]: q, l, u into ws[1:4], the solution into ws[4] (qp_solve)."""
    qp_vectors(qpd, ws[0], ws[1], ws[2], ws[3], ws[5])
    return qp_solve(qpd, ws)


@njit(cache=True, inline="always")
def mpc_observe(mem, cfg, qw, qx, qy, qz, fx, fy, fz, dt_s: float, on_ground: bool) -> bool:
    """The every-step part of `mpc_step` (quaternion and specific force of the reading): rotor model,
    observer, the held or pending correction. Returns whether an MPC solve is due now (`mpc_solve`)."""
    rotor_advance(mem, cfg, dt_s)
    on = cfg[C_DOB_ON] != 0.0
    if on:
        observer_update(mem, cfg, qw, qx, qy, qz, fx, fy, fz, rotor_u(mem, cfg)[0], dt_s, on_ground)
    for i in range(3):
        mem[D_HAT + i] = mem[D + i] if on else 0.0
    if on_ground:
        for i in range(4):
            mem[DELTA + i] = 0.0
        mem[SINCE] = NEVER
        return False
    mem[SINCE] += 1.0
    if mem[SINCE] < cfg[C_DIV]:
        if mem[HAS_PENDING] != 0.0:
            for i in range(4):
                mem[DELTA + i] = mem[PENDING + i]
            mem[HAS_PENDING] = 0.0
        return False
    mem[SINCE] = 0.0
    mem[HAS_PENDING] = 0.0
    return True


@njit(cache=True)
def mpc_solve(mem, cfg, qpd, ws, sens, ref, pid_i, stage: int) -> int:
    """The MPC-period part of `mpc_step`, after `mpc_observe` said a solve is due: state, theta, q/l/u,
    solve, delta (zero on failure)."""
    fill_theta(ws[0], mem, cfg, sens, ref, pid_i, stage, rotor_u(mem, cfg))
    status, it = solve_theta(qpd, ws)
    mem[ITERS] = it
    x = ws[4]
    nu = int(qpd[8][0])
    for c in range(4):
        mem[DELTA + c] = x[c * nu] if status > 0 else 0.0
    return status


@njit(cache=True)
def apply_budget(mem, budget_s: float, status: int, elapsed_s: float) -> bool:
    """The wall-time budget of a real-time vehicle on a step that solved (0: none): a valid solution that came
    later than budget_s is held (PENDING) and applies from the next control step, as an asynchronous solver's
    would; this step keeps delta = 0. Returns whether the step ran over."""
    over = budget_s > 0.0 and elapsed_s > budget_s
    if status > 0 and over:
        for i in range(4):
            mem[PENDING + i] = mem[DELTA + i]
            mem[DELTA + i] = 0.0
        mem[HAS_PENDING] = 1.0
    return over


@njit(cache=True)
def mpc_step(mem, cfg, qpd, ws, sens, ref, pid_i, stage: int, dt_s: float, on_ground: bool) -> int:
    """One control step of the upper level (see the module docstring): `mpc_observe`, then `mpc_solve`
    when due."""
    if not mpc_observe(mem, cfg, sens[6], sens[7], sens[8], sens[9], sens[16], sens[17], sens[18], dt_s,
                       on_ground):
        return NO_SOLVE
    return mpc_solve(mem, cfg, qpd, ws, sens, ref, pid_i, stage)


# ---------------------------------------------------------------- the Python controller's side (mpc.py)
class CompiledUpperLevel:
    """The arrays `mpc_step` works on, for `AdaptivePidMpc` with MPC_QP_SOLVER 1 (one per controller)."""

    def __init__(self) -> None:
        self.mem = new_mem()
        self.sens = np.zeros(SENS_SIZE)
        self.ref = np.zeros(REF_SIZE)
        self.pid_i = np.zeros(4)
        self.stages: dict[str, int] = {}
        self.cfg = np.zeros(CFG_SIZE)
        self.qpd: tuple | None = None
        self.ws: tuple | None = None

    def stage_code(self, stage: str) -> int:
        return self.stages.setdefault(stage, len(self.stages))

    def configure_qp(self, qp) -> None:
        self.qpd = pack_qp(qp)
        self.ws = workspace(qp)

    def step(self, s, ref, pid, dt_s: float, on_ground: bool) -> int:
        """`mpc_step` for a SensorReading and a RefSample: the two halves called apart, so that a step without
        a solve passes (and unboxes) only the few arrays and floats it reads."""
        qw, qx, qy, qz = s.quat
        fx, fy, fz = s.accel_mps2
        if not mpc_observe(self.mem, self.cfg, qw, qx, qy, qz, fx, fy, fz, dt_s, on_ground):
            return NO_SOLVE
        self.sens[:] = s.pos_m + s.vel_mps + s.quat + s.euler_rad + s.omega_radps + s.accel_mps2
        self.ref[:] = ref.pos_m + ref.vel_mps + ref.acc_mps2 + (ref.yaw_rad, ref.yaw_rate_radps)
        self.pid_i[:] = (pid.ix, pid.iy, pid.iz, pid.iyaw)
        return mpc_solve(self.mem, self.cfg, self.qpd, self.ws, self.sens, self.ref, self.pid_i,
                         self.stage_code(ref.stage))


# numba's cache stamp: this file and what its kernels call or read (autopilot/compiled_cache.py)
track(globals(), _mpc_status, _qp_dual, _compiled)
