"""What the sensor drivers hand the flight software (PX4's sensor_* topics): raw, noisy, in the sensors' own
units and frames. The world (`sitl/sensors/`) fills these; the estimator reads nothing else.

Frames: body FLU (x forward, y left, z up); velocities ENU. Times are sim seconds at the sample's validity.
"""

from __future__ import annotations

from dataclasses import dataclass

from autopilot.types import Vec3


@dataclass(slots=True)
class ImuSample:
    t_s: float
    dt_s: float  # integration period this sample stands for
    gyro_radps: Vec3
    accel_mps2: Vec3  # specific force (a stationary level IMU reads +g on body z in FLU)


@dataclass(slots=True)
class GpsSample:
    t_s: float  # time of delivery (the fix is valid EKF2_GPS_DELAY earlier)
    lat_deg: float
    lon_deg: float
    alt_m: float  # AMSL
    vel_enu_mps: Vec3
    eph_m: float
    epv_m: float
    sacc_mps: float
    fix_type: int  # 0 none, 2 2D, 3 3D (GPS_FIX_TYPE)
    satellites: int


@dataclass(slots=True)
class BaroSample:
    t_s: float
    pressure_pa: float
    temperature_c: float


@dataclass(slots=True)
class MagSample:
    t_s: float
    field_gauss: Vec3  # body FLU


@dataclass(slots=True)
class RawSensors:
    """One control step's sensor data: the IMU sample always (None while the IMU is off), the slower sensors
    only on the steps where a new sample arrived. `on_ground` is the landing-gear contact switch."""

    t_s: float = 0.0  # the step's time (the estimator's clock, also while a sensor is silent)
    imu: ImuSample | None = None
    gps: GpsSample | None = None
    baro: BaroSample | None = None
    mag: MagSample | None = None
    on_ground: bool = True
