"""The Autopilot's side of a compiled stretch (a mixin of `autopilot.autopilot.Autopilot`).

A compiled stretch (sitl/dynamics/flight_kernel.py, kernels in autopilot/control/compiled.py) steps many control
periods of a mission flight in one call. That is only the reference's flight while every per-step decision of
the flight software would leave its state as it is, or change it only in the ways the kernels reproduce:

- land detector: its ground timer is kept by the kernel, which stops before a landing or a lift-off would be
  confirmed; landed with the reference not above the vehicle it idles the rotors as the reference does, and
  stops before the auto-disarm (COM_DISARM_LAND) would act;
- commander: no auto-disarm (flying), no fence breach being handled and a fence that cannot act (else the
  kernel stops at each 0.1 s fence check), position valid (ideal sensing, or realistic sensing with every
  estimator flag valid: the kernel stops before a flag would change, so the position-loss failsafe cannot
  start in a stretch);
  the battery level and the failure detector's thresholds are checked by the kernel, which stops before the
  step at which either would act; with a ground station linked the kernel stops before the sim time at which
  the data-link timeout (COM_DL_LOSS_T after its last heartbeat) could act; OFFBOARD is another mode;
- navigator: the active element is a Segment, a Hold or a Touchdown and its end not reached (the kernel stops
  at its end: waypoint acceptance, the next leg and every stage change stay the reference's); its touchdown
  timer is kept by the kernel, which stops before it would confirm the landing;
- mode MISSION with no ROI; the PID controller, or pid-mpc with its compiled upper level when
  `AdaptivePidMpc.stretch_ready` holds (MPC_QP_SOLVER 1, no late correction pending; a real-time vehicle's
  wall-time budget is applied by the kernel as by `_update_compiled`): the kernel runs its control steps (rotor
  model, observer, eq. 13 around the correction) and its solves (mpc_compiled.mpc_solve, timed), which
  `AdaptivePidMpc.stretch_solved` then counts as its own.

`stretch_element` says whether this holds now and returns the element; `stretch_end` leaves the state as the
reference's last control step of the stretch would have. Disarmed (on the pad, after the auto-disarm) no
controller runs and the reference is the reading at rest: `stretch_idle` / `stretch_idle_end` (the land
detector and the commander's checks as above; not in OFFBOARD, not with an ROI).
"""

from __future__ import annotations

from autopilot.control.mpc import AdaptivePidMpc
from autopilot.control.pid import PidCascade
from autopilot.guidance.segments import Hold, Segment
from autopilot.navigator import Touchdown
from autopilot.types import ControlOutput, RefSample, SensorReading


class StretchApi:
    def stretch_element(self, ctrl_dt_s: float):
        """(element, commander inputs, timers) if a compiled stretch may fly from this control step (control
        period ctrl_dt_s), else None.
        timers: the land detector's ground time, whether the navigator's touchdown timer runs, its start, and
        whether the navigator has landed."""
        if not (self.armed and self.mode == "MISSION"):
            return None
        nav = self.nav
        if nav is None or self.roi is not None:
            return None
        ctrl = self.controller
        if type(ctrl) is AdaptivePidMpc:
            if not ctrl.stretch_ready(ctrl_dt_s):
                return None
        elif type(ctrl) is not PidCascade:
            return None
        if nav.finished != self.mission_finished or not nav.active:
            return None
        el = nav.active[0]
        if type(el) not in (Segment, Hold, Touchdown):
            return None
        checks = self.commander.stretch_inputs()
        if checks is None:
            return None
        return el, checks, (self._ground_t, nav.touchdown_timer_runs(), nav.touchdown_timer_s, nav.landed)

    def stretch_end(self, t_s: float, reading: SensorReading, ref: RefSample, out: ControlOutput,
                    fence_next_t: float, ground_t: float | None, touchdown_since: float | None,
                    idle_on_ground: bool) -> None:
        """The state after a compiled stretch whose last control step ran at t_s on `reading`."""
        self.t_s = t_s
        self.last_reading = reading
        self._ground_t = ground_t
        if self.nav.touchdown_timer_runs():
            self.nav.touchdown_timer_s = touchdown_since
        self.idle_on_ground = idle_on_ground
        self.last_ref = self.nav.last_ref = ref
        self.last_out = out
        self.commander.stretch_done(fence_next_t)

    def stretch_idle(self):
        """(commander inputs, timers) if a compiled stretch may fly this control step disarmed (on the pad, or
        after the auto-disarm): no controller runs, the reference is the reading at rest ("ground"), the output
        nothing; the land detector and the commander's checks as armed (the kernel stops before either acts).
        None in OFFBOARD (its setpoint timer acts disarmed too) or with an ROI."""
        if self.armed or self.roi is not None or self.mode == "OFFBOARD":
            return None
        checks = self.commander.stretch_inputs()
        if checks is None:
            return None
        nav = self.nav
        return checks, (self._ground_t, False, None, nav.landed if nav is not None else False)

    def stretch_idle_end(self, t_s: float, reading: SensorReading, ref: RefSample, out: ControlOutput,
                         fence_next_t: float, ground_t: float | None) -> None:
        """The state after a compiled stretch flown disarmed whose last control step ran at t_s on `reading`."""
        self.t_s = t_s
        self.last_reading = reading
        self._ground_t = ground_t
        self.last_ref = ref
        self.last_out = out
        self.commander.stretch_done(fence_next_t)
