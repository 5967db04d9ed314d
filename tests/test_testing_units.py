"""sitl.testing's own parts: ports, heartbeat recognition, start-up failure reporting."""

from __future__ import annotations

import socket
import sys
from pathlib import Path

import pytest

from sitl.testing import VehicleStartError, _port_range, free_udp_ports, is_heartbeat, sitl_run_command, vehicle


def _frame(msgid: int, sysid: int = 1, compid: int = 1, payload: bytes = b"\x00" * 9, signed: bool = False) -> bytes:
    head = bytes([0xFD, len(payload), 1 if signed else 0, 0, 7, sysid, compid,
                  msgid & 0xFF, (msgid >> 8) & 0xFF, msgid >> 16])
    return head + payload + b"\x00\x00" + (b"\x00" * 13 if signed else b"")


def test_heartbeat_recognised_only_from_the_autopilot():
    assert is_heartbeat(_frame(0))
    assert not is_heartbeat(_frame(0, compid=190))
    assert not is_heartbeat(_frame(33, payload=b"\x00" * 28))
    assert not is_heartbeat(b"\xfe\x09\x00\x01\x01\x00" + b"\x00" * 11)  # MAVLink 1
    assert is_heartbeat(_frame(30, payload=b"\x01" * 28, signed=True) + _frame(0))  # second frame in a datagram


def test_free_ports_are_distinct_and_bindable():
    ports = free_udp_ports(3)
    assert len(set(ports)) == 3
    for p in ports:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", p))
        s.close()
    lo, hi = _port_range()
    if hi:  # Linux: below the ephemeral range, where the kernel never gives a port to an unbound socket
        low = int(Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[0])
        assert all(lo <= p <= hi < low for p in ports)


def test_command_line():
    cmd = sitl_run_command("a.plan", "table3", 5, "pid", 7, (-2.2, -80.9, 3.0), "x.mcap",
                           ["udpout:127.0.0.1:1", "udpout:127.0.0.1:2"], ["--param", "X=1"])
    assert cmd[:4] == [sys.executable, "-m", "sitl.cli", "run"]
    s = " ".join(cmd)
    for part in ("--wind table3", "--speed 5", "--seed 7", "--mission a.plan", "--controller pid",
                 "--home=-2.2,-80.9,3.0", "--log x.mcap", "--mavlink udpout:127.0.0.1:1",
                 "--mavlink udpout:127.0.0.1:2", "--param X=1"):
        assert part in s


def test_a_vehicle_that_cannot_start_is_reported_with_its_output(tmp_path):
    with pytest.raises(VehicleStartError) as exc:
        with vehicle(plan=tmp_path / "missing.plan", startup_timeout_s=30):
            pass
    assert "missing.plan" in str(exc.value)
