"""Attitude-level control for the modes that set attitude and thrust directly (Altitude, Stabilized, Acro,
offboard SET_ATTITUDE_TARGET): the inner loops of the PID cascade (eq. 13's attitude part) and the mixer.

Thrust is PX4's normalized collective thrust: a motor command in [0, 1] proportional to rotor speed (PX4's
default THR_MDL_FAC = 0), so the force is thrust^2 times the rotors' maximum; hover sits at
sqrt(m g / F_max) (about 0.61 for the default airframe, where PX4 SITL's x500 hovers too).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.control.mixer import mix
from autopilot.control.pid import PidGains
from autopilot.guidance.quintic import wrap_pi
from autopilot.types import ControlOutput, SensorReading


@dataclass(slots=True)
class AttitudeSetpoint:
    """Roll, pitch (FLU: positive pitch = nose down), yaw (ENU) in rad; yaw None = hold with yaw_rate only;
    body_rates (FLU rad/s) replace the angles when given; thrust normalized [0, 1] or force_n directly."""

    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float | None = None
    yaw_rate_radps: float = 0.0
    body_rates: tuple[float, float, float] | None = None
    thrust: float = 0.0
    force_n: float | None = None


class AttitudeControl:
    def __init__(self, params, airframe) -> None:
        self.params = params
        self.af = airframe
        self.yaw_hold: float | None = None

    def hover_thrust(self) -> float:
        af = self.af
        return math.sqrt(min(1.0, af.mass_kg * af.g_mps2 / (4.0 * af.f_max_n)))

    def force_of(self, thrust: float) -> float:
        t = min(max(thrust, 0.0), 1.0)
        return 4.0 * self.af.f_max_n * t * t

    def output(self, s: SensorReading, sp: AttitudeSetpoint, dt_s: float) -> ControlOutput:
        g, af = PidGains(self.params), self.af
        roll, pitch, yaw = s.euler_rad
        wx, wy, wz = s.omega_radps
        u1 = sp.force_n if sp.force_n is not None else self.force_of(sp.thrust)
        if sp.body_rates is not None:
            p_d, q_d, r_d = sp.body_rates
            u2 = af.ixx * g.att_d * (p_d - wx) - wy * wz * (af.iyy - af.izz)
            u3 = af.iyy * g.att_d * (q_d - wy) - wx * wz * (af.izz - af.ixx)
            u4 = af.izz * g.yaw_d * (r_d - wz)
            self.yaw_hold = None
            att = (roll, pitch, yaw)
        else:
            if sp.yaw_rad is not None:
                yaw_d = sp.yaw_rad
                self.yaw_hold = None
            else:
                if self.yaw_hold is None:
                    self.yaw_hold = yaw
                self.yaw_hold = wrap_pi(self.yaw_hold + sp.yaw_rate_radps * dt_s)
                yaw_d = self.yaw_hold
            e_r, e_p, e_y = sp.roll_rad - roll, sp.pitch_rad - pitch, wrap_pi(yaw_d - yaw)
            u2 = af.ixx * (g.att_p * e_r - g.att_d * wx) - wy * wz * (af.iyy - af.izz)
            u3 = af.iyy * (g.att_p * e_p - g.att_d * wy) - wx * wz * (af.izz - af.ixx)
            u4 = af.izz * (g.yaw_p * e_y + g.yaw_d * (sp.yaw_rate_radps - wz))
            att = (sp.roll_rad, sp.pitch_rad, yaw_d)
        w, u = mix(u1, u2, u3, u4, af)
        return ControlOutput(u, w, att, {"thrust": sp.thrust})
