"""Guided flight from outside the mission: DO_REPOSITION (goto) and offboard setpoints (SET_POSITION_TARGET_*).

A mixin of `autopilot.autopilot.Autopilot` (it uses the Autopilot's state: t_s, pos, yaw, queue, params,
commander); split out so that autopilot.py keeps arming, modes and the control step.
"""

from __future__ import annotations

import math

from autopilot.guidance.segments import Hold, Segment, plan_chain
from autopilot.navigator import limits_from_params
from autopilot.types import RefSample, Vec3


class GuidedApi:
    """goto, set_offboard_setpoint and the offboard reference (velocity-only setpoints integrate)."""

    offboard_sp: RefSample | None
    _offboard_vel_only: bool
    _offboard_t0: float
    _offboard_base: Vec3

    def goto(self, target: Vec3, yaw_rad: float | None = None,
             speed_mps: float | None = None) -> tuple[bool, str]:
        """Fly to a point and hold there (DO_REPOSITION); PX4 shows this as Hold."""
        if not self.armed or self.landed:
            return False, "not flying"
        if not all(math.isfinite(v) for v in target):
            return False, "target is not a finite position"
        lim = limits_from_params(self.params, speed_mps if speed_mps and speed_mps > 0 else
                                 self.speed_override_mps)
        seg = plan_chain(self.t_s, [self.pos, target], lim, self.yaw, "hold", 1)[0]
        if yaw_rad is not None:
            seg = Segment(seg.t0, seg.T, seg.start, seg.end, (0, 0, 0), (0, 0, 0), yaw0=self.yaw, yaw1=yaw_rad,
                          yaw_rate=lim.yaw_rate_radps, stage="hold")
        self.queue = [seg, Hold(seg.t_end, seg.end, seg.yaw1, math.inf, "hold")]
        self._set_mode("HOLD")
        return True, ""

    def set_offboard_setpoint(self, pos: Vec3 | None, vel: Vec3 = (0.0, 0.0, 0.0), yaw_rad: float | None = None,
                              yaw_rate_radps: float = 0.0) -> None:
        """An external setpoint (SET_POSITION_TARGET_*). pos None: velocity only (the reference position
        moves with the commanded velocity from where the vehicle is)."""
        yaw = self.yaw if yaw_rad is None else yaw_rad
        self.offboard_kind = "position"
        if pos is None:
            moving = self.offboard_sp is not None and self._offboard_vel_only
            base = self._offboard_ref(self.t_s).pos_m if moving else self.pos
            self._offboard_vel_only = True
            self._offboard_t0 = self.t_s
            self._offboard_base = base
            pos = base
        else:
            self._offboard_vel_only = False
        self.offboard_sp = RefSample(pos, vel, (0.0, 0.0, 0.0), yaw, yaw_rate_radps, "offboard")
        self.commander.offboard_seen()

    def _offboard_ref(self, t: float) -> RefSample:
        sp = self.offboard_sp
        if not self._offboard_vel_only:
            return sp
        dt = max(0.0, t - self._offboard_t0)
        b, v = self._offboard_base, sp.vel_mps
        pos = (b[0] + v[0] * dt, b[1] + v[1] * dt, max(b[2] + v[2] * dt, -1.0))
        return RefSample(pos, v, (0.0, 0.0, 0.0), sp.yaw_rad + sp.yaw_rate_radps * dt, sp.yaw_rate_radps, "offboard")
