"""`CompiledQuadrotor`: the quadrotor of `sitl/dynamics/quadrotor.py` (the readable reference, eq. 1-5) with its
step in the numba kernel `sitl/dynamics/kernels.py: quad_step`, state in two plain float arrays.

Same interface and public state as `Quadrotor` (properties read and write the arrays), so the sensors, the
log and the MAVLink services see no difference. tests/test_compiled_core.py holds the two equal step by step
and over whole flights.

numba is imported when the first CompiledQuadrotor is built, not with this module: the python core (the
default) never pays numba's import (about 0.3 s of every `sitl fly`/`sitl run` start-up).
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.types import Quat, Vec3
from sitl.dynamics.quadrotor import QuadParams, Quadrotor, euler_to_quat, quat_to_euler


class CompiledQuadrotor:
    """`Quadrotor` with a compiled step."""

    def __init__(self, params: QuadParams | None = None, integrator: str = "euler",
                 pos_m: Vec3 = (0.0, 0.0, 0.0), yaw_rad: float = 0.0) -> None:
        if integrator not in ("euler", "rk4"):
            raise ValueError(f"unknown integrator {integrator!r} (euler | rk4)")
        from sitl.dynamics import kernels as K

        self._k = K
        self.integrator = integrator
        self._mode = K.EULER if integrator == "euler" else K.RK4
        self.s = np.zeros(K.N_STATE)
        self._views: tuple | None = None
        self.a = np.zeros(K.N_AUX)
        self.pv = np.zeros(K.N_PARAM)
        self._lag_key: tuple[float, float] | None = None
        self.p = params or QuadParams()
        self.thrust_factor = (1.0, 1.0, 1.0, 1.0)
        self.t_s = 0.0
        self.pos_m = pos_m
        self.quat = euler_to_quat(0.0, 0.0, yaw_rad)
        self.on_ground = pos_m[2] <= 0.0

    # ------------------------------------------------------------------ parameters
    @property
    def p(self) -> QuadParams:
        return self._p

    @p.setter
    def p(self, params: QuadParams) -> None:
        self._p = params
        q = params
        self.pv[:15] = (q.mass_kg, q.arm_m, q.kf, q.km, q.ixx, q.iyy, q.izz, q.jr, q.mu[0], q.mu[1], q.mu[2],
                        q.motor_tau_s, q.w_min_radps, q.w_max_radps, q.g_mps2)
        self._lag_key = None

    def _lag(self, dt_s: float) -> None:
        key = (dt_s, self._p.motor_tau_s)
        if key != self._lag_key:
            self._lag_key = key
            tau = self._p.motor_tau_s
            self.pv[15] = 1.0 - math.exp(-dt_s / tau) if tau > 0.0 else 1.0

    # ------------------------------------------------------------------ state views (tuples, as Quadrotor's)
    # The tuples of one state are built together, once, when first read after a step (the sensors, the wind
    # model and the log read several per control period): `_views` is None after every step and every write.
    def _all(self) -> tuple:
        v = self._views
        if v is None:
            s, a = self.s.tolist(), self.a.tolist()
            v = self._views = ((s[0], s[1], s[2]), (s[3], s[4], s[5]), (s[6], s[7], s[8], s[9]),
                               (s[10], s[11], s[12]), (s[13], s[14], s[15], s[16]), (a[0], a[1], a[2]),
                               (a[3], a[4], a[5]), (a[6], a[7], a[8], a[9]))
        return v

    def _set(self, lo: int, hi: int, v) -> None:
        self.s[lo:hi] = v
        self._views = None

    pos_m = property(lambda self: self._all()[0], lambda self, v: self._set(0, 3, v))
    vel_mps = property(lambda self: self._all()[1], lambda self, v: self._set(3, 6, v))
    quat = property(lambda self: self._all()[2], lambda self, v: self._set(6, 10, v))
    omega_radps = property(lambda self: self._all()[3], lambda self, v: self._set(10, 13, v))
    rotor_radps = property(lambda self: self._all()[4], lambda self, v: self._set(13, 17, v))
    thrust_factor = property(lambda self: tuple(self.pv[16:20].tolist()),
                             lambda self, v: self.pv.__setitem__(slice(16, 20), v))
    last_force_n = property(lambda self: self._all()[5])
    last_accel_body = property(lambda self: self._all()[6])
    last_u = property(lambda self: self._all()[7])

    @property
    def on_ground(self) -> bool:
        return bool(self.a[10] != 0.0)

    @on_ground.setter
    def on_ground(self, v: bool) -> None:
        self.a[10] = 1.0 if v else 0.0
        self._views = None

    # ------------------------------------------------------------------ the model
    def inputs(self, w: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
        return Quadrotor.inputs(self, w)  # type: ignore[arg-type] - reads only self.p

    def euler_rad(self) -> Vec3:
        return quat_to_euler(self.quat)

    def attitude(self) -> Quat:
        return self.quat

    def step(self, dt_s: float, rotor_cmd_radps: tuple[float, float, float, float], wind_mps: Vec3) -> None:
        self._lag(dt_s)
        c = rotor_cmd_radps
        self._k.quad_step(self.s, self.a, self.pv, dt_s, c[0], c[1], c[2], c[3], wind_mps[0], wind_mps[1],
                          wind_mps[2], self._mode)
        self._views = None
        self.t_s += dt_s

    def run(self, n: int, dt_s: float, rotor_cmd_radps: tuple[float, float, float, float], wind_mps: Vec3) -> None:
        """n steps with the same commands and wind."""
        self._lag(dt_s)
        c = rotor_cmd_radps
        self._k.quad_run(self.s, self.a, self.pv, dt_s, c[0], c[1], c[2], c[3], wind_mps[0], wind_mps[1],
                         wind_mps[2], self._mode, n)
        self._views = None
        for _ in range(n):
            self.t_s += dt_s

    def prepare(self, dt_s: float) -> int:
        """Before a kernel steps the arrays s, a, pv directly (sitl/dynamics/flight_kernel.py): the motor-lag
        factor for dt_s; returns the integrator's code."""
        self._lag(dt_s)
        return self._mode

    def stepped(self, t_s: float) -> None:
        """After such a kernel: the state arrays changed and the clock reads t_s."""
        self._views = None
        self.t_s = t_s

    def run_period(self, m: int, dt_s: float, rotor_cmd_radps: tuple[float, float, float, float], winds,
                   grounded) -> None:
        """m steps with the same commands, step j in the wind winds[j] (an m x 3 array); grounded[j] (an array
        of m floats) is set to the on-ground flag after step j (sitl/dynamics/period.py)."""
        self._lag(dt_s)
        c = rotor_cmd_radps
        self._k.quad_period(self.s, self.a, self.pv, dt_s, c[0], c[1], c[2], c[3], winds, m, self._mode, grounded)
        self._views = None
        for _ in range(m):
            self.t_s += dt_s


def make_quadrotor(core: str, params: QuadParams, integrator: str):
    """The dynamics for `core`: "python" (the readable reference) or "numba" (compiled)."""
    if core == "python":
        return Quadrotor(params, integrator)
    if core == "numba":
        return CompiledQuadrotor(params, integrator)
    raise ValueError(f"unknown core {core!r} (python | numba)")
