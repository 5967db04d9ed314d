"""The upload rules that make transfers survive loss (sitl/mavlink/missions.py, docs/links.md), against a
pymavlink ground station that loses, duplicates and reorders on purpose: re-requests on the vehicle's own
timer for as long as the sender stays, never advancing twice, a stale item walking the sender forward, and
the final MISSION_ACK repeated (and re-sent for a duplicate of the last item)."""

from __future__ import annotations

import time

import pytest
from vehicle_fixtures import PyGcs, mavlink, vehicle_starter

M = mavlink
LAT0, LON0 = int(-2.2108e7), int(-80.9594e7)


@pytest.fixture
def gcs(tmp_path):
    for start in vehicle_starter(tmp_path):
        v = start(speed=5.0)
        g = PyGcs(v.port)
        try:
            assert g.connect(20.0)
            yield g
        finally:
            g.close()


def items(n: int) -> list:
    return [M.MAVLink_mission_item_int_message(1, 1, s, 6, 16, 0, 1, 0.0, 2.0, 0.0, float("nan"),
                                               LAT0 + 300 * s, LON0 + 200 * s, 10.0 + s, 0) for s in range(n)]


def requests_until(g: PyGcs, t_s: float) -> list:
    out = []
    end = time.monotonic() + t_s
    while time.monotonic() < end:
        out += [m for m in g.pump(0.02) if m.get_type() in ("MISSION_REQUEST_INT", "MISSION_ACK")]
    return out


def stored(g: PyGcs) -> list:
    g.send(M.MAVLink_mission_request_list_message(1, 1, 0))
    c = g.wait("MISSION_COUNT", 2.0)
    got = []
    for s in range(c.count):
        g.send(M.MAVLink_mission_request_int_message(1, 1, s, 0))
        got.append(g.wait("MISSION_ITEM_INT", 1.0, lambda m, s=s: m.seq == s))
    g.send(M.MAVLink_mission_ack_message(1, 1, 0, 0))
    return [(m.seq, m.x, m.y, m.z) for m in got]


def test_rerequests_while_the_sender_stays_then_duplicates_stale_items_and_the_final_ack(gcs):
    its = items(5)
    gcs.send(M.MAVLink_mission_count_message(1, 1, len(its), 0))
    assert gcs.wait("MISSION_REQUEST_INT", 2.0, lambda m: m.seq == 0)
    gcs.send(its[0])
    gcs.send(its[0])  # a duplicate: stored once, no extra request for it
    # withhold item 1 for 3 s (less than the 5 s protocol timeout): the vehicle keeps asking for it
    seen = requests_until(gcs, 3.0)
    assert all(m.get_type() == "MISSION_REQUEST_INT" for m in seen)
    assert {m.seq for m in seen} == {0, 1}  # re-requests of 1, every second one a probe for 0
    assert len(seen) >= 3
    gcs.send(its[0])  # the answer to a probe: the vehicle asks for 1 again at once
    assert gcs.wait("MISSION_REQUEST_INT", 1.0, lambda m: m.seq == 1)
    gcs.send(its[1])
    assert gcs.wait("MISSION_REQUEST_INT", 1.0, lambda m: m.seq == 2)
    gcs.send(its[2])
    assert gcs.wait("MISSION_REQUEST_INT", 1.0, lambda m: m.seq == 3)
    # a stale item (the sender went back to 0): answered with a request for the item after it (the retry
    # timer would only ask for 3 again)
    gcs.send(its[0])
    assert gcs.wait("MISSION_REQUEST_INT", 1.0, lambda m: m.seq == 1)
    gcs.send(its[3])
    assert gcs.wait("MISSION_REQUEST_INT", 1.0, lambda m: m.seq == 4)
    gcs.send(its[4])
    acks = [m for m in requests_until(gcs, 1.5) if m.get_type() == "MISSION_ACK"]
    assert len(acks) == 4 and all(a.type == M.MAV_MISSION_ACCEPTED for a in acks)  # sent, then 3 repeats
    gcs.send(its[4])  # the last item again: the sender missed the ACK
    ack = gcs.wait("MISSION_ACK", 1.0)
    assert ack is not None and ack.type == M.MAV_MISSION_ACCEPTED
    assert stored(gcs) == [(m.seq, m.x, m.y, m.z) for m in its]  # never advanced twice


def test_the_ack_repeats_stop_when_the_sender_moves_on(gcs):
    its = items(3)
    gcs.send(M.MAVLink_mission_count_message(1, 1, len(its), 0))
    for s in range(3):
        assert gcs.wait("MISSION_REQUEST_INT", 2.0, lambda m, s=s: m.seq == s)
        gcs.send(its[s])
    assert gcs.wait("MISSION_ACK", 1.0)
    gcs.send(M.MAVLink_mission_request_list_message(1, 1, 0))  # the sender moved on at once
    acks = [m for m in requests_until(gcs, 1.5) if m.get_type() == "MISSION_ACK"]
    assert acks == []
