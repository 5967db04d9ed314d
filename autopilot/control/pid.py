"""The PID cascade of eq. 13 (the lower level of the paper's hierarchy, and the honest baseline).

Outer loop (x, y, z): a_cmd = a_ref + K_p e + K_d e_dot + K_i int(e) per axis (feed-forward from the
reference acceleration; integral clamped to CTRL_I_LIM, frozen on the ground: anti-windup). The horizontal
command is limited to the tilt limit. The attitude setpoints come from inverting eq. 2's translational
rows exactly for the vehicle's current yaw psi (the tilt then points where the acceleration is wanted even
while the heading lags its reference, e.g. after a motor fault; the yaw loop tracks the reference yaw):
with A = (a_x, a_y, a_z + g),
  a_fwd = a_x cos psi + a_y sin psi,  a_left = -a_x sin psi + a_y cos psi,
  phi_d = asin(-a_left / |A|),  theta_d = atan2(a_fwd, a_z + g),  U1 = m A . b3 (b3: current body z axis).
Inner loops (roll, pitch, yaw): U_k = J_k (K_p e + K_i int(e) + K_d (rate_ref - rate)), plus the
cancellation of eq. 2's cross-coupling term w x J w. Their integrators, as PX4's rate controller's
(mc_rate_control), are what holds a torque the airframe model does not know (a weak motor, an offset centre of
mass): each is clamped to MC_RR_INT_LIM / MC_PR_INT_LIM / MC_YR_INT_LIM of the full torque the mixer can give
on that axis (two rotors at full thrust against two at none), and stops growing in the direction in which the
mixer saturated on the previous step (PX4's saturation-aware anti-windup). Gains are in acceleration units so
that they carry over to other airframes; docs/pid.md gives the tuning and its reasoning.
"""

from __future__ import annotations

import math

from autopilot.control.base import Airframe
from autopilot.control.mixer import mix, saturation
from autopilot.guidance.quintic import wrap_pi
from autopilot.types import ControlOutput, RefSample, SensorReading


class PidGains:
    __slots__ = ("pos_p", "pos_d", "pos_i", "z_p", "z_d", "z_i", "att_p", "att_d", "att_i", "yaw_p",
                 "yaw_d", "yaw_i", "i_lim", "tilt_max_rad", "int_lim_frac")

    def __init__(self, p) -> None:
        self.pos_p, self.pos_d, self.pos_i = p["CTRL_POS_P"], p["CTRL_POS_D"], p["CTRL_POS_I"]
        self.z_p, self.z_d, self.z_i = p["CTRL_Z_P"], p["CTRL_Z_D"], p["CTRL_Z_I"]
        self.att_p, self.att_d, self.att_i = p["CTRL_ATT_P"], p["CTRL_ATT_D"], p["CTRL_ATT_I"]
        self.yaw_p, self.yaw_d, self.yaw_i = p["CTRL_YAW_P"], p["CTRL_YAW_D"], p["CTRL_YAW_I"]
        self.i_lim = p["CTRL_I_LIM"]
        self.tilt_max_rad = math.radians(p["MPC_TILTMAX_AIR"])
        self.int_lim_frac = (p["MC_RR_INT_LIM"], p["MC_PR_INT_LIM"], p["MC_YR_INT_LIM"])


def torque_authority_radps2(af: Airframe) -> tuple[float, float, float]:
    """Full angular acceleration per axis from the mixer (eq. 1): two rotors at f_max against two at none."""
    f2 = 2.0 * af.f_max_n
    return f2 * af.arm_m / af.ixx, f2 * af.arm_m / af.iyy, f2 * af.km / af.kf / af.izz


def attitude_int_limits(g: PidGains, af: Airframe) -> tuple[float, float, float]:
    """Clamp of each attitude integral (rad s) so that K_i int(e) stays within MC_*R_INT_LIM of the authority."""
    auth = torque_authority_radps2(af)
    ki = (g.att_i, g.att_i, g.yaw_i)
    return tuple(f * a / k if k > 0.0 else 0.0 for f, a, k in zip(g.int_lim_frac, auth, ki, strict=True))

def _clamp(v: float, lim: float) -> float:
    return lim if v > lim else (-lim if v < -lim else v)


