"""PX4's Follow Me (AUTO.FOLLOW_TARGET) on FOLLOW_TARGET messages from the ground station.

The vehicle keeps FLW_TGT_DST metres from the target at FLW_TGT_FA degrees from the target's heading (0 in
front, 180 behind; the heading is the target's course while it moves faster than 0.5 m/s, else the last one),
FLW_TGT_HT metres above home (FLW_TGT_ALT_M 0 and 1; this world is flat) or above the target's GPS altitude
(2), never below 1 m above home. The target position is low-pass filtered with FLW_TGT_RS (0 follows at once, 1
barely moves); the reference moves towards the follow point at up to FLW_TGT_MAX_VEL plus the target's
velocity, and the nose points at the target. Without target data it holds where it is.
"""

from __future__ import annotations

import math

from autopilot.types import RefSample, Vec3

MIN_ALT_M = 1.0
COURSE_MIN_MPS = 0.5


class FollowTarget:
    def __init__(self, params) -> None:
        self.params = params
        self.target: Vec3 | None = None  # filtered, local ENU (z above home)
        self.target_vel: Vec3 = (0.0, 0.0, 0.0)
        self.heading = 0.0
        self.last_update_s: float | None = None
        self.ref: Vec3 | None = None
        self.t_last: float | None = None

    def update_target(self, t_s: float, pos: Vec3, vel: Vec3 | None) -> None:
        rs = min(max(float(self.params["FLW_TGT_RS"]), 0.0), 1.0)
        if self.target is None:
            self.target = pos
        else:
            k = 1.0 - rs
            self.target = tuple(a + k * (b - a) for a, b in zip(self.target, pos, strict=True))
        if vel is not None and all(math.isfinite(v) for v in vel):
            self.target_vel = vel
            if math.hypot(vel[0], vel[1]) > COURSE_MIN_MPS:
                self.heading = math.atan2(vel[1], vel[0])
        self.last_update_s = t_s

    def follow_point(self) -> Vec3:
        p = self.params
        ang = self.heading + math.radians(float(p["FLW_TGT_FA"]))
        d = float(p["FLW_TGT_DST"])
        tx, ty, tz = self.target
        alt = float(p["FLW_TGT_HT"]) + (tz if int(p["FLW_TGT_ALT_M"]) == 2 else 0.0)
        return (tx + d * math.cos(ang), ty + d * math.sin(ang), max(alt, MIN_ALT_M))

    def reference(self, t_s: float, pos: Vec3, yaw: float) -> RefSample:
        if self.ref is None:
            self.ref, self.t_last = pos, t_s
        dt = max(0.0, t_s - self.t_last)
        self.t_last = t_s
        if self.target is None:
            return RefSample(self.ref, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), yaw, 0.0, "follow")
        goal = self.follow_point()
        vmax = max(float(self.params["FLW_TGT_MAX_VEL"]), 0.1)
        delta = [g - r for g, r in zip(goal, self.ref, strict=True)]
        dist = math.sqrt(sum(c * c for c in delta))
        speed = min(vmax, dist / 1.0)  # slow down within the last metre
        v = [c / dist * speed if dist > 1e-6 else 0.0 for c in delta]
        v = [v[0] + self.target_vel[0], v[1] + self.target_vel[1], v[2]]
        self.ref = tuple(r + vi * dt for r, vi in zip(self.ref, v, strict=True))
        look = math.atan2(self.target[1] - pos[1], self.target[0] - pos[0])
        yaw_d = look if math.hypot(self.target[0] - pos[0], self.target[1] - pos[1]) > 1.0 else yaw
        return RefSample(self.ref, tuple(v), (0.0, 0.0, 0.0), yaw_d, 0.0, "follow")
