"""The flight software's plain Python API: arming, flight modes, mission, and the control step.

The MAVLink services (in `sitl/mavlink/`) and the headless runner call only this API. Modes follow PX4's:
HOLD (AUTO.LOITER: where a freshly booted PX4 sits, and the pause), TAKEOFF (then HOLD at altitude), MISSION
(started on the ground it takes off first; at the end it holds, or lands/returns as the mission says),
RTL (climb to RTL_RETURN_ALT, fly home, land), LAND, POSCTL (hold position, no sticks in SITL), OFFBOARD
(follow an external position setpoint) and READY (AUTO.READY, kept for old scripts). After a landing the
vehicle disarms once COM_DISARM_LAND has passed and returns to the last mode the user chose that allows arming
(PX4's UserModeIntention: Takeoff, Land and Return are never restored).
"""

from __future__ import annotations

import math
from collections.abc import Callable

from autopilot.commander import Commander
from autopilot.commander_api import CommanderApi
from autopilot.control.base import Airframe, Controller
from autopilot.control.pid import PidCascade
from autopilot.guidance.segments import Hold, Segment, plan_chain
from autopilot.guided import GuidedApi
from autopilot.mission.geo import LocalFrame
from autopilot.mission.model import AMSL_FRAMES, NAV_LAND, NAV_TAKEOFF, POSITION_COMMANDS, Mission
from autopilot.modes.descend import descend_ref
from autopilot.modes.hooks import EXTRA_MODES, ModeHooks
from autopilot.navigator import MissionNavigator, Touchdown, limits_from_params, plan_return
from autopilot.stretch import StretchApi
from autopilot.types import ControlOutput, RefSample, SensorReading, Vec3

MODES = ("READY", "TAKEOFF", "HOLD", "MISSION", "RTL", "LAND", "POSCTL", "OFFBOARD", "DESCEND", *EXTRA_MODES)
IDLE_RADPS = 120.0  # armed on the ground: rotors turn at idle
LAND_CONFIRM_S = 0.3
AUTO_MODES = ("TAKEOFF", "HOLD", "MISSION", "RTL", "LAND", "READY", "DESCEND")  # PX4 flag_control_auto_enabled
# PX4: modes that prevent arming, and take-off: never restored after a disarm
NOT_RESTORED_AFTER_DISARM = ("TAKEOFF", "LAND", "RTL", "ORBIT", "FOLLOW", "DESCEND")


def make_controller(name: str, params, airframe: Airframe | None = None) -> Controller:
    """The controller registry: `pid` (eq. 13) or `pid-mpc` (eq. 13-17)."""
    if name == "pid":
        return PidCascade(params, airframe)
    if name == "pid-mpc":
        try:
            from autopilot.control.mpc import AdaptivePidMpc
        except ImportError:
            raise ValueError("controller 'pid-mpc' is not available in this build (use --controller pid)") from None
        return AdaptivePidMpc(params, airframe)
    raise ValueError(f"unknown controller {name!r} (pid | pid-mpc)")


