"""The one parameter table: name, type, default, range, unit, description.

MAVLink's parameter service, the command line (`--param NAME=VALUE`, `--params FILE`) and the run's
metadata all read this table. PX4 names are used where the meaning matches; the project's own parameters
use the prefixes SIM_ (the simulated world, Table II and paper-model.md defaults), AP_ (the airframe model the
flight software believes, equal to SIM_ by default), CTRL_ (controller choice
and PID gains), MPC_ (the upper MPC level), WIND_ and BAT_.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from autopilot.params_sensing import SENSING_ROWS

INT32 = "INT32"
REAL32 = "REAL32"


@dataclass(frozen=True, slots=True)
class ParamDef:
    name: str
    type: str  # INT32 | REAL32
    default: float
    min: float
    max: float
    unit: str
    description: str

    def check(self, value: float) -> float | int:
        """Return the value coerced to the parameter's type, or raise ValueError with a one-line reason."""
        if isinstance(value, bool):
            value = int(value)
        if not isinstance(value, (int, float)) or math.isnan(float(value)):
            raise ValueError(f"{self.name}: not a number: {value!r}")
        if self.type == INT32:
            if float(value) != int(value):
                raise ValueError(f"{self.name}: integer parameter, got {value!r}")
            value = int(value)
        else:
            value = float(value)
        if not (self.min <= value <= self.max):
            raise ValueError(f"{self.name}: {value} outside [{self.min}, {self.max}] {self.unit}".rstrip())
        return value


def _p(name: str, typ: str, default: float, lo: float, hi: float, unit: str, desc: str) -> ParamDef:
    return ParamDef(name, typ, default, lo, hi, unit, desc)


R, I = REAL32, INT32

