"""The MPC QP's fast path (`MpcQp.solve_exact`) against OSQP solved tightly (eps 1e-9): equal within 1e-6 on
every decision variable, whether the exact unconstrained minimiser applies (no constraint binds) or OSQP is
needed (constraints bind); and the vectors assembled by matrix products equal the per-channel formulas."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_mpc import models, qp_config

from autopilot.control.mpc_qp import TILT_SIDES, MpcQp

TOL = 1e-6


def _random_problem(qp: MpcQp, rng, scale: float):
    z0 = {"x": scale * rng.normal(size=6), "y": scale * rng.normal(size=6), "z": scale * rng.normal(size=4),
          "yaw": scale * rng.normal(size=4)}
    d = scale * rng.normal(size=3)
    j = scale * rng.normal(size=3)
    w = {"x": np.array([d[0], j[0]]), "y": np.array([d[1], j[1]]), "z": np.array([d[2], j[2]]),
         "yaw": np.zeros(2)}
    dss = np.array([-d[0], -d[1], -d[2], 0.0])
    prev = 0.1 * rng.normal(size=4)
    a_ref = 2.0 * scale * rng.normal(size=3)
    return z0, w, dss, prev, a_ref, j


def _reference_vectors(qp: MpcQp, z0, w, dss, prev, a_ref, j):
    """The per-channel formulas of eq. 14-17 written out (what vectors() computed before it was one product)."""
    qs, free = [], []
    for i, c in enumerate(("x", "y", "z", "yaw")):
        theta = np.concatenate([z0[c], w[c], dss[i:i + 1], prev[i:i + 1]])
        qs.append(qp.G[c] @ theta)
        if i < 3:
            cc = qp.cc[c]
            free.append(cc.Tx @ z0[c] + cc.Tw @ w[c] + a_ref[i] + j[i] * qp.t_k)
    fx, fy, fz = free
    lo, hi = qp.l.copy(), qp.u.copy()
    nb, N = qp.n_var, qp.N
    tilt = (np.outer(fx, qp.tilt_c) + np.outer(fy, qp.tilt_s) - qp.rho * fz[:, None]).ravel()
    hi[nb:nb + N * TILT_SIDES] = qp.rho * qp.cfg.g_mps2 - tilt
    o = nb + N * TILT_SIDES
    lo[o:o + N] = qp.az_lo - fz
    hi[o:o + N] = qp.az_hi - fz
    return np.concatenate(qs), lo, hi


def test_vectors_equal_the_per_channel_formulas():
    qp = MpcQp(models(), qp_config())
    rng = np.random.default_rng(3)
    for _ in range(20):
        args = _random_problem(qp, rng, 0.5)
        for got, want in zip(qp.vectors(*args), _reference_vectors(qp, *args), strict=True):
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("scale", [0.02, 0.5])
def test_fast_path_equals_osqp(scale):
    """Small errors: the constraints stay inactive (exact path); large ones: they bind (OSQP path)."""
    rng = np.random.default_rng(17)
    fast, ref = MpcQp(models(), qp_config(eps=1e-9)), MpcQp(models(), qp_config(eps=1e-9))
    exact_used = osqp_used = 0
    for _ in range(25):
        q, lo, hi = fast.vectors(*_random_problem(fast, rng, scale))
        r_ref = ref.solve(q, lo, hi)
        x_ref = ref.solver.solve(raise_error=False).x
        r_fast = fast.solve_exact(q, lo, hi)
        assert r_fast.ok == r_ref.ok
        if not r_ref.ok:
            continue
        if r_fast.iters == 0:
            exact_used += 1
            x = -(fast.P_inv @ q)
            ax = fast.A_dense @ x
            assert np.all(ax >= lo) and np.all(ax <= hi)  # feasible: then it is the QP's unique minimiser
            np.testing.assert_allclose(x, x_ref, atol=TOL)
        else:
            osqp_used += 1
        np.testing.assert_allclose(r_fast.delta0, r_ref.delta0, atol=TOL)
    assert (exact_used > 0) if scale < 0.1 else (osqp_used > 0)
    assert math.isfinite(float(np.sum(fast.P_inv)))
