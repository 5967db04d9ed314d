"""The lockstep layouts of benchmarks/bench_lockstep.py end in the same bits as the flights stepped one after the
other (the benchmark checks it too, but only when `make bench` runs): the reduced step in both lockstep
layouts, and the column copy of the flight core's own quadrotor step (`kernels.quad_step`, Euler) through a
rest on the pad, a take-off and a touchdown. If quad_step's arithmetic changes, its column copy has to follow.
Batch sizes that are no multiple of a vector width, so the loops' remainders run too."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import bench_lockstep as bl  # noqa: E402


@pytest.mark.parametrize("B", [1, 7, 37])
def test_reduced_step_in_lockstep_equals_sequential_bit_for_bit(B):
    n = 3000
    wind = np.sin(np.arange(n) * bl.DT) * 3.0
    rows = bl.start(B)
    bl.sequential(rows, wind, n)
    for fn in (bl.lockstep, bl.lockstep_columns):
        cols = np.ascontiguousarray(bl.start(B).T)
        fn(cols, wind, n)
        assert np.array_equal(rows, cols.T), fn.__name__
    assert not np.array_equal(rows, bl.start(B))  # (the flights moved)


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