PARAM_TABLE: tuple[ParamDef, ...] = (
    # --- PX4 names (same meaning) ---
    _p("MIS_TAKEOFF_ALT", R, 2.5, 0.5, 100.0, "m", "Take-off altitude above home when none is given"),
    _p("RTL_RETURN_ALT", R, 10.0, 0.0, 150.0, "m", "Return altitude above home"),
    _p("RTL_DESCEND_ALT", R, 5.0, 0.5, 100.0, "m", "Altitude above home where the return descends to land"),
    _p("MPC_XY_CRUISE", R, 5.0, 0.5, 20.0, "m/s", "Default horizontal cruise speed in missions"),
    _p("MPC_XY_VEL_MAX", R, 12.0, 0.5, 20.0, "m/s", "Maximum horizontal speed"),
    _p("MPC_Z_VEL_MAX_UP", R, 3.0, 0.5, 8.0, "m/s", "Maximum ascent speed"),
    _p("MPC_Z_VEL_MAX_DN", R, 1.5, 0.5, 4.0, "m/s", "Maximum descent speed"),
    _p("MPC_LAND_SPEED", R, 0.7, 0.2, 2.0, "m/s", "Final landing descent speed"),
    _p("MPC_LAND_ALT3", R, 1.0, 0.0, 10.0, "m", "Height below which the landing crawls (PX4: range finder; here baro)"),
    _p("MPC_LAND_CRWL", R, 0.3, 0.1, 1.0, "m/s", "Landing crawl speed below MPC_LAND_ALT3"),
    _p("MPC_ACC_HOR", R, 3.0, 0.5, 15.0, "m/s^2", "Horizontal acceleration limit for trajectories"),
    _p("MPC_ACC_UP_MAX", R, 4.0, 0.5, 15.0, "m/s^2", "Upward acceleration limit for trajectories"),
    _p("MPC_ACC_DOWN_MAX", R, 3.0, 0.5, 15.0, "m/s^2", "Downward acceleration limit for trajectories"),
    _p("MPC_YAWRAUTO_MAX", R, 45.0, 5.0, 360.0, "deg/s", "Maximum yaw rate in auto modes"),
    _p("MPC_TILTMAX_AIR", R, 35.0, 5.0, 80.0, "deg", "Maximum tilt in flight"),
    _p("NAV_ACC_RAD", R, 2.0, 0.05, 200.0, "m", "Default acceptance radius of a waypoint"),
    _p("NAV_DLL_ACT", I, 0, 0, 6, "",
       "Data-link loss action (0 disabled, 1 hold, 2 return, 3 land, 5 terminate, 6 disarm)"),
    _p("COM_DL_LOSS_T", R, 10.0, 5.0, 300.0, "s",
       "Data-link loss timeout (sim time x the speed factor, as PX4 SITL scales it: wall time)"),
    _p("COM_OF_LOSS_T", R, 1.0, 0.0, 60.0, "s", "Offboard setpoint loss timeout (scaled like COM_DL_LOSS_T)"),
    _p("COM_LOW_BAT_ACT", I, 0, 0, 3, "",
       "Battery failsafe (0 warning, 1 return, 2 land, 3 return at critical and land at emergency)"),
    _p("BAT_LOW_THR", R, 0.15, 0.12, 0.5, "", "Battery low level (fraction of capacity)"),
    _p("BAT_CRIT_THR", R, 0.07, 0.05, 0.5, "", "Battery critical level"),
    _p("BAT_EMERGEN_THR", R, 0.05, 0.03, 0.5, "", "Battery emergency level"),
    _p("COM_POS_FS_DELAY", R, 1.0, 0.0, 100.0, "s", "Delay before the position-loss failsafe acts"),
    _p("FD_FAIL_R", R, 60.0, 0.0, 180.0, "deg", "Failure detector: maximum roll (0: off)"),
    _p("FD_FAIL_P", R, 60.0, 0.0, 180.0, "deg", "Failure detector: maximum pitch (0: off)"),
    _p("FD_FAIL_R_TTRI", R, 0.3, 0.02, 5.0, "s", "Failure detector: time over FD_FAIL_R before it trips"),
    _p("FD_FAIL_P_TTRI", R, 0.3, 0.02, 5.0, "s", "Failure detector: time over FD_FAIL_P before it trips"),
    _p("CBRK_FLIGHTTERM", I, 121212, 0, 121212, "",
       "Flight termination circuit breaker (121212: engaged, the failure detector only warns)"),
    _p("NAV_RCL_ACT", I, 2, 0, 6, "", "RC (stick input) loss action in manual modes (0 off, 1 hold, 2 return, 3 land)"),
    _p("COM_RC_LOSS_T", R, 0.5, 0.0, 35.0, "s", "Stick input (MANUAL_CONTROL) loss timeout"),
    _p("MPC_VEL_MANUAL", R, 10.0, 1.0, 20.0, "m/s", "Maximum horizontal speed from the sticks (Position)"),
    _p("MPC_MAN_TILT_MAX", R, 35.0, 1.0, 85.0, "deg", "Maximum tilt from the sticks (Altitude, Stabilized)"),
    _p("MPC_MAN_Y_MAX", R, 150.0, 0.0, 400.0, "deg/s", "Maximum yaw rate from the sticks"),
    _p("MPC_HOLD_DZ", R, 0.1, 0.0, 1.0, "", "Stick dead zone around the centre"),
    _p("MC_ACRO_R_MAX", R, 720.0, 0.0, 1800.0, "deg/s", "Acro: maximum roll rate"),
    _p("MC_ACRO_P_MAX", R, 720.0, 0.0, 1800.0, "deg/s", "Acro: maximum pitch rate"),
    _p("MC_ACRO_Y_MAX", R, 540.0, 0.0, 1800.0, "deg/s", "Acro: maximum yaw rate"),
    _p("FLW_TGT_HT", R, 8.0, 8.0, 100.0, "m", "Follow Me: height above home (or above the target, FLW_TGT_ALT_M 2)"),
    _p("FLW_TGT_DST", R, 8.0, 1.0, 100.0, "m", "Follow Me: distance to the target"),
    _p("FLW_TGT_FA", R, 180.0, -180.0, 180.0, "deg", "Follow Me: angle from the target's heading (0 front)"),
    _p("FLW_TGT_RS", R, 0.1, 0.0, 1.0, "", "Follow Me: target filter (0 responsive, 1 sluggish)"),
    _p("FLW_TGT_ALT_M", I, 0, 0, 2, "", "Follow Me altitude: 0 above home, 1 terrain, 2 the target's GPS"),
    _p("FLW_TGT_MAX_VEL", R, 5.0, 0.0, 20.0, "m/s", "Follow Me: maximum speed towards the follow point"),
    _p("COM_DISARM_LAND", R, 2.0, -1.0, 20.0, "s", "Auto-disarm delay after landing (<0: never)"),
    _p("COM_DISARM_PRFLT", R, 10.0, -1.0, 60.0, "s", "Auto-disarm delay when armed but not taking off"),
    _p("COM_ARM_WO_GPS", I, 1, 0, 1, "", "Allow arming without GPS (1: allowed)"),
    _p("GF_ACTION", I, 1, 0, 5, "",
       "Geofence breach action (0 none, 1 warning, 2 hold, 3 return, 4 terminate, 5 land)"),
    _p("GF_MAX_HOR_DIST", R, 0.0, 0.0, 10000.0, "m", "Maximum horizontal distance from home (0: off)"),
    _p("GF_MAX_VER_DIST", R, 0.0, 0.0, 1000.0, "m", "Maximum altitude above home (0: off)"),
    _p("SYS_AUTOSTART", I, 10016, 0, 9999999, "", "Airframe id (10016: generic quadcopter SITL)"),
    _p("SYS_AUTOCONFIG", I, 0, 0, 2, "", "Reset parameters on next boot (ignored in SITL)"),
    _p("SYS_HITL", I, 0, -1, 2, "", "Hardware in the loop (0: off; this is SITL)"),
    _p("MAV_SYS_ID", I, 1, 1, 250, "", "MAVLink system id"),
    _p("MAV_COMP_ID", I, 1, 1, 250, "", "MAVLink component id"),
    _p("MAV_TYPE", I, 2, 0, 30, "", "MAVLink vehicle type (2: quadrotor)"),
    _p("COM_FLTMODE1", I, 0, -1, 20, "", "Flight-mode slot 1 (PX4 numbering; no RC in SITL)"),
    _p("COM_FLTMODE2", I, 2, -1, 20, "", "Flight-mode slot 2"),
    _p("COM_FLTMODE3", I, 3, -1, 20, "", "Flight-mode slot 3"),
    _p("COM_FLTMODE4", I, 4, -1, 20, "", "Flight-mode slot 4"),
    _p("COM_FLTMODE5", I, 5, -1, 20, "", "Flight-mode slot 5"),
    _p("COM_FLTMODE6", I, 6, -1, 20, "", "Flight-mode slot 6"),
    _p("COM_RC_IN_MODE", I, 1, 0, 4, "", "RC input mode (1: joystick/none)"),
    _p("BAT1_N_CELLS", I, 4, 1, 14, "", "Battery cells in series"),
    _p("BAT1_CAPACITY", R, 5000.0, 100.0, 100000.0, "mAh", "Battery capacity"),
    _p("BAT1_V_CHARGED", R, 4.2, 3.5, 4.4, "V", "Cell voltage when full"),
    _p("BAT1_V_EMPTY", R, 3.5, 2.5, 4.0, "V", "Cell voltage when empty"),
    _p("BAT1_R_INTERNAL", R, 0.008, 0.0, 0.2, "Ohm",
       "Per-cell internal resistance the battery estimate assumes for load compensation"),
    # --- the simulated world (paper Table II and paper-model.md defaults) ---
    _p("SIM_MASS", R, 1.5, 0.1, 20.0, "kg", "Vehicle mass (Table II)"),
    _p("SIM_ARM_L", R, 0.225, 0.05, 2.0, "m", "Arm length L (Table II, eq. 1)"),
    _p("SIM_KF", R, 8.048e-6, 1e-8, 1e-3, "N s^2", "Rotor lift coefficient k_f (Table II)"),
    _p("SIM_KM", R, 2.423e-7, 1e-10, 1e-4, "N m s^2", "Rotor drag-torque coefficient k_m (Table II)"),
    _p("SIM_IXX", R, 0.0035, 1e-5, 10.0, "kg m^2", "Inertia J_xx (Table II)"),
    _p("SIM_IYY", R, 0.0035, 1e-5, 10.0, "kg m^2", "Inertia J_yy (Table II)"),
    _p("SIM_IZZ", R, 0.005, 1e-5, 10.0, "kg m^2", "Inertia J_zz (Table II)"),
    _p("SIM_JR", R, 6.0e-5, 0.0, 1e-2, "kg m^2", "Rotor inertia J_R (gyroscopic term, eq. 2)"),
    _p("SIM_MU_X", R, 0.10, 0.0, 10.0, "N s^2/m^2", "Drag coefficient mu_x (eq. 4)"),
    _p("SIM_MU_Y", R, 0.10, 0.0, 10.0, "N s^2/m^2", "Drag coefficient mu_y (eq. 4)"),
    _p("SIM_MU_Z", R, 0.20, 0.0, 10.0, "N s^2/m^2", "Drag coefficient mu_z (eq. 4)"),
    _p("SIM_MOT_TAU", R, 0.03, 0.0, 1.0, "s", "Motor first-order time constant"),
    _p("SIM_MOT_WMAX", R, 1100.0, 100.0, 5000.0, "rad/s", "Maximum rotor speed"),
    _p("SIM_MOT_WMIN", R, 0.0, 0.0, 1000.0, "rad/s", "Minimum rotor speed while armed"),
    _p("SIM_GRAVITY", R, 9.81, 0.0, 30.0, "m/s^2", "Gravitational acceleration g"),
    _p("SIM_GPS_NOISE", R, 0.0, 0.0, 10.0, "m", "GPS position noise (1 sigma; 0: ideal)"),
    _p("SIM_GPS_LAT_S", R, 0.0, 0.0, 1.0, "s", "GPS latency"),
    _p("SIM_IMU_NOISE", R, 0.0, 0.0, 1.0, "rad/s", "Gyro noise (1 sigma; 0: ideal)"),
    _p("SIM_IMU_BIAS", R, 0.0, 0.0, 0.5, "rad/s", "Gyro bias magnitude"),
    _p("SIM_ATT_NOISE", R, 0.0, 0.0, 0.5, "rad", "Attitude estimate noise (1 sigma)"),
    _p("WIND_SCALE", R, 1.0, 0.0, 10.0, "", "Scale applied to every wind component"),
    # --- the flight software's own airframe model (what the autopilot believes; the world's truth is SIM_*).
    # Equal to the SIM_ defaults, independent of them: `--param SIM_MASS=1.95` makes the vehicle heavier than
    # the autopilot thinks. Read by Airframe.from_params (controllers, disturbance observer, MPC model).
    _p("AP_MASS", R, 1.5, 0.1, 20.0, "kg", "Vehicle mass the autopilot assumes"),
    _p("AP_ARM_L", R, 0.225, 0.05, 2.0, "m", "Arm length the autopilot assumes (eq. 1)"),
    _p("AP_KF", R, 8.048e-6, 1e-8, 1e-3, "N s^2", "Rotor lift coefficient k_f the autopilot assumes"),
    _p("AP_KM", R, 2.423e-7, 1e-10, 1e-4, "N m s^2", "Rotor drag-torque coefficient k_m the autopilot assumes"),
    _p("AP_IXX", R, 0.0035, 1e-5, 10.0, "kg m^2", "Inertia J_xx the autopilot assumes"),
    _p("AP_IYY", R, 0.0035, 1e-5, 10.0, "kg m^2", "Inertia J_yy the autopilot assumes"),
    _p("AP_IZZ", R, 0.005, 1e-5, 10.0, "kg m^2", "Inertia J_zz the autopilot assumes"),
    _p("AP_MU_X", R, 0.10, 0.0, 10.0, "N s^2/m^2", "Drag coefficient mu_x the autopilot assumes (eq. 4)"),
    _p("AP_MU_Y", R, 0.10, 0.0, 10.0, "N s^2/m^2", "Drag coefficient mu_y the autopilot assumes (eq. 4)"),
    _p("AP_MU_Z", R, 0.20, 0.0, 10.0, "N s^2/m^2", "Drag coefficient mu_z the autopilot assumes (eq. 4)"),
    _p("AP_MOT_TAU", R, 0.03, 0.0, 1.0, "s", "Motor time constant the autopilot assumes"),
    _p("AP_MOT_WMAX", R, 1100.0, 100.0, 5000.0, "rad/s", "Maximum rotor speed the autopilot commands"),
    _p("AP_MOT_WMIN", R, 0.0, 0.0, 1000.0, "rad/s", "Minimum rotor speed the autopilot commands while armed"),
    _p("AP_GRAVITY", R, 9.81, 0.0, 30.0, "m/s^2", "Gravitational acceleration the autopilot assumes"),
    # --- the controller ---
    _p("CTRL_TYPE", I, 1, 0, 1, "", "Controller: 0 PID cascade, 1 adaptive PID-based MPC"),
    _p("CTRL_RATE_HZ", R, 500.0, 50.0, 1000.0, "Hz", "Controller rate (physics runs at 1/dt)"),
    _p("CTRL_POS_P", R, 12.0, 0.0, 50.0, "1/s^2", "Position loop P gain (x, y; eq. 13)"),
    _p("CTRL_POS_D", R, 6.5, 0.0, 50.0, "1/s", "Position loop D gain (x, y; eq. 13)"),
    _p("CTRL_POS_I", R, 8.0, 0.0, 50.0, "1/s^3", "Position loop I gain (x, y; eq. 13)"),
    _p("CTRL_Z_P", R, 18.0, 0.0, 50.0, "1/s^2", "Altitude loop P gain (eq. 13)"),
    _p("CTRL_Z_D", R, 7.5, 0.0, 50.0, "1/s", "Altitude loop D gain (eq. 13)"),
    _p("CTRL_Z_I", R, 13.5, 0.0, 50.0, "1/s^3", "Altitude loop I gain (eq. 13)"),
    _p("CTRL_ATT_P", R, 324.0, 0.0, 2000.0, "1/s^2", "Roll/pitch loop P gain (eq. 13)"),
    _p("CTRL_ATT_D", R, 32.0, 0.0, 200.0, "1/s", "Roll/pitch loop D gain (eq. 13)"),
    _p("CTRL_ATT_I", R, 430.0, 0.0, 2000.0, "1/s^3", "Roll/pitch loop I gain (eq. 13; PX4's I/P 1.33/s)"),
    _p("CTRL_YAW_P", R, 25.0, 0.0, 2000.0, "1/s^2", "Yaw loop P gain (eq. 13)"),
    _p("CTRL_YAW_D", R, 9.0, 0.0, 200.0, "1/s", "Yaw loop D gain (eq. 13)"),
    _p("CTRL_YAW_I", R, 12.5, 0.0, 2000.0, "1/s^3", "Yaw loop I gain (eq. 13; PX4's I/P 0.5/s)"),
    _p("CTRL_I_LIM", R, 2.0, 0.0, 20.0, "m/s^2", "Integral anti-windup limit (acceleration units)"),
    # PX4's rate-integrator limits: a fraction of the full torque authority (mc_rate_control MC_*R_INT_LIM)
    _p("MC_RR_INT_LIM", R, 0.30, 0.0, 1.0, "", "Roll integrator limit, fraction of the full roll torque"),
    _p("MC_PR_INT_LIM", R, 0.30, 0.0, 1.0, "", "Pitch integrator limit, fraction of the full pitch torque"),
    _p("MC_YR_INT_LIM", R, 0.30, 0.0, 1.0, "", "Yaw integrator limit, fraction of the full yaw torque"),
    _p("MPC_HORIZON", I, 20, 2, 100, "", "MPC prediction horizon N (steps, eq. 17)"),
    _p("MPC_RATE_HZ", R, 50.0, 5.0, 500.0, "Hz", "MPC rate"),
    _p("MPC_W_POS", R, 1.0, 0.0, 1e6, "", "MPC weight on position error (eq. 17)"),
    _p("MPC_W_YAW", R, 0.5, 0.0, 1e6, "", "MPC weight on yaw error (eq. 17)"),
    _p("MPC_W_U", R, 0.01, 0.0, 1e6, "", "MPC weight on control effort"),
    _p("MPC_W_DU", R, 0.1, 0.0, 1e6, "", "MPC weight on control changes"),
    _p("MPC_BUDGET_MS", R, 5.0, 0.1, 1000.0, "ms", "QP wall-time budget before falling back to PID"),
    _p("MPC_DOB_ENABLE", I, 1, 0, 1, "", "Disturbance observer feeding the MPC prediction (adaptive)"),
    _p("MPC_DOB_TAU", R, 0.02, 0.0, 2.0, "s", "Disturbance observer low-pass time constant"),
    _p("MPC_MOVES", I, 8, 1, 100, "", "MPC move blocks over the horizon (decision moves per channel)"),
    _p("MPC_DA_MAX", R, 6.0, 0.0, 30.0, "m/s^2", "Bound on the MPC correction to the PID acceleration"),
    _p("MPC_DYAW_MAX", R, 0.5, 0.0, 10.0, "rad/s", "Bound on the MPC correction to the yaw-rate setpoint"),
    _p("MPC_QP_EXACT", I, 1, 0, 1, "", "QP: exact unconstrained solution when it is feasible, else OSQP (0: OSQP)"),
    _p("MPC_QP_SOLVER", I, 1, 0, 1, "", "MPC step: 1 compiled kernels + dual active set (exact), 0 Python + OSQP"),
) + tuple(_p(*row) for row in SENSING_ROWS)  # sensors, estimator, failure injection (params_sensing.py)

