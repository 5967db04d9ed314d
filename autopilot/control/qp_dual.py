"""A compiled dual active-set solver (Goldfarb & Idnani, 1983) for the MPC's small dense QP (eq. 17).

    minimise 1/2 x' P x + q' x   subject to   lo <= A x <= hi          (P positive definite, n ~ 32, m ~ 212)

Why this method for this problem: P is positive definite and the same for every solve of a flight (it changes
only with the linearisation), so its inverse Cholesky factor J0 = L^-T (P = L L') is computed once. The dual
method starts from the unconstrained minimiser x* = -P^-1 q, which `mpc_qp.solve_exact` already computes and
which is THE solution in most solves; when some rows are violated it adds the most violated one (scaled by the
row's norm), steps primal and dual variables so that the row becomes active while the others stay satisfied
as equalities, and drops a row whose multiplier would turn negative. Each add or drop is an O(n^2) update of J
and of the upper-triangular R (J' N = [R; 0], N the active normals) by Givens rotations: no factorisation per
solve. The answer is the QP's solution to rounding (no iteration tolerance like an ADMM's): it stops when no
row is violated by more than `tol` (in the row's own units per unit normal).

Warm start: the set of rows active at the end of the last solve (`warm` flags) is preferred when choosing the
next row to add (the most violated warm row first): on consecutive MPC problems it is usually the same set,
which avoids adds that are dropped again.

Each two-sided row i is two inequalities: k = i (lower, n_k = a_i, b_k = lo_i) and k = m + i (upper,
n_k = -a_i, b_k = -hi_i); n_k' x >= b_k. Infinite bounds are never violated. Multipliers lam >= 0 belong to
the active inequalities `act[:n_act]`; at the solution P x + q = sum_j lam_j n_act[j] (KKT stationarity).

Status codes: DUAL_OPTIMAL, DUAL_INFEASIBLE (no step can satisfy a violated row: the QP has no feasible point),
DUAL_MAX_ITER.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from autopilot.compiled_cache import track

DUAL_OPTIMAL = 0
DUAL_INFEASIBLE = 1
DUAL_MAX_ITER = 2
DEPENDENT_REL = 1e-12  # |J2' n_p|^2 below this fraction of |J' n_p|^2: n_p is in the span of the active rows


def dual_workspace(n_var: int, n_con: int) -> tuple[np.ndarray, ...]:
    """(J, R, d, z, r, lam, act, is_act, warm, ax): the solver's preallocated arrays."""
    return (np.zeros((n_var, n_var)), np.zeros((n_var, n_var)), np.zeros(n_var), np.zeros(n_var),
            np.zeros(n_var), np.zeros(n_var), np.zeros(n_var, dtype=np.int64),
            np.zeros(2 * n_con, dtype=np.int8), np.zeros(2 * n_con, dtype=np.int8), np.zeros(n_con))


def inverse_cholesky(P: np.ndarray) -> np.ndarray:
    """J0 = L^-T for P = L L' (so J0 J0' = P^-1): the solver's starting basis."""
    L = np.linalg.cholesky(P)
    return np.ascontiguousarray(np.linalg.inv(L).T)


@njit(cache=True)
def _normal_dot(A: np.ndarray, k: int, v: np.ndarray) -> float:
    """n_k' v for inequality k (lower rows k < m, upper rows k >= m)."""
    m = A.shape[0]
    i = k if k < m else k - m
    s = 0.0
    for j in range(A.shape[1]):
        s += A[i, j] * v[j]
    return s if k < m else -s


@njit(cache=True)
def _slack(A: np.ndarray, lo: np.ndarray, hi: np.ndarray, k: int, x: np.ndarray) -> float:
    """n_k' x - b_k (negative: violated)."""
    m = A.shape[0]
    if k < m:
        return _normal_dot(A, k, x) - lo[k]
    return hi[k - m] + _normal_dot(A, k, x)


@njit(cache=True)
def _most_violated(ax, lo, hi, anorm, is_act, warm, tol: float) -> int:
    """The most violated inactive inequality (a warm one first), or -1 when none is violated beyond tol."""
    m = ax.shape[0]
    best, best_v = -1, -tol
    best_w, best_wv = -1, -tol
    for i in range(m):
        for k in (i, m + i):
            if is_act[k] != 0:
                continue
            v = (ax[i] - lo[i] if k < m else hi[i] - ax[i]) / anorm[i]
            if v < best_v:
                best, best_v = k, v
            if warm[k] != 0 and v < best_wv:
                best_w, best_wv = k, v
    return best_w if best_w >= 0 else best


@njit(cache=True)
def _add(J, R, d, n_act: int) -> None:
    """Append the row whose d = J' n_p is given: rotate d[n_act:] into d[n_act] (columns of J with it)."""
    n = J.shape[0]
    for j in range(n - 1, n_act, -1):
        c, s = d[j - 1], d[j]
        h = math.hypot(c, s)
        if h == 0.0:
            continue
        c /= h
        s /= h
        d[j - 1] = h
        d[j] = 0.0
        for k in range(n):
            t1, t2 = J[k, j - 1], J[k, j]
            J[k, j - 1] = c * t1 + s * t2
            J[k, j] = -s * t1 + c * t2
    for i in range(n_act + 1):
        R[i, n_act] = d[i]


