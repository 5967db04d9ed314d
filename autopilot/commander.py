"""The commander's failsafes, on sim time, as PX4's Commander and failsafe framework (commander/failsafe/
failsafe.cpp) take them. The autopilot steps it every control step; the MAVLink side only reports what it sees
(`gcs_heartbeat()`, offboard setpoints through the autopilot's API) and reads the state back.

- Data-link loss: no ground-station heartbeat for COM_DL_LOSS_T (once one was seen) -> NAV_DLL_ACT (1 Hold,
  2 Return, 3 Land, 5 terminate, 6 disarm); ignored disarmed and in Land. PX4 SITL multiplies the link timeouts
  by its speed factor (ground links live outside lockstep), so the timeout in sim time is COM_DL_LOSS_T x
  `link_time_scale` (the vehicle's --speed; 1 headless): the same wall time at any speed.
- Offboard loss: no setpoint for COM_OF_LOSS_T (x the same scale) in Offboard -> Hold.
- Auto-disarm: landed after a flight for COM_DISARM_LAND, or armed on the ground without taking off for
  COM_DISARM_PRFLT (PX4's two hysteresis times of the same landed check).
- Geofence (autopilot/geofence.py) -> GF_ACTION, once per breach.
- Battery (the flight software's own estimate, autopilot/battery_monitor.py): a warning at each new level;
  COM_LOW_BAT_ACT acts at critical (1 / 3 Return, 2 Land) and emergency (1 Return, 2 / 3 Land).
- Position loss: no valid position estimate in flight for COM_POS_FS_DELAY -> PX4's fallback chain ends in
  Descend (land without position on the baro height), announced.
- Failure detector: roll or pitch beyond FD_FAIL_R / FD_FAIL_P for FD_FAIL_R_TTRI / FD_FAIL_P_TTRI -> a critical
  message; flight termination only with the circuit breaker CBRK_FLIGHTTERM released (PX4's default 121212
  keeps it engaged: warn only).
"""

from __future__ import annotations

import math

from autopilot.battery_monitor import WARNING_CRITICAL, WARNING_EMERGENCY, WARNING_NONE, WARNING_WORDS, BatteryMonitor
from autopilot.geofence import GF_ACTIONS, Geofence
from autopilot.types import SensorReading

DLL_ACTIONS = {1: "HOLD", 2: "RTL", 3: "LAND"}  # 5 terminate, 6 disarm (lockdown)
FENCE_CHECK_S = 0.1
CBRK_FLIGHTTERM_KEY = 121212


