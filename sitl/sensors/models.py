"""The four simulated sensors. Each reads its SIM_* parameters at every sample (a change over MAVLink takes
effect at once) and draws from its own generator, seeded from the run's (a flight stays a pure function of its
seed). Noise is drawn in blocks of unit normals and scaled by the current parameters.

- IMU: specific force and body rate + white noise + bias (turn-on bias from the seed + random walk)
  + optional vibration noise growing with (rotor speed / max)^2.
- GPS: fixes at SIM_GPS_RATE_HZ, delivered SIM_GPS_DELAY_S late; position error = first-order Gauss-Markov
  (sigma SIM_GPS_H_NOISE / SIM_GPS_V_NOISE, correlation time SIM_GPS_TAU_S: the slowly wandering error of a
  real receiver) + white noise; velocity white noise; eph/epv from the same figures; SIM_GPS_USED satellites.
- Barometer: ISA pressure at the true altitude AMSL + white noise + random-walk drift.
- Magnetometer: the World Magnetic Model field at home (pygeomag, once per flight) rotated into the body
  frame + white noise.
"""

from __future__ import annotations

import functools
import math
import threading
from collections import deque

import numpy as np

from autopilot.estimation.measurements import BaroSample, GpsSample, ImuSample, MagSample
from autopilot.types import Quat, Vec3
from sitl.sensors import atmosphere

BLOCK = 1024
_SINGLES = 32  # draws converted one row at a time before a block is converted whole (arr.tolist(), 0.1-0.2 ms)


