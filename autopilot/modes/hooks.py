"""The Autopilot's side of the extra modes (a mixin, so autopilot.py keeps only one-line hooks).

Public API for the MAVLink services: start_orbit, orbit_status, follow_target_update, manual_input,
set_offboard_attitude, set_home, set_roi (the link-time scale is the commander's). The hooks the Autopilot
calls: _mode_reference (a RefSample for ORBIT, FOLLOW, POSCTL with sticks, the attitude modes),
_mode_attitude (an AttitudeSetpoint or None), _mode_left (clean up), _mode_allowed (may this mode be
selected now) and _check_rc_loss.
"""

from __future__ import annotations

import math

from autopilot.modes.attitude import AttitudeControl, AttitudeSetpoint
from autopilot.modes.follow import FollowTarget
from autopilot.modes.manual import ATTITUDE_STICK_MODES, ManualSticks, rc_lost
from autopilot.modes.orbit import Orbit
from autopilot.types import RefSample, SensorReading, Vec3

EXTRA_MODES = ("ORBIT", "FOLLOW", *ATTITUDE_STICK_MODES)
RCL_ACTIONS = {1: "HOLD", 2: "RTL", 3: "LAND"}


class ModeHooks:
    def _init_modes(self) -> None:
        self.orbit: Orbit | None = None
        self.follow = FollowTarget(self.params)
        self.sticks = ManualSticks(self.params)
        self.offboard_att: AttitudeSetpoint | None = None
        self.offboard_kind = "position"  # the latest offboard setpoint: position | attitude
        self.home_position = self.home  # what HOME_POSITION reports (DO_SET_HOME changes it)
        self.return_point = (0.0, 0.0)  # where Return flies (local ENU)
        self.roi: Vec3 | None = None  # DO_SET_ROI_LOCATION (local ENU): Hold and Mission point the nose at it
        self._att = AttitudeControl(self.params, self.controller_airframe())

    def controller_airframe(self):
        af = getattr(self.controller, "af", None)
        if af is None:
            from autopilot.control.base import Airframe

            af = Airframe.from_params(self.params)
        return af

    # ------------------------------------------------------------------ public API
    def start_orbit(self, center: tuple[float, float] | None, alt_m: float | None, radius_m: float,
                    speed_mps: float, yaw_behaviour: int) -> tuple[bool, str]:
        """DO_ORBIT: center (local ENU) None = keep the current orbit's, else circle where the vehicle is."""
        if not self.armed or self.landed:
            return False, "not flying"
        pos, here_orbit = self.pos, self.orbit if self.mode == "ORBIT" else None
        if not math.isfinite(radius_m) or radius_m == 0.0:
            radius_m = here_orbit.radius_m if here_orbit is not None else 1.0
        if center is None:
            center = here_orbit.center if here_orbit is not None else (pos[0], pos[1])
        if alt_m is None or not math.isfinite(alt_m):
            alt_m = here_orbit.alt_m if here_orbit is not None else pos[2]
        if yaw_behaviour not in range(5):
            yaw_behaviour = here_orbit.yaw_behaviour if here_orbit is not None else 0
        if not all(math.isfinite(c) for c in center):
            return False, "orbit centre is not a finite position"
        self.queue = []
        self.orbit = Orbit(self.params, self.t_s, pos, self.yaw, center, max(alt_m, 0.5), radius_m, speed_mps,
                           yaw_behaviour)
        self._set_mode("ORBIT")
        return True, ""

    def orbit_status(self):
        """(signed radius m, centre ENU (x, y), altitude above home m) while orbiting, else None."""
        o = self.orbit if self.mode == "ORBIT" else None
        return None if o is None else (o.radius_m, o.center, o.alt_m)

    def follow_target_update(self, pos: Vec3, vel: Vec3 | None) -> None:
        self.follow.update_target(self.t_s, pos, vel)

    def manual_input(self, x: float, y: float, z: float, r: float) -> None:
        self.sticks.update(self.t_s, x, y, z, r)

    def set_offboard_attitude(self, sp: AttitudeSetpoint) -> None:
        self.offboard_att = sp
        self.offboard_kind = "attitude"

    def set_home(self, lla: tuple[float, float, float]) -> None:
        """DO_SET_HOME: the home position reported and the point Return flies to (the local frame's origin,
        and so relative altitudes, stay where the vehicle started)."""
        self.home_position = lla
        self.return_point = self.frame.horizontal_enu(lla[0], lla[1])

    def set_roi(self, roi: Vec3 | None) -> None:
        self.roi = roi

    # ------------------------------------------------------------------ hooks
    def _mode_allowed(self, mode: str) -> tuple[bool, str]:
        if mode == "FOLLOW" and (not self.armed or self.landed):
            return False, "not flying"
        if mode in ATTITUDE_STICK_MODES and self.sticks.last_input_s is None:
            return False, "no manual control input"
        if mode == "ORBIT":
            if not self.armed or self.landed:
                return False, "not flying"
            p = self.pos  # PX4: Orbit selected as a mode circles a centre 1 m away at 1 m/s
            return self.start_orbit((p[0] - 1.0, p[1]), None, 1.0, 1.0, 0)
        return True, ""

    def _mode_left(self, new_mode: str) -> None:
        if new_mode != "ORBIT":
            self.orbit = None
        if new_mode != "FOLLOW":
            self.follow.ref = None
        if new_mode not in ("POSCTL", *ATTITUDE_STICK_MODES):
            self.sticks.reset()
        self._att.yaw_hold = None

    def _here(self, s: SensorReading, stage: str) -> RefSample:
        return RefSample(s.pos_m, s.vel_mps, (0.0, 0.0, 0.0), s.euler_rad[2], 0.0, stage)

    def _mode_reference(self, t: float, s: SensorReading) -> RefSample | None:
        m = self.mode
        if m == "ORBIT" and self.orbit is not None:
            return self.orbit.reference(t, s.pos_m, s.euler_rad[2])
        if m == "FOLLOW":
            return self.follow.reference(t, s.pos_m, s.euler_rad[2])
        if m == "POSCTL" and self.sticks.last_input_s is not None:
            return self.sticks.position_reference(t, s.pos_m, s.euler_rad[2])
        if m in ATTITUDE_STICK_MODES:
            return self._here(s, "manual")
        if m == "OFFBOARD" and self.offboard_kind == "attitude" and self.offboard_att is not None:
            return self._here(s, "offboard")
        return None

    def _mode_attitude(self, t: float, s: SensorReading) -> AttitudeSetpoint | None:
        m = self.mode
        if m == "OFFBOARD" and self.offboard_kind == "attitude" and self.offboard_att is not None:
            return self.offboard_att
        if m in ATTITUDE_STICK_MODES:
            af = self._att.af
            tilt = math.acos(max(-1.0, min(1.0, math.cos(s.euler_rad[0]) * math.cos(s.euler_rad[1]))))
            return self.sticks.attitude_setpoint(m, t, s.vel_mps[2], tilt, self._att.hover_thrust(), af.mass_kg,
                                                 af.g_mps2)
        return None

    def _attitude_output(self, s: SensorReading, sp: AttitudeSetpoint, dt_s: float):
        """None while the setpoint cannot lift the vehicle off the ground (it idles there)."""
        af = self._att.af
        force = sp.force_n if sp.force_n is not None else self._att.force_of(sp.thrust)
        if self.landed and force < af.mass_kg * af.g_mps2:
            return None
        return self._att.output(s, sp, dt_s)

    def _point_at_roi(self, ref: RefSample, s: SensorReading) -> RefSample:
        if self.roi is None or self.mode not in ("HOLD", "MISSION"):
            return ref
        dx, dy = self.roi[0] - s.pos_m[0], self.roi[1] - s.pos_m[1]
        if math.hypot(dx, dy) > 1.0:
            ref.yaw_rad, ref.yaw_rate_radps = math.atan2(dy, dx), 0.0
        return ref

    def _check_rc_loss(self, t: float) -> None:
        manual = self.mode in ATTITUDE_STICK_MODES or self.mode == "POSCTL"
        if not manual or not self.armed or self.landed:
            return
        timeout = float(self.params["COM_RC_LOSS_T"]) * self.commander.link_time_scale
        if rc_lost(t, self.sticks.last_input_s, timeout):
            self.sticks.last_input_s = None  # once per loss
            action = RCL_ACTIONS.get(int(self.params["NAV_RCL_ACT"]))
            self.emit("critical", "manual control lost" + (f": switching to {action}" if action else ""))
            if action:
                self.set_mode(action)
