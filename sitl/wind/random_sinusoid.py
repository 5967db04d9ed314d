"""The random sinusoid of paper eq. 6-7: a mean wind plus a sine whose amplitude, sign and whole number of
half-waves are drawn per interval of random length from the flight's seeded generator, in blocks, so the wind
depends on the seed only. Its series over many times or steps are compiled (sitl/wind/series_compiled.py) with
the per-call path's arithmetic.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.types import RefSample, Vec3
from sitl.wind.models import Component, copy_rng, vec3
from sitl.wind.window import Window


class RandomSinusoid(Component):
    """Eq. 6-7: V_B(tau) = V0 + s_k A_k sin(Omega_k (tau - tau_k)) on the k-th interval [tau_k, tau_k+1).

    Per interval k: its length L_k is uniform in ``interval_s``; the amplitude A_k is drawn per axis from the
    normal distribution of eq. 7, N(amplitude_mean, amplitude_sigma); the frequency (one for all axes, as in
    eq. 6) fits a whole number n_k of half-waves into the interval, Omega_k = pi n_k / L_k, with n_k uniform
    among the integers >= 1 that keep n_k / (2 L_k) inside ``frequency_hz`` (the nearest one if none does);
    the sign s_k = +-1 (phase 0 or pi) is a fair coin. The sine is zero at both ends of every interval, so
    V_B is continuous and passes through V0 at each boundary. Optional ``clip`` bounds each axis of the
    output to [lo, hi]. Draws come from ``rng`` in blocks of 256 intervals, so the sequence depends on the
    seed only, never on how often or how finely it is sampled.
    """

    position_free = True

    __slots__ = ("mean", "amp_mean", "amp_sigma", "interval", "freq", "clip", "_rng", "_seed_rng",
                 "_starts", "_amps", "_raw", "_signs", "_omegas", "_i", "_cur", "_bounds", "_sigma", "_amp0")

    BLOCK = 256

    def __init__(self, mean_mps: Vec3, amplitude_mean_mps: Vec3, amplitude_sigma_mps: Vec3,
                 rng: np.random.Generator, interval_s: tuple[float, float] = (1.0, 4.0),
                 frequency_hz: tuple[float, float] = (0.05, 0.5),
                 clip_mps: tuple[tuple[float, float], ...] | None = None, window: Window | None = None) -> None:
        super().__init__("random-sinusoid", window)
        self.mean = vec3(mean_mps)
        self.amp_mean = vec3(amplitude_mean_mps)
        self.amp_sigma = vec3(amplitude_sigma_mps)
        self.interval = (float(interval_s[0]), float(interval_s[1]))
        self.freq = (float(frequency_hz[0]), float(frequency_hz[1]))
        self.clip = None if clip_mps is None else tuple((float(lo), float(hi)) for lo, hi in clip_mps)
        clip = self.clip or ((0.0, 0.0),) * 3
        self._bounds = (np.array(self.mean), np.array([c[0] for c in clip]), np.array([c[1] for c in clip]))
        self._sigma, self._amp0 = np.array(self.amp_sigma), np.array(self.amp_mean)
        self._seed_rng = rng
        self.reset()

    def reset(self) -> None:
        self._rng = copy_rng(self._seed_rng)
        # the schedule as arrays (the compiled series reads them as they are): interval starts (k + 1,),
        # Omega_k (k,), s_k A_k (k, 3), A_k as drawn (k, 3), s_k (k,)
        self._starts = np.zeros(1)
        self._omegas = np.zeros(0)
        self._amps = np.zeros((0, 3))
        self._raw = np.zeros((0, 3))
        self._signs = np.zeros(0)
        self._i = 0
        self._cur: tuple | None = None
        # the first block is drawn when the wind is first asked for (_cover): the same draws in the same order
        # (only _extend draws from _rng), and building a scenario to check it (sitl campaign, before any worker
        # starts) needs no compiled code

    def _cover(self, tau: float) -> None:
        """The schedule drawn past tau (more intervals drawn never change a value)."""
        while len(self._omegas) == 0 or self._starts[-1] <= tau:
            self._extend()

    def _extend(self) -> None:
        """BLOCK more intervals (eq. 7-9): lengths, amplitudes, signs and whole numbers of half-waves, drawn in
        blocks from the flight's generator (lengths, the amplitudes' normals, the picks, the signs' coins, in
        that order). n_k = ceil(2 L_k f_lo), ..., floor(2 L_k f_hi) (the nearest when none fits), picked
        uniformly; Omega_k = pi n_k / L_k; the starts the running sum of the lengths (the arithmetic compiled:
        series_compiled.schedule_block; tests/test_wind_random.py holds it to the scalar recipe bit for bit)."""
        from sitl.wind.series_compiled import schedule_block

        n = self.BLOCK
        rng = self._rng
        lengths = rng.uniform(self.interval[0], self.interval[1], n)
        z = rng.standard_normal((n, 3))  # (rng.normal(0, 1): the same draws, the same numbers)
        pick = rng.uniform(0.0, 1.0, n)
        coin = rng.uniform(0.0, 1.0, n)
        starts, omegas, raw, signs, amps = schedule_block(lengths, z, pick, coin, self.freq[0], self.freq[1],
                                                          self._sigma, self._amp0, float(self._starts[-1]))
        self._starts = np.concatenate((self._starts, starts))
        self._omegas = np.concatenate((self._omegas, omegas))
        self._raw = np.concatenate((self._raw, raw))
        self._signs = np.concatenate((self._signs, signs))
        self._amps = np.concatenate((self._amps, amps))

    def schedule(self, until_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(interval starts, amplitudes A_k (k, 3) as drawn, signs s_k, Omega_k) covering [0, until_s)."""
        self._cover(until_s)
        k = int(np.searchsorted(self._starts, until_s, side="right"))
        return (self._starts[:k].copy(), self._raw[:k].copy(), self._signs[:k].copy(), self._omegas[:k].copy())

    def _at(self, tau: float, duration: float, pos_m: Vec3, stage: RefSample) -> Vec3:
        cur = self._cur  # (t_k, t_k+1, Omega_k, s_k A_k) of the interval used last, as floats
        if cur is None or not (cur[0] <= tau < cur[1]):
            self._cover(tau)
            starts = self._starts
            i = self._i = int(np.searchsorted(starts, tau, side="right")) - 1
            cur = self._cur = (starts[i].item(), starts[i + 1].item(), self._omegas[i].item(), self._amps[i].tolist())
        t0, _, omega, a = cur
        s = math.sin(omega * (tau - t0))
        m = self.mean
        v0, v1, v2 = m[0] + a[0] * s, m[1] + a[1] * s, m[2] + a[2] * s
        c = self.clip
        if c is not None:
            (l0, h0), (l1, h1), (l2, h2) = c
            v0 = l0 if v0 < l0 else (h0 if v0 > h0 else v0)
            v1 = l1 if v1 < l1 else (h1 if v1 > h1 else v1)
            v2 = l2 if v2 < l2 else (h2 if v2 > h2 else v2)
        return (v0, v1, v2)

    def series_steps(self, k0: int, n: int, dt_s: float, stage: RefSample) -> np.ndarray:
        """Component.series_steps in one compiled pass (series_compiled.sinusoid_steps): the times, the window's
        taus and the interval search of series_mps on np.arange(k0, k0 + n) * dt_s, without the arrays between."""
        from sitl.wind.series_compiled import sinusoid_steps

        mode, t_off, lo_t, hi_t, _ = self.window.step_span(stage)
        if mode == 0 or n <= 0:
            return np.zeros((max(n, 0), 3))
        t_last = (k0 + n - 1) * dt_s
        # (the schedule drawn past the last tau: more intervals drawn never change a value)
        self._cover(t_last if mode == 2 else t_last - t_off)
        mean, lo, hi = self._bounds
        out = np.empty((n, 3))
        self._i = sinusoid_steps(k0, n, dt_s, mode, t_off, lo_t, hi_t, self._starts, self._omegas, self._amps, mean,
                                 lo, hi, self.clip is not None, self._i, out)
        return out

    def _series(self, tau, duration):
        from sitl.wind.series_compiled import sinusoid_series

        if len(tau) == 0:
            return np.zeros((0, 3))
        self._cover(tau.max())
        mean, lo, hi = self._bounds
        out = np.empty((len(tau), 3))
        self._i = sinusoid_series(np.ascontiguousarray(tau, dtype=np.float64), self._starts, self._omegas,
                                  self._amps, mean, lo, hi, self.clip is not None, self._i, out)
        return out
