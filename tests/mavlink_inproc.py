"""An in-process vehicle for unit tests of the MAVLink services: the real Simulation and MavlinkServer on a
loop link (messages in are queued by the test, messages out are collected), clocked by sim time."""

from __future__ import annotations

from sitl.battery import Battery
from sitl.mavlink.links import mavlink
from sitl.mavlink.server import MavlinkServer
from sitl.sim import SimConfig, Simulation

M = mavlink
_gcs = M.MAVLink(None, srcSystem=255, srcComponent=190)


class LoopLink:
    def __init__(self, index: int = 0) -> None:
        self.index = index
        self.intervals: dict[int, float] = {}
        self.spec = None
        self.bad_frames = 0
        self.injector = None  # no link faults
        self.inbox: list = []
        self.sent: list = []

    def send(self, msg) -> None:
        self.sent.append(msg)

    def receive(self) -> list:
        out, self.inbox = self.inbox, []
        return out

    def close(self) -> None:
        pass


def as_received(msg):
    """A message as the vehicle would receive it from the ground station (255/190), packed and parsed."""
    buf = msg.pack(_gcs)
    return M.MAVLink(None).decode(bytearray(buf))


class Vehicle:
    def __init__(self, controller: str = "pid", **cfg) -> None:
        self.sim = Simulation(SimConfig(controller=controller, **cfg))
        self.link = LoopLink()
        self.server = MavlinkServer(self.sim, [self.link], Battery(self.sim.params), None, 1.0,
                                    clock=lambda: self.sim.t_s)
        for msg_id in self.server.telemetry.builders:  # streams off: the tests see only replies
            self.link.intervals[msg_id] = -1.0

    def request(self, msg, steps: int = 0) -> list:
        """Deliver msg, handle it, run one tick; returns what the vehicle sent."""
        self.link.sent.clear()
        self.link.inbox.append(as_received(msg))
        self.server.poll()
        for _ in range(steps):
            self.sim.step(10)
        self.server.tick(self.sim.t_s)
        return list(self.link.sent)


def command(v: Vehicle, cmd: int, *params: float) -> int:
    p = list(params) + [0.0] * (7 - len(params))
    out = v.request(M.MAVLink_command_long_message(1, 1, cmd, 0, *p))
    return next(m for m in out if m.get_type() == "COMMAND_ACK").result


def fly(v: Vehicle, seconds: float, every=None, every_s: float = 0.05) -> list:
    """Run the flight loop for `seconds` of sim time (ticking the services every 0.1 s); `every()` returns a
    message to deliver every `every_s` (sticks, setpoints). Returns what the vehicle sent."""
    sent = []
    steps = int(round(seconds * 100))
    k_every = max(1, int(round(every_s * 100)))
    for k in range(steps):
        if every is not None and k % k_every == 0:
            v.link.inbox.append(as_received(every()))
            v.server.poll()
        v.sim.step(10)
        if k % 10 == 0:
            v.link.sent.clear()
            v.server.tick(v.sim.t_s)
            sent += v.link.sent
    return sent


def airborne(v: Vehicle, alt_m: float = 2.5) -> None:
    fly(v, 1.5)
    assert command(v, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert command(v, M.MAV_CMD_NAV_TAKEOFF, *[float("nan")] * 6, float("nan")) == M.MAV_RESULT_ACCEPTED
    fly(v, 8.0)
    assert abs(v.server.ap.pos[2] - alt_m) < 0.3