PARAMS_BY_NAME: dict[str, ParamDef] = {p.name: p for p in PARAM_TABLE}
assert all(len(p.name) <= 16 for p in PARAM_TABLE), "MAVLink param ids are at most 16 characters"


# the defaults as the table's checks coerce them, once per process (a campaign builds a store per flight)
_DEFAULTS: dict[str, float | int] = {p.name: p.check(p.default) for p in PARAM_TABLE}


class ParamStore:
    """Current parameter values with validation and change listeners (a change takes effect live)."""

    def __init__(self, overrides: dict[str, float] | None = None) -> None:
        self._values: dict[str, float | int] = dict(_DEFAULTS)
        self._listeners: list[Callable[[str, float | int], None]] = []
        for name, value in (overrides or {}).items():
            self.set(name, value)

    @staticmethod
    def definitions() -> tuple[ParamDef, ...]:
        return PARAM_TABLE

    def __getitem__(self, name: str) -> float | int:
        return self._values[name]

    def get(self, name: str) -> float | int:
        return self._values[name]

    def set(self, name: str, value: float) -> float | int:
        """Validate and store; raise KeyError for an unknown name, ValueError for a bad value."""
        if name not in PARAMS_BY_NAME:
            raise KeyError(f"unknown parameter {name!r}")
        v = PARAMS_BY_NAME[name].check(value)
        if self._values[name] != v:
            self._values[name] = v
            for listener in list(self._listeners):
                listener(name, v)
        return v

    def subscribe(self, listener: Callable[[str, float | int], None]) -> None:
        self._listeners.append(listener)

    def items(self) -> Iterable[tuple[str, float | int]]:
        return self._values.items()

    def as_dict(self) -> dict[str, float | int]:
        return dict(self._values)


