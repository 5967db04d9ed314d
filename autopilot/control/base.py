"""The controller interface and the airframe model the flight software believes in.

A controller maps a sensor reading and a reference sample to rotor-speed commands. The PID cascade (eq. 13)
implements it; the adaptive PID-based MPC (eq. 14-17) wraps the PID and implements it too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from autopilot.types import ControlOutput, RefSample, SensorReading


@dataclass(frozen=True, slots=True)
class Airframe:
    """The autopilot's model of its own vehicle (Table II values by default, from the parameter table)."""

    mass_kg: float = 1.5
    arm_m: float = 0.225
    kf: float = 8.048e-6
    km: float = 2.423e-7
    ixx: float = 0.0035
    iyy: float = 0.0035
    izz: float = 0.005
    w_min_radps: float = 0.0
    w_max_radps: float = 1100.0
    g_mps2: float = 9.81
    motor_tau_s: float = 0.03
    mu: tuple[float, float, float] = (0.10, 0.10, 0.20)

    @classmethod
    def from_params(cls, p) -> Airframe:
        """The autopilot's own AP_* parameters: never the world's SIM_* truth."""
        return cls(p["AP_MASS"], p["AP_ARM_L"], p["AP_KF"], p["AP_KM"], p["AP_IXX"], p["AP_IYY"],
                   p["AP_IZZ"], p["AP_MOT_WMIN"], p["AP_MOT_WMAX"], p["AP_GRAVITY"], p["AP_MOT_TAU"],
                   (p["AP_MU_X"], p["AP_MU_Y"], p["AP_MU_Z"]))

    @property
    def f_max_n(self) -> float:
        """Largest thrust of one rotor: k_f w_max^2."""
        return self.kf * self.w_max_radps ** 2

    @property
    def hover_radps(self) -> float:
        return math.sqrt(self.mass_kg * self.g_mps2 / (4.0 * self.kf))


class Controller(Protocol):
    """What every controller implements."""

    name: str

    def reset(self) -> None:
        """Forget integrators and internal state (on arming, on mode changes that jump the reference)."""
        ...

    def update(self, s: SensorReading, ref: RefSample, dt_s: float, on_ground: bool) -> ControlOutput:
        """One control step: rotor commands for the reading `s` and the reference `ref`."""
        ...