class _Normals:
    """Unit normal draws, `n` at a time, from a block refilled as needed (one numpy call per BLOCK samples).

    Blocks may be drawn ahead (`rows`, for the compiled sensors of a stretch): the model's generator serves
    nothing else once the model is built, so a block drawn early holds the numbers it would have held when
    drawn on demand, and the draws are the same, in the same order, either way. The block in use and those
    drawn ahead lie in one array (`buf`: rows 0 .. BLOCK - 1 the block in use), the blocks ahead drawn straight
    into it (standard_normal(out=...): the generator's numbers in its order, as block after block), so a
    stretch reads them without a copy and a block used up is dropped from the front as a view."""

    __slots__ = ("rng", "n", "buf", "block", "k", "_singles")

    def __init__(self, rng: np.random.Generator, n: int) -> None:
        self.rng, self.n = rng, n
        self.buf: np.ndarray | None = None  # the block in use, then the blocks drawn ahead of need, in order
        self.block: list | None = None  # the block in use as lists (made at the first draw from it)
        self.k = BLOCK  # the next draw's row in the block in use
        self._singles = 0  # draws from the block since it was last (re)entered, each converted as its own row

    @property
    def arr(self) -> np.ndarray | None:
        """The block in use (the compiled sensors read its rows, k on)."""
        return None if self.buf is None else self.buf[:BLOCK]

    def _next(self, fill=None) -> None:
        buf = self.buf
        if buf is not None and len(buf) > BLOCK:
            self.buf = buf[BLOCK:]
        elif fill is None:
            self.buf = self.rng.standard_normal((BLOCK, self.n))
        else:  # (the same numbers: fill is numpy's ziggurat, compiled)
            self.buf = np.empty((BLOCK, self.n))
            fill(self.rng, self.buf)
        self.block = None
        self._singles = 0
        self.k = 0

    def draw(self) -> list[float]:
        if self.k >= BLOCK:
            self._next()
        if self.block is None:
            if self._singles < _SINGLES:  # a few draws between compiled stretches: this row alone
                self._singles += 1
                row = self.buf[self.k].tolist()
                self.k += 1
                return row
            self.block = self.buf[:BLOCK].tolist()  # a run of draws (the step-by-step loop): the block once
        row = self.block[self.k]
        self.k += 1
        return row

    def rows(self, need: int, fill=None) -> np.ndarray:
        """The block in use and those drawn ahead as one (m, n) array whose row k is the next draw, with at
        least `need` rows from k on (more blocks drawn ahead as needed). `fill(rng, out)`: what draws the blocks
        ahead (default the generator's standard_normal(out=)); the compiled core passes its own
        (sitl/sensors/normals.py `fill_normals`: numpy's PCG64 and ziggurat compiled, the same numbers at
        about a third of numpy's cost)."""
        if self.k >= BLOCK:
            self._next(fill)
        buf = self.buf
        have = len(buf)
        if have - self.k < need:
            more = -(-(need - (have - self.k)) // BLOCK) * BLOCK
            grown = np.empty((have + more, self.n))
            grown[:have] = buf
            if fill is None:
                self.rng.standard_normal(out=grown[have:])
            else:
                fill(self.rng, grown[have:])
            self.buf = buf = grown  # (the block in use keeps its numbers: self.block stays valid)
        return buf

    def consumed(self, k_rows: int) -> None:
        """The draws taken from `rows()` up to row k_rows (the next draw is row k_rows): as many draws taken
        one at a time would leave the blocks."""
        b = k_rows // BLOCK
        if b == 0:
            self.k = k_rows
            return
        buf = self.buf
        if b * BLOCK >= len(buf):  # every row taken (k_rows == all of them): the next draw needs a new block
            self.buf, self.k = buf[len(buf) - BLOCK:], BLOCK
        else:
            self.buf, self.k = buf[b * BLOCK:], k_rows - b * BLOCK
        self.block = None
        self._singles = 0


def rotate_to_body(q: Quat, v: Vec3) -> Vec3:
    """R^T v for a body->world quaternion."""
    qw, qx, qy, qz = q
    x, y, z = v
    return (
        (1 - 2 * (qy * qy + qz * qz)) * x + 2 * (qx * qy + qw * qz) * y + 2 * (qx * qz - qw * qy) * z,
        2 * (qx * qy - qw * qz) * x + (1 - 2 * (qx * qx + qz * qz)) * y + 2 * (qy * qz + qw * qx) * z,
        2 * (qx * qz + qw * qy) * x + 2 * (qy * qz - qw * qx) * y + (1 - 2 * (qx * qx + qy * qy)) * z,
    )


class _Live:
    """Keeps the SIM_* values a sensor uses, re-read whenever a parameter changes (live, no per-sample
    table lookups)."""

    NAMES: tuple[str, ...] = ()

    def _bind(self, params) -> None:
        self.params = params
        self._reload()
        params.subscribe(lambda name, value: self._reload() if name in self.NAMES else None)

    def _reload(self) -> None:
        self.v = {n: float(self.params[n]) for n in self.NAMES}


class ImuModel(_Live):
    NAMES = ("SIM_GYRO_BIAS", "SIM_ACC_BIAS", "SIM_GYRO_NOISE", "SIM_ACC_NOISE", "SIM_ACC_VIB", "SIM_GYRO_RW",
             "SIM_ACC_RW")

    def __init__(self, params, rng: np.random.Generator) -> None:
        self._bind(params)
        turn_on = rng.standard_normal(6).tolist()
        self.gyro_bias_unit = turn_on[0:3]
        self.acc_bias_unit = turn_on[3:6]
        self.gyro_walk = [0.0, 0.0, 0.0]
        self.acc_walk = [0.0, 0.0, 0.0]
        self.noise = _Normals(rng, 12)

    def gyro_bias(self) -> Vec3:
        b = self.v["SIM_GYRO_BIAS"]
        u, w = self.gyro_bias_unit, self.gyro_walk
        return (b * u[0] + w[0], b * u[1] + w[1], b * u[2] + w[2])

    def accel_bias(self) -> Vec3:
        b = self.v["SIM_ACC_BIAS"]
        u, w = self.acc_bias_unit, self.acc_walk
        return (b * u[0] + w[0], b * u[1] + w[1], b * u[2] + w[2])

    def sample(self, t_s: float, dt_s: float, omega: Vec3, f_body: Vec3, rotor_frac2: float) -> ImuSample:
        p = self.v
        n = self.noise.draw()
        sg, sa = p["SIM_GYRO_NOISE"], p["SIM_ACC_NOISE"]
        vib = p["SIM_ACC_VIB"] * rotor_frac2
        if vib > 0.0:
            sa = math.sqrt(sa * sa + vib * vib)
        sq = math.sqrt(dt_s)
        rg, ra = p["SIM_GYRO_RW"] * sq, p["SIM_ACC_RW"] * sq
        gw, aw = self.gyro_walk, self.acc_walk
        gw[0] += rg * n[6]
        gw[1] += rg * n[7]
        gw[2] += rg * n[8]
        aw[0] += ra * n[9]
        aw[1] += ra * n[10]
        aw[2] += ra * n[11]
        b, u = p["SIM_GYRO_BIAS"], self.gyro_bias_unit
        bg = (b * u[0] + gw[0], b * u[1] + gw[1], b * u[2] + gw[2])
        b, u = p["SIM_ACC_BIAS"], self.acc_bias_unit
        ba = (b * u[0] + aw[0], b * u[1] + aw[1], b * u[2] + aw[2])
        return ImuSample(
            t_s, dt_s,
            (omega[0] + bg[0] + sg * n[0], omega[1] + bg[1] + sg * n[1], omega[2] + bg[2] + sg * n[2]),
            (f_body[0] + ba[0] + sa * n[3], f_body[1] + ba[1] + sa * n[4], f_body[2] + ba[2] + sa * n[5]),
        )


class GpsModel:
    def __init__(self, params, rng: np.random.Generator, frame) -> None:
        self.params = params
        self.frame = frame  # the world's geodetic projection (truth ENU -> lat, lon, alt)
        self.noise = _Normals(rng, 9)
        first = rng.standard_normal(3).tolist()
        self.err = [params["SIM_GPS_H_NOISE"] * first[0], params["SIM_GPS_H_NOISE"] * first[1],
                    params["SIM_GPS_V_NOISE"] * first[2]]  # start in the stationary distribution
        self.next_t = 0.0
        self.pending: deque[GpsSample] = deque()

    def due(self, t_s: float) -> bool:
        return t_s >= self.next_t - 1e-9

    def measure(self, t_s: float, pos: Vec3, vel: Vec3) -> None:
        """Take a fix of the truth at t_s (delivered SIM_GPS_DELAY_S later)."""
        p = self.params
        period = 1.0 / p["SIM_GPS_RATE_HZ"]
        self.next_t = t_s + period
        n = self.noise.draw()
        a = math.exp(-period / p["SIM_GPS_TAU_S"])
        b = math.sqrt(max(0.0, 1.0 - a * a))
        sh, sv, sw = p["SIM_GPS_H_NOISE"], p["SIM_GPS_V_NOISE"], p["SIM_GPS_WHITE"]
        e = self.err
        e[0] = a * e[0] + b * sh * n[0]
        e[1] = a * e[1] + b * sh * n[1]
        e[2] = a * e[2] + b * sv * n[2]
        x = pos[0] + e[0] + sw * n[3]
        y = pos[1] + e[1] + sw * n[4]
        z = pos[2] + e[2] + 1.5 * sw * n[5]
        svel = p["SIM_GPS_VELNOISE"]
        v = (vel[0] + svel * n[6], vel[1] + svel * n[7], vel[2] + svel * n[8])
        lat, lon, alt = self.frame.to_geodetic((x, y, z))
        sats = int(p["SIM_GPS_USED"])
        fix = 3 if sats >= 4 else 0
        eph = math.sqrt(2.0 * (sh * sh + sw * sw)) if fix else 100.0
        epv = math.sqrt(sv * sv + 2.25 * sw * sw) if fix else 100.0
        self.pending.append(GpsSample(t_s + p["SIM_GPS_DELAY_S"], lat, lon, alt, v, max(eph, 0.01),
                                      max(epv, 0.01), max(svel, 0.01) if fix else 100.0, fix, sats))

    def deliver(self, t_s: float) -> GpsSample | None:
        out = None
        while self.pending and self.pending[0].t_s <= t_s + 1e-9:
            out = self.pending.popleft()
        return out


class BaroModel:
    def __init__(self, params, rng: np.random.Generator, home_alt_m: float) -> None:
        self.params = params
        self.home_alt_m = home_alt_m
        self.noise = _Normals(rng, 2)
        self.drift_pa = 0.0
        self.next_t = 0.0
        self.last_t = 0.0

    def due(self, t_s: float) -> bool:
        return t_s >= self.next_t - 1e-9

    def sample(self, t_s: float, z_m: float) -> BaroSample:
        p = self.params
        self.next_t = t_s + 1.0 / p["SIM_BARO_RATE_HZ"]
        n = self.noise.draw()
        dt = max(0.0, t_s - self.last_t)
        self.last_t = t_s
        self.drift_pa += p["SIM_BARO_DRIFT"] * math.sqrt(dt) * n[1]
        alt = self.home_alt_m + z_m
        pres = atmosphere.pressure_pa(alt) + p["SIM_BARO_NOISE"] * n[0] + self.drift_pa
        return BaroSample(t_s, pres, atmosphere.temperature_k(alt) - 273.15)


@functools.cache
def _geomag():
    """One pygeomag model per process: its first calculation reads the WMM coefficients (~1 ms), each later one
    reuses them (~0.2 ms, the same numbers). A lock keeps calculations one at a time."""
    from pygeomag import GeoMag

    return GeoMag(), threading.Lock()


@functools.lru_cache(maxsize=64)
def earth_field_enu_gauss(lat_deg: float, lon_deg: float, alt_m: float, year: float = 2026.9) -> Vec3:
    """The World Magnetic Model's field (pygeomag) in ENU gauss (a pure function of its arguments: kept for the
    homes a process has seen, a campaign's flights share one)."""
    model, lock = _geomag()
    with lock:
        r = model.calculate(glat=lat_deg, glon=lon_deg, alt=alt_m / 1000.0, time=year)
    return (r.y * 1e-5, r.x * 1e-5, -r.z * 1e-5)  # nT (north, east, down) -> gauss (east, north, up)


class MagModel:
    def __init__(self, params, rng: np.random.Generator, home: tuple[float, float, float]) -> None:
        self.params = params
        self.field_enu = earth_field_enu_gauss(*home)  # once per flight: a quadcopter stays within km
        self.noise = _Normals(rng, 3)
        self.next_t = 0.0

    def due(self, t_s: float) -> bool:
        return t_s >= self.next_t - 1e-9

    def sample(self, t_s: float, q: Quat) -> MagSample:
        p = self.params
        self.next_t = t_s + 1.0 / p["SIM_MAG_RATE_HZ"]
        n = self.noise.draw()
        s = p["SIM_MAG_NOISE"]
        b = rotate_to_body(q, self.field_enu)
        return MagSample(t_s, (b[0] + s * n[0], b[1] + s * n[1], b[2] + s * n[2]))
