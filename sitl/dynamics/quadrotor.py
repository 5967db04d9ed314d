"""Cross-shaped quadcopter, the paper's eq. 1-5, on Python floats (no small-array overhead).

State: position and velocity in the world frame (ENU), attitude quaternion body(FLU) -> world, body rates,
rotor speeds. Inputs: commanded rotor speeds, reached through a first-order motor lag (SIM_MOT_TAU) and
clipped to [SIM_MOT_WMIN, SIM_MOT_WMAX].

- eq. 1: F_i = k_f w_i^2, M_i = k_m w_i^2; U1 = sum F; U2 = (F1 - F2 - F3 + F4) L;
  U3 = (-F1 - F2 + F3 + F4) L; U4 = M1 - M2 + M3 - M4. Rotor 1 front-left, 2 front-right, 3 rear-right,
  4 rear-left (the layout these signs imply in FLU); the paper's lever arm L is used as written.
- eq. 2-3: translational acceleration R e3 U1 / m - g e3 - Phi / m; rotational
  J w_dot = M - w x J w + tau_gyro with tau_gyro = -w x (J_R Omega_R e3), Omega_R = w1 - w2 + w3 - w4.
  (The paper prints a minus on both gyroscopic terms; the cross product gives -w_y for roll and +w_x for
  pitch, which is what is used here.)
- eq. 4-5: Phi = mu v|v| per axis on the air-relative velocity v = V_C - V_B. paper-model.md: the paper
  writes Phi in newtons but subtracts it from accelerations, so Phi / m is applied.
- Integration: explicit Euler (the paper's, 1 ms) or classic RK4 over the rigid body; the motor lag is
  integrated exactly (exponential) in both. Attitude is a unit quaternion, renormalised each step.
- Ground contact at z = 0: no sinking; the vehicle stays put until U1 > m g (lift-off condition of §II.D).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.types import Quat, Vec3


@dataclass(slots=True)
class QuadParams:
    mass_kg: float = 1.5
    arm_m: float = 0.225
    kf: float = 8.048e-6
    km: float = 2.423e-7
    ixx: float = 0.0035
    iyy: float = 0.0035
    izz: float = 0.005
    jr: float = 6.0e-5
    mu: Vec3 = (0.10, 0.10, 0.20)
    motor_tau_s: float = 0.03
    w_min_radps: float = 0.0
    w_max_radps: float = 1100.0
    g_mps2: float = 9.81

    @classmethod
    def from_params(cls, p) -> QuadParams:
        """Build from the parameter table (autopilot.params.ParamStore)."""
        return cls(
            mass_kg=p["SIM_MASS"], arm_m=p["SIM_ARM_L"], kf=p["SIM_KF"], km=p["SIM_KM"],
            ixx=p["SIM_IXX"], iyy=p["SIM_IYY"], izz=p["SIM_IZZ"], jr=p["SIM_JR"],
            mu=(p["SIM_MU_X"], p["SIM_MU_Y"], p["SIM_MU_Z"]), motor_tau_s=p["SIM_MOT_TAU"],
            w_min_radps=p["SIM_MOT_WMIN"], w_max_radps=p["SIM_MOT_WMAX"], g_mps2=p["SIM_GRAVITY"],
        )

    def hover_radps(self) -> float:
        """Rotor speed at which the four rotors carry the weight: sqrt(m g / (4 k_f))."""
        return math.sqrt(self.mass_kg * self.g_mps2 / (4.0 * self.kf))


def quat_to_euler(q: Quat) -> Vec3:
    """ZYX Euler angles (roll, pitch, yaw) of a body->world quaternion."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    pitch = math.asin(1.0 if s > 1.0 else (-1.0 if s < -1.0 else s))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return (roll, pitch, yaw)


def euler_to_quat(roll: float, pitch: float, yaw: float) -> Quat:
    cr, sr = math.cos(roll * 0.5), math.sin(roll * 0.5)
    cp, sp = math.cos(pitch * 0.5), math.sin(pitch * 0.5)
    cy, sy = math.cos(yaw * 0.5), math.sin(yaw * 0.5)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


