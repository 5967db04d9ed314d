"""The upper level's quadratic programme (eq. 17 plus effort terms and constraints), solved with OSQP.

Decision variable u = [u_x, u_y, u_z, u_psi] (N_u moves per channel, move-blocked over the horizon N): the
correction delta the MPC adds to the PID's commanded acceleration (x, y, z; m/s^2) and to the yaw setpoint
(psi; rad). Per channel c, with e_k its predicted output error (mpc_model: e = Sx z0 + Su u + Sw w):

  J = sum_c  w_c sum_{k=1..N} e_{c,k}^2                                        (eq. 17, w_pos or w_yaw)
           + w_u  sum_{k=0..N-1} (delta_{c,k} - delta_ss,c)^2                   effort above the steady state
           + w_du sum_{k=0..N-1} (delta_{c,k} - delta_{c,k-1})^2                changes (delta_{-1}: last applied)

delta_ss = -d_hat is the correction that holds the reference against the estimated disturbance (offset-free
MPC: effort is counted from the input that keeps the reference, not from zero).

Constraints, for every step k = 0..N-1 of the horizon (a = a_ref + K z + delta, the commanded acceleration):
  |delta_c| <= delta_max,c                             the bounded adaptation of U^PID (the paper's tau(k))
  cos(phi_j) a_x + sin(phi_j) a_y <= rho (g + a_z)     tilt cone |a_xy| <= tan(tilt_max) (g + a_z) as an
                                                       inscribed M-gon, rho = cos(pi/M) tan(tilt_max)
  -0.9 g <= a_z <= 4 k_f w_max^2 cos(tilt_max) / m - g rotor thrust U1 in [0.1 m g, 4 k_f w_max^2]
                                                       (U1 = m |A| <= m (g + a_z) / cos(tilt_max))
The rows are hard. When a wind asks for more than the airframe has (the PID's own response already so far
outside the cone that the bounded correction cannot bring it back), the QP is infeasible: the controller then
falls back to the PID for that step (mpc.py), whose tilt clip applies, and counts it.

Set up once; per step only q, l and u change: the per-step data (initial states, disturbance, steady-state and
previous corrections, reference acceleration and jerk) is written in place into one parameter vector theta,
and q and the moving bounds are two matrix-vector products with matrices precomputed from the model (no
per-element Python). P and A values are updated in place (fixed sparsity) when the linearisation changes
(gains, airframe, weights).

`solve_exact` first tries the exact answer of this small fixed-structure QP: P is positive definite, so the
unconstrained minimiser x* = -P^-1 q (a precomputed 32 x 32 matrix times q) is THE solution whenever it
satisfies every constraint (l <= A x* <= u, checked exactly, no tolerance); only when some constraint binds does
OSQP run (warm-started from the last solution). `solve` is OSQP alone (the reference the fast path is tested
against, tests/test_mpc_fast.py).
"""

from __future__ import annotations

import copy
import math
import pickle
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from autopilot.control.mpc_model import ChannelModel, CondensedChannel, block_matrix, condense

if TYPE_CHECKING:
    import scipy.sparse as sp

TILT_SIDES = 8
CHANNELS = ("x", "y", "z", "yaw")
OSQP_SOLVED = "solved"


NO_TIME_LIMIT_S = 1e10  # OSQP wants a positive limit; headless solves stop on iterations only
BUILT_KEEP = 8  # matrices kept per process (by models and configuration): the flights of a campaign share them
_BUILT: dict[bytes, dict] = {}


def _time_limit(cfg: QpConfig) -> float:
    return cfg.budget_s if cfg.budget_s > 0.0 else NO_TIME_LIMIT_S


@dataclass
class QpConfig:
    horizon: int
    moves: int
    ts_s: float
    w_pos: float
    w_yaw: float
    w_u: float
    w_du: float
    da_max_mps2: float
    dyaw_max_rad: float
    tilt_max_rad: float
    az_max_mps2: float  # upper bound of the commanded vertical acceleration (thrust limit)
    g_mps2: float
    eps: float = 1e-5
    max_iter: int = 400
    budget_s: float = 0.005


@dataclass
class QpResult:
    ok: bool
    status: str
    delta0: np.ndarray  # (4,) first-step correction [ax, ay, az, yaw]
    iters: int
    solve_s: float


def _pattern_values(dense: np.ndarray, pattern: sp.csc_matrix) -> np.ndarray:
    cols = np.repeat(np.arange(pattern.shape[1]), np.diff(pattern.indptr))
    return dense[pattern.indices, cols]


