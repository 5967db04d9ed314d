"""Manual control (MANUAL_CONTROL sticks, QGroundControl's virtual joystick, MAVSDK ManualControl) as PX4 maps
it for a multicopter.

Sticks, normalized: pitch x and roll y in [-1, 1] (forward, right), throttle z in [0, 1] (0.5 centre), yaw r in
[-1, 1] (clockwise). Dead zone MPC_HOLD_DZ around the centres.
- Position (POSCTL): x, y -> horizontal velocity up to MPC_VEL_MANUAL along the heading; z -> climb rate up to
  MPC_Z_VEL_MAX_UP / _DN; r -> yaw rate up to MPC_MAN_Y_MAX. Centred sticks hold the position.
- Altitude (ALTCTL): x, y -> tilt up to MPC_MAN_TILT_MAX; z -> climb rate (the altitude is held); r -> yaw rate.
- Stabilized (and Manual, which a multicopter flies as Stabilized): x, y -> tilt; z -> thrust, rescaled so the
  centre is the hover thrust (PX4's MPC_THR_CURVE 0); r -> yaw rate.
- Acro: x, y, r -> body rates up to MC_ACRO_R_MAX, MC_ACRO_P_MAX, MC_ACRO_Y_MAX; z -> thrust as Stabilized.
RC loss: `rc_lost` is true once no stick input has come for COM_RC_LOSS_T (the commander calls it; the caller
scales the timeout by the speed factor as PX4 SITL does for links outside lockstep).
"""

from __future__ import annotations

import math

from autopilot.modes.attitude import AttitudeSetpoint
from autopilot.types import RefSample, Vec3

ATTITUDE_STICK_MODES = ("ALTCTL", "STABILIZED", "ACRO", "MANUAL")
LEASH_M = 3.0  # the position reference stays this close to the vehicle


def rc_lost(t_s: float, last_input_s: float | None, timeout_s: float) -> bool:
    """PX4's RC-loss condition: sticks were seen and nothing came for timeout_s."""
    return last_input_s is not None and t_s - last_input_s > timeout_s


def _clip(v: float, lo: float) -> float:
    return min(max(v, lo), 1.0) if math.isfinite(v) else (0.5 if lo == 0.0 else 0.0)


def _dz(v: float, dz: float) -> float:
    if abs(v) <= dz:
        return 0.0
    return math.copysign((abs(v) - dz) / (1.0 - dz), v)


class ManualSticks:
    def __init__(self, params) -> None:
        self.params = params
        self.x = self.y = self.r = 0.0
        self.z = 0.5
        self.last_input_s: float | None = None
        self.ref: Vec3 | None = None
        self.yaw_ref: float | None = None
        self.vz_int_alt: float | None = None
        self.t_last: float | None = None

    def update(self, t_s: float, x: float, y: float, z: float, r: float) -> None:
        self.x, self.y, self.z, self.r = _clip(x, -1.0), _clip(y, -1.0), _clip(z, 0.0), _clip(r, -1.0)
        self.last_input_s = t_s

    def reset(self) -> None:
        self.ref = self.yaw_ref = self.t_last = self.vz_int_alt = None

    def _dt(self, t_s: float) -> float:
        dt = 0.0 if self.t_last is None else max(0.0, t_s - self.t_last)
        self.t_last = t_s
        return dt

    def _climb(self) -> float:
        p = self.params
        c = _dz(2.0 * self.z - 1.0, float(p["MPC_HOLD_DZ"]))
        return c * (p["MPC_Z_VEL_MAX_UP"] if c > 0 else p["MPC_Z_VEL_MAX_DN"])

    def _yaw_rate(self) -> float:
        return -_dz(self.r, float(self.params["MPC_HOLD_DZ"])) * math.radians(self.params["MPC_MAN_Y_MAX"])

    def position_reference(self, t_s: float, pos: Vec3, yaw: float) -> RefSample:
        """POSCTL: a reference that moves with the stick velocity (ENU) and stops when the sticks centre."""
        p = self.params
        dt = self._dt(t_s)
        if self.ref is None:
            self.ref, self.yaw_ref = pos, yaw
        dz = float(p["MPC_HOLD_DZ"])
        fwd, right = _dz(self.x, dz) * p["MPC_VEL_MANUAL"], _dz(self.y, dz) * p["MPC_VEL_MANUAL"]
        c, s = math.cos(self.yaw_ref), math.sin(self.yaw_ref)
        vel = (fwd * c + right * s, fwd * s - right * c, self._climb())
        ref = [r + v * dt for r, v in zip(self.ref, vel, strict=True)]
        off = [a - b for a, b in zip(ref, pos, strict=True)]
        d = math.sqrt(sum(o * o for o in off))
        if d > LEASH_M:
            ref = [b + o * LEASH_M / d for b, o in zip(pos, off, strict=True)]
        ref[2] = max(ref[2], -1.0)
        self.ref = tuple(ref)
        rate = self._yaw_rate()
        self.yaw_ref += rate * dt
        return RefSample(self.ref, vel, (0.0, 0.0, 0.0), self.yaw_ref, rate, "manual")

    def attitude_setpoint(self, mode: str, t_s: float, vz_mps: float, tilt_rad: float, hover_thrust: float,
                          mass_kg: float, g_mps2: float) -> AttitudeSetpoint:
        p = self.params
        dt = self._dt(t_s)
        if mode == "ACRO":
            rates = (math.radians(p["MC_ACRO_R_MAX"]) * self.y, math.radians(p["MC_ACRO_P_MAX"]) * self.x,
                     -math.radians(p["MC_ACRO_Y_MAX"]) * self.r)
            return AttitudeSetpoint(body_rates=rates, thrust=self._thrust(hover_thrust))
        tilt = math.radians(p["MPC_MAN_TILT_MAX"])
        sp = AttitudeSetpoint(roll_rad=self.y * tilt, pitch_rad=self.x * tilt, yaw_rad=None,
                              yaw_rate_radps=self._yaw_rate())
        if mode == "ALTCTL":  # climb-rate loop on the vertical velocity, with a slow integrator
            err = self._climb() - vz_mps
            self.vz_int_alt = max(-3.0, min(3.0, (self.vz_int_alt or 0.0) + err * dt))
            az = 3.0 * err + 1.0 * self.vz_int_alt
            sp.force_n = mass_kg * (g_mps2 + az) / max(math.cos(tilt_rad), 0.5)
        else:
            sp.thrust = self._thrust(hover_thrust)
        return sp

    def _thrust(self, hover: float) -> float:
        z = self.z
        return z / 0.5 * hover if z <= 0.5 else hover + (z - 0.5) / 0.5 * (1.0 - hover)