class PidCascade:
    """Eq. 13 as a cascade: position/altitude PID -> attitude setpoints -> attitude PID -> U -> rotors."""

    name = "pid"

    def __init__(self, params, airframe: Airframe | None = None) -> None:
        self.params = params
        self.af = airframe or Airframe.from_params(params)
        self.gains = PidGains(params)
        self.att_lim = attitude_int_limits(self.gains, self.af)
        params.subscribe(self._on_param)
        self.reset()

    def _on_param(self, name: str, value) -> None:
        if name.startswith(("CTRL_", "MPC_TILT", "MC_")):
            self.gains = PidGains(self.params)
        elif name.startswith("AP_"):
            self.af = Airframe.from_params(self.params)
        self.att_lim = attitude_int_limits(self.gains, self.af)

    def reset(self) -> None:
        self.ix = self.iy = self.iz = 0.0
        self.iroll = self.ipitch = self.iyaw = 0.0
        self.sat = NO_SAT  # per axis (more +, more -) the mixer could not give on the last step

    def acceleration_command(self, s: SensorReading, ref: RefSample, dt_s: float, on_ground: bool
                             ) -> tuple[float, float, float]:
        """The outer loop: commanded acceleration (ENU, m/s^2) with feed-forward and anti-windup."""
        g = self.gains
        px, py, pz = s.pos_m
        vx, vy, vz = s.vel_mps
        rx, ry, rz = ref.pos_m
        ex, ey, ez = rx - px, ry - py, rz - pz
        if not on_ground:
            lim = g.i_lim
            if g.pos_i > 0.0:
                self.ix = _clamp(self.ix + ex * dt_s, lim / g.pos_i)
                self.iy = _clamp(self.iy + ey * dt_s, lim / g.pos_i)
            if g.z_i > 0.0:
                self.iz = _clamp(self.iz + ez * dt_s, lim / g.z_i)
        ax = ref.acc_mps2[0] + g.pos_p * ex + g.pos_d * (ref.vel_mps[0] - vx) + g.pos_i * self.ix
        ay = ref.acc_mps2[1] + g.pos_p * ey + g.pos_d * (ref.vel_mps[1] - vy) + g.pos_i * self.iy
        az = ref.acc_mps2[2] + g.z_p * ez + g.z_d * (ref.vel_mps[2] - vz) + g.z_i * self.iz
        return ax, ay, az

    def update(self, s: SensorReading, ref: RefSample, dt_s: float, on_ground: bool) -> ControlOutput:
        ax, ay, az = self.acceleration_command(s, ref, dt_s, on_ground)
        return self.from_acceleration(s, ref, ax, ay, az, dt_s, on_ground)

    def from_acceleration(self, s: SensorReading, ref: RefSample, ax: float, ay: float, az: float,
                          dt_s: float, on_ground: bool) -> ControlOutput:
        """Attitude setpoints, inner loops and mixing for a commanded acceleration."""
        g, af = self.gains, self.af
        grav = af.g_mps2
        azg = az + grav
        if azg < 0.1 * grav:
            azg = 0.1 * grav  # never ask to fall faster than at 0.9 g
        # tilt limit on the horizontal command
        axy = math.hypot(ax, ay)
        axy_max = azg * math.tan(g.tilt_max_rad)
        if axy > axy_max:
            k = axy_max / axy
            ax, ay = ax * k, ay * k
        yaw_d = ref.yaw_rad
        yaw_now = s.euler_rad[2]  # the tilt is asked for in the heading the vehicle has
        cy, sy = math.cos(yaw_now), math.sin(yaw_now)
        a_fwd = ax * cy + ay * sy
        a_left = -ax * sy + ay * cy
        norm = math.sqrt(ax * ax + ay * ay + azg * azg)
        roll_d = math.asin(_clamp(-a_left / norm, 1.0))
        pitch_d = math.atan2(a_fwd, azg)
        qw, qx, qy, qz = s.quat
        b3x = 2.0 * (qx * qz + qw * qy)
        b3y = 2.0 * (qy * qz - qw * qx)
        b3z = 1.0 - 2.0 * (qx * qx + qy * qy)
        proj = ax * b3x + ay * b3y + azg * b3z
        if proj < 0.3 * norm:
            proj = 0.3 * norm
        u1 = af.mass_kg * proj
        roll, pitch, yaw = s.euler_rad
        wx, wy, wz = s.omega_radps
        e_r, e_p, e_y = roll_d - roll, pitch_d - pitch, wrap_pi(yaw_d - yaw)
        if not on_ground:
            sr, sp, sw = self.sat
            lr, lp, lw = self.att_lim
            if g.att_i > 0.0:
                self.iroll = _integrate(self.iroll, e_r * dt_s, lr, sr)
                self.ipitch = _integrate(self.ipitch, e_p * dt_s, lp, sp)
            if g.yaw_i > 0.0:
                self.iyaw = _integrate(self.iyaw, e_y * dt_s, lw, sw)
        u2 = af.ixx * (g.att_p * e_r + g.att_i * self.iroll - g.att_d * wx) - wy * wz * (af.iyy - af.izz)
        u3 = af.iyy * (g.att_p * e_p + g.att_i * self.ipitch - g.att_d * wy) - wx * wz * (af.izz - af.ixx)
        u4 = af.izz * (g.yaw_p * e_y + g.yaw_i * self.iyaw + g.yaw_d * (ref.yaw_rate_radps - wz))
        w, u = mix(u1, u2, u3, u4, af)
        sat_r, sat_p, sat_y = saturation(w, af)
        self.sat = (_short(u2, u[1], sat_r), _short(u3, u[2], sat_p), _short(u4, u[3], sat_y))
        return ControlOutput(u, w, (roll_d, pitch_d, yaw_d), {"a_cmd": (ax, ay, az)})


NO_SAT = ((False, False), (False, False), (False, False))


def _short(asked: float, given: float, rotors: tuple[bool, bool]) -> tuple[bool, bool]:
    """(more +, more -) saturated: the mixer gave less / more torque than asked, or a rotor is at a limit."""
    d = asked - given
    tol = 1e-9 + 1e-6 * abs(asked)
    return rotors[0] or d > tol, rotors[1] or d < -tol


def _integrate(i: float, de: float, lim: float, sat: tuple[bool, bool]) -> float:
    """One anti-windup integrator step: clamped to +-lim, and not grown in a saturated direction."""
    if (de > 0.0 and sat[0]) or (de < 0.0 and sat[1]):
        return i
    return _clamp(i + de, lim)