def _csc(dense: np.ndarray, mask: np.ndarray) -> sp.csc_matrix:
    """CSC matrix with the structural pattern `mask` (explicit zeros kept) and the values of `dense`."""
    import scipy.sparse as sp

    pat = sp.csc_matrix(mask.astype(float))
    pat.sort_indices()
    out = pat.copy()
    out.data = _pattern_values(dense, pat)
    return out


class MpcQp:
    """The condensed QP over the four channels; `solve(theta)` returns the first move."""

    def __init__(self, models: dict[str, ChannelModel], cfg: QpConfig) -> None:
        self.cfg = cfg
        self.N = cfg.horizon
        self.M = block_matrix(cfg.horizon, cfg.moves)
        self.nu = self.M.shape[1]
        self.block_start = np.array([int(np.argmax(self.M[:, j] > 0)) for j in range(self.nu)])
        self.n_var = 4 * self.nu
        self._build(models)
        self._solver = None  # OSQP, set up at its first use (the compiled upper level never needs it)

    # ------------------------------------------------------------------ matrices
    def _build(self, models: dict[str, ChannelModel]) -> None:
        """The matrices for these models and self.cfg; built once per process for equal inputs (a campaign's
        flights, a parameter set back and forth) and copied from there, so no two controllers share an array."""
        key = pickle.dumps((list(models.items()), self.cfg))
        built = _BUILT.get(key)
        if built is None:
            scratch = object.__new__(type(self))  # (what __init__ set from cfg, then the matrices alone)
            vars(scratch).update({k: getattr(self, k) for k in ("cfg", "N", "M", "nu", "block_start", "n_var")})
            scratch._build_matrices(models)
            built = {k: v for k, v in vars(scratch).items() if k != "cfg"}
            if len(_BUILT) >= BUILT_KEEP:
                _BUILT.pop(next(iter(_BUILT)))
            _BUILT[key] = built
        vars(self).update(copy.deepcopy(built))

    def _build_matrices(self, models: dict[str, ChannelModel]) -> None:
        cfg, N, nu, M = self.cfg, self.N, self.nu, self.M
        self.models = models
        self.cc: dict[str, CondensedChannel] = {c: condense(models[c], cfg.ts_s, M) for c in CHANNELS}
        D = np.eye(N) - np.eye(N, k=-1)
        DM = D @ M
        e1 = np.zeros(N)
        e1[0] = 1.0
        P = np.zeros((self.n_var, self.n_var))
        self.G: dict[str, np.ndarray] = {}
        for i, c in enumerate(CHANNELS):
            cc = self.cc[c]
            wy = cfg.w_yaw if c == "yaw" else cfg.w_pos
            H = 2.0 * (wy * cc.Su.T @ cc.Su + cfg.w_u * M.T @ M + cfg.w_du * DM.T @ DM)
            s = slice(i * nu, (i + 1) * nu)
            P[s, s] = H
            # q_c = G_c @ [z0, w, delta_ss, delta_prev]
            self.G[c] = np.hstack([2.0 * wy * cc.Su.T @ cc.Sx, 2.0 * wy * cc.Su.T @ cc.Sw,
                                   (-2.0 * cfg.w_u * M.T @ np.ones(N))[:, None],
                                   (-2.0 * cfg.w_du * DM.T @ e1)[:, None]])
        self.P_dense = P
        # constraint matrix
        rows = []
        masks = []
        ident = np.eye(self.n_var)
        rows.append(ident)
        masks.append(ident > 0)
        kk = np.arange(N)
        tri = (self.block_start[None, :] <= kk[:, None])  # (N, nu): move j acts at step k
        rho = math.cos(math.pi / TILT_SIDES) * math.tan(cfg.tilt_max_rad)
        self.rho = rho
        phis = 2.0 * math.pi * np.arange(TILT_SIDES) / TILT_SIDES
        self.tilt_c, self.tilt_s = np.cos(phis), np.sin(phis)
        Tx, Ty, Tz = self.cc["x"].Tu, self.cc["y"].Tu, self.cc["z"].Tu
        tilt = np.zeros((N * TILT_SIDES, self.n_var))
        tmask = np.zeros_like(tilt, dtype=bool)
        for k in range(N):
            for j in range(TILT_SIDES):
                r = k * TILT_SIDES + j
                tilt[r, 0:nu] = self.tilt_c[j] * Tx[k]
                tilt[r, nu:2 * nu] = self.tilt_s[j] * Ty[k]
                tilt[r, 2 * nu:3 * nu] = -rho * Tz[k]
                tmask[r, 0:3 * nu] = np.tile(tri[k], 3)
        rows.append(tilt)
        masks.append(tmask)
        thr = np.zeros((N, self.n_var))
        thr[:, 2 * nu:3 * nu] = Tz
        thm = np.zeros_like(thr, dtype=bool)
        thm[:, 2 * nu:3 * nu] = tri
        rows.append(thr)
        masks.append(thm)
        self.A_dense = np.vstack(rows)
        self.A_mask = np.vstack(masks)
        self.P_mask = np.triu(np.kron(np.eye(4), np.ones((nu, nu))) > 0)
        self.n_con = self.A_dense.shape[0]
        box = np.concatenate([np.full(nu, cfg.da_max_mps2)] * 3 + [np.full(nu, cfg.dyaw_max_rad)])
        self.l = np.concatenate([-box, np.full(N * TILT_SIDES, -np.inf), np.zeros(N)])
        self.u = np.concatenate([box, np.zeros(N * TILT_SIDES), np.zeros(N)])
        self.t_k = kk * cfg.ts_s
        self.az_lo = -0.9 * cfg.g_mps2
        self.az_hi = cfg.az_max_mps2
        self._build_maps()

    def _build_maps(self) -> None:
        """theta = [z0_c, w_c, delta_ss_c, delta_prev_c for c in CHANNELS] + a_ref (3) + j_ref (3); then
        q = Q theta, the free response of a_x, a_y, a_z over the horizon F theta, and the moving bounds
        B theta (tilt rows, then thrust rows). Also P^-1 for the exact unconstrained minimiser."""
        N, nu = self.N, self.nu
        sizes = {c: self.G[c].shape[1] for c in CHANNELS}
        self.theta_slices: dict[str, tuple[slice, slice, int, int]] = {}
        o = 0
        for c in CHANNELS:
            nz = sizes[c] - 4
            self.theta_slices[c] = (slice(o, o + nz), slice(o + nz, o + nz + 2), o + nz + 2, o + nz + 3)
            o += sizes[c]
        self.o_aref, self.o_jref = o, o + 3
        n_theta = o + 6
        self.theta = np.zeros(n_theta)
        Q = np.zeros((self.n_var, n_theta))
        F = np.zeros((3 * N, n_theta))
        for i, c in enumerate(CHANNELS):
            zs, ws, _, _ = self.theta_slices[c]
            start = zs.start
            Q[i * nu:(i + 1) * nu, start:start + sizes[c]] = self.G[c]
            if i < 3:
                cc = self.cc[c]
                rows = slice(i * N, (i + 1) * N)
                F[rows, zs] = cc.Tx
                F[rows, ws] = cc.Tw
                F[rows, self.o_aref + i] = 1.0
                F[rows, self.o_jref + i] = self.t_k
        tilt = np.zeros((N * TILT_SIDES, 3 * N))
        for k in range(N):
            r = slice(k * TILT_SIDES, (k + 1) * TILT_SIDES)
            tilt[r, k] = self.tilt_c
            tilt[r, N + k] = self.tilt_s
            tilt[r, 2 * N + k] = -self.rho
        self.Q = Q
        self.B = np.vstack([tilt @ F, F[2 * N:]])  # (N*TILT_SIDES + N, n_theta)
        self.F = F
        self.P_inv = np.linalg.inv(self.P_dense)
        self.P_inv = 0.5 * (self.P_inv + self.P_inv.T)
        self._bounds = np.zeros(self.B.shape[0])
        self._x_exact: np.ndarray | None = None  # last exact solution, the next OSQP solve's warm start

    def rebuild(self, models: dict[str, ChannelModel], cfg: QpConfig) -> None:
        """New linearisation or weights (same horizon and moves): update P and A in place."""
        if cfg.horizon != self.cfg.horizon or cfg.moves != self.cfg.moves:
            self.__init__(models, cfg)
            return
        self.cfg = cfg
        self._build(models)
        if self._solver is not None:
            self._solver.update(Px=_pattern_values(self.P_dense, self._P_pat),
                                Ax=_pattern_values(self.A_dense, self._A_pat))
            self._solver.update_settings(time_limit=_time_limit(cfg), eps_abs=cfg.eps, eps_rel=cfg.eps)

    @property
    def solver(self):
        """The OSQP instance (osqp and scipy are imported, and the solver set up, at the first use)."""
        if self._solver is None:
            self._setup()
        return self._solver

    def _setup(self) -> None:
        import osqp

        cfg = self.cfg
        P = _csc(self.P_dense, self.P_mask)
        A = _csc(self.A_dense, self.A_mask)
        self._P_pat, self._A_pat = P, A
        self._solver = osqp.OSQP()
        self._solver.setup(P, np.zeros(self.n_var), A, self.l, self.u, verbose=False, warm_starting=True,
                          polishing=False, eps_abs=cfg.eps, eps_rel=cfg.eps, max_iter=cfg.max_iter,
                          check_termination=5, adaptive_rho_interval=25, time_limit=_time_limit(cfg))

    # ------------------------------------------------------------------ per step
    def vectors(self, z0: dict[str, np.ndarray], w: dict[str, np.ndarray], delta_ss: np.ndarray,
                delta_prev: np.ndarray, a_ref: np.ndarray, j_ref: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, l, u for the current state. z0/w per channel; delta_ss, delta_prev, a_ref, j_ref: (4,) / (3,)."""
        th = self.theta
        for i, c in enumerate(CHANNELS):
            zs, ws, i_ss, i_prev = self.theta_slices[c]
            th[zs] = z0[c]
            th[ws] = w[c]
            th[i_ss] = delta_ss[i]
            th[i_prev] = delta_prev[i]
        th[self.o_aref:self.o_aref + 3] = a_ref[:3]
        th[self.o_jref:self.o_jref + 3] = j_ref[:3]
        return self.vectors_theta(th)

    def vectors_theta(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q, l, u from a filled parameter vector (layout: `theta_slices`, `o_aref`, `o_jref`)."""
        q = self.Q @ theta
        b = np.dot(self.B, theta, out=self._bounds)
        nb, nt, N = self.n_var, self.N * TILT_SIDES, self.N
        l, u = self.l.copy(), self.u.copy()
        np.subtract(self.rho * self.cfg.g_mps2, b[:nt], out=u[nb:nb + nt])
        fz = b[nt:]
        np.subtract(self.az_lo, fz, out=l[nb + nt:nb + nt + N])
        np.subtract(self.az_hi, fz, out=u[nb + nt:nb + nt + N])
        return q, l, u

    def solve(self, q: np.ndarray, l: np.ndarray, u: np.ndarray) -> QpResult:
        t0 = time.perf_counter()
        self.solver.update(q=q, l=l, u=u)
        res = self.solver.solve(raise_error=False)
        dt = time.perf_counter() - t0
        status = res.info.status
        ok = status == OSQP_SOLVED and res.x is not None and bool(np.all(np.isfinite(res.x)))
        if ok:
            x = res.x
            nu = self.nu
            d0 = np.array([x[0], x[nu], x[2 * nu], x[3 * nu]])
        else:
            d0 = np.zeros(4)
        return QpResult(ok, status, d0, int(res.info.iter), dt)

    def solve_exact(self, q: np.ndarray, l: np.ndarray, u: np.ndarray) -> QpResult:
        """The unconstrained minimiser when it is feasible (then it is the QP's exact solution), else OSQP."""
        t0 = time.perf_counter()
        x = -(self.P_inv @ q)
        ax = self.A_dense @ x
        if bool(np.all(ax >= l)) and bool(np.all(ax <= u)):
            self._x_exact = x
            nu = self.nu
            d0 = np.array([x[0], x[nu], x[2 * nu], x[3 * nu]])
            return QpResult(True, OSQP_SOLVED, d0, 0, time.perf_counter() - t0)
        if self._x_exact is not None:
            # OSQP's own warm start is its last solve; the exact solutions since are the better guess
            self.solver.warm_start(x=self._x_exact, y=np.zeros(self.n_con))
            self._x_exact = None
        res = self.solve(q, l, u)
        res.solve_s = time.perf_counter() - t0
        return res

    def unconstrained(self, q: np.ndarray) -> np.ndarray:
        """The analytic minimiser -P^-1 q (for tests and checks)."""
        return -np.linalg.solve(self.P_dense, q)

    def cold_start(self) -> None:
        """Forget the previous solution (next solve starts from zero)."""
        self._x_exact = None
        self.solver.warm_start(x=np.zeros(self.n_var), y=np.zeros(self.n_con))
