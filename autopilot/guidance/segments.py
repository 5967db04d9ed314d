"""Reference trajectories built from quintic segments (eq. 18), with heading (eq. 19).

A Segment is one leg from one point to the next, a quintic per axis plus a quintic yaw blend. A chain is a run
of legs between two stop points: its duration comes from the speed and acceleration limits (the rest-to-rest
quintic reaches 15/8 of its mean speed and 10/sqrt(3) D/T^2 of acceleration), shared between its legs in
proportion to their length; through a via point the velocity is the mean velocity across the two neighbouring
legs, the acceleration zero.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.guidance.quintic import (
    QUINTIC_PEAK_ACCEL,
    QUINTIC_PEAK_SPEED,
    heading_rad,
    quintic_coeffs,
    quintic_eval,
    quintic_position,
    wrap_pi,
)
from autopilot.types import RefSample, Vec3

MIN_HEADING_DIST_M = 0.5  # legs shorter than this horizontally keep the previous heading


@dataclass(frozen=True, slots=True)
class Limits:
    """Speed and acceleration limits that set segment times (from MPC_* parameters)."""

    v_xy_mps: float = 5.0
    v_up_mps: float = 3.0
    v_down_mps: float = 1.5
    a_xy_mps2: float = 3.0
    a_up_mps2: float = 4.0
    a_down_mps2: float = 3.0
    yaw_rate_radps: float = math.radians(45.0)


class Segment:
    """One leg: quintic in x, y, z (eq. 18) from t0 to t0 + T, and a yaw blend to the leg's heading."""

    __slots__ = ("t0", "T", "cx", "cy", "cz", "yaw0", "yaw1", "T_yaw", "stage", "leg", "heading",
                 "start", "end", "item", "stage_t0", "stage_duration")

    def __init__(self, t0: float, T: float, start: Vec3, end: Vec3, v0: Vec3, v1: Vec3,
                 a0: Vec3 = (0.0, 0.0, 0.0), a1: Vec3 = (0.0, 0.0, 0.0), yaw0: float = 0.0,
                 yaw1: float | None = None, yaw_rate: float = math.radians(45.0), stage: str = "cruise",
                 leg: int = 0, item: int = -1) -> None:
        self.t0, self.T = t0, max(T, 0.0)
        self.start, self.end = start, end
        self.cx = quintic_coeffs(start[0], v0[0], a0[0], end[0], v1[0], a1[0], self.T)
        self.cy = quintic_coeffs(start[1], v0[1], a0[1], end[1], v1[1], a1[1], self.T)
        self.cz = quintic_coeffs(start[2], v0[2], a0[2], end[2], v1[2], a1[2], self.T)
        dx, dy = end[0] - start[0], end[1] - start[1]
        self.heading = heading_rad(dx, dy) if math.hypot(dx, dy) >= MIN_HEADING_DIST_M else yaw0
        target = self.heading if yaw1 is None else yaw1
        self.yaw0 = yaw0
        self.yaw1 = yaw0 + wrap_pi(target - yaw0)
        dpsi = abs(self.yaw1 - self.yaw0)
        self.T_yaw = min(self.T, QUINTIC_PEAK_SPEED * dpsi / yaw_rate) if self.T > 0 else 0.0
        if dpsi > 0 and self.T_yaw < QUINTIC_PEAK_SPEED * dpsi / yaw_rate:
            self.T_yaw = QUINTIC_PEAK_SPEED * dpsi / yaw_rate  # a yaw slower than the leg spills over
        self.stage, self.leg, self.item = stage, leg, item
        self.stage_t0, self.stage_duration = t0, self.T

    @property
    def t_end(self) -> float:
        return self.t0 + self.T

    def _tau(self, t: float) -> float:
        """The segment's own time at t, held at its ends."""
        tau = t - self.t0
        return 0.0 if tau < 0.0 else (self.T if tau > self.T else tau)

    def position_m(self, t: float) -> Vec3:
        """sample(t).pos_m alone (quintic_position: quintic_eval's position term)."""
        tau = self._tau(t)
        return (quintic_position(self.cx, tau), quintic_position(self.cy, tau), quintic_position(self.cz, tau))

    def sample(self, t: float) -> RefSample:
        tau = self._tau(t)
        x, vx, ax = quintic_eval(self.cx, tau)
        y, vy, ay = quintic_eval(self.cy, tau)
        z, vz, az = quintic_eval(self.cz, tau)
        ty = t - self.t0
        if self.T_yaw <= 0.0 or ty >= self.T_yaw:
            yaw, yaw_rate = self.yaw1, 0.0
        else:
            ty = max(ty, 0.0)
            s = ty / self.T_yaw
            blend = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
            dblend = 30.0 * s * s * (1.0 - s) ** 2 / self.T_yaw
            yaw = self.yaw0 + (self.yaw1 - self.yaw0) * blend
            yaw_rate = (self.yaw1 - self.yaw0) * dblend
        return RefSample((x, y, z), (vx, vy, vz), (ax, ay, az), wrap_pi(yaw), yaw_rate, self.stage, self.leg,
                         self.stage_t0, self.stage_duration, self.heading, self.t0, self.T)


