"""Plain data types shared by the flight software's parts.

Everything is SI and ENU (x east, y north, z up); body frame is FLU (x forward, y left, z up).
Tuples of floats are used on purpose: the flight loop runs at 1 kHz and small numpy arrays cost more
than they save there.
"""

from __future__ import annotations

from dataclasses import dataclass, field

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]  # (w, x, y, z), body -> world


@dataclass(slots=True)
class SensorReading:
    """What the sensors tell the autopilot (the only input it has; never the simulator's truth).

    With `--sensors ideal` these are the true state (the paper's assumption, passed through); with
    `--sensors realistic` they are the onboard estimator's output (autopilot/estimation). The validity flags
    say what the estimator vouches for (PX4's xy_valid, v_xy_valid, z_valid, attitude valid, and its pre-arm
    readiness); `estimator_reason` is why it is not ready (for the pre-arm STATUSTEXT).
    """

    t_s: float
    pos_m: Vec3
    vel_mps: Vec3
    quat: Quat
    euler_rad: Vec3  # roll, pitch, yaw (ZYX)
    omega_radps: Vec3  # body rates (FLU)
    accel_mps2: Vec3  # specific force, body frame
    on_ground: bool  # landing-gear contact switch / land detector input
    gps_fix: int = 3
    satellites: int = 12
    eph_m: float = 0.5
    epv_m: float = 0.8
    # the estimator's health (set by the estimator; True with ideal sensing): the commander reacts to them
    pos_valid: bool = True
    vel_valid: bool = True
    hgt_valid: bool = True
    att_valid: bool = True
    estimator_ready: bool = True
    estimator_reason: str = ""


@dataclass(slots=True)
class RefSample:
    """One instant of the reference trajectory (eq. 18-19): position, velocity, acceleration, heading."""

    pos_m: Vec3
    vel_mps: Vec3 = (0.0, 0.0, 0.0)
    acc_mps2: Vec3 = (0.0, 0.0, 0.0)
    yaw_rad: float = 0.0
    yaw_rate_radps: float = 0.0
    stage: str = "hold"  # takeoff | cruise | landing | hold | return | ...
    leg: int = 0  # 1-based segment index within the mission (leg N goes from point N-1 to point N)
    stage_t0_s: float = 0.0  # start time of the current stage window (sim time)
    stage_duration_s: float = 0.0  # planned duration of the current stage window
    heading_rad: float = 0.0  # chi of the current segment (eq. 19), for path-frame deviation (eq. 20)
    leg_t0_s: float = 0.0  # start time of the current leg (sim time), for `leg:N` wind windows
    leg_duration_s: float = 0.0  # planned duration of the current leg


@dataclass(slots=True)
class ControlOutput:
    """What a controller returns each control step."""

    u: tuple[float, float, float, float]  # U1 [N], U2, U3, U4 [N m] actually applied after saturation (eq. 1)
    rotor_cmd_radps: tuple[float, float, float, float]
    att_sp_rad: Vec3  # roll, pitch, yaw setpoints handed to the inner loop
    internals: dict = field(default_factory=dict)  # gains, solve_ms, fallback flags: for the log