class Commander:
    def __init__(self, ap) -> None:
        self.ap = ap
        self.params = ap.params
        self.battery = BatteryMonitor(ap.params)
        self.geofence = Geofence(ap.frame, ap.params, ap.emit)
        self.link_time_scale = 1.0
        self.gcs_seen_t: float | None = None
        self.dl_lost = False
        self.offboard_t: float | None = None
        self.fence_breached = False
        self._fence_next_t = 0.0
        self._bat_level = WARNING_NONE
        self._idle_since: float | None = None
        self._pos_bad_since: float | None = None
        self.position_lost = False
        self._fd_since: float | None = None
        self.fd_tripped = False

    # ------------------------------------------------------------------ what the MAVLink side reports
    def gcs_heartbeat(self) -> None:
        self.gcs_seen_t = self.ap.t_s
        if self.dl_lost:
            self.dl_lost = False
            self.ap.emit("info", "data link regained")

    def offboard_seen(self) -> None:
        self.offboard_t = self.ap.t_s

    @property
    def in_failsafe(self) -> bool:
        """A failsafe condition holds (HEARTBEAT system_status CRITICAL)."""
        dl = self.dl_lost and int(self.params["NAV_DLL_ACT"]) != 0
        return dl or self.battery.charge_state >= WARNING_CRITICAL or self.position_lost

    # ------------------------------------------------------------------ compiled stretches (autopilot/stretch.py)
    def stretch_inputs(self) -> tuple[bool, bool, float, int, float] | None:
        """None if a failsafe timer could act in flight without a threshold the compiled core checks (a breach
        or lost position being handled); else (fence inert: no check can ever act, failure detector armed, next
        fence check time, battery level already announced, the sim time from which the data-link check could
        act: the last ground-station heartbeat + COM_DL_LOSS_T, inf without a live link). The compiled core
        stops before that time; a heartbeat between two stretches moves it."""
        if self.fence_breached or self.position_lost:
            return None
        p = self.params
        inert = int(p["GF_ACTION"]) == 0 or (p["GF_MAX_HOR_DIST"] <= 0 and p["GF_MAX_VER_DIST"] <= 0
                                             and not self.ap.mission.fence)
        link_t = math.inf
        if self.gcs_seen_t is not None and not self.dl_lost:
            link_t = self.gcs_seen_t + p["COM_DL_LOSS_T"] * self.link_time_scale
        return inert, not self.fd_tripped, self._fence_next_t, self._bat_level, link_t

    def stretch_done(self, fence_next_t: float) -> None:
        """After a compiled stretch of control steps in flight, none of which tripped a check: the timers as
        those steps left them."""
        self._fence_next_t = fence_next_t
        self._idle_since = self._pos_bad_since = self._fd_since = None

    # ------------------------------------------------------------------ the step
    def step(self, t: float, s: SensorReading) -> None:
        self._auto_disarm(t)
        self._data_link(t)
        self._offboard(t)
        if t >= self._fence_next_t:
            self._fence_next_t = t + FENCE_CHECK_S
            self.check_geofence(s.pos_m)
        self._battery()
        self._position(t, s)
        self._failure_detector(t, s)

    def _flying(self) -> bool:
        return self.ap.armed and not self.ap.landed

    def _auto_disarm(self, t: float) -> None:
        ap, p = self.ap, self.params
        if not (ap.armed and ap.idle_on_ground):
            self._idle_since = None
            return
        if ap.landed_since_s is not None:  # landed after a flight
            delay = p["COM_DISARM_LAND"]
            if delay >= 0 and t - ap.landed_since_s >= delay:
                flew = ap.mode in ("LAND", "RTL", "MISSION", "DESCEND")
                ap.disarm(reason="auto-disarm after landing" if flew else "auto-disarm")
            return
        if ap.mode == "TAKEOFF":
            self._idle_since = None
            return
        if self._idle_since is None:
            self._idle_since = t
        limit = p["COM_DISARM_PRFLT"]
        if limit > 0 and t - self._idle_since >= limit:
            self._idle_since = None
            ap.disarm(reason="auto-disarm: no take-off")

    def _data_link(self, t: float) -> None:
        if self.gcs_seen_t is None or self.dl_lost:
            return
        if t - self.gcs_seen_t <= self.params["COM_DL_LOSS_T"] * self.link_time_scale:
            return
        self.dl_lost = True
        ap = self.ap
        ap.emit("critical", "data link lost")
        action = int(self.params["NAV_DLL_ACT"])
        if not action or not self._flying() or ap.mode in ("LAND", "DESCEND"):
            return  # PX4: not while disarmed or landing
        if action == 5:
            ap.disarm(force=True, reason="data link lost: flight termination")
        elif action == 6:
            ap.disarm(force=True, reason="data link lost: lockdown")
        elif action in DLL_ACTIONS:
            self._act(DLL_ACTIONS[action], "data link lost")

    def _offboard(self, t: float) -> None:
        ap = self.ap
        if ap.mode != "OFFBOARD" or self.offboard_t is None:
            return
        if t - self.offboard_t > self.params["COM_OF_LOSS_T"] * self.link_time_scale:
            ap.emit("warning", "offboard setpoints lost: holding")
            ap.set_mode("HOLD", user=False)

    def check_geofence(self, pos) -> None:
        """On a breach in flight, act per GF_ACTION (once per breach)."""
        ap = self.ap
        action = int(self.params["GF_ACTION"])
        if not self._flying() or action == 0:
            self.fence_breached = False
            return
        why = self.geofence.violation(ap.mission.fence, pos)
        if not why:
            self.fence_breached = False
            return
        if self.fence_breached:
            return
        self.fence_breached = True
        ap.emit("critical", f"geofence breached: {why}")
        if action == 4:
            ap.disarm(force=True, reason="geofence: flight termination")
        elif action in GF_ACTIONS and (action == 2 or ap.mode != GF_ACTIONS[action]):
            ap.set_mode(GF_ACTIONS[action], user=False)  # Hold brakes where it is, also after a goto (Hold)

    def _battery(self) -> None:
        level = self.battery.charge_state
        if level <= self._bat_level:
            return
        self._bat_level = level
        ap = self.ap
        ap.emit("critical" if level >= WARNING_CRITICAL else "warning",
                f"battery {WARNING_WORDS[level]}: {self.battery.remaining * 100:.0f}% remaining")
        act = int(self.params["COM_LOW_BAT_ACT"])
        mode = None
        if level == WARNING_CRITICAL:
            mode = {1: "RTL", 2: "LAND", 3: "RTL"}.get(act)
        elif level == WARNING_EMERGENCY:
            mode = {1: "RTL", 2: "LAND", 3: "LAND"}.get(act)
        if mode and self._flying() and ap.mode not in (mode, "DESCEND"):
            self._act(mode, f"battery {WARNING_WORDS[level]}")

    def _position(self, t: float, s: SensorReading) -> None:
        if s.pos_valid or not self._flying():
            self._pos_bad_since = None
            return
        if self._pos_bad_since is None:
            self._pos_bad_since = t
        if self.position_lost or t - self._pos_bad_since < self.params["COM_POS_FS_DELAY"]:
            return
        if self.ap.mode == "DESCEND":
            return
        self.position_lost = True
        self.ap.emit("critical", "no position estimate: descending (land on baro height)")
        self.ap.descend()

    def _failure_detector(self, t: float, s: SensorReading) -> None:
        if self.fd_tripped or not self._flying():
            self._fd_since = None
            return
        p = self.params
        roll, pitch = abs(s.euler_rad[0]), abs(s.euler_rad[1])
        bad = (p["FD_FAIL_R"] > 0 and roll > math.radians(p["FD_FAIL_R"])) or \
              (p["FD_FAIL_P"] > 0 and pitch > math.radians(p["FD_FAIL_P"]))
        if not bad:
            self._fd_since = None
            return
        if self._fd_since is None:
            self._fd_since = t
        if t - self._fd_since < max(p["FD_FAIL_R_TTRI"], p["FD_FAIL_P_TTRI"]):
            return
        self.fd_tripped = True
        self.ap.emit("critical", f"Critical failure detected: attitude (roll {math.degrees(roll):.0f} deg, "
                                 f"pitch {math.degrees(pitch):.0f} deg)")
        if int(p["CBRK_FLIGHTTERM"]) != CBRK_FLIGHTTERM_KEY:
            self.ap.disarm(force=True, reason="failure detector: flight termination")

    def _act(self, mode: str, why: str) -> None:
        self.ap.emit("warning", f"{why}: switching to {mode}")
        self.ap.set_mode(mode, user=False)
