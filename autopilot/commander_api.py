"""The Autopilot's public face of its commander: what the MAVLink side reports (ground-station heartbeats,
offboard setpoints, the speed factor, power-module readings) and what it reads back (geofence, battery,
failsafe). A mixin of `autopilot.autopilot.Autopilot`; the commander itself is `autopilot/commander.py`.
"""

from __future__ import annotations

from autopilot.types import Vec3


class CommanderApi:
    """Pass-throughs to `self.commander` (set up by the Autopilot)."""

    # ------------------------------------------------------------------ geofence (autopilot/geofence.py)
    def refresh_fence(self) -> None:
        """Build the active fence now (after an upload), so that a zone without home is reported at once."""
        self.commander.geofence.zones(self.mission.fence)

    def fence_violation(self, pos: Vec3) -> str:
        """Why pos breaks the geofence (uploaded zones, GF_MAX_HOR_DIST, GF_MAX_VER_DIST), or ""."""
        return self.commander.geofence.violation(self.mission.fence, pos)

    # ------------------------------------------------------------------ what the MAVLink side reports
    def gcs_heartbeat(self) -> None:
        """A ground-station heartbeat arrived (the data-link-loss failsafe watches these, on sim time)."""
        self.commander.gcs_heartbeat()

    def offboard_setpoint_seen(self) -> None:
        """An offboard setpoint of any kind arrived (restarts the commander's offboard-loss timer)."""
        self.commander.offboard_seen()

    def set_link_time_scale(self, scale: float) -> None:
        """PX4 SITL scales its link-loss timeouts (data link, offboard, sticks) by the speed factor: pass the
        vehicle's --speed."""
        self.commander.link_time_scale = max(float(scale), 1e-6)

    def update_battery(self, t_s: float, voltage_v: float, current_a: float) -> None:
        """A power-module reading (the battery estimate and its failsafe are the commander's)."""
        self.commander.battery.update(t_s, voltage_v, current_a)

    @property
    def battery(self):
        return self.commander.battery

    @property
    def in_failsafe(self) -> bool:
        return self.commander.in_failsafe
