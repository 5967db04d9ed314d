"""Quintic segments (eq. 18), heading (eq. 19) and chain timing from the limits."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from autopilot.guidance.quintic import QUINTIC_PEAK_ACCEL, QUINTIC_PEAK_SPEED, quintic_coeffs, quintic_eval
from autopilot.guidance.segments import Limits, Segment, chain_duration, plan_chain


def test_each_quintic_meets_its_boundary_conditions():
    rng = random.Random(3)
    for _ in range(200):
        p0, v0, a0, p1, v1, a1 = (rng.uniform(-10, 10) for _ in range(6))
        T = rng.uniform(0.2, 30.0)
        c = quintic_coeffs(p0, v0, a0, p1, v1, a1, T)
        s0 = quintic_eval(c, 0.0)
        s1 = quintic_eval(c, T)
        assert s0 == pytest.approx((p0, v0, a0), abs=1e-9)
        assert s1 == pytest.approx((p1, v1, a1), rel=1e-7, abs=1e-7)


def test_rest_to_rest_peaks():
    D, T = 5.0, 10.0
    c = quintic_coeffs(0, 0, 0, D, 0, 0, T)
    ts = [T * k / 10000 for k in range(10001)]
    vmax = max(quintic_eval(c, t)[1] for t in ts)
    amax = max(abs(quintic_eval(c, t)[2]) for t in ts)
    assert vmax == pytest.approx(QUINTIC_PEAK_SPEED * D / T, rel=1e-6)
    assert amax == pytest.approx(QUINTIC_PEAK_ACCEL * D / T ** 2, rel=1e-4)


def test_chain_duration_respects_speed_and_accel_limits():
    lim = Limits(v_xy_mps=2.0, a_xy_mps2=1.0)
    pts = [(0.0, 0.0, 5.0), (10.0, 0.0, 5.0)]
    T = chain_duration(pts, lim)
    assert T == pytest.approx(max(QUINTIC_PEAK_SPEED * 10 / 2.0, math.sqrt(QUINTIC_PEAK_ACCEL * 10 / 1.0)))


def test_chain_through_via_points_is_continuous_and_ends_at_rest():
    pts = [(2.0, 0.0, 5.0), (6.0, 4.0, 5.0), (10.0, 4.0, 5.0), (14.0, 0.0, 5.0)]
    lim = Limits(v_xy_mps=0.9571067811865475)
    segs = plan_chain(10.0, pts, lim, 0.0, "cruise", 2)
    assert len(segs) == 3
    assert segs[0].t0 == 10.0
    assert segs[-1].t_end == pytest.approx(40.0, abs=1e-9)
    for a, b in zip(segs, segs[1:], strict=False):
        ra, rb = a.sample(a.t_end), b.sample(b.t0)
        assert ra.pos_m == pytest.approx(rb.pos_m, abs=1e-9)
        assert ra.vel_mps == pytest.approx(rb.vel_mps, abs=1e-9)
        assert ra.acc_mps2 == pytest.approx(rb.acc_mps2, abs=1e-9)
    end = segs[-1].sample(40.0)
    assert end.pos_m == pytest.approx(pts[-1]) and end.vel_mps == pytest.approx((0, 0, 0), abs=1e-12)
    # heading chi = atan2 of each leg (eq. 19), the yaw reference blends to it
    assert segs[0].heading == pytest.approx(math.pi / 4)
    assert segs[1].heading == pytest.approx(0.0)
    assert segs[2].heading == pytest.approx(-math.pi / 4)
    assert segs[0].sample(segs[0].t_end).yaw_rad == pytest.approx(math.pi / 4)


def test_position_alone_is_the_samples_position_bit_for_bit():
    """Segment.position_m (what the navigator's corner check reads) is sample().pos_m, before, inside and after."""
    rng = np.random.default_rng(3)
    for _ in range(200):
        a, b, v0, v1 = (tuple(rng.normal(0.0, 30.0, 3).tolist()) for _ in range(4))
        seg = Segment(float(rng.uniform(0, 50)), float(rng.uniform(0.5, 30)), a, b, v0, v1)
        for t in np.linspace(seg.t0 - 1.0, seg.t_end + 1.0, 37).tolist():
            assert seg.position_m(t) == seg.sample(t).pos_m
