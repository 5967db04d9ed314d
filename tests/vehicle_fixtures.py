"""Shared helpers for the MAVLink vehicle tests: free loopback ports, a `sitl run` subprocess that is always
stopped, and a small pymavlink ground station with bounded waits.

A test module imports what it needs (pytest puts tests/ on sys.path) and declares its own fixture:

    @pytest.fixture
    def vehicles(tmp_path):
        yield from vehicle_starter(tmp_path)
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

import contextlib  # noqa: E402
import signal  # noqa: E402
import socket  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from pathlib import Path  # noqa: E402

from pymavlink.dialects.v20 import development as mavlink  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
GCS_SYSID, GCS_COMPID = 255, 190

__all__ = ["ROOT", "VehicleProcess", "PyGcs", "free_udp_port", "vehicle_starter", "start_vehicle", "mavlink",
           "wait_until"]


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
    finally:
        s.close()


@dataclass
class VehicleProcess:
    proc: subprocess.Popen
    port: int
    log_path: Path
    out_path: Path
    extra_ports: list[int] = field(default_factory=list)

    @property
    def mavsdk_url(self) -> str:
        return f"udpin://127.0.0.1:{self.port}"

    def output(self) -> str:
        try:
            return self.out_path.read_text(encoding="utf-8", errors="replace")
        except OSError:
            return ""

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, timeout_s: float = 10.0) -> int:
        for sig, wait_s in ((signal.SIGINT, timeout_s), (signal.SIGKILL, 5.0)):
            if self.proc.poll() is not None:
                break
            with contextlib.suppress(ProcessLookupError):
                self.proc.send_signal(sig)
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.proc.wait(wait_s)
        return self.proc.returncode


def start_vehicle(tmp_path: Path, *args: str, speed: float = 5.0, controller: str = "pid",
                  links: int = 1, core: str = "python") -> VehicleProcess:
    """core: these vehicles answer protocol questions and fly short hops, where the readable core is the
    cheaper one (numba's import and kernel loading cost a process about 0.5 CPU-s); the mission-length
    end-to-end flights (tests/test_gcs_fly.py) fly the default, compiled core."""
    ports = [free_udp_port() for _ in range(links)]
    log = tmp_path / f"vehicle-{ports[0]}.mcap"
    out = tmp_path / f"vehicle-{ports[0]}.out"
    cmd = [sys.executable, "-m", "sitl.cli", "run", "--speed", str(speed), "--controller", controller,
           "--log", str(log), "--core", core]
    for p in ports:
        cmd += ["--mavlink", f"udpout:127.0.0.1:{p}"]
    cmd += list(args)
    fh = open(out, "w", encoding="utf-8")  # noqa: SIM115 - closed by the process' end
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=fh, stderr=subprocess.STDOUT, env=env)
    fh.close()
    return VehicleProcess(proc, ports[0], log, out, ports[1:])


def vehicle_starter(tmp_path):
    """Generator for a fixture: yields start(*args, speed=..) -> VehicleProcess; stops every one after."""
    started: list[VehicleProcess] = []

    def start(*args: str, **kw) -> VehicleProcess:
        v = start_vehicle(tmp_path, *args, **kw)
        started.append(v)
        return v

    yield start
    for v in started:
        v.stop()


def wait_until(pred, timeout_s: float, step_s: float = 0.05):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        v = pred()
        if v:
            return v
        time.sleep(step_s)
    return None


class PyGcs:
    """A pymavlink ground station on a UDP port (it listens; the vehicle's udpout link sends to it)."""

    def __init__(self, port: int, sysid: int = GCS_SYSID, compid: int = GCS_COMPID, key: bytes | None = None,
                 sign: bool = True) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.05)
        self.peer: tuple[str, int] | None = None
        self.mav = mavlink.MAVLink(self, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        if key is not None:
            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = sign
            self.mav.signing.link_id = 7
            self.mav.signing.timestamp = int((time.time() - 1420070400) * 100_000)
        self.received: list = []
        self.rx_times: list[float] = []
        self._hb_next = 0.0
        self.heartbeats = True  # send a 1 Hz GCS heartbeat while pumping

    # the MAVLink object's file
    def write(self, buf: bytes) -> None:
        if self.peer is not None:
            self.sock.sendto(buf, self.peer)

    def send(self, msg) -> None:
        self.mav.send(msg)

    def send_raw(self, data: bytes) -> None:
        if self.peer is not None:
            self.sock.sendto(data, self.peer)

    def heartbeat(self) -> None:
        self.send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                                    mavlink.MAV_STATE_ACTIVE, 3))

    def pump(self, duration_s: float = 0.0) -> list:
        """Read for duration_s (at least one pass); keep a 1 Hz GCS heartbeat going. Returns new messages."""
        new: list = []
        end = time.monotonic() + duration_s
        while True:
            now = time.monotonic()
            if self.peer is not None and self.heartbeats and now >= self._hb_next:
                self._hb_next = now + 1.0
                self.heartbeat()
            try:
                data, addr = self.sock.recvfrom(65535)
            except (TimeoutError, BlockingIOError):
                data = None
            except OSError:
                data = None
            if data:
                self.peer = addr
                msgs = self.mav.parse_buffer(data) or []
                self.mav.buf = bytearray()
                self.mav.buf_index = 0
                t = time.monotonic()
                for m in msgs:
                    if m.get_msgId() >= 0:
                        new.append(m)
                        self.received.append(m)
                        self.rx_times.append(t)
            if time.monotonic() >= end:
                return new

    def wait(self, mtype: str | tuple, timeout_s: float, cond=None):
        """The first message of that type (and condition) arriving within timeout_s, else None."""
        types = (mtype,) if isinstance(mtype, str) else mtype
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            for m in self.pump(0.0):
                if m.get_type() in types and (cond is None or cond(m)):
                    return m
        return None

    def connect(self, timeout_s: float = 15.0):
        return self.wait("HEARTBEAT", timeout_s, lambda m: m.get_srcSystem() == 1 and m.get_srcComponent() == 1)

    def command_long(self, command: int, *params: float, timeout_s: float = 1.2, confirmation: int = 0):
        p = list(params) + [0.0] * (7 - len(params))
        self.send(mavlink.MAVLink_command_long_message(1, 1, command, confirmation, *p))
        return self.wait("COMMAND_ACK", timeout_s, lambda m: m.command == command)

    def command_int(self, command: int, frame: int, p1: float, p2: float, p3: float, p4: float, x: int, y: int,
                    z: float, timeout_s: float = 1.2):
        self.send(mavlink.MAVLink_command_int_message(1, 1, frame, command, 0, 0, p1, p2, p3, p4, x, y, z))
        return self.wait("COMMAND_ACK", timeout_s, lambda m: m.command == command)

    def close(self) -> None:
        self.sock.close()