@njit(cache=True)
def _drop(J, R, lam, act, is_act, n_act: int, pos: int) -> None:
    """Remove active position `pos`; restore R's triangle by Givens rotations (rows of R, columns of J)."""
    n = J.shape[0]
    is_act[act[pos]] = 0
    for j in range(pos, n_act - 1):
        act[j] = act[j + 1]
        lam[j] = lam[j + 1]
        for i in range(j + 2):
            R[i, j] = R[i, j + 1]
    last = n_act - 1
    for i in range(n_act):
        R[i, last] = 0.0
    for j in range(pos, last):
        c, s = R[j, j], R[j + 1, j]
        h = math.hypot(c, s)
        if h == 0.0:
            continue
        c /= h
        s /= h
        R[j, j] = h
        R[j + 1, j] = 0.0
        for k in range(j + 1, last):
            t1, t2 = R[j, k], R[j + 1, k]
            R[j, k] = c * t1 + s * t2
            R[j + 1, k] = -s * t1 + c * t2
        for k in range(n):
            t1, t2 = J[k, j], J[k, j + 1]
            J[k, j] = c * t1 + s * t2
            J[k, j + 1] = -s * t1 + c * t2


@njit(cache=True)
def dual_solve(J0, A, anorm, lo, hi, x, J, R, d, z, r, lam, act, is_act, warm, ax, tol: float,
               max_iter: int) -> tuple[int, int, int]:
    """Solve from x = the unconstrained minimiser (overwritten with the solution).

    Returns (status, iterations (adds + drops), number of active inequalities). `warm` is read (preferred
    rows) and overwritten with the final active set; `act[:n_act]`, `lam[:n_act]` hold the active rows and
    their multipliers."""
    n = x.shape[0]
    m = A.shape[0]
    for i in range(n):  # (explicit loops: numba compiles slice assignment slowly)
        for j in range(n):
            J[i, j] = J0[i, j]
    for k in range(2 * m):
        is_act[k] = 0
    n_act = 0
    it = 0
    status = DUAL_OPTIMAL
    while True:
        for i in range(m):
            s = 0.0
            for j in range(n):
                s += A[i, j] * x[j]
            ax[i] = s
        p = _most_violated(ax, lo, hi, anorm, is_act, warm, tol)
        if p < 0:
            break
        lam_p = 0.0
        added = False
        while not added:
            it += 1
            if it > max_iter:
                status = DUAL_MAX_ITER
                break
            row = p if p < m else p - m
            sign = 1.0 if p < m else -1.0
            for j in range(n):  # d = J' n_p
                s = 0.0
                for i in range(n):
                    s += J[i, j] * A[row, i]
                d[j] = sign * s
            dd = 0.0
            d2 = 0.0
            for j in range(n):
                dd += d[j] * d[j]
                if j >= n_act:
                    d2 += d[j] * d[j]
            for i in range(n):  # z = J2 d2, the primal direction (keeps the active rows)
                s = 0.0
                for j in range(n_act, n):
                    s += J[i, j] * d[j]
                z[i] = s
            for i in range(n_act - 1, -1, -1):  # r = R^-1 d1, the dual direction
                s = d[i]
                for j in range(i + 1, n_act):
                    s -= R[i, j] * r[j]
                r[i] = s / R[i, i]
            t1, drop_at = np.inf, -1  # partial step: the first active multiplier to reach zero
            for j in range(n_act):
                if r[j] > 0.0 and lam[j] / r[j] < t1:
                    t1, drop_at = lam[j] / r[j], j
            t2 = np.inf  # full step: row p becomes active
            if d2 > DEPENDENT_REL * dd:
                zn = _normal_dot(A, p, z)
                if zn > 0.0:
                    t2 = -_slack(A, lo, hi, p, x) / zn
            t = t1 if t1 < t2 else t2
            if t == np.inf:
                status = DUAL_INFEASIBLE
                break
            for j in range(n_act):
                lam[j] -= t * r[j]
            lam_p += t
            if t2 < np.inf:
                for i in range(n):
                    x[i] += t * z[i]
            if t2 <= t1:
                _add(J, R, d, n_act)
                act[n_act] = p
                lam[n_act] = lam_p
                is_act[p] = 1
                n_act += 1
                added = True
            else:
                _drop(J, R, lam, act, is_act, n_act, drop_at)
                n_act -= 1
        if status != DUAL_OPTIMAL:
            break
    for k in range(2 * m):
        warm[k] = is_act[k]
    return status, it, n_act


# numba's cache stamp: this file and what its kernels call or read (autopilot/compiled_cache.py)
track(globals())
