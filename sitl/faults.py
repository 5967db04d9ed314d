"""Failure injection, PX4's way: one function, `inject_failure`, called by the MAVLink command
(MAV_CMD_INJECT_FAILURE, sitl/mavlink/commands.py) and by headless `sitl fly --inject T:UNIT:TYPE` at sim times.

The fault state lives in the world: the sensor suite consults it for every sample (off: no data; stuck: the
last value again; wrong: PX4's offsets; intermittent: every sample dropped with probability 1/2, from the
run's seeded generator), the quadrotor has a per-motor thrust factor (off: 0; partial: 0 < k < 1), the
battery a fault mode. The flight software sees only the consequences.

Acks as PX4's (mavlink_receiver + simulation/failure_injection): SYS_FAILURE_EN = 0 -> DENIED; a handled unit
with a supported type -> ACCEPTED; a handled unit with an unsupported type -> UNSUPPORTED. Units PX4's SITL
does not handle get no ack from PX4 (the sender times out); here they are answered UNSUPPORTED so a script is
told at once.
"""

from __future__ import annotations

from dataclasses import dataclass, field

# MAVLink FAILURE_UNIT / FAILURE_TYPE
UNITS = {"gyro": 0, "accel": 1, "mag": 2, "baro": 3, "gps": 4, "optical_flow": 5, "vio": 6,
         "distance_sensor": 7, "airspeed": 8, "battery": 100, "motor": 101, "servo": 102, "avoidance": 103,
         "rc_signal": 104, "mavlink_signal": 105}
TYPES = {"ok": 0, "off": 1, "stuck": 2, "garbage": 3, "wrong": 4, "slow": 5, "delayed": 6, "intermittent": 7}
UNIT_NAMES = {v: k for k, v in UNITS.items()}
TYPE_NAMES = {v: k for k, v in TYPES.items()}
SENSOR_UNITS = ("gyro", "accel", "mag", "baro", "gps")
SUPPORTED = {
    "gyro": ("ok", "off", "stuck", "wrong", "intermittent"),
    "accel": ("ok", "off", "stuck", "wrong", "intermittent"),
    "mag": ("ok", "off", "stuck", "wrong", "intermittent"),
    "baro": ("ok", "off", "stuck", "wrong", "intermittent"),
    "gps": ("ok", "off", "stuck", "wrong", "intermittent"),
    "motor": ("ok", "off", "wrong"),  # wrong: partial thrust (value, default 0.5)
    "battery": ("ok", "off"),  # off: the pack reads empty (PX4 battery_simulator); other types UNSUPPORTED
}
N_MOTORS = 4
MAV_RESULT_ACCEPTED, MAV_RESULT_DENIED, MAV_RESULT_UNSUPPORTED = 0, 2, 3


@dataclass
class FaultState:
    """Per-unit failure mode ('ok' | 'off' | 'stuck' | 'wrong' | 'intermittent'), motor thrust factors."""

    sensors: dict[str, str] = field(default_factory=lambda: {u: "ok" for u in SENSOR_UNITS})
    motor_factor: list[float] = field(default_factory=lambda: [1.0] * N_MOTORS)
    battery: str = "ok"
    active: bool = False  # any sensor not ok (the sensor suite's fast path)

    def update_active(self) -> None:
        self.active = any(m != "ok" for m in self.sensors.values())


@dataclass(frozen=True)
class FaultSpec:
    """One scheduled fault from `--inject T:UNIT:TYPE` (e.g. 22:gps:off, 30:motor1:0.5, 40:battery:off)."""

    t_s: float
    unit: int
    ftype: int
    instance: int = 0
    value: float | None = None

    def label(self) -> str:
        u = UNIT_NAMES.get(self.unit, str(self.unit))
        inst = str(self.instance) if self.instance else ""
        what = f"{self.value:g}" if self.value is not None else TYPE_NAMES.get(self.ftype, str(self.ftype))
        return f"{u}{inst}:{what}"


def parse_inject(text: str) -> FaultSpec:
    """`T:UNIT[N]:TYPE|FACTOR` -> FaultSpec; raises ValueError with a one-line reason."""
    parts = text.split(":")
    if len(parts) != 3:
        raise ValueError(f"--inject {text!r}: expected T:UNIT:TYPE (e.g. 22:gps:off, 30:motor1:0.5)")
    t_txt, unit_txt, type_txt = (p.strip().lower() for p in parts)
    try:
        t = float(t_txt)
    except ValueError:
        raise ValueError(f"--inject {text!r}: time {t_txt!r} is not a number of seconds") from None
    if not t >= 0.0 or t == float("inf"):
        raise ValueError(f"--inject {text!r}: time must be >= 0 s")
    base = unit_txt.rstrip("0123456789")
    inst_txt = unit_txt[len(base):]
    if base not in UNITS:
        raise ValueError(f"--inject {text!r}: unknown unit {base!r} ({', '.join(sorted(SUPPORTED))})")
    instance = int(inst_txt) if inst_txt else 0
    if base == "motor" and not 0 <= instance <= N_MOTORS:
        raise ValueError(f"--inject {text!r}: motor instance must be 1..{N_MOTORS} (0: all)")
    value = None
    if type_txt in TYPES:
        ftype = TYPES[type_txt]
    else:
        try:
            value = float(type_txt)
        except ValueError:
            raise ValueError(f"--inject {text!r}: unknown type {type_txt!r} ({', '.join(TYPES)}, or a "
                             "thrust factor for a motor)") from None
        if base != "motor" or not 0.0 <= value <= 1.0:
            raise ValueError(f"--inject {text!r}: a number is a motor thrust factor in [0, 1]")
        ftype = TYPES["wrong"]
    return FaultSpec(t, UNITS[base], ftype, instance, value)


def inject_failure(sim, unit: int, ftype: int, instance: int = 0, value: float | None = None) -> int:
    """Apply a failure to the world at the current sim time. Returns the MAV_RESULT PX4 would send."""
    if not int(sim.params["SYS_FAILURE_EN"]):
        return MAV_RESULT_DENIED
    uname, tname = UNIT_NAMES.get(int(unit)), TYPE_NAMES.get(int(ftype))
    if uname not in SUPPORTED or tname not in SUPPORTED[uname]:
        return MAV_RESULT_UNSUPPORTED
    faults: FaultState = sim.faults
    if uname in SENSOR_UNITS:
        faults.sensors[uname] = tname
        faults.update_active()
    elif uname == "motor":
        if tname == "ok":
            k = 1.0
        elif tname == "off":
            k = 0.0
        else:
            k = 0.5 if value is None else min(1.0, max(0.0, float(value)))
        idx = range(N_MOTORS) if instance == 0 else [instance - 1]
        if instance > N_MOTORS or instance < 0:
            return MAV_RESULT_UNSUPPORTED
        for i in idx:
            faults.motor_factor[i] = k
        sim.quad.thrust_factor = tuple(faults.motor_factor)
    elif uname == "battery":
        faults.battery = tname
    label = f"{uname}{instance or ''} {tname if value is None else f'thrust {value:g}'}"
    sim.announce("warning" if tname != "ok" else "info", f"failure injected: {label}")
    return MAV_RESULT_ACCEPTED