def chain_duration(points: list[Vec3], lim: Limits) -> float:
    """Duration of a rest-to-rest run through `points` (first = start) from the speed/acceleration limits."""
    h = up = dn = 0.0
    for a, b in zip(points, points[1:], strict=False):
        h += math.hypot(b[0] - a[0], b[1] - a[1])
        dz = b[2] - a[2]
        if dz > 0:
            up += dz
        else:
            dn -= dz
    t = 0.0
    for dist, v, acc in ((h, lim.v_xy_mps, lim.a_xy_mps2), (up, lim.v_up_mps, lim.a_up_mps2),
                         (dn, lim.v_down_mps, lim.a_down_mps2)):
        if dist > 0.0:
            t = max(t, QUINTIC_PEAK_SPEED * dist / v, math.sqrt(QUINTIC_PEAK_ACCEL * dist / acc))
    return t


def plan_chain(t0: float, points: list[Vec3], lim: Limits, yaw0: float, stage: str, first_leg: int,
               items: list[int] | None = None, yaws: list[float | None] | None = None) -> list[Segment]:
    """Segments from points[0] (at rest) through points[1:-1] (fly-through) to points[-1] (at rest)."""
    n = len(points) - 1
    if n <= 0:
        return []
    T = chain_duration(points, lim)
    lengths = [math.dist(a, b) for a, b in zip(points, points[1:], strict=False)]
    total = sum(lengths)
    times = [T * (L / total) if total > 0 else T / n for L in lengths]
    vel: list[Vec3] = [(0.0, 0.0, 0.0)] * (n + 1)
    for i in range(1, n):
        dt = times[i - 1] + times[i]
        a, b = points[i - 1], points[i + 1]
        vel[i] = ((b[0] - a[0]) / dt, (b[1] - a[1]) / dt, (b[2] - a[2]) / dt) if dt > 0 else (0.0, 0.0, 0.0)
    segs: list[Segment] = []
    t = t0
    yaw = yaw0
    for i in range(n):
        seg = Segment(t, times[i], points[i], points[i + 1], vel[i], vel[i + 1], yaw0=yaw,
                      yaw1=(yaws[i] if yaws else None), yaw_rate=lim.yaw_rate_radps, stage=stage,
                      leg=first_leg + i, item=(items[i] if items else -1))
        segs.append(seg)
        yaw = seg.yaw1
        t += times[i]
    for s in segs:
        s.stage_t0, s.stage_duration = t0, T
    return segs


class AtPoint:
    """Elements that stand at one point with one heading (`pos`, `yaw`): where they end and face."""

    __slots__ = ()

    @property
    def end(self) -> Vec3:
        return self.pos

    @property
    def yaw1(self) -> float:
        return self.yaw


class Hold(AtPoint):
    """A stationary reference (hold, loiter, delay) at a point and heading."""

    __slots__ = ("t0", "T", "pos", "yaw", "stage", "leg", "item", "heading")

    def __init__(self, t0: float, pos: Vec3, yaw: float, T: float = math.inf, stage: str = "hold",
                 leg: int = 0, item: int = -1) -> None:
        self.t0, self.T, self.pos, self.yaw, self.stage, self.leg, self.item = t0, T, pos, yaw, stage, leg, item
        self.heading = yaw

    @property
    def t_end(self) -> float:
        return self.t0 + self.T

    def sample(self, t: float) -> RefSample:
        return RefSample(self.pos, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), self.yaw, 0.0, self.stage, self.leg,
                         self.t0, self.T if math.isfinite(self.T) else 0.0, self.heading, self.t0,
                         self.T if math.isfinite(self.T) else 0.0)
