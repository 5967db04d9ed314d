"""The wind model interface (paper eq. 4-10).

A wind model returns the wind velocity V_B (ENU, m/s) for a simulated time, a position and the mission
stage the vehicle is in. Components add up. The drag force of eq. 4-5 is computed by the dynamics from the
air-relative velocity v = V_C - V_B.
"""

from __future__ import annotations

from typing import Protocol

from autopilot.types import RefSample, Vec3


class WindModel(Protocol):
    """One wind component or a sum of them."""

    name: str
    position_free: bool  # True: velocity_mps never reads pos_m (then series_mps evaluates many times at once)

    def velocity_mps(self, t_s: float, pos_m: Vec3, stage: RefSample) -> Vec3:
        """Wind velocity at sim time t_s, position pos_m (ENU) while flying stage/leg `stage`."""
        ...

    # A position-free model may also give `series_mps(t_s, stage)` (an (n, 3) array for an array of times, the
    # same numbers) and `series_steps_mps(k0, n, dt_s, stage)` (the same at the physics steps k0 .. k0 + n - 1,
    # t = k dt_s): the compiled flight core evaluates a stretch's wind with the second where there is one, else
    # with the first (sitl/dynamics/flight_kernel.py).


class NoWind:
    name = "none"
    position_free = True  # a model that never reads pos_m declares it (sitl/dynamics/period.py, flight_kernel.py)

    def series_mps(self, t_s, stage: RefSample):
        import numpy as np

        return np.zeros((len(t_s), 3))

    def velocity_mps(self, t_s: float, pos_m: Vec3, stage: RefSample) -> Vec3:
        return (0.0, 0.0, 0.0)
