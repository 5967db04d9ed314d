"""Random sinusoid (eq. 6-7): Gaussian amplitudes, random intervals, continuity, determinism per seed."""

from __future__ import annotations

import math

import numpy as np

from autopilot.types import RefSample
from sitl.wind import load_wind
from sitl.wind.random_sinusoid import RandomSinusoid
from sitl.wind.timeline import PaperTimeline

ORIGIN = (0.0, 0.0, 5.0)
ALWAYS = RefSample(ORIGIN)


def make(seed=0, **kw) -> RandomSinusoid:
    args = dict(mean_mps=(1.5, 0.5, 0.0), amplitude_mean_mps=(0.75, 0.25, 0.0),
                amplitude_sigma_mps=(0.25, 0.1, 0.0), rng=np.random.default_rng([seed, 0]),
                interval_s=(1.0, 4.0), frequency_hz=(0.05, 0.5))
    args.update(kw)
    return RandomSinusoid(**args)


def test_amplitudes_are_gaussian_with_the_given_mean_and_sigma():
    m = make()
    starts, amps, signs, omegas = m.schedule(50000.0)
    n = len(amps)
    assert n > 15000
    for ax, (mu, sigma) in enumerate(((0.75, 0.25), (0.25, 0.1))):
        a = amps[:, ax]
        assert abs(a.mean() - mu) < 4.0 * sigma / math.sqrt(n)
        assert abs(a.std(ddof=1) - sigma) < 4.0 * sigma / math.sqrt(2.0 * (n - 1))
        # Gaussian shape: fraction within one sigma (0.6827), binomial tolerance
        frac = np.mean(np.abs(a - mu) < sigma)
        assert abs(frac - 0.682689) < 4.0 * math.sqrt(0.682689 * 0.317311 / n)
    assert np.all(amps[:, 2] == 0.0)
    lengths = np.diff(starts)
    assert lengths.min() >= 1.0 and lengths.max() <= 4.0
    assert abs(lengths.mean() - 2.5) < 4.0 * (3.0 / math.sqrt(12.0)) / math.sqrt(len(lengths))
    f = omegas / (2 * math.pi)
    assert f.min() >= 0.05 - 1e-12 and f.max() <= 0.5 + 1e-12
    half_waves = omegas[:-1] * lengths / math.pi  # a whole number of half-waves per interval
    assert np.allclose(half_waves, np.round(half_waves), atol=1e-9) and half_waves.min() >= 1 - 1e-9
    assert set(np.unique(signs)) == {-1.0, 1.0}
    assert abs(np.mean(signs > 0) - 0.5) < 4.0 * 0.5 / math.sqrt(n)


def test_output_is_eq6_inside_each_interval_and_continuous():
    m = make()
    starts, amps, signs, omegas = m.schedule(200.0)
    for k in range(1, len(starts) - 1):
        v = m.velocity_mps(float(starts[k]), ORIGIN, ALWAYS)
        assert math.isclose(v[0], 1.5, abs_tol=1e-12) and math.isclose(v[1], 0.5, abs_tol=1e-12)
        mid = 0.5 * (starts[k] + starts[k + 1])
        v = m.velocity_mps(float(mid), ORIGIN, ALWAYS)
        expect = 1.5 + signs[k] * amps[k, 0] * math.sin(omegas[k] * (mid - starts[k]))
        assert math.isclose(v[0], expect, rel_tol=1e-12, abs_tol=1e-12)
    dt = 1e-3
    v = np.array([m.velocity_mps(float(t), ORIGIN, ALWAYS) for t in np.arange(0.0, 200.0, dt)])
    slope = np.max(np.abs(amps[:, :2]) * omegas[:, None], axis=0)  # |dV/dt| <= A Omega
    assert np.all(np.max(np.abs(np.diff(v[:, :2], axis=0)), axis=0) <= slope * dt * 1.0001)


def test_clip_bounds_the_output():
    m = make(amplitude_sigma_mps=(2.0, 2.0, 0.0), clip_mps=((0.0, 3.0), (0.0, 1.0), (0.0, 0.0)))
    v = np.array([m.velocity_mps(float(t), ORIGIN, ALWAYS) for t in np.arange(0.0, 300.0, 0.01)])
    assert v[:, 0].min() >= 0.0 and v[:, 0].max() <= 3.0 and v[:, 1].max() <= 1.0
    assert v[:, 0].max() == 3.0  # the clip is reached with these wide amplitudes


