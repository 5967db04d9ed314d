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
"""

from __future__ import annotations

from dataclasses import dataclass

from sitl.mavlink.links import mavlink as M

PROBES = 8  # MISSION_REQUESTs for the last item after the final ACK
PROBE_S = 0.24  # between them (each refreshes MAVSDK's 0.5 s timeout, so an old upload never times out meanwhile)
QUIET_ACK_S = 1.0  # after an ambiguous MAVSDK answer: > its 0.5 s timeout (DEFAULT_TIMEOUT_S) + a round trip
QUIET_ITEM_S = 2.0  # after an ambiguous item answer: > QGroundControl's 1.5 s ack timeout (it then re-sends COUNT)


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
    probes: int = 0
    quiet_until: float = 0.0

    def ack_msg(self):
        return M.MAVLink_mission_ack_message(self.sysid, self.compid, self.result, self.mission_type)

    def probe_due(self, now: float) -> bool:
        return self.probes < PROBES and now >= self.quiet_until and now - self.wall >= PROBE_S

    def probe_msg(self, now: float):
        self.probes += 1
        self.wall = now
        return M.MAVLink_mission_request_message(self.sysid, self.compid, self.count - 1, self.mission_type)

    def answered(self, msg, now: float, as_item: bool) -> bool:
        """The sender answered (the last item again, or MAVSDK's UNSUPPORTED ACK of this type): True = it is the
        old upload, send the ACK again. A last item re-sent before any probe is a sender's own retry (PX4
        answers it with the ACK too)."""
        gaps = getattr(msg, "rx_gaps", None)
        if (as_item and self.probes == 0) or (gaps is not None and gaps == self.gaps):
            self.wall = now
            return True
        self.gaps = gaps  # something of the sender's was lost since the reference: maybe a new upload's COUNT
        self.quiet_until = now + (QUIET_ITEM_S if as_item else QUIET_ACK_S)
        return False