def parse_assignments(pairs: Iterable[str], source: str = "--param") -> dict[str, float]:
    """Parse `NAME=VALUE` strings (CLI) into a dict, raising ValueError with a one-line message."""
    out: dict[str, float] = {}
    for pair in pairs:
        if "=" not in pair:
            raise ValueError(f"{source}: expected NAME=VALUE, got {pair!r}")
        name, _, text = pair.partition("=")
        name = name.strip().upper()
        if name not in PARAMS_BY_NAME:
            raise ValueError(f"{source}: unknown parameter {name!r}")
        try:
            value = float(text)
        except ValueError:
            raise ValueError(f"{source}: {name}: not a number: {text!r}") from None
        PARAMS_BY_NAME[name].check(value)
        out[name] = value
    return out


def load_param_file(path: str) -> dict[str, float]:
    """Read a parameter file: `NAME VALUE` or `NAME=VALUE` per line, or QGC's tab-separated export
    (`sysid compid NAME VALUE type`). `#` starts a comment."""
    out: dict[str, float] = {}
    with open(path, encoding="utf-8") as fh:
        for lineno, raw in enumerate(fh, 1):
            line = raw.split("#", 1)[0].strip()
            if not line:
                continue
            parts = line.replace("=", " ").split()
            if len(parts) >= 4 and parts[0].isdigit() and parts[1].isdigit():
                parts = parts[2:4]
            if len(parts) < 2:
                raise ValueError(f"{path}: line {lineno}: expected NAME VALUE")
            out.update(parse_assignments([f"{parts[0]}={parts[1]}"], source=f"{path}: line {lineno}"))
    return out
