"""The PID cascade of eq. 13 (the lower level of the paper's hierarchy, and the honest baseline).

Outer loop (x, y, z): a_cmd = a_ref + K_p e + K_d e_dot + K_i int(e) per axis (feed-forward from the
reference acceleration; integral clamped to CTRL_I_LIM, frozen on the ground: anti-windup). The horizontal
command is limited to the tilt limit. The attitude setpoints come from inverting eq. 2's translational
rows exactly for the reference yaw: with A = (a_x, a_y, a_z + g) and yaw psi,
  a_fwd = a_x cos psi + a_y sin psi,  a_left = -a_x sin psi + a_y cos psi,
  phi_d = asin(-a_left / |A|),  theta_d = atan2(a_fwd, a_z + g),  U1 = m A . b3 (b3: current body z axis).
Inner loops (roll, pitch, yaw): U_k = J_k (K_p e + K_i int(e) + K_d (rate_ref - rate)), plus the
cancellation of eq. 2's cross-coupling term w x J w. Gains are in acceleration units so that they carry over
to other airframes; docs/control.md gives the tuning and its reasoning.
"""

from __future__ import annotations

import math

from autopilot.control.base import Airframe
from autopilot.control.mixer import mix
from autopilot.guidance.quintic import wrap_pi
from autopilot.types import ControlOutput, RefSample, SensorReading


class PidGains:
    __slots__ = ("pos_p", "pos_d", "pos_i", "z_p", "z_d", "z_i", "att_p", "att_d", "att_i", "yaw_p",
                 "yaw_d", "yaw_i", "i_lim", "tilt_max_rad")

    def __init__(self, p) -> None:
        self.pos_p, self.pos_d, self.pos_i = p["CTRL_POS_P"], p["CTRL_POS_D"], p["CTRL_POS_I"]
        self.z_p, self.z_d, self.z_i = p["CTRL_Z_P"], p["CTRL_Z_D"], p["CTRL_Z_I"]
        self.att_p, self.att_d, self.att_i = p["CTRL_ATT_P"], p["CTRL_ATT_D"], p["CTRL_ATT_I"]
        self.yaw_p, self.yaw_d, self.yaw_i = p["CTRL_YAW_P"], p["CTRL_YAW_D"], p["CTRL_YAW_I"]
        self.i_lim = p["CTRL_I_LIM"]
        self.tilt_max_rad = math.radians(p["MPC_TILTMAX_AIR"])


def _clamp(v: float, lim: float) -> float:
    return lim if v > lim else (-lim if v < -lim else v)


class PidCascade:
    """Eq. 13 as a cascade: position/altitude PID -> attitude setpoints -> attitude PID -> U -> rotors."""

    name = "pid"

    def __init__(self, params, airframe: Airframe | None = None) -> None:
        self.params = params
        self.af = airframe or Airframe.from_params(params)
        self.gains = PidGains(params)
        params.subscribe(self._on_param)
        self.reset()

    def _on_param(self, name: str, value) -> None:
        if name.startswith(("CTRL_", "MPC_TILT")):
            self.gains = PidGains(self.params)
        elif name.startswith("AP_"):
            self.af = Airframe.from_params(self.params)

    def reset(self) -> None:
        self.ix = self.iy = self.iz = 0.0
        self.iroll = self.ipitch = self.iyaw = 0.0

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
        cy, sy = math.cos(yaw_d), math.sin(yaw_d)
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
            if g.att_i > 0.0:
                lim = g.i_lim / g.att_i
                self.iroll = _clamp(self.iroll + e_r * dt_s, lim)
                self.ipitch = _clamp(self.ipitch + e_p * dt_s, lim)
            if g.yaw_i > 0.0:
                self.iyaw = _clamp(self.iyaw + e_y * dt_s, g.i_lim / g.yaw_i)
        u2 = af.ixx * (g.att_p * e_r + g.att_i * self.iroll - g.att_d * wx) - wy * wz * (af.iyy - af.izz)
        u3 = af.iyy * (g.att_p * e_p + g.att_i * self.ipitch - g.att_d * wy) - wx * wz * (af.izz - af.ixx)
        u4 = af.izz * (g.yaw_p * e_y + g.yaw_i * self.iyaw + g.yaw_d * (ref.yaw_rate_radps - wz))
        w, u = mix(u1, u2, u3, u4, af)
        return ControlOutput(u, w, (roll_d, pitch_d, yaw_d), {"a_cmd": (ax, ay, az)})
