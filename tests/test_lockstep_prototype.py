"""The column copy of the flight core's own quadrotor step in benchmarks/bench_lockstep.py (`quad_run_columns`:
`kernels.quad_step`, Euler, over one array per state variable) ends in the same bits as quad_step on each
flight, through a rest on the pad, a take-off and a touchdown. The benchmark checks this too, and its reduced
step's layouts as well, but only when `make bench` runs; this test fails as soon as quad_step's arithmetic
changes and its column copy does not follow. The batch sizes are no multiple of a vector width, so the loops'
remainders run too."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import bench_lockstep as bl  # noqa: E402


@pytest.mark.parametrize("B", [9, 37])  # (at least one flight of each kind)
def test_quad_step_in_lockstep_equals_quad_step_bit_for_bit_through_rest_takeoff_and_touchdown(B):
    n1, n = 3000, 12000  # the take-offs are in the air after 3 s; the sinking flights are down by 12 s
    p, S, A, C, wind, ws = bl.quad_start(B, n)
    cols = [np.ascontiguousarray(x.T) for x in (S, A, C)]
    work = (np.zeros((3, B)), np.zeros(B))
    kind = np.arange(B) % 8
    assert (A[kind == 7, 10] == 1.0).all() and (A[kind == 1, 10] == 0.0).all()
    for lo, hi in ((0, n1), (n1, n)):
        bl.sequential_quad(S, A, p, bl.DT, C, wind[lo:hi], ws, hi - lo)
        bl.quad_run_columns(cols[0], cols[1], p, bl.DT, cols[2], wind[lo:hi], ws, hi - lo, *work)
        assert np.array_equal(S, cols[0].T) and np.array_equal(A, cols[1].T)
        if lo == 0:
            assert (A[kind == 7, 10] == 0.0).all() and (S[kind == 7, 2] > 0.5).all()  # took off
    assert (A[kind == 0, 10] == 1.0).all() and (S[kind == 0, 2] == 0.0).all()  # rested on the pad throughout
    assert (A[kind == 1, 10] == 1.0).all() and (S[kind == 1, 2] == 0.0).all()  # touched down, at rest
