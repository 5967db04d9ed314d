"""PX4's Orbit mode (MAV_CMD_DO_ORBIT, FlightTaskOrbit): circle a centre at a radius and tangential speed.

Radius > 0 circles clockwise seen from above, < 0 counter-clockwise; |radius| in [1, 1000] m. The speed is
limited to 10 m/s and to sqrt(|r| * MPC_ACC_HOR) (the centripetal acceleration). The vehicle first moves
radially onto the circle (at most the orbit speed) while it climbs or descends to the orbit altitude (at most
MPC_Z_VEL_MAX_UP / _DN); the tangential speed ramps up at MPC_ACC_HOR. Yaw behaviour as ORBIT_YAW_BEHAVIOUR:
0 front to the centre, 1 the initial heading, 2 uncontrolled (held), 3 front tangent to the circle, 4 (RC) held.
"""

from __future__ import annotations

import math

from autopilot.types import RefSample, Vec3

RADIUS_MIN_M, RADIUS_MAX_M, SPEED_MAX_MPS, SPEED_DEFAULT_MPS = 1.0, 1000.0, 10.0, 1.0
YAW_FRONT_TO_CENTER, YAW_INITIAL, YAW_UNCONTROLLED, YAW_TANGENT, YAW_RC = 0, 1, 2, 3, 4


class Orbit:
    def __init__(self, params, t_s: float, pos: Vec3, yaw: float, center: tuple[float, float], alt_m: float,
                 radius_m: float, speed_mps: float, yaw_behaviour: int) -> None:
        self.params = params
        self.center = center
        self.alt_m = alt_m
        self.radius_m = math.copysign(min(max(abs(radius_m), RADIUS_MIN_M), RADIUS_MAX_M), radius_m)
        self.yaw_behaviour = yaw_behaviour
        self.yaw0 = yaw
        self.t_last = t_s
        self.rho = math.hypot(pos[0] - center[0], pos[1] - center[1])
        self.theta = math.atan2(pos[1] - center[1], pos[0] - center[0])
        self.z = pos[2]
        self.v_tan = 0.0
        self.set_speed(speed_mps)

    def set_speed(self, speed_mps: float) -> None:
        v = SPEED_DEFAULT_MPS if not math.isfinite(speed_mps) or speed_mps <= 0 else speed_mps
        self.speed_mps = min(v, SPEED_MAX_MPS, math.sqrt(abs(self.radius_m) * self.params["MPC_ACC_HOR"]))

    @property
    def on_circle(self) -> bool:
        return abs(self.rho - abs(self.radius_m)) < 0.5

    def reference(self, t_s: float, pos: Vec3, yaw: float) -> RefSample:
        p = self.params
        dt = max(0.0, t_s - self.t_last)
        self.t_last = t_s
        r = abs(self.radius_m)
        # radial approach onto the circle
        dr = r - self.rho
        v_rad = math.copysign(min(abs(dr) / 0.5 if abs(dr) < 0.5 else self.speed_mps, self.speed_mps), dr)
        self.rho += v_rad * dt
        # vertical approach
        dz = self.alt_m - self.z
        vz_max = p["MPC_Z_VEL_MAX_UP"] if dz > 0 else p["MPC_Z_VEL_MAX_DN"]
        vz = math.copysign(min(abs(dz) / 0.5 if abs(dz) < 0.5 else vz_max, vz_max), dz)
        self.z += vz * dt
        # tangential speed ramps up once close to the circle
        target_v = self.speed_mps if abs(r - self.rho) < 0.3 * r + 0.5 else 0.0
        acc = p["MPC_ACC_HOR"]
        self.v_tan += max(-acc * dt, min(acc * dt, target_v - self.v_tan))
        direction = -1.0 if self.radius_m > 0 else 1.0  # clockwise from above = decreasing ENU angle
        omega = direction * self.v_tan / max(self.rho, 0.1)
        self.theta += omega * dt
        c, s = math.cos(self.theta), math.sin(self.theta)
        cx, cy = self.center
        ref_pos = (cx + self.rho * c, cy + self.rho * s, self.z)
        vel = (v_rad * c - self.rho * omega * s, v_rad * s + self.rho * omega * c, vz)
        acc_c = (-self.rho * omega * omega * c, -self.rho * omega * omega * s, 0.0)
        yaw_d, yaw_rate = self._yaw(yaw, omega, direction)
        return RefSample(ref_pos, vel, acc_c, yaw_d, yaw_rate, "orbit")

    def _yaw(self, yaw: float, omega: float, direction: float) -> tuple[float, float]:
        b = self.yaw_behaviour
        if b == YAW_FRONT_TO_CENTER:
            return self.theta + math.pi, omega
        if b == YAW_TANGENT:
            return self.theta + direction * 0.5 * math.pi, omega
        if b == YAW_INITIAL:
            return self.yaw0, 0.0
        return yaw, 0.0  # uncontrolled / RC: keep what it has
