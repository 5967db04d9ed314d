"""The flight sample: one record of the world and the autopilot, taken at the sample rate (100 Hz sim time).

The same stream feeds the metrics (autopilot.mission.metrics) and the MCAP recorder, so metrics recomputed
from a log equal the ones the run wrote.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

from autopilot.types import Quat, Vec3

SAMPLE_RATE_HZ = 100.0


@dataclass(slots=True)
class FlightSample:
    t_s: float  # sim time since the run's start
    # truth
    pos_m: Vec3  # ENU, relative to home
    vel_mps: Vec3
    quat: Quat  # (w, x, y, z) body FLU -> world ENU
    euler_rad: Vec3  # roll, pitch, yaw
    omega_radps: Vec3
    lla: tuple[float, float, float]  # lat deg, lon deg, alt m AMSL
    on_ground: bool
    # reference and setpoints
    ref_pos_m: Vec3
    ref_vel_mps: Vec3
    ref_acc_mps2: Vec3
    ref_yaw_rad: float
    att_sp_rad: Vec3  # roll, pitch, yaw setpoints of the inner loop
    stage: str
    leg: int
    heading_rad: float  # chi of the current segment (eq. 19)
    # world inputs
    wind_mps: Vec3
    wind_force_n: Vec3  # drag force Phi of eq. 4 (N, world frame)
    # control
    u: tuple[float, float, float, float]
    rotor_radps: tuple[float, float, float, float]
    rotor_cmd_radps: tuple[float, float, float, float]
    armed: bool
    mode: str
    in_mission: bool  # True while the reference comes from the mission (metrics window)
    internals: dict = field(default_factory=dict)
    # realistic sensing only (None with --sensors ideal): the estimate the flight software flew on, and the
    # latest raw sample of each sensor (with its own time: slower sensors repeat between their samples)
    est_pos_m: Vec3 | None = None
    est_vel_mps: Vec3 | None = None
    est_quat: Quat | None = None
    est_euler_rad: Vec3 | None = None
    est_flags: int | None = None  # ESTIMATOR_STATUS_FLAGS
    imu_t_s: float | None = None
    imu_gyro_radps: Vec3 | None = None  # body FLU
    imu_accel_mps2: Vec3 | None = None
    gps_t_s: float | None = None
    gps_lla: Vec3 | None = None
    gps_vel_mps: Vec3 | None = None  # ENU
    gps_eph_m: float | None = None
    gps_epv_m: float | None = None
    gps_satellites: int | None = None
    gps_fix: int | None = None
    baro_t_s: float | None = None
    baro_pa: float | None = None
    baro_temp_c: float | None = None
    mag_t_s: float | None = None
    mag_gauss: Vec3 | None = None  # body FLU


class SampleSink(Protocol):
    """Anything that receives samples and events from the flight loop (metrics, recorder)."""

    def on_sample(self, s: FlightSample) -> None: ...

    def on_event(self, t_s: float, level: str, text: str) -> None: ...
