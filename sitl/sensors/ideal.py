"""`--sensors ideal`: the paper's assumption, the state itself handed to the flight software.

Ideal by default (the paper's assumption: the state is measured exactly). With SIM_GPS_NOISE, SIM_GPS_LAT_S,
SIM_IMU_NOISE, SIM_IMU_BIAS or SIM_ATT_NOISE set, readings get Gaussian noise, a constant gyro bias drawn
from the seed, and GPS latency (a delay line of past truth). Every draw comes from the run's seeded
generator, so a flight stays a pure function of its seed.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from autopilot.types import SensorReading
from sitl.dynamics.quadrotor import Quadrotor, euler_to_quat


class SensorModel:
    realistic = False

    def __init__(self, params, rng: np.random.Generator) -> None:
        self.params = params
        self.rng = rng
        self.gyro_bias = (0.0, 0.0, 0.0)
        self._bias_sigma = 0.0
        self._history: deque = deque()
        self.last: dict = {}
        self.refresh()

    def refresh(self) -> None:
        """(Re)read the parameters: a SIM_* noise set over MAVLink takes effect at once."""
        params, rng = self.params, self.rng
        self.gps_sigma = float(params["SIM_GPS_NOISE"])
        self.gps_lat_s = float(params["SIM_GPS_LAT_S"])
        self.gyro_sigma = float(params["SIM_IMU_NOISE"])
        self.att_sigma = float(params["SIM_ATT_NOISE"])
        b = float(params["SIM_IMU_BIAS"])
        if b != self._bias_sigma:  # a new bias magnitude: a new turn-on bias from the seeded generator
            self.gyro_bias = tuple(float(x) for x in rng.normal(0.0, b, 3)) if b > 0 else (0.0, 0.0, 0.0)
            self._bias_sigma = b
        self.ideal = self.gps_sigma == 0 and self.gps_lat_s == 0 and self.gyro_sigma == 0 \
            and self.att_sigma == 0 and b == 0

    def read(self, q: Quadrotor) -> SensorReading:
        euler = q.euler_rad()
        if self.ideal:
            return SensorReading(q.t_s, q.pos_m, q.vel_mps, q.quat, euler, q.omega_radps, q.last_accel_body,
                                 q.on_ground)
        pos, vel = q.pos_m, q.vel_mps
        if self.gps_lat_s > 0:
            self._history.append((q.t_s, pos, vel))
            while len(self._history) > 1 and self._history[1][0] <= q.t_s - self.gps_lat_s:
                self._history.popleft()
            _, pos, vel = self._history[0]
        if self.gps_sigma > 0:
            n = self.rng.normal(0.0, self.gps_sigma, 6)
            pos = (pos[0] + n[0], pos[1] + n[1], pos[2] + 1.5 * n[2])
            vel = (vel[0] + 0.1 * n[3], vel[1] + 0.1 * n[4], vel[2] + 0.1 * n[5])
        om = q.omega_radps
        if self.gyro_sigma > 0 or self.gyro_bias != (0.0, 0.0, 0.0):
            n = self.rng.normal(0.0, self.gyro_sigma, 3) if self.gyro_sigma > 0 else (0.0, 0.0, 0.0)
            om = (om[0] + self.gyro_bias[0] + n[0], om[1] + self.gyro_bias[1] + n[1],
                  om[2] + self.gyro_bias[2] + n[2])
        quat = q.quat
        if self.att_sigma > 0:
            n = self.rng.normal(0.0, self.att_sigma, 3)
            euler = (euler[0] + n[0], euler[1] + n[1], math.remainder(euler[2] + n[2], 2 * math.pi))
            quat = euler_to_quat(*euler)
        eph = max(0.3, 2.0 * self.gps_sigma)
        return SensorReading(q.t_s, tuple(pos), tuple(vel), quat, euler, om, q.last_accel_body, q.on_ground,
                             3, 14, eph, 1.5 * eph)
