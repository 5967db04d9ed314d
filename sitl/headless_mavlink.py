"""The MAVLink telemetry a headless flight would have sent, for its log (`sitl fly --log`).

`sitl fly` has no links, but its log should read like a `sitl run` log: the same MAVLink services run beside
the flight on a link that goes nowhere, clocked by simulated time, and every message they send lands on
`/mavlink/out/NAME`. Streams run at reduced rates (LOG_INTERVALS_S) so the log stays within the logging
budget; the vehicle's default rates are in sitl/mavlink/telemetry.py.
"""

from __future__ import annotations

from sitl.mavlink.links import mavlink
from sitl.mavlink.server import MavlinkServer

M = mavlink
# stream -> interval (s of sim time); streams not listed are off in headless logs
LOG_INTERVALS_S = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 0.2,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 0.2,
    M.MAVLINK_MSG_ID_ATTITUDE: 0.2,
    M.MAVLINK_MSG_ID_VFR_HUD: 0.5,
    M.MAVLINK_MSG_ID_HOME_POSITION: 5.0,
}


class NullLink:
    """A link that sends nowhere and receives nothing (what the MAVLink services send is only logged)."""

    def __init__(self, index: int = 0) -> None:
        self.index = index
        self.intervals: dict[int, float] = {}
        self.spec = None
        self.injector = None  # no link faults on a link that goes nowhere (the server's RADIO_STATUS ticker asks)
        self.bad_frames = 0  # the server's SYS_STATUS errors_comm sums this over its links

    def send(self, msg) -> None:
        pass

    def receive(self) -> list:
        return []

    def close(self) -> None:
        pass


class HeadlessTelemetry:
    """Runs the vehicle's MAVLink services on sim time beside a headless flight; `tick()` after each chunk."""

    def __init__(self, sim, recorder) -> None:
        self.sim = sim
        self.battery = sim.battery
        self.recorder = recorder
        link = NullLink()
        self.server = MavlinkServer(sim, [link], self.battery, recorder, 1.0, clock=lambda: sim.t_s)
        sim.autopilot.set_alignment_time(0.0)  # headless flights start at t = 0, as the paper's do
        for msg_id in self.server.telemetry.builders:
            link.intervals[msg_id] = LOG_INTERVALS_S.get(msg_id, -1.0)
        self.next_t = 0.0

    def tick(self) -> None:
        t = self.sim.t_s
        if t >= self.next_t and getattr(self.recorder, "wants_data", True):  # False: live view, nobody watches
            self.server.tick(t)
            self.next_t = t + 0.1
