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
