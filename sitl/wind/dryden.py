"""Dryden turbulence, MIL-F-8785C low-altitude form (h < 1000 ft).

Scales and intensities (h in feet, W20 = wind speed at 20 ft: 15 / 30 / 45 kt for light / moderate / severe):
  L_w = h,  L_u = L_v = h / (0.177 + 0.000823 h)^1.2
  sigma_w = 0.1 W20,  sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4
Spectra (one-sided, spatial frequency Omega in rad/m):
  Phi_u = sigma_u^2 (2 L_u / pi) / (1 + (L_u Omega)^2)
  Phi_v = sigma_v^2 (L_v / pi) (1 + 3 (L_v Omega)^2) / (1 + (L_v Omega)^2)^2   (and w with L_w, sigma_w)
equivalently the shaping filters sigma_u sqrt(2 L_u / (pi V)) / (1 + (L_u/V) s) and
sigma sqrt(L / (pi V)) (1 + sqrt(3) (L/V) s) / (1 + (L/V) s)^2 driven by unit white noise.

Implementation. Each axis is a unit-variance process in the normalised distance xi = (distance flown
through the air) / L, scaled by sigma(h) on output. Over one update the air distance is V dt, so
Delta = V dt / L, and the process is advanced by the EXACT discretisation of its shaping filter for that
Delta: x <- F(Delta) x + w, w ~ N(0, Q(Delta)) with F = exp(A Delta), Q = int_0^Delta e^{As} B B^T e^{A^T s} ds
(first order: F = e^{-Delta}, Q = 1 - e^{-2 Delta}). The samples therefore have exactly the Dryden
autocorrelation (R_u = sigma^2 e^{-|x|/L}, R_v = sigma^2 (1 - |x|/(2L)) e^{-|x|/L}) at the update instants, for
any update rate. Updates happen on a fixed grid of sim time (``update_hz``, default 100 Hz); between updates
the value is held (zero-order hold), so most calls cost a comparison and a return.

Airspeed V (converts spatial to temporal frequency): ``airspeed_mps`` pins it; otherwise
V = max(|reference velocity|, airspeed_min_mps) with airspeed_min_mps = 1 m/s (RotorPy's pinned value), the
reference velocity being ``stage.vel_mps`` (the plan's, so the wind does not depend on the controller).
Altitude h = pos_m[2] (ENU up, above the home level), clamped to [10 ft, 1000 ft]: the low-altitude model is
defined above 10 ft; above 1000 ft the medium/high-altitude model (not implemented) would apply.
Axes: u along the horizontal reference velocity (the last such direction when it is below 0.1 m/s; east before
any), v horizontal to its left, w up. Explicit ``sigma_mps``/``scale_m`` replace the altitude laws.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.types import RefSample, Vec3
from sitl.wind.models import ZERO, Component, copy_rng
from sitl.wind.window import Window

FT_M = 0.3048
KT_MPS = 1852.0 / 3600.0
W20_KT = {"light": 15.0, "moderate": 30.0, "severe": 45.0}
H_MIN_M = 10.0 * FT_M
H_MAX_M = 1000.0 * FT_M
SQRT3 = math.sqrt(3.0)
MAX_CATCHUP_STEPS = 10000


def low_altitude_parameters(h_m: float, w20_mps: float) -> tuple[float, float, float, float, float, float]:
    """(sigma_u, sigma_v, sigma_w [m/s], L_u, L_v, L_w [m]) of MIL-F-8785C at altitude h_m (clamped)."""
    h_ft = min(max(h_m, H_MIN_M), H_MAX_M) / FT_M
    k = 0.177 + 0.000823 * h_ft
    l_uv = h_ft / k**1.2 * FT_M
    sigma_w = 0.1 * w20_mps
    sigma_uv = sigma_w / k**0.4
    return (sigma_uv, sigma_uv, sigma_w, l_uv, l_uv, h_ft * FT_M)


def second_order_step(delta: float) -> tuple[float, float, float, float, float, float, float]:
    """Exact discretisation over normalised distance delta of x1' = x2, x2' = -x1 - 2 x2 + w (unit noise).

    Returns (F11, F12, F21, F22, L11, L21, L22): transition matrix and the Cholesky factor of Q(delta).
    The output x1 + sqrt(3) x2 then has unit variance and autocorrelation (1 - |d|/2) e^{-|d|}.
    """
    e = math.exp(-delta)
    f11, f12, f21, f22 = e * (1.0 + delta), e * delta, -e * delta, e * (1.0 - delta)
    i0, i1, i2 = (_moment(k, delta) for k in (0, 1, 2))  # int_0^delta s^k e^{-2s} ds
    q11, q12, q22 = i2, i1 - i2, i0 - 2.0 * i1 + i2
    l11 = math.sqrt(q11)
    l21 = q12 / l11 if l11 > 0.0 else 0.0
    l22 = math.sqrt(max(q22 - l21 * l21, 0.0))
    return f11, f12, f21, f22, l11, l21, l22


def _moment(k: int, d: float) -> float:
    """int_0^d s^k e^{-2s} ds, by its power series for small d (the closed form cancels badly there)."""
    if d < 0.1:
        total, coef = 0.0, 1.0
        for j in range(14):
            total += coef * d ** (k + j + 1) / (k + j + 1)
            coef *= -2.0 / (j + 1)
        return total
    e = math.exp(-2.0 * d)
    if k == 0:
        return (1.0 - e) / 2.0
    if k == 1:
        return (1.0 - e * (1.0 + 2.0 * d)) / 4.0
    return (1.0 - e * (1.0 + 2.0 * d + 2.0 * d * d)) / 4.0


class Dryden(Component):
    """Dryden turbulence (see the module docstring); seeded, zero-order hold at ``update_hz``."""

    __slots__ = ("w20", "sigma", "scale", "airspeed", "airspeed_min", "dt", "_seed_rng", "_rng", "_normals",
                 "_ni", "_k", "_t_last", "_next_t", "_held", "_xu", "_xv", "_xw", "_dir", "_coef_key",
                 "_coef")

    def __init__(self, rng: np.random.Generator, intensity: str | None = "light",
                 sigma_mps: Vec3 | None = None, scale_m: Vec3 | None = None, airspeed_mps: float | None = None,
                 airspeed_min_mps: float = 1.0, update_hz: float = 100.0, window: Window | None = None) -> None:
        super().__init__("dryden", window)
        if sigma_mps is not None and scale_m is not None:
            self.w20 = None
            self.sigma = tuple(float(x) for x in sigma_mps)
            self.scale = tuple(float(x) for x in scale_m)
        else:
            self.w20 = W20_KT[intensity or "light"] * KT_MPS
            self.sigma = self.scale = None
        self.airspeed = None if airspeed_mps is None else float(airspeed_mps)
        self.airspeed_min = float(airspeed_min_mps)
        self.dt = 1.0 / float(update_hz)
        self._seed_rng = rng
        self.reset()

    def reset(self) -> None:
        self._rng = copy_rng(self._seed_rng)
        self._normals: list[float] = []
        self._ni = 0
        self._k = -1  # grid index of the held state (-1: not started)
        self._t_last = -math.inf
        self._next_t = -math.inf
        self._held: Vec3 = ZERO
        self._xu = 0.0
        self._xv = [0.0, 0.0]
        self._xw = [0.0, 0.0]
        self._dir = (1.0, 0.0)
        self._coef_key: tuple[float, float] | None = None
        self._coef: tuple = ()

    def parameters(self, h_m: float) -> tuple[float, float, float, float, float, float]:
        """(sigma_u, sigma_v, sigma_w, L_u, L_v, L_w) used at altitude h_m."""
        if self.w20 is None:
            return (*self.sigma, *self.scale)
        return low_altitude_parameters(h_m, self.w20)

    def velocity_mps(self, t_s: float, pos_m: Vec3, stage: RefSample) -> Vec3:
        if self.window.span(t_s, stage) is None:
            return ZERO
        if self._t_last <= t_s < self._next_t:
            return self._held
        return self._update(t_s, pos_m, stage)

    def _at(self, tau: float, duration: float, pos_m: Vec3, stage: RefSample) -> Vec3:  # pragma: no cover
        raise NotImplementedError("Dryden overrides velocity_mps")

    def _normal(self) -> float:
        if self._ni >= len(self._normals):
            self._normals = self._rng.standard_normal(5 * 512).tolist()
            self._ni = 0
        x = self._normals[self._ni]
        self._ni += 1
        return x

    def _update(self, t_s: float, pos_m: Vec3, stage: RefSample) -> Vec3:
        if t_s < self._t_last:  # time went backwards: a new run, replay from the seed
            self.reset()
        k_target = math.floor(t_s / self.dt + 1e-9)
        vx, vy, vz = stage.vel_mps
        vh = math.hypot(vx, vy)
        if vh >= 0.1:
            self._dir = (vx / vh, vy / vh)
        speed = self.airspeed if self.airspeed is not None else max(math.sqrt(vh * vh + vz * vz),
                                                                     self.airspeed_min)
        h = min(max(pos_m[2], H_MIN_M), H_MAX_M)
        su, sv, sw, lu, lv, lw = self.parameters(h)
        nrm = self._normal
        if self._k < 0:  # start in the stationary distribution (no transient)
            self._xu = nrm()
            self._xv = [0.5 * nrm(), 0.5 * nrm()]
            self._xw = [0.5 * nrm(), 0.5 * nrm()]
            self._k = k_target
        steps = k_target - self._k
        if steps > 0:
            if steps > MAX_CATCHUP_STEPS:  # a long gap: one exact transition over all of it
                self._advance(speed * self.dt * steps, lu, lv, lw)
            else:
                coef = self._coefficients(speed * self.dt, lu, lv, lw)
                for _ in range(steps):
                    self._step(coef)
            self._k = k_target
        yu, yv, yw = su * self._xu, sv * (self._xv[0] + SQRT3 * self._xv[1]), sw * (self._xw[0] + SQRT3 *
                                                                                    self._xw[1])
        c, s = self._dir
        self._held = (yu * c - yv * s, yu * s + yv * c, yw)
        self._t_last = self._k * self.dt
        self._next_t = (self._k + 1) * self.dt
        if self._t_last > t_s:  # guard the ZOH interval against rounding of k * dt
            self._t_last = t_s
        return self._held

    def _coefficients(self, dist_m: float, lu: float, lv: float, lw: float) -> tuple:
        key = (dist_m, lu, lv, lw)
        if key != self._coef_key:
            du = dist_m / lu
            au = math.exp(-du)
            self._coef = (au, math.sqrt(-math.expm1(-2.0 * du)), second_order_step(dist_m / lv),
                          second_order_step(dist_m / lw))
            self._coef_key = key
        return self._coef

    def _advance(self, dist_m: float, lu: float, lv: float, lw: float) -> None:
        du = dist_m / lu
        self._step((math.exp(-du), math.sqrt(-math.expm1(-2.0 * du)), second_order_step(dist_m / lv),
                    second_order_step(dist_m / lw)))

    def _step(self, coef: tuple) -> None:
        au, bu, cv, cw = coef
        nrm = self._normal
        self._xu = au * self._xu + bu * nrm()
        for x, (f11, f12, f21, f22, l11, l21, l22) in ((self._xv, cv), (self._xw, cw)):
            n1, n2 = nrm(), nrm()
            x0, x1 = x[0], x[1]
            x[0] = f11 * x0 + f12 * x1 + l11 * n1
            x[1] = f21 * x0 + f22 * x1 + l21 * n1 + l22 * n2
