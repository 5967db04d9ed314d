"""Two ground stations at once (QGroundControl and a script side by side), each on its own vehicle link.

Both get telemetry at the rates they asked for, one uploads while the other downloads, two simultaneous
uploads leave one mission stored whole (the other sender is told DENIED), and commands are acked to their
sender only. pymavlink ground stations over loopback UDP (tests/vehicle_fixtures.py).
"""

from __future__ import annotations

import time

import pytest
from vehicle_fixtures import PyGcs, mavlink, vehicle_starter

M = mavlink
LAT0, LON0 = int(-2.2108e7), int(-80.9594e7)


@pytest.fixture
def vehicles(tmp_path):
    yield from vehicle_starter(tmp_path)


def items(n: int, lat_off: int, mission_type: int = 0) -> list:
    return [M.MAVLink_mission_item_int_message(1, 1, s, 6, 16, 0, 1, 0.0, 2.0, 0.0, float("nan"),
                                               LAT0 + lat_off + 100 * s, LON0 + 50 * s, 10.0 + s, mission_type)
            for s in range(n)]


def key(m) -> tuple:
    return (m.seq, m.command, m.x, m.y, m.z)


def two(vehicles, speed: float = 5.0):
    v = vehicles(speed=speed, links=2)
    a, b = PyGcs(v.port, sysid=255, compid=190), PyGcs(v.extra_ports[0], sysid=254, compid=191)
    assert a.connect(20.0) and b.connect(20.0)
    return v, a, b


def serve_upload(gcs: PyGcs, its: list, budget_s: float = 10.0, send_count: bool = True):
    """(Send MISSION_COUNT and) answer the vehicle's requests until its MISSION_ACK."""
    if send_count:
        gcs.send(M.MAVLink_mission_count_message(1, 1, len(its), 0))
    end = time.monotonic() + budget_s
    while time.monotonic() < end:
        m = gcs.wait(("MISSION_REQUEST_INT", "MISSION_ACK"), 2.0)
        if m is None:
            return None
        if m.get_type() == "MISSION_ACK":
            return m
        gcs.send(its[m.seq])
    return None


def download(gcs: PyGcs, pause_s: float = 0.0) -> list | None:
    gcs.send(M.MAVLink_mission_request_list_message(1, 1, 0))
    c = gcs.wait("MISSION_COUNT", 2.0, lambda m: m.mission_type == 0)
    if c is None:
        return None
    out = []
    for s in range(c.count):
        gcs.send(M.MAVLink_mission_request_int_message(1, 1, s, 0))
        it = gcs.wait("MISSION_ITEM_INT", 1.0, lambda m, s=s: m.seq == s)
        if it is None:
            return None
        out.append(it)
        if pause_s:
            gcs.pump(pause_s)
    gcs.send(M.MAVLink_mission_ack_message(1, 1, 0, 0))
    return out


def test_each_gets_telemetry_at_its_requested_rate(vehicles):
    v, a, b = two(vehicles, speed=1.0)
    try:
        gp = M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
        rates_hz = {id(a): 2.0, id(b): 10.0}
        for g in (a, b):
            ack = g.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, gp, 1e6 / rates_hz[id(g)])
            assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        for g in (a, b):
            g.pump(0.5)  # settle
            g.received.clear()
            g.rx_times.clear()
        window_s = 3.0
        end = time.monotonic() + window_s
        while time.monotonic() < end:
            a.pump(0.0)
            b.pump(0.0)
        for g in (a, b):
            n = sum(1 for m in g.received if m.get_type() == "GLOBAL_POSITION_INT")
            expect = rates_hz[id(g)] * window_s  # speed 1: the nominal rate is the wall rate
            assert abs(n - expect) <= 0.25 * expect + 1, (n, expect)
    finally:
        a.close()
        b.close()


def test_one_uploads_while_the_other_downloads(vehicles):
    v, a, b = two(vehicles)
    try:
        first, second = items(12, 0), items(9, 5000)
        ack = serve_upload(a, first)
        assert ack is not None and ack.type == M.MAV_MISSION_ACCEPTED
        # B downloads slowly while A uploads the second mission: B sees the first one, whole
        a.send(M.MAVLink_mission_count_message(1, 1, len(second), 0))
        got_b = download(b, pause_s=0.05)
        ack = serve_upload(a, second, send_count=False)
        assert ack is not None and ack.type == M.MAV_MISSION_ACCEPTED
        assert got_b is not None and [key(m) for m in got_b] == [key(m) for m in first]  # not a mix, not partial
        assert [key(m) for m in download(b)] == [key(m) for m in second]
        assert [key(m) for m in download(a)] == [key(m) for m in second]
    finally:
        a.close()
        b.close()


def test_two_simultaneous_uploads_one_wins_whole_the_other_is_told(vehicles):
    v, a, b = two(vehicles)
    try:
        mine, theirs = items(15, 0), items(11, 8000)
        a.send(M.MAVLink_mission_count_message(1, 1, len(mine), 0))
        b.send(M.MAVLink_mission_count_message(1, 1, len(theirs), 0))
        answers = {}
        end = time.monotonic() + 15.0
        while time.monotonic() < end and len(answers) < 2:
            for g, its, name in ((a, mine, "a"), (b, theirs, "b")):
                for m in g.pump(0.01):
                    if m.get_type() == "MISSION_REQUEST_INT" and name not in answers:
                        g.send(its[m.seq])
                    elif m.get_type() == "MISSION_ACK" and name not in answers:
                        answers[name] = m.type
        assert sorted(answers.values()) == sorted([M.MAV_MISSION_ACCEPTED, M.MAV_MISSION_DENIED]), answers
        winner = mine if answers["a"] == M.MAV_MISSION_ACCEPTED else theirs
        for g in (a, b):
            assert [key(m) for m in download(g)] == [key(m) for m in winner]
    finally:
        a.close()
        b.close()


def test_commands_are_acked_to_their_sender(vehicles):
    v, a, b = two(vehicles)
    try:
        for g in (a, b):
            g.received.clear()
        a.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                              M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0))
        b.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_HOME, 0, 1, 0, 0, 0, 0, 0, 0))
        ack_a = a.wait("COMMAND_ACK", 3.0)
        ack_b = b.wait("COMMAND_ACK", 3.0)
        assert ack_a is not None and ack_a.command == M.MAV_CMD_REQUEST_MESSAGE
        assert (ack_a.target_system, ack_a.target_component) == (255, 190)
        assert ack_b is not None and ack_b.command == M.MAV_CMD_DO_SET_HOME
        assert (ack_b.target_system, ack_b.target_component) == (254, 191)
        a.pump(0.3)
        b.pump(0.3)
        assert all(m.command != M.MAV_CMD_DO_SET_HOME for m in a.received if m.get_type() == "COMMAND_ACK")
        assert all(m.command != M.MAV_CMD_REQUEST_MESSAGE for m in b.received if m.get_type() == "COMMAND_ACK")
    finally:
        a.close()
        b.close()
