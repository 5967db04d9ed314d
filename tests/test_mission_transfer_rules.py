"""The upload rules that make transfers survive loss (sitl/mavlink/missions.py, docs/links.md), against a
pymavlink ground station that loses, duplicates and reorders on purpose: re-requests on the vehicle's own
timer for as long as the sender stays, never advancing twice, a stale item walking the sender forward, and
the final MISSION_ACK sent once and re-sent only to a sender still waiting for it (sitl/mavlink/final_ack.py: asked
with MISSION_REQUEST, told from a next upload whose MISSION_COUNT was lost by the packet sequence numbers; never a
blind repeat, which could land in the sender's next transfer). A lost frame is simulated by skipping a sequence
number (lose())."""

from __future__ import annotations

import time

import pytest
from vehicle_fixtures import PyGcs, mavlink, vehicle_starter

from sitl.mavlink.final_ack import PROBE_S, PROBES, QUIET_ACK_S

MAVSDK_TIMEOUT_S = 0.5  # MavlinkMissionTransferClient's DEFAULT_TIMEOUT_S (the timeout_s of a work item)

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
        out += [m for m in g.pump(0.02) if m.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK")]
    return out


def lose(g: PyGcs) -> None:
    """A frame of the ground station's lost on the way: its sequence number is skipped."""
    g.mav.seq = (g.mav.seq + 1) % 256


def unsupported(mission_type: int):
    """MAVSDK's answer to a MISSION_REQUEST while it uploads (UploadWorkItem::process_mission_request)."""
    return M.MAVLink_mission_ack_message(1, 1, M.MAV_MISSION_UNSUPPORTED, mission_type)


def upload(g: PyGcs, its: list, mission_type: int = 0) -> None:
    """A whole upload; returns after the vehicle's final ACK (checked ACCEPTED)."""
    g.send(M.MAVLink_mission_count_message(1, 1, len(its), mission_type))
    for s in range(len(its)):
        assert g.wait("MISSION_REQUEST_INT", 2.0, lambda m, s=s: m.seq == s and m.mission_type == mission_type)
        g.send(its[s])
    ack = g.wait("MISSION_ACK", 1.0)
    assert ack is not None and (ack.type, ack.mission_type) == (M.MAV_MISSION_ACCEPTED, mission_type)


def probe(g: PyGcs, its: list, timeout_s: float = 1.0):
    """The vehicle's next question about the final ACK: MISSION_REQUEST for the last item, never _INT."""
    out = g.wait("MISSION_REQUEST", timeout_s)
    assert out is not None and (out.seq, out.mission_type) == (len(its) - 1, its[0].mission_type)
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
    seen = requests_until(gcs, 1.5)  # we act as if the ACK was lost: the vehicle asks for the last item again
    acks = [m for m in seen if m.get_type() == "MISSION_ACK"]
    assert len(acks) == 1 and acks[0].type == M.MAV_MISSION_ACCEPTED and acks[0].mission_type == 0
    probes = [m for m in seen if m.get_type() != "MISSION_ACK"]
    assert len(probes) >= 2 and {(m.get_type(), m.seq, m.mission_type) for m in probes} == {("MISSION_REQUEST", 4, 0)}
    gcs.send(its[4])  # the last item again (QGroundControl's answer when it missed the ACK): the ACK again
    ack = gcs.wait("MISSION_ACK", 1.0)
    assert ack is not None and ack.type == M.MAV_MISSION_ACCEPTED
    assert stored(gcs) == [(m.seq, m.x, m.y, m.z) for m in its]  # never advanced twice


def test_a_lost_final_ack_is_sent_again_to_mavsdks_answer(gcs):
    its = items(3)
    upload(gcs, its)  # ... and the ACK is lost: MAVSDK waits; it answers the vehicle's question with UNSUPPORTED
    probe(gcs, its)
    gcs.send(unsupported(0))
    ack = gcs.wait("MISSION_ACK", 1.0)
    assert ack is not None and (ack.type, ack.mission_type) == (M.MAV_MISSION_ACCEPTED, 0)


def test_an_answer_after_a_lost_frame_waits_out_the_senders_timeout_then_gets_the_ack(gcs):
    """Something of the sender's was lost since its last item: it may have been a next upload's COUNT, so no ACK
    and no question for longer than MAVSDK's 0.5 s timeout; asked again, an answer with nothing lost since the
    previous one is the old upload (a new one would have re-sent its COUNT meanwhile)."""
    assert MAVSDK_TIMEOUT_S < QUIET_ACK_S < 2 * MAVSDK_TIMEOUT_S  # a new upload re-sends its COUNT; an old one
    # spends one of its tries, not two
    its = items(3)
    upload(gcs, its)
    lose(gcs)  # e.g. a heartbeat
    probe(gcs, its)
    gcs.send(unsupported(0))
    t0 = time.monotonic()
    seen = requests_until(gcs, MAVSDK_TIMEOUT_S + 0.1)
    assert seen == []  # no ACK, no probe: quiet
    probe(gcs, its, 1.0)
    assert time.monotonic() - t0 >= QUIET_ACK_S - 0.02
    gcs.send(unsupported(0))
    ack = gcs.wait("MISSION_ACK", 1.0)
    assert ack is not None and (ack.type, ack.mission_type) == (M.MAV_MISSION_ACCEPTED, 0)


def test_a_next_upload_of_another_type_whose_count_was_lost_is_not_harmed(gcs):
    fence = items(4)
    for m in fence:
        m.mission_type, m.command, m.frame, m.param1 = 1, 5001, 5, 4.0
    upload(gcs, fence, 1)
    lose(gcs)  # the rally upload's MISSION_COUNT
    probe(gcs, fence)
    gcs.send(unsupported(2))  # MAVSDK answers with the type of its current (rally) upload
    assert requests_until(gcs, 1.5) == []  # no ACK; and no more questions: the sender has moved on
    rally = items(2)
    for m in rally:
        m.mission_type, m.command = 2, 5100
    upload(gcs, rally, 2)  # its COUNT again (MAVSDK's timeout): the upload goes through


def test_a_next_upload_of_the_same_type_whose_count_was_lost_is_not_harmed(gcs):
    first, second = items(4), items(6)
    upload(gcs, first)
    lose(gcs)  # the second upload's MISSION_COUNT
    probe(gcs, first)
    gcs.send(unsupported(0))  # the same answer as the old upload's: ambiguous, and a frame is missing
    assert requests_until(gcs, 0.5) == []  # no ACK (it would end the new upload) and quiet, so that ...
    gcs.send(M.MAVLink_mission_count_message(1, 1, len(second), 0))  # ... MAVSDK's timeout re-sends the COUNT
    for s in range(len(second)):
        assert gcs.wait("MISSION_REQUEST_INT", 2.0, lambda m, s=s: m.seq == s)
        gcs.send(second[s])
    ack = gcs.wait("MISSION_ACK", 1.0)
    assert ack is not None and ack.type == M.MAV_MISSION_ACCEPTED
    assert stored(gcs) == [(m.seq, m.x, m.y, m.z) for m in second]


def test_no_second_ack_for_a_duplicated_frame_or_a_copy_that_answers_the_vehicles_own_request(gcs):
    """MAVSDK starts its next upload as soon as it has the ACK; a second ACK would end that one. Neither the same
    frame twice (a duplicating link) nor a copy of the last item sent for a re-request that crossed it is a sign
    that the ACK was lost."""
    its = items(3)
    gcs.send(M.MAVLink_mission_count_message(1, 1, len(its), 0))
    for s in range(2):
        assert gcs.wait("MISSION_REQUEST_INT", 2.0, lambda m, s=s: m.seq == s)
        gcs.send(its[s])
    assert gcs.wait("MISSION_REQUEST_INT", 2.0, lambda m: m.seq == 2)
    assert gcs.wait("MISSION_REQUEST_INT", 2.0, lambda m: m.seq == 2)  # the vehicle asked twice: two answers
    frame = bytes(its[2].pack(gcs.mav))
    gcs.mav.seq = (gcs.mav.seq + 1) % 256  # pack() alone does not advance it
    gcs.send_raw(frame)
    gcs.send_raw(frame)  # the same frame again (duplicated on the way)
    gcs.send(its[2])  # the answer to the second request
    seen = requests_until(gcs, 0.2)
    assert [m.type for m in seen if m.get_type() == "MISSION_ACK"] == [M.MAV_MISSION_ACCEPTED]  # once


def test_a_copy_of_the_last_item_counts_only_after_a_question(gcs):
    """A copy before any question may answer a request of ours the link duplicated (MAVSDK then sends the item
    twice): no ACK for it; the same copy after a question is an answer (QGroundControl's): the ACK again."""
    its = items(3)
    upload(gcs, its)
    gcs.send(its[2])
    assert [m for m in requests_until(gcs, 0.15) if m.get_type() == "MISSION_ACK"] == []
    probe(gcs, its)
    gcs.send(its[2])
    ack = gcs.wait("MISSION_ACK", 1.0)
    assert ack is not None and (ack.type, ack.mission_type) == (M.MAV_MISSION_ACCEPTED, 0)


def test_no_ack_to_a_sender_that_never_asked(gcs):
    its = items(3)
    upload(gcs, its)  # the sender has its ACK and stays idle: it never answers
    seen = requests_until(gcs, PROBES * PROBE_S + 1.0)
    assert seen and all((m.get_type(), m.seq) == ("MISSION_REQUEST", 2) for m in seen)  # questions only
    assert len(seen) <= PROBES  # and no more than its budget (fewer only if the vehicle was starved of CPU)


def test_no_stale_ack_reaches_a_next_upload_whose_count_was_lost(gcs):
    """A fence upload, then at once a rally upload whose first MISSION_COUNT is lost: nothing the vehicle sends
    for the fence may look like an answer in the rally transfer (MAVSDK takes any MISSION_ACK as the end of
    its current upload, whatever its mission type, and a request for seq 0 as its first request)."""
    fence = [M.MAVLink_mission_item_int_message(1, 1, s, 5, 5001, 0, 1, 4.0, 0.0, 0.0, 0.0, LAT0 + dx, LON0 + dy,
                                                0.0, 1)
             for s, (dx, dy) in enumerate([(-5000, -5000), (-5000, 5000), (5000, 5000), (5000, -5000)])]
    rally = [M.MAVLink_mission_item_int_message(1, 1, s, 6, 5100, 0, 1, 0.0, 0.0, 0.0, 0.0, LAT0 + 1000 * s, LON0,
                                                20.0, 2) for s in range(3)]
    gcs.send(M.MAVLink_mission_count_message(1, 1, len(fence), 1))
    for s in range(len(fence)):
        assert gcs.wait("MISSION_REQUEST_INT", 2.0, lambda m, s=s: m.seq == s and m.mission_type == 1)
        gcs.send(fence[s])
    ack = gcs.wait("MISSION_ACK", 1.0)
    assert ack is not None and (ack.type, ack.mission_type) == (M.MAV_MISSION_ACCEPTED, 1)
    # the rally upload starts now; its MISSION_COUNT is lost. Wait as long as the vehicle's probes last
    # (a client resends its count after 0.5 s; the silence here is longer than any client's)
    lose(gcs)
    seen = requests_until(gcs, 2.5)
    assert [m for m in seen if m.get_type() == "MISSION_ACK"] == []
    assert all((m.get_type(), m.seq) == ("MISSION_REQUEST", len(fence) - 1) for m in seen)  # never _INT
    gcs.send(M.MAVLink_mission_count_message(1, 1, len(rally), 2))  # the count again
    for s in range(len(rally)):
        assert gcs.wait("MISSION_REQUEST_INT", 2.0, lambda m, s=s: m.seq == s and m.mission_type == 2)
        gcs.send(rally[s])
    ack = gcs.wait("MISSION_ACK", 1.0)
    assert ack is not None and (ack.type, ack.mission_type) == (M.MAV_MISSION_ACCEPTED, 2)
    for mt, n in ((1, len(fence)), (2, len(rally))):
        gcs.send(M.MAVLink_mission_request_list_message(1, 1, mt))
        c = gcs.wait("MISSION_COUNT", 2.0, lambda m, mt=mt: m.mission_type == mt)
        assert c is not None and c.count == n


def test_a_late_copy_of_the_previous_transfers_item_does_not_end_the_next_one(gcs):
    """A link that duplicates or reorders may deliver the fence's last item again after the rally upload's
    MISSION_COUNT (seen at 10 % loss, 2 % duplication and reordering): an item of another type than the transfer's,
    but a copy of the transfer just ended, is ignored; the rally upload goes through (it once ended with
    INVALID_SEQUENCE)."""
    fence = items(4)
    for m in fence:
        m.mission_type, m.command, m.frame, m.param1 = 1, 5001, 5, 4.0
    rally = items(3)
    for m in rally:
        m.mission_type, m.command = 2, 5100
    upload(gcs, fence, 1)
    gcs.send(M.MAVLink_mission_count_message(1, 1, len(rally), 2))
    assert gcs.wait("MISSION_REQUEST_INT", 2.0, lambda m: m.seq == 0 and m.mission_type == 2)
    gcs.send(fence[-1])  # the fence's last item once more, late
    for s in range(len(rally)):
        if s:
            assert gcs.wait("MISSION_REQUEST_INT", 2.0, lambda m, s=s: m.seq == s and m.mission_type == 2)
        gcs.send(rally[s])
    ack = gcs.wait("MISSION_ACK", 1.0, lambda m: m.mission_type == 2)
    assert ack is not None and ack.type == M.MAV_MISSION_ACCEPTED
    for mt, n in ((1, len(fence)), (2, len(rally))):
        gcs.send(M.MAVLink_mission_request_list_message(1, 1, mt))
        c = gcs.wait("MISSION_COUNT", 2.0, lambda m, mt=mt: m.mission_type == mt)
        assert c is not None and c.count == n


def test_a_one_item_upload_is_asked_about_too(gcs):
    """A MISSION_REQUEST for seq 0 is no first request to MAVSDK (only _INT is), so one item is asked about too."""
    one = items(1)
    upload(gcs, one)
    seen = requests_until(gcs, 0.6)
    assert seen and all((m.get_type(), m.seq) == ("MISSION_REQUEST", 0) for m in seen)
    gcs.send(unsupported(0))
    ack = gcs.wait("MISSION_ACK", 1.0)
    assert ack is not None and ack.type == M.MAV_MISSION_ACCEPTED


def test_the_probes_stop_when_the_sender_moves_on(gcs):
    its = items(3)
    gcs.send(M.MAVLink_mission_count_message(1, 1, len(its), 0))
    for s in range(3):
        assert gcs.wait("MISSION_REQUEST_INT", 2.0, lambda m, s=s: m.seq == s)
        gcs.send(its[s])
    assert gcs.wait("MISSION_ACK", 1.0)
    gcs.send(M.MAVLink_mission_request_list_message(1, 1, 0))  # the sender moved on at once
    assert requests_until(gcs, 1.5) == []  # no ACK, no probe


class OrderedSender:
    """MAVSDK's UploadWorkItem as read in its source (mavlink_mission_transfer_client.cpp), taking the vehicle's
    messages in the order they arrive: a MISSION_REQUEST_INT for seq sends item seq and expects seq + 1 next (an
    earlier seq too: it goes back), one for a later seq is ignored, and a MISSION_ACK ends the upload: SUCCESS only
    if the last item was the last one sent, else PROTOCOL_ERROR, whatever the ACK's mission type."""

    def __init__(self, g: PyGcs, its: list) -> None:
        self.g, self.its, self.next, self.result = g, its, 0, None

    def take(self, m) -> None:
        t = m.get_type()
        if self.result is not None:
            return
        if t == "MISSION_REQUEST_INT" and m.seq <= self.next:
            self.next = m.seq + 1
            self.g.send(self.its[m.seq])
        elif t == "MISSION_REQUEST":
            self.g.send(unsupported(self.its[0].mission_type))  # the answer to a question; its state unchanged
        elif t == "MISSION_ACK":
            ok = m.type == M.MAV_MISSION_ACCEPTED and self.next == len(self.its)
            self.result = "SUCCESS" if ok else "PROTOCOL_ERROR"


def test_a_sender_that_answers_late_is_asked_for_the_last_item_again_before_the_ack(gcs):
    """A stalled MAVSDK (a loaded machine) takes the vehicle's re-requests of the last item and the probe for
    the item before it all at once: its copy of the last item reaches the vehicle while it expects the earlier
    item. The vehicle asks for the last item once more before the ACK, so the ACK finds it at the end (the
    failure this guards against: PROTOCOL_ERROR on a lossy link in CI)."""
    its = items(3)
    sender = OrderedSender(gcs, its)
    gcs.send(M.MAVLink_mission_count_message(1, 1, len(its), 0))
    for s in range(2):
        req = gcs.wait("MISSION_REQUEST_INT", 2.0, lambda m, s=s: m.seq == s)
        assert req is not None
        sender.take(req)
    backlog = []  # the stall: requests pile up until the vehicle probes for the item before the last
    end = time.monotonic() + 3.0
    while time.monotonic() < end and not any(m.seq == 1 for m in backlog):
        backlog += [m for m in gcs.pump(0.02) if m.get_type() == "MISSION_REQUEST_INT"]
    assert [m.seq for m in backlog][0] == 2 and backlog[-1].seq == 1
    for m in backlog:
        sender.take(m)
    end = time.monotonic() + 1.5
    while time.monotonic() < end and sender.result is None:
        for m in gcs.pump(0.02):
            if m.get_type().startswith("MISSION_"):
                sender.take(m)
    assert sender.result == "SUCCESS"
    assert stored(gcs) == [(m.seq, m.x, m.y, m.z) for m in its]


def test_a_late_item_after_the_final_ack_does_not_end_the_questions(gcs):
    """A late copy of an earlier item (an answer to one of the vehicle's own requests, reordered or held up) is
    no sign that the sender moved on: no request goes out without a COUNT, so it is no next upload's item. The
    questions about the final ACK go on, and an answer after them still gets the ACK again."""
    its = items(3)
    upload(gcs, its)
    gcs.send(its[1])  # the late copy, after the ACK (lost: the sender still waits)
    probe(gcs, its)
    gcs.send(unsupported(0))
    ack = gcs.wait("MISSION_ACK", 1.0)
    assert ack is not None and (ack.type, ack.mission_type) == (M.MAV_MISSION_ACCEPTED, 0)