class Autopilot(GuidedApi, CommanderApi, ModeHooks, StretchApi):
    """Commander + navigator + controller, stepped by the flight loop at the control rate."""

    def __init__(self, params, home: tuple[float, float, float], controller: Controller,
                 mission: Mission | None = None) -> None:
        self.params = params
        self.frame = LocalFrame(home)
        self.home = home
        self.controller = controller
        self.mission = mission or Mission()
        self.armed = False
        self.mode = "HOLD"  # PX4 boots in AUTO.LOITER
        self.mode_after_disarm = "HOLD"
        self.landed = True
        self.t_s = 0.0
        self.listeners_event: list[Callable[[str, str], None]] = []
        self.listeners_reached: list[Callable[[int], None]] = []
        self.listeners_mode: list[Callable[[str], None]] = []
        self.nav: MissionNavigator | None = None
        self.mission_seq = 0  # the current item (kept across pause/resume)
        self.mission_finished = False
        self.seq_reached = -1  # the last mission item reached (-1: none since the mission was loaded)
        self.queue: list = []  # reference elements of the non-mission modes
        self.offboard_sp: RefSample | None = None
        self._pre_mission = False
        self._landed_since: float | None = None
        self._ground_t: float | None = None
        self.last_reading: SensorReading | None = None
        self.last_ref: RefSample | None = None
        self.last_out: ControlOutput | None = None
        self.disarm_reason = ""
        self.ready_after_s = 0.0  # estimator alignment: pre-arm checks fail before this sim time
        self.idle_on_ground = False  # armed, landed and not asked to climb (COM_DISARM_PRFLT watches this)
        self.pending_takeoff_alt: float | None = None  # take-off asked for while disarmed (starts on arming)
        self.speed_override_mps: float | None = None  # DO_CHANGE_SPEED outside a mission (goto, return)
        self._offboard_vel_only = False
        self._offboard_t0 = 0.0
        self._offboard_base: Vec3 = (0.0, 0.0, 0.0)
        self.commander = Commander(self)
        self._init_modes()  # Orbit, Follow Me, sticks, attitude setpoints (autopilot/modes/)

    # ------------------------------------------------------------------ events
    def emit(self, level: str, text: str) -> None:
        for cb in self.listeners_event:
            cb(level, text)

    def _reached(self, seq: int) -> None:
        self.seq_reached = seq
        self.mission_seq = seq + 1 if seq + 1 < len(self.mission.items) else seq
        for cb in self.listeners_reached:
            cb(seq)

    def _set_mode(self, mode: str, user: bool = True) -> None:
        """Change the flight mode. `user`: the choice is the user's (or the navigator's on the user's behalf),
        so it is what the vehicle returns to after a disarm; failsafes pass False."""
        if user and mode not in NOT_RESTORED_AFTER_DISARM:
            self.mode_after_disarm = mode
        if mode != self.mode:
            self._mode_left(mode)
            self.mode = mode
            self.emit("info", f"mode: {mode}")
            for cb in self.listeners_mode:
                cb(mode)

    # ------------------------------------------------------------------ state
    @property
    def pos(self) -> Vec3:
        return self.last_reading.pos_m if self.last_reading else (0.0, 0.0, 0.0)

    @property
    def yaw(self) -> float:
        return self.last_reading.euler_rad[2] if self.last_reading else 0.0

    @property
    def landed_since_s(self) -> float | None:
        """Sim time of the last confirmed landing since arming (None: not landed since arming)."""
        return self._landed_since

    @property
    def mission_started(self) -> bool:
        """A mission has been started (flying it, or climbing to its first item) and not abandoned."""
        return self.nav is not None or self._pre_mission

    def set_alignment_time(self, t_s: float) -> None:
        """Sim time before which the estimator is not aligned (pre-arm checks fail)."""
        self.ready_after_s = float(t_s)

    def replace_plan_set(self, mission: Mission) -> None:
        """Replace the stored geofence / rally points (the mission items unchanged; already validated)."""
        self.mission = mission
        if self.nav is not None:
            self.nav.mission = mission

    @property
    def in_touchdown(self) -> bool:
        """True once the landing leg's reference has reached the ground (final descent to contact)."""
        if self.mode == "MISSION" and self.nav is not None and self.nav.active:
            return isinstance(self.nav.active[0], Touchdown)
        return bool(self.queue) and isinstance(self.queue[0], Touchdown)

    def landed_state(self) -> str:
        """PX4's EXTENDED_SYS_STATE.landed_state: ON_GROUND while the land detector says landed (arming alone
        changes nothing), else TAKEOFF / LANDING while an auto mode flies a take-off / landing setpoint, else
        IN_AIR."""
        if not self.armed or self.landed:
            return "ON_GROUND"
        if self.mode in AUTO_MODES:
            stage = self.last_ref.stage if self.last_ref is not None else ""
            if stage == "takeoff":
                return "TAKEOFF"
            if stage == "landing" or self.mode == "LAND" or self.in_touchdown:
                return "LANDING"
        return "IN_AIR"

    def ready_to_fly(self) -> tuple[bool, str]:
        """Pre-arm checks: sensors present, position known."""
        r = self.last_reading
        if r is None:
            return False, "no sensor data yet"
        if self.t_s < self.ready_after_s:
            return False, "estimator not aligned yet"
        if not r.estimator_ready:
            return False, r.estimator_reason or "estimator not ready"  # PX4's pre-arm refusal (STATUSTEXT)
        if not (r.att_valid and r.hgt_valid):
            return False, "no attitude or height estimate"
        if self.battery.charge_state >= 3:
            return False, "battery critical"
        if r.gps_fix < 3 and not self.params["COM_ARM_WO_GPS"]:
            return False, "no 3D GPS fix"
        return True, ""

    # ------------------------------------------------------------------ commands (plain API)
    def arm(self, force: bool = False) -> tuple[bool, str]:
        if self.armed:
            return True, "already armed"
        ok, why = self.ready_to_fly()
        if not ok and not force:
            return False, why
        if not self.landed and not force:
            return False, "not on the ground"
        if self.mode in ("LAND", "RTL", "DESCEND") and not force:
            return False, f"mode {self.mode} does not allow arming"  # PX4 mode_req_prevent_arming
        self.armed = True
        self.controller.reset()
        self._landed_since = None  # COM_DISARM_LAND counts from a landing, not from an old one
        self.disarm_reason = ""
        self.emit("info", "armed")
        if self.mode == "TAKEOFF":
            # PX4: Takeoff selected while disarmed; arming launches it
            alt, self.pending_takeoff_alt = self.pending_takeoff_alt, None
            self._start_takeoff(alt)
        elif self.mode == "MISSION":
            # arming in Mission mode starts (or restarts) the mission from the current item
            if self.mission_finished:
                self.mission_seq = 0
                self.mission_finished = False
                self.seq_reached = -1
            self.nav = None
            self.queue = []
        return True, ""

    def disarm(self, force: bool = False, reason: str = "") -> tuple[bool, str]:
        if not self.armed:
            return True, "already disarmed"
        if not self.landed and not force:
            return False, "in the air (use force to kill)"
        self.armed = False
        self.disarm_reason = reason
        self.queue = []
        self.pending_takeoff_alt = None
        self.idle_on_ground = False
        self._set_mode(self.mode_after_disarm)  # PX4 UserModeIntention::onDisarm
        self.emit("info", f"disarmed{': ' + reason if reason else ''}")
        return True, ""

    def load_mission(self, mission: Mission) -> None:
        """Replace the stored mission (already validated). Flying a mission is restarted from item 0."""
        self.mission = mission
        self.mission_seq = 0
        self.mission_finished = False
        self.seq_reached = -1
        if self.mode == "MISSION" and self.armed:
            self._start_nav(self.t_s, 0)

    def set_mission_current(self, seq: int) -> bool:
        if not 0 <= seq < max(len(self.mission.items), 1):
            return False
        self.mission_seq = seq
        self.mission_finished = False
        if self.mode == "MISSION" and self.armed and not self.landed:
            self._start_nav(self.t_s, seq)
        return True

    def set_mode(self, mode: str, user: bool = True) -> tuple[bool, str]:
        """Switch flight mode as PX4 does; returns (accepted, reason). `user` False: a failsafe's switch (not
        restored after a disarm)."""
        if mode not in MODES:
            return False, f"unknown mode {mode}"
        t = self.t_s
        if mode == "MISSION":
            if not self.mission.items:
                return False, "no mission"
            self._set_mode("MISSION")
            if self.armed:
                self._begin_mission(t)
            return True, ""
        if mode == "TAKEOFF":
            return self.takeoff(None)
        if mode == "LAND":
            return self.land()
        if mode == "RTL":
            return self.return_to_launch()
        if mode in ("HOLD", "POSCTL"):
            self._set_mode(mode, user)
            if self.armed and not self.landed:
                self._hold_here(t)
            return True, ""
        if mode == "ORBIT":
            return self._mode_allowed(mode)  # starts an orbit here
        if mode in EXTRA_MODES:
            ok, why = self._mode_allowed(mode)
            if not ok:
                return False, why
            self.queue = []
            self._set_mode(mode)
            return True, ""
        if mode == "OFFBOARD":
            if self.offboard_sp is None and self.offboard_att is None:
                return False, "no offboard setpoint yet"
            self._set_mode("OFFBOARD")
            self.commander.offboard_seen()
            return True, ""
        self._set_mode(mode)
        return True, ""

    def takeoff(self, alt_rel_m: float | None) -> tuple[bool, str]:
        """Take off to alt_rel_m above home (None/NaN: MIS_TAKEOFF_ALT), then Hold there. Disarmed, the
        vehicle selects Takeoff and launches when armed (PX4); it refuses while pre-arm checks fail."""
        alt = None if alt_rel_m is None or math.isnan(alt_rel_m) else float(alt_rel_m)
        if alt is not None and not math.isfinite(alt):
            return False, "take-off altitude is not finite"
        if alt is not None and alt <= 0.0:
            return False, f"take-off altitude {alt:.1f} m is not above home"
        if not self.armed:
            ok, why = self.ready_to_fly()
            if not ok:
                return False, why
            self.pending_takeoff_alt = alt
            self.queue = []
            self._set_mode("TAKEOFF")
            return True, ""
        self._start_takeoff(alt)
        return True, ""

    def _start_takeoff(self, alt: float | None) -> None:
        alt = self.params["MIS_TAKEOFF_ALT"] if alt is None else alt
        p = self.pos
        lim = self._limits()
        seg = plan_chain(self.t_s, [p, (p[0], p[1], max(alt, 0.5))], lim, self.yaw, "takeoff", 1)[0]
        self.queue = [seg, Hold(seg.t_end, seg.end, seg.yaw1, math.inf, "hold")]
        self._set_mode("TAKEOFF")

    def _limits(self):
        return limits_from_params(self.params, self.speed_override_mps)

    def set_speed(self, speed_mps: float, kind: int = 1) -> tuple[bool, str]:
        """DO_CHANGE_SPEED: speed type 0/1 horizontal, 2 climb, 3 descent; -1 or NaN: back to the default.
        Applies to the legs planned from now on (the mission's next leg, the next goto or return)."""
        if math.isnan(speed_mps) or speed_mps < 0:
            speed = None
        elif speed_mps == 0:
            return False, "speed 0 is not a speed"
        else:
            speed = float(speed_mps)
        if kind in (0, 1):
            self.speed_override_mps = speed
        if self.nav is not None:
            if kind in (0, 1):
                self.nav.v_xy = speed
            elif kind == 2:
                self.nav.v_up = speed
            elif kind == 3:
                self.nav.v_down = speed
        return True, ""

    def land(self) -> tuple[bool, str]:
        if not self.armed or self.landed:
            self.queue = []  # PX4 accepts Land on the ground: the land detector already says landed
            self._set_mode("LAND")
            return True, ""
        p = self.pos
        lim = self._limits()
        seg = plan_chain(self.t_s, [p, (p[0], p[1], 0.0)], lim, self.yaw, "landing", 1)[0]
        td = Touchdown(seg.t_end, seg.end, seg.yaw1, self.params["MPC_LAND_SPEED"] * 0.5, 1, -1, seg.stage_t0,
                       seg.stage_duration)
        self.queue = [seg, td]
        self._set_mode("LAND")
        return True, ""

    def return_to_launch(self) -> tuple[bool, str]:
        if not self.armed or self.landed:
            self.queue = []  # PX4 accepts Return on the ground (nothing to fly)
            self._set_mode("RTL")
            return True, ""
        segs, td = plan_return(self.t_s, self.pos, self.yaw, self.params, 1, self.return_point)
        self.queue = [*segs, td]
        self._set_mode("RTL")
        return True, ""

    def descend(self) -> None:
        """PX4's Descend: no position estimate, so level attitude and a landing on the baro height
        (autopilot/modes/descend.py)."""
        self.queue = []
        self._set_mode("DESCEND", user=False)

    # ------------------------------------------------------------------ internals
    def _hold_here(self, t: float) -> None:
        """Brake smoothly from the current velocity to a stop, then hold (Hold / pause)."""
        r = self.last_reading
        p, v = r.pos_m, r.vel_mps
        speed = math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)
        T = max(0.5, 2.0 * speed / max(self.params["MPC_ACC_HOR"], 0.1))
        stop = (p[0] + v[0] * T * 0.5, p[1] + v[1] * T * 0.5, p[2] + v[2] * T * 0.5)
        seg = Segment(t, T, p, stop, v, (0.0, 0.0, 0.0), yaw0=self.yaw, yaw1=self.yaw, stage="hold")
        self.queue = [seg, Hold(seg.t_end, stop, self.yaw, math.inf, "hold")]

    def _begin_mission(self, t: float) -> None:
        self.mission_finished = False
        if self.landed:
            first = next((it for it in self.mission.items[self.mission_seq:] if it.command in POSITION_COMMANDS),
                         None)
            if first is None or first.command != NAV_TAKEOFF:
                # PX4: a mission started on the ground takes off to MIS_TAKEOFF_ALT first
                p = self.pos
                lim = limits_from_params(self.params)
                first_alt = self.nav_first_altitude()
                alt = max(self.params["MIS_TAKEOFF_ALT"], first_alt if first_alt is not None else 0.0)
                seg = plan_chain(t, [p, (p[0], p[1], alt)], lim, self.yaw, "takeoff", 0)[0]
                self.queue = [seg]
                self._pre_mission = True
                self.nav = None
                return
        self._start_nav(t, self.mission_seq)

    def nav_first_altitude(self) -> float | None:
        """Altitude above home of the next position item (PX4 climbs to at least this before the mission)."""
        for it in self.mission.items[self.mission_seq:]:
            if it.command in POSITION_COMMANDS:
                if it.command == NAV_LAND or math.isnan(it.z):
                    return None
                return it.z - self.frame.alt0 if it.frame in AMSL_FRAMES else it.z
        return None

    def _start_nav(self, t: float, seq: int) -> None:
        self.queue = []
        self._pre_mission = False
        self.nav = MissionNavigator(self.mission, self.frame, self.params, self.emit, self._reached)
        self.nav.start(t, self.pos if self.last_reading else (0.0, 0.0, 0.0), self.yaw, seq)

    def _queue_ref(self, t: float) -> RefSample:
        while len(self.queue) > 1 and t >= self.queue[0].t_end and not isinstance(self.queue[0], Touchdown):
            self.queue.pop(0)
        el = self.queue[0]
        return el.sample(t)

    def _land_detect(self, t: float, s: SensorReading) -> None:
        if s.on_ground:
            if self._ground_t is None:
                self._ground_t = t
            if not self.landed and t - self._ground_t >= LAND_CONFIRM_S:
                self.landed = True
                self._landed_since = t
                self.emit("info", "landed")
        else:
            self._ground_t = None
            if self.landed and s.pos_m[2] > 0.05:
                self.landed = False
                self._landed_since = None
                self.emit("info", "airborne")

    def update(self, t: float, s: SensorReading, dt_s: float) -> tuple[ControlOutput, RefSample]:
        """One control step at sim time t with the sensor reading s."""
        self.t_s = t
        self.last_reading = s
        self._land_detect(t, s)
        self.commander.step(t, s)
        self._check_rc_loss(t)
        ref = self._point_at_roi(self._reference(t, s), s)
        att_sp = self._mode_attitude(t, s) if self.armed else None
        if not self.armed:
            out = ControlOutput((0.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0), s.euler_rad)
        elif att_sp is not None:  # attitude-level modes (sticks, offboard attitude)
            out = self._attitude_output(s, att_sp, dt_s)
            self.idle_on_ground = out is None
            if out is None:
                out = ControlOutput((0.0, 0.0, 0.0, 0.0), (IDLE_RADPS,) * 4, s.euler_rad)
        elif self.landed and ref.pos_m[2] <= s.pos_m[2] + 0.02 and ref.vel_mps[2] <= 0.0:
            out = ControlOutput((0.0, 0.0, 0.0, 0.0), (IDLE_RADPS,) * 4, s.euler_rad)
            self.controller.reset()
            self.idle_on_ground = True
        else:
            self.idle_on_ground = False
            out = self.controller.update(s, ref, dt_s, s.on_ground)
        self.last_ref, self.last_out = ref, out
        return out, ref

    def _reference(self, t: float, s: SensorReading) -> RefSample:
        if not self.armed:
            return RefSample(s.pos_m, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), s.euler_rad[2], 0.0, "ground")
        if self.mode == "MISSION":
            if self._pre_mission:
                ref = self._queue_ref(t)
                if t >= self.queue[0].t_end:
                    self._start_nav(self.queue[0].t_end, self.mission_seq)
                else:
                    return ref
            if self.nav is None:
                self._begin_mission(t)
                if self._pre_mission:
                    return self._queue_ref(t)
            ref = self.nav.update(t, s.pos_m, s.on_ground)
            if self.nav.finished and not self.mission_finished:
                self.mission_finished = True
                # PX4 stays in Mission mode and loiters at the end (the navigator's final Hold)
                self.emit("info", "mission finished" if self.nav.landed else "mission finished, loitering")
            return ref
        mode_ref = self._mode_reference(t, s)  # Orbit, Follow Me, sticks, attitude setpoints
        if mode_ref is not None:
            return mode_ref
        if self.mode == "OFFBOARD" and self.offboard_sp is not None:
            return self._offboard_ref(t)
        if self.mode == "DESCEND":
            return descend_ref(s, self.params)  # PX4's land speed profile on the baro height
        if not self.queue:
            if self.landed:
                return RefSample(s.pos_m, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), s.euler_rad[2], 0.0, "ground")
            self._hold_here(t)
        ref = self._queue_ref(t)
        if self.mode == "TAKEOFF" and len(self.queue) == 1 and isinstance(self.queue[0], Hold):
            self._set_mode("HOLD")
        return ref
