"""After an upload's final MISSION_ACK: does the sender still wait for it? (docs/links.md, "The final ACK")

MAVSDK waits for the final ACK of an upload but never re-sends the last item by itself, so one lost ACK fails
its upload. The vehicle therefore asks, PROBES times every PROBE_S, with the deprecated MISSION_REQUEST (id 40)
for the last item. What each sender does with it (read in their sources, checked with MAVSDK itself):

* MAVSDK with an upload in progress (UploadWorkItem::process_mission_request, PX4 autopilot) answers
  MISSION_ACK(MAV_MISSION_UNSUPPORTED, mission_type = the type of ITS current upload) and refreshes its timeout;
  it changes nothing else (unlike MISSION_REQUEST_INT, which switches an upload still sending its COUNT to
  sending items). With no upload in progress it has no handler and says nothing.
* QGroundControl's PlanManager (and pymavlink-style senders) take it as a request: while waiting for the final
  ACK they re-send the item; in any other state of another mission type they ignore it.

An answer (that ACK of the finished type, or the last item again) is ambiguous: the old upload still waiting, or
a NEW upload of the same type whose MISSION_COUNT was lost (MAVSDK answers with the new upload's type, QGC with
the new upload's item). Every new upload starts with a MISSION_COUNT, so the MAVLink packet sequence numbers tell
them apart: if every frame the sender sent between the reference (its last item, or its previous answer) and
the answer arrived (links.py's rx_gaps unchanged) and none was a mission message (any would have ended the
probing), no COUNT was sent: it is the old upload, and the ACK is sent again. Otherwise nothing is sent (an ACK
would end a new MAVSDK upload with PROTOCOL_ERROR), the answer becomes the new reference, and the vehicle stays
quiet for longer than the sender's timeout (each probe refreshes it), so that a new upload re-sends its COUNT;
then it probes again. An answer of another mission type means the sender has moved on: probing stops.

Never a second ACK without a sign that the first was lost: MAVSDK starts a next upload as soon as it has the
ACK, and any ACK that reaches that upload before its first request ends it (PROTOCOL_ERROR). Only an answer
that follows a question sent after the last ACK is such a sign; not a copy of the last item before any question
(it may answer a request of ours that crossed the item or that the link duplicated: MAVSDK then sends the item
again), nor more copies than the vehicle's requests for it, nor the same frame twice (a duplicated datagram: the
same packet sequence number); after an ACK sent again the next question waits REACK_WAIT_S.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from sitl.mavlink.links import mavlink as M

PROBES = 12  # MISSION_REQUESTs for the last item after the final ACK
PROBE_S = 0.24  # between them (each refreshes MAVSDK's 0.5 s timeout, so an old upload never times out meanwhile)
# MAVSDK's upload counts a try for every 0.5 s (DEFAULT_TIMEOUT_S) without a message that refreshes its timeout and
# fails at the fifth, and a try spent after its last item is never given back: each silence of the vehicle
# longer than 0.5 s costs an old upload one try, longer than 1.0 s two
QUIET_ACK_S = 0.8  # after an ambiguous MAVSDK answer: > its 0.5 s timeout + a round trip (a new upload re-sends its
# COUNT), < two timeouts (an old upload spends one try, not two)
QUIET_ITEM_S = 2.0  # after an ambiguous item answer: > QGroundControl's 1.5 s ack timeout (it then re-sends COUNT)
REACK_WAIT_S = 0.3  # after an ACK sent again, the next question: > PROBE_S (an answer to a question sent before
# the ACK arrives before it), < MAVSDK's timeout (a lost ACK costs the old upload no try)


@dataclass
class Finished:
    """The last upload's final ACK and the state of asking whether it arrived."""

    link: object
    sysid: int
    compid: int
    mission_type: int
    count: int
    result: int
    wall: float  # the last ACK or probe sent
    gaps: int | None  # the sender's rx_gaps on the reference message (its last item, then its last answer)
    int_requests: int = 1  # MISSION_REQUEST_INTs the vehicle sent for the last item: each may draw a copy
    item_seqs: set = field(default_factory=set)  # packet sequence numbers of the last item's copies received
    probes: int = 0
    quiet_until: float = 0.0
    asking: bool = False  # a probe went out after the last ACK: only answers after it count
    answer_seq: int | None = None  # packet sequence number of the last answer (a duplicated datagram repeats it)

    def ack_msg(self):
        return M.MAVLink_mission_ack_message(self.sysid, self.compid, self.result, self.mission_type)

    def probe_due(self, now: float) -> bool:
        return self.probes < PROBES and now >= self.quiet_until and now - self.wall >= PROBE_S

    def probe_msg(self, now: float):
        self.probes += 1
        self.wall = now
        self.asking = True
        return M.MAVLink_mission_request_message(self.sysid, self.compid, self.count - 1, self.mission_type)

    def answered(self, msg, now: float, as_item: bool) -> bool:
        """The sender sent the last item again, or MAVSDK's UNSUPPORTED ACK of this type: True = it is the old
        upload still waiting, send the ACK again (and count that ACK as the last one sent). Only what comes after
        a question sent after the last ACK counts: the question reached the sender after the ACK did, so an
        answer says the ACK was lost; a copy of the item before that may answer a request of ours that the
        link duplicated (MAVSDK then sends the item twice), which says nothing about the ACK."""
        seq = msg.get_seq()
        if as_item:
            if seq in self.item_seqs:
                return False  # the same frame twice (a duplicated datagram): nothing new from the sender
            self.item_seqs.add(seq)
            if len(self.item_seqs) <= self.int_requests:
                return False  # it answers one of our own (duplicate, crossed) requests: no sign of a lost ACK
        elif seq == self.answer_seq:
            return False  # a duplicated datagram
        self.answer_seq = seq
        if not self.asking:
            return False  # an answer to a question sent before the last ACK: the sender may have it by now
        gaps = getattr(msg, "rx_gaps", None)
        if gaps is not None and self.gaps is not None and gaps == self.gaps:
            return self._acked(now)
        self.gaps = gaps  # something of the sender's was lost since the reference: maybe a new upload's COUNT
        self.quiet_until = now + (QUIET_ITEM_S if as_item else QUIET_ACK_S)
        return False

    def _acked(self, now: float) -> bool:
        self.wall = now
        self.asking = False
        self.quiet_until = now + REACK_WAIT_S
        return True