def series(model, ts):
    model.reset()
    tl = PaperTimeline()
    out = []
    for t in ts:
        pos, r = tl(float(t))
        out.append(model.velocity_mps(float(t), pos, r))
    return out


def test_same_seed_same_wind_bit_for_bit_other_seed_other_wind():
    ts = np.arange(0.0, 50.0, 0.01)
    a = series(load_wind("table3", 7), ts)
    b = series(load_wind("table3", 7), ts)
    c = series(load_wind("table3", 8), ts)
    assert a == b
    assert a != c
    w = load_wind("table3", 7)
    assert series(w, ts) == a and series(w, ts) == a  # reset() replays


def test_values_do_not_depend_on_how_often_it_is_sampled():
    fine = np.arange(0.0, 50.0, 0.001)
    coarse = fine[::37]
    a = series(load_wind("table3", 3), fine)
    b = series(load_wind("table3", 3), coarse)
    assert [a[i] for i in range(0, len(fine), 37)] == b


def test_table3_axes_and_ranges_per_stage():
    ts = np.arange(0.0, 50.0, 0.005)
    v = np.array(series(load_wind("table3", 1), ts))
    tl = PaperTimeline()
    legs = np.array([tl(float(t))[1].leg for t in ts])
    expect = {1: ((0, 0), (0, 3), (0, 0)), 5: ((0, 0), (0, 3), (0, 0)), 2: ((0, 2), (0, 1), (0, 0)),
              4: ((0, 2), (0, 1), (0, 0)), 3: ((0, 0), (0, 0), (0, 5))}
    for leg, ranges in expect.items():
        sel = v[legs == leg]
        for ax, (lo, hi) in enumerate(ranges):
            assert sel[:, ax].min() >= lo and sel[:, ax].max() <= hi
            if hi > lo:
                assert sel[:, ax].max() - sel[:, ax].min() > 0.1 * (hi - lo)  # it does vary


def _scalar_schedule(seed: int, n_blocks: int, interval_s, frequency_hz, block: int):
    """The interval draws of eq. 7-9 one interval at a time (the scalar recipe RandomSinusoid._extend's arrays
    follow): the same generator calls, then per interval the half-wave count, Omega_k and the running start."""
    rng = np.random.default_rng([seed, 0])
    starts, omegas, raw, amps = [0.0], [], [], []
    for _ in range(n_blocks):
        lengths = rng.uniform(interval_s[0], interval_s[1], block)
        a = rng.normal(0.0, 1.0, (block, 3)) * np.array((0.25, 0.1, 0.0)) + np.array((0.75, 0.25, 0.0))
        pick = rng.uniform(0.0, 1.0, block)
        signs = np.where(rng.uniform(0.0, 1.0, block) < 0.5, -1.0, 1.0)
        t = starts[-1]
        for k in range(block):
            length = float(lengths[k])
            lo = max(1, math.ceil(2.0 * length * frequency_hz[0] - 1e-9))
            hi = math.floor(2.0 * length * frequency_hz[1] + 1e-9)
            if hi < lo:
                lo = hi = max(1, round(2.0 * length * frequency_hz[1]))
            half_waves = lo + min(int(pick[k] * (hi - lo + 1)), hi - lo)
            omegas.append(math.pi * half_waves / length)
            t += length
            starts.append(t)
            row = tuple(float(x) for x in a[k])
            raw.append(row)
            amps.append(tuple(float(signs[k]) * x for x in row))
    return starts, omegas, raw, amps


def test_interval_draws_equal_the_scalar_recipe_bit_for_bit():
    """Also with intervals too short for a whole half-wave in the frequency range (the nearest count)."""
    cases = ((0, (1.0, 4.0), (0.05, 0.5)), (3, (0.2, 1.0), (0.6, 0.9)), (7, (1.0, 60.0), (0.01, 2.0)))
    for seed, interval, freq in cases:
        m = make(seed, interval_s=interval, frequency_hz=freq)
        m.schedule(0.0)  # the first block (drawn when first asked for)
        m.schedule(m._starts[-1] + 1.0)  # a second block
        n = len(m._omegas) // m.BLOCK
        starts, omegas, raw, amps = _scalar_schedule(seed, n, interval, freq, m.BLOCK)
        assert n >= 2 and m._starts.tolist() == starts and m._omegas.tolist() == omegas
        assert list(map(tuple, m._raw.tolist())) == raw and list(map(tuple, m._amps.tolist())) == amps