class Quadrotor:
    """The 6-DOF model. Public state attributes are plain floats/tuples, read by sensors and the log."""

    __slots__ = (
        "p", "t_s", "pos_m", "vel_mps", "quat", "omega_radps", "rotor_radps", "on_ground",
        "integrator", "last_force_n", "last_accel_body", "last_u", "_lag_key", "_lag_a", "thrust_factor",
    )

    def __init__(self, params: QuadParams | None = None, integrator: str = "euler",
                 pos_m: Vec3 = (0.0, 0.0, 0.0), yaw_rad: float = 0.0) -> None:
        if integrator not in ("euler", "rk4"):
            raise ValueError(f"unknown integrator {integrator!r} (euler | rk4)")
        self.p = params or QuadParams()
        self.integrator = integrator
        self.t_s = 0.0
        self.pos_m: Vec3 = pos_m
        self.vel_mps: Vec3 = (0.0, 0.0, 0.0)
        self.quat: Quat = euler_to_quat(0.0, 0.0, yaw_rad)
        self.omega_radps: Vec3 = (0.0, 0.0, 0.0)
        self.rotor_radps: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
        self.on_ground = pos_m[2] <= 0.0
        self.last_force_n: Vec3 = (0.0, 0.0, 0.0)  # wind load Phi (eq. 4), world frame, N
        self.last_accel_body: Vec3 = (0.0, 0.0, 0.0)  # specific force in body frame (IMU)
        self.last_u: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
        self._lag_key: tuple[float, float] | None = None
        self._lag_a = 1.0
        self.thrust_factor: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)  # injected motor faults

    # ------------------------------------------------------------------ eq. 1
    def inputs(self, w: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
        """Motion modes U = [U1, U2, U3, U4] from rotor speeds (eq. 1)."""
        p = self.p
        k = self.thrust_factor  # a failed motor (sitl/faults.py) gives k < 1 of its thrust and drag torque
        w1s, w2s, w3s, w4s = w[0] * w[0] * k[0], w[1] * w[1] * k[1], w[2] * w[2] * k[2], w[3] * w[3] * k[3]
        kf, km, L = p.kf, p.km, p.arm_m
        return (
            kf * (w1s + w2s + w3s + w4s),
            kf * L * (w1s - w2s - w3s + w4s),
            kf * L * (-w1s - w2s + w3s + w4s),
            km * (w1s - w2s + w3s - w4s),
        )

    def euler_rad(self) -> Vec3:
        return quat_to_euler(self.quat)

    # ------------------------------------------------------------------ eq. 2-5
    def _deriv(self, vel: Vec3, q: Quat, om: Vec3, u: tuple[float, float, float, float],
               omega_r: float, wind: Vec3):
        """Time derivatives (pos, vel, quat, omega) of the rigid body for fixed inputs."""
        p = self.p
        qw, qx, qy, qz = q
        # third column of R (body z axis in world): thrust direction; equals eq. 2's trig terms
        r13 = 2.0 * (qx * qz + qw * qy)
        r23 = 2.0 * (qy * qz - qw * qx)
        r33 = 1.0 - 2.0 * (qx * qx + qy * qy)
        # eq. 4-5: Phi = mu v|v|, v = V_C - V_B
        vx, vy, vz = vel[0] - wind[0], vel[1] - wind[1], vel[2] - wind[2]
        fx = p.mu[0] * vx * abs(vx)
        fy = p.mu[1] * vy * abs(vy)
        fz = p.mu[2] * vz * abs(vz)
        inv_m = 1.0 / p.mass_kg
        a_t = u[0] * inv_m
        ax = a_t * r13 - fx * inv_m
        ay = a_t * r23 - fy * inv_m
        az = a_t * r33 - p.g_mps2 - fz * inv_m
        wx, wy, wz = om
        jr_or = p.jr * omega_r
        dwx = (u[1] + wy * wz * (p.iyy - p.izz) - jr_or * wy) / p.ixx
        dwy = (u[2] + wx * wz * (p.izz - p.ixx) + jr_or * wx) / p.iyy
        dwz = (u[3] + wx * wy * (p.ixx - p.iyy)) / p.izz
        # quaternion kinematics q_dot = 0.5 q (x) (0, w)
        dqw = 0.5 * (-qx * wx - qy * wy - qz * wz)
        dqx = 0.5 * (qw * wx + qy * wz - qz * wy)
        dqy = 0.5 * (qw * wy + qz * wx - qx * wz)
        dqz = 0.5 * (qw * wz + qx * wy - qy * wx)
        return (ax, ay, az), (dqw, dqx, dqy, dqz), (dwx, dwy, dwz), (fx, fy, fz)

    def step(self, dt_s: float, rotor_cmd_radps: tuple[float, float, float, float], wind_mps: Vec3) -> None:
        p = self.p
        # motor lag, integrated exactly over the step (commands clipped to the speed limits)
        lo, hi = p.w_min_radps, p.w_max_radps
        key = (dt_s, p.motor_tau_s)
        if key != self._lag_key:
            self._lag_key = key
            self._lag_a = 1.0 - math.exp(-dt_s / p.motor_tau_s) if p.motor_tau_s > 0.0 else 1.0
        a = self._lag_a
        o0, o1, o2, o3 = self.rotor_radps
        c0, c1, c2, c3 = rotor_cmd_radps
        c0 = lo if c0 < lo else (hi if c0 > hi else c0)
        c1 = lo if c1 < lo else (hi if c1 > hi else c1)
        c2 = lo if c2 < lo else (hi if c2 > hi else c2)
        c3 = lo if c3 < lo else (hi if c3 > hi else c3)
        w = (o0 + a * (c0 - o0), o1 + a * (c1 - o1), o2 + a * (c2 - o2), o3 + a * (c3 - o3))
        self.rotor_radps = w
        u = self.inputs(w)
        self.last_u = u
        omega_r = w[0] - w[1] + w[2] - w[3]

        pos, vel, q, om = self.pos_m, self.vel_mps, self.quat, self.omega_radps
        if self.on_ground:
            if u[0] <= p.mass_kg * p.g_mps2:
                # resting on the support: normal reaction balances the load, no motion (§II.D)
                self.vel_mps = (0.0, 0.0, 0.0)
                self.omega_radps = (0.0, 0.0, 0.0)
                self.last_force_n = (0.0, 0.0, 0.0)
                self.last_accel_body = (0.0, 0.0, p.g_mps2)
                self.t_s += dt_s
                return
            self.on_ground = False

        if self.integrator == "euler":
            acc, dq, dom, force = self._deriv(vel, q, om, u, omega_r, wind_mps)
            pos = (pos[0] + dt_s * vel[0], pos[1] + dt_s * vel[1], pos[2] + dt_s * vel[2])
            vel = (vel[0] + dt_s * acc[0], vel[1] + dt_s * acc[1], vel[2] + dt_s * acc[2])
            q = (q[0] + dt_s * dq[0], q[1] + dt_s * dq[1], q[2] + dt_s * dq[2], q[3] + dt_s * dq[3])
            om = (om[0] + dt_s * dom[0], om[1] + dt_s * dom[1], om[2] + dt_s * dom[2])
        else:
            pos, vel, q, om, acc, force = self._rk4(dt_s, pos, vel, q, om, u, omega_r, wind_mps)
        n = 1.0 / math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        q = (q[0] * n, q[1] * n, q[2] * n, q[3] * n)

        if pos[2] <= 0.0 and vel[2] <= 0.0:
            # touchdown: the ground stops the descent and the horizontal slide
            pos = (pos[0], pos[1], 0.0)
            vel = (0.0, 0.0, 0.0)
            om = (0.0, 0.0, 0.0)
            roll, pitch, yaw = quat_to_euler(q)
            q = euler_to_quat(0.0, 0.0, yaw)
            self.on_ground = True
        self.pos_m, self.vel_mps, self.quat, self.omega_radps = pos, vel, q, om
        self.last_force_n = force
        # specific force in the body frame (what an accelerometer reads): R^T (a - g)
        ax, ay, az = acc[0], acc[1], acc[2] + p.g_mps2
        qw, qx, qy, qz = q
        self.last_accel_body = (
            (1 - 2 * (qy * qy + qz * qz)) * ax + 2 * (qx * qy + qw * qz) * ay + 2 * (qx * qz - qw * qy) * az,
            2 * (qx * qy - qw * qz) * ax + (1 - 2 * (qx * qx + qz * qz)) * ay + 2 * (qy * qz + qw * qx) * az,
            2 * (qx * qz + qw * qy) * ax + 2 * (qy * qz - qw * qx) * ay + (1 - 2 * (qx * qx + qy * qy)) * az,
        )
        self.t_s += dt_s

    def _rk4(self, h, pos, vel, q, om, u, omega_r, wind):
        def add(a, b, s):
            return tuple(x + s * y for x, y in zip(a, b, strict=True))

        a1, q1, w1, f1 = self._deriv(vel, q, om, u, omega_r, wind)
        v1 = vel
        v2 = add(vel, a1, h / 2)
        a2, q2, w2, _ = self._deriv(v2, add(q, q1, h / 2), add(om, w1, h / 2), u, omega_r, wind)
        v3 = add(vel, a2, h / 2)
        a3, q3, w3, _ = self._deriv(v3, add(q, q2, h / 2), add(om, w2, h / 2), u, omega_r, wind)
        v4 = add(vel, a3, h)
        a4, q4, w4, _ = self._deriv(v4, add(q, q3, h), add(om, w3, h), u, omega_r, wind)

        def comb(x, k1, k2, k3, k4):
            return tuple(xi + h / 6.0 * (a + 2 * b + 2 * c + d)
                         for xi, a, b, c, d in zip(x, k1, k2, k3, k4, strict=True))

        return (comb(pos, v1, v2, v3, v4), comb(vel, a1, a2, a3, a4), comb(q, q1, q2, q3, q4),
                comb(om, w1, w2, w3, w4), a1, f1)
