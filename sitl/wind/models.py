"""The wind component base, the deterministic components (paper eq. 6, 8-10) and their sum (the random
sinusoid of eq. 6-7 is sitl/wind/random_sinusoid.py, the Dryden turbulence sitl/wind/dryden.py).

Every component has a Window (see sitl.wind.window) and is evaluated at the window-relative time tau; it is
zero outside its window. Velocities are ENU m/s. The per-call path uses Python floats and the math module
only; random draws are made up front (or in blocks) from a seeded numpy Generator.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.types import RefSample, Vec3
from sitl.wind.window import Window, known_duration

ZERO: Vec3 = (0.0, 0.0, 0.0)
TWO_PI = 2.0 * math.pi


class Component:
    """Base class: window handling; subclasses implement ``_at(tau, duration, pos_m, stage)``."""

    __slots__ = ("name", "window")
    # True when `_at` never reads pos_m: the wind of a stretch of flight is then a function of time and stage
    # only and `series_mps` gives it for many times at once (subclasses that implement `_series` say so)
    position_free = False

    def __init__(self, name: str, window: Window | None) -> None:
        self.name = name
        self.window = window if window is not None else Window()

    def velocity_mps(self, t_s: float, pos_m: Vec3, stage: RefSample) -> Vec3:
        span = self.window.span(t_s, stage)
        if span is None:
            return ZERO
        return self._at(span[0], span[1], pos_m, stage)

    def _at(self, tau: float, duration: float, pos_m: Vec3, stage: RefSample) -> Vec3:
        raise NotImplementedError

    def series_mps(self, t_s: np.ndarray, stage: RefSample) -> np.ndarray:
        """velocity_mps at each of the times t_s (n,) for one reference stage: (n, 3), element for element the
        same arithmetic as the per-call path (position-free components only)."""
        mask, tau, duration = self.window.span_series(t_s, stage)
        if len(t_s) and mask.all():  # the window open throughout: no masking (a fresh, writeable (n, 3) array)
            return np.require(self._series(tau, duration), dtype=float, requirements=["C", "W", "O"])
        out = np.zeros((len(t_s), 3))
        if mask.any():
            out[mask] = self._series(tau[mask], duration)
        return out

    def _series(self, tau: np.ndarray, duration: float) -> np.ndarray:
        raise NotImplementedError

    def series_steps(self, k0: int, n: int, dt_s: float, stage: RefSample) -> np.ndarray:
        """series_mps at the physics steps k0 .. k0 + n - 1 (t = k dt_s): a fresh (n, 3) array. A subclass may
        compute it in one compiled pass (random_sinusoid.RandomSinusoid), with the same numbers."""
        return self.series_mps(np.arange(k0, k0 + n) * dt_s, stage)

    def reset(self) -> None:
        """Forget any internal state (stateless components: nothing to do)."""


class Constant(Component):
    """V_B = V0, the constant part of eq. 6."""

    position_free = True

    __slots__ = ("v",)

    def __init__(self, velocity_mps: Vec3, window: Window | None = None) -> None:
        super().__init__("constant", window)
        self.v = vec3(velocity_mps)

    def _at(self, tau: float, duration: float, pos_m: Vec3, stage: RefSample) -> Vec3:
        return self.v

    def _series(self, tau, duration):
        return np.broadcast_to(np.array(self.v), (len(tau), 3))


class Sinusoid(Component):
    """Eq. 6 with fixed parameters: V_B(tau) = V0 + V_B sin(Omega tau + phase), per axis, one Omega."""

    position_free = True

    __slots__ = ("mean", "amp", "omega", "phase")

    def __init__(self, mean_mps: Vec3, amplitude_mps: Vec3, frequency_hz: float, phase_rad: float = 0.0,
                 window: Window | None = None) -> None:
        super().__init__("sinusoid", window)
        self.mean = vec3(mean_mps)
        self.amp = vec3(amplitude_mps)
        self.omega = TWO_PI * float(frequency_hz)
        self.phase = float(phase_rad)

    def _at(self, tau: float, duration: float, pos_m: Vec3, stage: RefSample) -> Vec3:
        s = math.sin(self.omega * tau + self.phase)
        m, a = self.mean, self.amp
        return (m[0] + a[0] * s, m[1] + a[1] * s, m[2] + a[2] * s)

    def _series(self, tau, duration):
        s = np.sin(self.omega * tau + self.phase)
        return np.array(self.mean) + np.array(self.amp) * s[:, None]


class Pulse(Component):
    """Eq. 8: V_B = k1(tau) V0 with k1 = 1 for t0 <= tau < tf, else 0.

    Either explicit ``t0_s``/``tf_s`` (window-relative) or ``duty`` in (0, 1]: on during the first duty
    fraction of the window's planned duration (off if that duration is unknown).
    """

    position_free = True

    __slots__ = ("v", "t0", "tf", "duty")

    def __init__(self, velocity_mps: Vec3, duty: float | None = None, t0_s: float = 0.0,
                 tf_s: float = math.inf, window: Window | None = None) -> None:
        super().__init__("pulse", window)
        self.v = vec3(velocity_mps)
        self.duty = duty
        self.t0 = float(t0_s)
        self.tf = float(tf_s)

    def _at(self, tau: float, duration: float, pos_m: Vec3, stage: RefSample) -> Vec3:
        if self.duty is None:
            return self.v if self.t0 <= tau < self.tf else ZERO
        if self.duty >= 1.0:
            return self.v
        if not known_duration(duration):
            return ZERO
        return self.v if tau < self.duty * duration else ZERO

    def _series(self, tau, duration):
        if self.duty is None:
            on = (self.t0 <= tau) & (tau < self.tf)
        elif self.duty >= 1.0:
            on = np.ones(tau.shape, bool)
        elif not known_duration(duration):
            on = np.zeros(tau.shape, bool)
        else:
            on = tau < self.duty * duration
        return np.where(on[:, None], np.array(self.v), 0.0)


class Step(Component):
    """Eq. 9: V_B = k2(tau) V0 with k2 = 1 for tau >= onset, else 0.

    The onset is ``t0_s`` (window-relative), or with ``duty`` in (0, 1] it is (1 - duty) * duration, so the
    step is on for the last duty fraction of the window (duty 1: the whole window, as in Table IV).
    """

    position_free = True

    __slots__ = ("v", "t0", "duty")

    def __init__(self, velocity_mps: Vec3, t0_s: float = 0.0, duty: float | None = None,
                 window: Window | None = None) -> None:
        super().__init__("step", window)
        self.v = vec3(velocity_mps)
        self.t0 = float(t0_s)
        self.duty = duty

    def _at(self, tau: float, duration: float, pos_m: Vec3, stage: RefSample) -> Vec3:
        if self.duty is None or self.duty >= 1.0:
            return self.v if tau >= self.t0 else ZERO
        if not known_duration(duration):
            return ZERO
        return self.v if tau >= (1.0 - self.duty) * duration else ZERO

    def _series(self, tau, duration):
        if self.duty is None or self.duty >= 1.0:
            on = tau >= self.t0
        elif not known_duration(duration):
            on = np.zeros(tau.shape, bool)
        else:
            on = tau >= (1.0 - self.duty) * duration
        return np.where(on[:, None], np.array(self.v), 0.0)


def fourier_coefficients(duty: float, harmonics: int) -> tuple[float, list[float], list[float]]:
    """Series of the unit pulse train p(tau) = 1 for (tau mod T) < duty T, else 0 (eq. 10, general duty).

    p(tau) = a0 + sum_{n=1..N} [a_n cos(n w0 tau) + b_n sin(n w0 tau)] with a0 = duty,
    a_n = sin(2 pi n duty) / (n pi), b_n = (1 - cos(2 pi n duty)) / (n pi). For duty 1/2 the cosine terms
    vanish and b_n = 2 / (n pi) for odd n: the paper's printed form V0/2 + sum V_n sin(n w0 t).
    """
    a = [math.sin(TWO_PI * n * duty) / (n * math.pi) for n in range(1, harmonics + 1)]
    b = [(1.0 - math.cos(TWO_PI * n * duty)) / (n * math.pi) for n in range(1, harmonics + 1)]
    return duty, a, b


def fourier_series(phase: np.ndarray, duty: float, harmonics: int) -> np.ndarray:
    """The N-harmonic unit pulse train at phase = tau / T (array; for tables and tests)."""
    a0, a, b = fourier_coefficients(duty, harmonics)
    out = np.full(np.shape(phase), a0, dtype=float)
    for n in range(1, harmonics + 1):
        x = TWO_PI * n * np.asarray(phase, dtype=float)
        out += a[n - 1] * np.cos(x) + b[n - 1] * np.sin(x)
    return out


class Fourier(Component):
    """Eq. 10: a periodic pulse of height V0, period T, duty D, approximated by N harmonics.

    V_B(tau) = V0 [D + sum_{n=1..N} (a_n cos(n w0 tau) + b_n sin(n w0 tau))], w0 = 2 pi / T; pulses start at
    the window start and every T after. For speed the N-harmonic series (not the ideal pulse) is tabulated over
    one period at 256 N points and linearly interpolated (error below 1e-4 V0).
    """

    position_free = True

    __slots__ = ("v", "period", "duty_frac", "harmonics", "_tab", "_m", "_tab_a")

    def __init__(self, velocity_mps: Vec3, period_s: float, duty: float, harmonics: int = 25,
                 window: Window | None = None) -> None:
        super().__init__("fourier", window)
        self.v = vec3(velocity_mps)
        self.period = float(period_s)
        self.duty_frac = float(duty)
        self.harmonics = int(harmonics)
        m = max(256 * self.harmonics, 1024)
        tab = fourier_series(np.arange(m + 1) / m, self.duty_frac, self.harmonics)
        self._tab = [float(x) for x in tab]
        self._tab_a = tab
        self._m = m

    def _at(self, tau: float, duration: float, pos_m: Vec3, stage: RefSample) -> Vec3:
        x = (tau / self.period) % 1.0 * self._m
        i = int(x)
        tab = self._tab
        g = tab[i] + (x - i) * (tab[i + 1] - tab[i])
        v = self.v
        return (v[0] * g, v[1] * g, v[2] * g)

    def _series(self, tau, duration):
        x = (tau / self.period) % 1.0 * self._m
        i = x.astype(np.int64)
        tab = self._tab_a
        g = tab[i] + (x - i) * (tab[i + 1] - tab[i])
        return np.array(self.v) * g[:, None]


class OneMinusCosine(Component):
    """Discrete gust: V = Vm/2 (1 - cos(pi s / d)) for 0 <= s < d (build-up length d, s = tau - t0), then Vm.

    With ``hold_s`` absent the gust holds Vm until the window closes (MIL-F-8785C's discrete gust). With
    ``hold_s`` given it holds Vm for hold_s and returns the same way, V = Vm/2 (1 + cos(pi r / d)) over d,
    then zero; hold_s = 0 gives the full "1-cosine" bump of length 2 d.
    """

    position_free = True

    __slots__ = ("v", "length", "t0", "hold")

    def __init__(self, amplitude_mps: Vec3, length_s: float, t0_s: float = 0.0, hold_s: float | None = None,
                 window: Window | None = None) -> None:
        super().__init__("one-minus-cosine", window)
        self.v = vec3(amplitude_mps)
        self.length = float(length_s)
        self.t0 = float(t0_s)
        self.hold = math.inf if hold_s is None else float(hold_s)

    def _at(self, tau: float, duration: float, pos_m: Vec3, stage: RefSample) -> Vec3:
        s = tau - self.t0
        if s < 0.0:
            return ZERO
        d = self.length
        if s < d:
            g = 0.5 * (1.0 - math.cos(math.pi * s / d))
        elif s < d + self.hold:
            return self.v
        else:
            r = s - d - self.hold
            if r >= d:
                return ZERO
            g = 0.5 * (1.0 + math.cos(math.pi * r / d))
        v = self.v
        return (v[0] * g, v[1] * g, v[2] * g)

    def _series(self, tau, duration):
        s, d = tau - self.t0, self.length
        r = s - d - self.hold
        g = np.where(s < 0.0, 0.0, np.where(s < d, 0.5 * (1.0 - np.cos(math.pi * s / d)), np.where(
            s < d + self.hold, 1.0, np.where(r >= d, 0.0, 0.5 * (1.0 + np.cos(math.pi * r / d))))))
        hold = (s >= d) & (s < d + self.hold)  # exactly V there (the reference returns it unscaled)
        out = np.array(self.v) * g[:, None]
        out[hold] = self.v
        return out


class Scenario:
    """A named sum of components: what load_wind returns (implements the WindModel protocol)."""

    def __init__(self, name: str, components: list, seed: int = 0, source: str = "") -> None:
        self.name = name
        self.components = list(components)
        self.seed = seed
        self.source = source
        self._cache: dict[tuple[str, int], tuple] = {}

    def _open(self, stage: RefSample) -> tuple:
        """The components whose window may open in this stage and leg (kept per stage and leg)."""
        key = (stage.stage, stage.leg)
        comps = self._cache.get(key)
        if comps is None:
            comps = tuple(c for c in self.components if c.window.may_open(stage.stage, stage.leg))
            self._cache[key] = comps
        return comps

    def velocity_mps(self, t_s: float, pos_m: Vec3, stage: RefSample) -> Vec3:
        if not self.components:
            return ZERO
        comps = self._open(stage)
        if len(comps) == 1:
            return comps[0].velocity_mps(t_s, pos_m, stage)
        vx = vy = vz = 0.0
        for c in comps:
            a, b, d = c.velocity_mps(t_s, pos_m, stage)
            vx += a
            vy += b
            vz += d
        return (vx, vy, vz)

    @property
    def position_free(self) -> bool:
        return all(c.position_free for c in self.components)

    def series_mps(self, t_s: np.ndarray, stage: RefSample) -> np.ndarray:
        """velocity_mps at each of the times t_s for one reference stage (position-free components only)."""
        comps = self._open(stage)
        if len(comps) == 1:
            return comps[0].series_mps(t_s, stage)
        out = np.zeros((len(t_s), 3))
        for c in comps:
            out += c.series_mps(t_s, stage)
        return out

    def series_steps_mps(self, k0: int, n: int, dt_s: float, stage: RefSample) -> np.ndarray:
        """series_mps at the physics steps k0 .. k0 + n - 1 (t = k dt_s), each component's in one pass where it
        has one (Component.series_steps): the same numbers."""
        comps = self._open(stage)
        if len(comps) == 1:
            return comps[0].series_steps(k0, n, dt_s, stage)
        out = np.zeros((n, 3))
        for c in comps:
            out += c.series_steps(k0, n, dt_s, stage)
        return out

    def reset(self) -> None:
        """Restart every stateful component from its seed (same wind again from t = 0)."""
        for c in self.components:
            c.reset()

    def __repr__(self) -> str:
        parts = ", ".join(f"{c.name}@{c.window.label}" for c in self.components)
        return f"Scenario({self.name!r}, seed={self.seed}, [{parts}])"


def vec3(v) -> Vec3:
    """Three numbers as a float 3-tuple (the components' parameters; shared by the wind modules)."""
    x, y, z = v
    return (float(x), float(y), float(z))


_SEED0 = np.random.SeedSequence(0)  # (seeds the copy's bit generator before its state is replaced: no OS entropy)


def copy_rng(rng: np.random.Generator) -> np.random.Generator:
    """An independent Generator in the same state (so reset() replays the same draws)."""
    g = np.random.Generator(type(rng.bit_generator)(_SEED0))
    g.bit_generator.state = rng.bit_generator.state
    return g
