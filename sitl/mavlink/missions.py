"""The mission microservice for the three mission types (0 mission, 1 geofence, 2 rally points).

Upload: MISSION_COUNT -> MISSION_REQUEST_INT for seq 0..n-1 -> MISSION_ITEM_INT -> MISSION_ACK with the
mission_type. As PX4's MavlinkMissionManager, the vehicle (the receiver) re-requests the item it needs on its own
wall-clock timeout (RETRY_S: 0.1 s where PX4 waits 0.25 s, see there; longer when the measured round trip is: MAVSDK
never resends an item by itself) for as long as the sender is heard, and gives the transfer up after
PROTOCOL_TIMEOUT_S of silence from it. It advances only on the item it asked for: duplicates, late and reordered
items are ignored (no extra request either: each one would spend the client's retry budget; so is a late copy of
an item of the sender's previous transfer, of another type, within LATE_COPY_S of its end), except an item older
than the last one stored: the sender answered a stale (reordered) request and went back, and MAVSDK then ignores
requests beyond the one it expects, so the vehicle asks for the item after the stale one. Every second re-request of
an item asks for the item before it (a probe): the answer tells that the sender expects the item again, and the
request that follows is a fresh item to MAVSDK (its per-item budget of 5 sends starts again); a MISSION_COUNT from
the same sender starts the transfer again from item 0 (at item 0 that is PX4's "request lost, ask again"; later it
is a client that gave up and restarted), unless it comes within COUNT_DUPLICATE_S of an item: a late copy. Like PX4
the final MISSION_ACK goes out once, and a re-sent last item is answered with it again; if the last item came while
the vehicle's latest request asked for an earlier item (a probe: the item answers an earlier request), it first asks
for the last item once more, since MAVSDK takes requests in order and would meet the ACK rewound. MAVSDK never
re-sends the last item by itself (a lost ACK would time its upload out), so beyond PX4 the vehicle asks whether the
ACK arrived (sitl/mavlink/final_ack.py: a MISSION_REQUEST, which MAVSDK answers without changing its state, and the
packet sequence numbers, which tell the old upload from a next one whose MISSION_COUNT was lost) and sends it again
only to the old upload. A blind repeat of the ACK would end such a next transfer (MAVSDK does not check an ACK's
mission type), and so would a MISSION_REQUEST_INT (MAVSDK stops re-sending its COUNT on any). The received items are
validated (autopilot.mission.model.validate_items) and replace the stored set only when the transfer is complete and
valid; anything else leaves the good mission in place. Items are stored exactly as received (NaNs included); degE7
<-> degrees goes through sitl.mavlink.frames, so a download is bit exact.

Download: MISSION_REQUEST_LIST -> MISSION_COUNT -> MISSION_REQUEST_INT -> MISSION_ITEM_INT per item (the ground
station drives it and retries). MISSION_CLEAR_ALL and MISSION_SET_CURRENT are answered; progress is MISSION_CURRENT
(seq, total, mission_state) and one MISSION_ITEM_REACHED per reached item."""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from autopilot.mission.model import (
    MISSION_TYPE_FENCE,
    MISSION_TYPE_MISSION,
    MISSION_TYPE_RALLY,
    MissionItem,
    PlanError,
    validate_items,
)
from sitl.mavlink import frames
from sitl.mavlink.final_ack import Finished
from sitl.mavlink.links import mavlink

M = mavlink
# wall time before re-requesting an item. PX4 waits 0.25 s (MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT, checked on its
# loop, so a little more); MAVSDK counts one of an item's 5 attempts for every 0.5 s without a request, so at
# 0.25 s and more a single lost request costs it an attempt (at 30 % loss each way: 40-item uploads 6 of 20,
# docs/links.md). At 0.1 s two requests in a row may be lost before it counts one.
RETRY_S = 0.1
RETRY_MAX_S = 0.24  # the cap of the round-trip-based timer (two re-requests inside MAVSDK's 0.5 s); the timer of
# item 0, which has no probe between its re-requests (see tick)
PROTOCOL_TIMEOUT_S = 5.0  # sender silent this long: the upload is given up (PX4 MAVLINK_MISSION_PROTOCOL_TIMEOUT)
COUNT_DUPLICATE_S = 0.5  # the same count again this soon after an item is a late copy, not a restart
LATE_COPY_S = 1.0  # an item of the type of the sender's transfer that ended this recently is a late copy of it
MAX_ITEMS = 10000
TYPES = (MISSION_TYPE_MISSION, MISSION_TYPE_FENCE, MISSION_TYPE_RALLY)
TYPE_NAMES = {MISSION_TYPE_MISSION: "mission", MISSION_TYPE_FENCE: "geofence", MISSION_TYPE_RALLY: "rally points"}
MISSION_TYPE_ALL = 255
FIELD_ERRORS = {
    "command": M.MAV_MISSION_UNSUPPORTED, "frame": M.MAV_MISSION_UNSUPPORTED_FRAME,
    "latitude": M.MAV_MISSION_INVALID_PARAM5_X, "longitude": M.MAV_MISSION_INVALID_PARAM6_Y,
    "altitude": M.MAV_MISSION_INVALID_PARAM7, "param1": M.MAV_MISSION_INVALID_PARAM1,
    "param2": M.MAV_MISSION_INVALID_PARAM2, "param3": M.MAV_MISSION_INVALID_PARAM3,
    "param4": M.MAV_MISSION_INVALID_PARAM4,
}
# MISSION_STATE
STATE_UNKNOWN, STATE_NO_MISSION, STATE_NOT_STARTED, STATE_ACTIVE, STATE_PAUSED, STATE_COMPLETE = 0, 1, 2, 3, 4, 5
UINT16_MAX = 65535
REACHED_REPEATS = 10  # PX4 repeats the last MISSION_ITEM_REACHED this often with the periodic MISSION_CURRENT


@dataclass
class Upload:
    link: object
    sysid: int
    compid: int
    mission_type: int
    count: int
    started_wall: float
    items: list[MissionItem] = field(default_factory=list)
    last_request_wall: float = 0.0
    first_request_wall: float = 0.0  # of the current item
    last_rx_wall: float = 0.0  # the sender last heard (a mission message of this transfer)
    retries: int = 0
    probed: bool = False  # the last re-request asked for next_seq - 1 (see MissionService.tick)
    last_requests: int = 0  # MISSION_REQUEST_INTs sent for the last item
    last_sent_seq: int = -1  # the item the latest MISSION_REQUEST_INT asked for (a probe asks for an earlier one)

    @property
    def next_seq(self) -> int:
        return len(self.items)


def item_from_msg(msg) -> MissionItem:
    """MISSION_ITEM_INT (or legacy MISSION_ITEM) -> the model's item, losslessly."""
    frame = int(msg.frame)
    if msg.get_type() == "MISSION_ITEM_INT":
        x, y = frames.wire_xy_to_model(frame, int(msg.x), int(msg.y))
    else:
        x, y = frames.float_xy_to_model(frame, msg.x, msg.y)
    return MissionItem(int(msg.command), frame, float(msg.param1), float(msg.param2), float(msg.param3),
                       float(msg.param4), x, y, float(msg.z), int(msg.autocontinue))


def error_code(message: str) -> int:
    m = re.search(r"field '([a-z0-9]+)", message)
    return FIELD_ERRORS.get(m.group(1), M.MAV_MISSION_INVALID) if m else M.MAV_MISSION_INVALID


def _from_sender(rec, link, msg) -> bool:
    """Whether msg came over `link` from the sender that `rec` (an Upload or a Finished, or None) records."""
    return rec is not None and rec.link is link and rec.sysid == msg.get_srcSystem() \
        and rec.compid == msg.get_srcComponent()


class MissionService:
    def __init__(self, server) -> None:
        self.s = server
        self.upload: Upload | None = None
        self.finished: Finished | None = None
        self.ended: tuple[Upload, float] | None = None  # the last upload that ended, and the wall time it did
        self.rtt_s = 0.0  # EWMA of request -> item on first requests (the link's round trip)
        self.rerequests = 0
        self.duplicates_ignored = 0
        self.uploads_accepted = 0
        self.uploads_refused = 0
        self._pending_reached: list[int] = []
        self._current_dirty = False
        self._last_reached = -1
        self._reached_repeats = 0
        self._repeat_wall = 0.0
        server.ap.listeners_reached.append(self._on_reached)
        server.ap.listeners_mode.append(lambda _mode: self.mark_current())
        for t in ("MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_LIST",
                  "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT",
                  "MISSION_ACK"):
            server.register(t, self.handle)
        server.telemetry.register_stream(M.MAVLINK_MSG_ID_MISSION_CURRENT, self.mission_current_msg, 0.5)

    # ------------------------------------------------------------------ stored sets
    def items(self, mission_type: int) -> list[MissionItem]:
        return self.s.ap.mission.of_type(mission_type)

    def _replace(self, mission_type: int, items: list[MissionItem]) -> None:
        ap = self.s.ap
        new = ap.mission.with_type(mission_type, items)
        if mission_type == MISSION_TYPE_MISSION:
            ap.load_mission(new)
            rec = self.s.recorder
            if rec is not None:  # the new plan on /reference/path, for Foxglove's map and 3D panels
                from autopilot.mission.path import planned_path_enu

                rec.reference_path(self.s.sim.t_s, planned_path_enu(new, ap.home))
        else:
            ap.replace_plan_set(new)
            if mission_type == MISSION_TYPE_FENCE:
                ap.refresh_fence()
        if self.s.recorder is not None and hasattr(self.s.recorder, "plan_geometry"):  # the live 3D scene
            from sitl.logs.scene import plan_geometry

            self.s.recorder.plan_geometry(plan_geometry(new, ap.home))
        self.mark_current()

    # ------------------------------------------------------------------ progress
    def _on_reached(self, seq: int) -> None:
        self._pending_reached.append(seq)
        self._last_reached = seq
        self._reached_repeats = 0
        self._current_dirty = True

    def mark_current(self) -> None:
        """MISSION_CURRENT goes out on the next tick (progress or mode changed)."""
        self._current_dirty = True

    def current_seq(self) -> int:
        ap = self.s.ap
        if ap.mode == "MISSION" and ap.armed and ap.nav is not None:
            return ap.nav.current_seq
        return ap.mission_seq

    def mission_state(self) -> int:
        """PX4's MISSION_CURRENT.mission_state (MavlinkMissionManager::get_mission_state): UNKNOWN without a
        mission; NOT_STARTED until the first item is reached; COMPLETE once finished; else ACTIVE in Mission
        mode, PAUSED in Hold, UNKNOWN in any other mode (a return, a landing)."""
        ap = self.s.ap
        if not ap.mission.items:
            return STATE_UNKNOWN
        if ap.seq_reached < 0:
            return STATE_NOT_STARTED
        if ap.mission_finished:
            return STATE_COMPLETE
        if ap.mode == "MISSION":
            return STATE_ACTIVE
        if ap.mode == "HOLD":
            return STATE_PAUSED
        return STATE_UNKNOWN

    def mission_current_msg(self):
        """MISSION_CURRENT as PX4 fills it: total = item count (UINT16_MAX without a mission), mission_state, and
        mission_mode left 0 (unknown: PX4 does not fill it). PX4 also sends the CRC32 ids of the three stored
        sets; the MAVLink dialect this vehicle is built on has no such fields yet."""
        ap = self.s.ap
        total = len(ap.mission.items)
        seq = min(self.current_seq(), max(total - 1, 0))
        return M.MAVLink_mission_current_message(seq, total if total > 0 else UINT16_MAX, self.mission_state(), 0)

    # ------------------------------------------------------------------ protocol
    def handle(self, link, msg) -> None:
        t = msg.get_type()
        if not self.s.for_me(msg):
            return
        fin = self.finished
        if _from_sender(fin, link, msg):
            is_item = t in ("MISSION_ITEM_INT", "MISSION_ITEM")
            if self.upload is None and int(getattr(msg, "mission_type", -1)) == fin.mission_type and (
                    (is_item and int(msg.seq) == fin.count - 1)
                    or (t == "MISSION_ACK" and int(msg.type) == M.MAV_MISSION_UNSUPPORTED)):
                # the last item again, or MAVSDK's answer to a probe: re-send the ACK if it is the old upload
                if fin.answered(msg, self.s.wall(), is_item):
                    self.s.send(fin.link, fin.ack_msg())
                return
            if is_item and self.upload is None:
                return  # a late answer to one of the vehicle's own requests (no request goes out without a COUNT)
            if t != "MISSION_ACK" or int(msg.mission_type) != fin.mission_type:
                self.finished = None  # the sender has moved on (an answer of another type too): no more probes
        if t == "MISSION_COUNT":
            self._count(link, msg)
        elif t in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._item(link, msg)
        elif t == "MISSION_REQUEST_LIST":
            mt = int(msg.mission_type)
            if mt not in TYPES:
                self._ack(link, msg, M.MAV_MISSION_UNSUPPORTED, mt)
                return
            self.s.send(link, M.MAVLink_mission_count_message(msg.get_srcSystem(), msg.get_srcComponent(),
                                                             len(self.items(mt)), mt))
        elif t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._request(link, msg, t == "MISSION_REQUEST_INT")
        elif t == "MISSION_CLEAR_ALL":
            self._clear(link, msg)
        elif t == "MISSION_SET_CURRENT":
            ok = self.s.ap.set_mission_current(int(msg.seq))
            if not ok:
                self.s.statustext("warning", f"mission: no item {int(msg.seq)}")
            self.mark_current()
            self.s.send_all(self.mission_current_msg())
        # MISSION_ACK from the ground station ends its download: nothing to do

    def _ack(self, link, msg, result: int, mission_type: int) -> None:
        self.s.send(link, M.MAVLink_mission_ack_message(msg.get_srcSystem(), msg.get_srcComponent(), result,
                                                       mission_type))

    def _count(self, link, msg) -> None:
        mt, count = int(msg.mission_type), int(msg.count)
        now = self.s.wall()
        if mt not in TYPES:
            self._ack(link, msg, M.MAV_MISSION_UNSUPPORTED, mt)
            return
        up = self.upload
        same_partner = _from_sender(up, link, msg)
        if up is not None and not same_partner:
            self._ack(link, msg, M.MAV_MISSION_DENIED, mt)  # another ground station is uploading
            return
        if same_partner and (up.mission_type, up.count) == (mt, count) and up.next_seq > 0 \
                and now - up.last_rx_wall < COUNT_DUPLICATE_S:
            up.last_rx_wall = now  # a late copy of this transfer's count (its items are arriving): no restart
            return
        if count > MAX_ITEMS:
            self._ack(link, msg, M.MAV_MISSION_NO_SPACE, mt)
            return
        self.upload = None
        if count == 0:
            self._replace(mt, [])
            self._ack(link, msg, M.MAV_MISSION_ACCEPTED, mt)
            return
        self.upload = Upload(link, msg.get_srcSystem(), msg.get_srcComponent(), mt, count, now, last_rx_wall=now)
        self._request_next(now)

    def retry_s(self) -> float:
        return min(max(RETRY_S, 1.5 * self.rtt_s + 0.02), RETRY_MAX_S)

    def _request_next(self, now: float, first: bool = True) -> None:
        up = self.upload
        if first:
            up.first_request_wall = now
            up.retries = 0
            up.probed = False
        else:
            up.retries += 1
            self.rerequests += 1
        up.last_request_wall = now
        self._send_request(up, up.next_seq)

    def _send_request(self, up: Upload, seq: int) -> None:
        if seq == up.count - 1:
            up.last_requests += 1  # each may draw a copy of the last item (final_ack.py)
        up.last_sent_seq = seq
        self.s.send(up.link, M.MAVLink_mission_request_int_message(up.sysid, up.compid, seq, up.mission_type))

    def _item(self, link, msg) -> None:
        up = self.upload
        if not _from_sender(up, link, msg):
            return  # a late duplicate of a finished transfer, or not ours
        now = self.s.wall()
        mt = int(msg.mission_type)
        if mt != up.mission_type:
            if self._late_copy(link, msg, mt, now):
                # a copy of the sender's previous transfer, delivered late (a duplicating or reordering link)
                # after the COUNT of this one: not an answer of this transfer, and no reason to end it
                self.duplicates_ignored += 1
                return
            self.upload = None
            self.uploads_refused += 1
            self._final(up, M.MAV_MISSION_INVALID_SEQUENCE, now, msg)
            return
        up.last_rx_wall = now
        seq = int(msg.seq)
        if seq != up.next_seq:
            self.duplicates_ignored += 1  # a duplicate, late or reordered item: not stored
            if seq == up.next_seq - 1 and up.probed:
                up.probed = False  # the answer to our probe: the sender now expects next_seq, ask for it
                self._request_next(now, first=False)
            elif seq < up.next_seq - 1:
                # the sender went back (it answered a stale request: MAVSDK then waits for exactly seq + 1 and
                # ignores anything higher): ask for seq + 1 to walk it forward again
                self._send_request(up, seq + 1)
            return
        if up.retries == 0:
            rtt = now - up.first_request_wall
            self.rtt_s = rtt if self.rtt_s == 0.0 else 0.8 * self.rtt_s + 0.2 * rtt
        up.items.append(item_from_msg(msg))
        if up.next_seq < up.count:
            self._request_next(now)
            return
        self.upload = None
        if up.last_sent_seq != up.count - 1:
            # the last item answers an earlier request, and a later one asked for an earlier item (a probe, or a
            # walk forward): a sender that takes its requests in order (MAVSDK, stalled on a loaded machine or
            # behind a slow link) goes back to that item on it, and an ACK reaching it there ends its upload with
            # PROTOCOL_ERROR. Asking for the last item once more, ahead of the ACK, leaves it at the end again
            self._send_request(up, up.count - 1)
        self._finish(msg, up)

    def _late_copy(self, link, msg, mission_type: int, now: float) -> bool:
        if self.ended is None:
            return False
        up, wall = self.ended
        return _from_sender(up, link, msg) and up.mission_type == mission_type and int(msg.seq) < up.count \
            and now - wall < LATE_COPY_S

    def _finish(self, msg, up: Upload) -> None:
        mt = up.mission_type
        try:
            warnings = validate_items(up.items, mt, source=f"{TYPE_NAMES[mt]} upload", require_nonempty=False)
        except PlanError as exc:
            self.uploads_refused += 1
            self._final(up, error_code(str(exc)), self.s.wall(), msg)
            self.s.statustext("error", str(exc))
            return
        self._replace(mt, up.items)
        self.uploads_accepted += 1
        self._final(up, M.MAV_MISSION_ACCEPTED, self.s.wall(), msg)
        self.s.statustext("info", f"{TYPE_NAMES[mt]}: {len(up.items)} items accepted")
        for w in warnings[:5]:
            self.s.statustext("warning", w)
        if mt == MISSION_TYPE_MISSION:
            self.s.send_all(self.mission_current_msg())

    def _final(self, up: Upload, result: int, now: float, last_msg) -> None:
        self.ended = (up, now)
        self.finished = Finished(up.link, up.sysid, up.compid, up.mission_type, up.count, result, now,
                                 getattr(last_msg, "rx_gaps", None), up.last_requests, {last_msg.get_seq()})
        self.s.send(up.link, self.finished.ack_msg())

    def _request(self, link, msg, as_int: bool) -> None:
        mt, seq = int(msg.mission_type), int(msg.seq)
        if mt not in TYPES:
            self._ack(link, msg, M.MAV_MISSION_UNSUPPORTED, mt)
            return
        items = self.items(mt)
        if not 0 <= seq < len(items):
            self._ack(link, msg, M.MAV_MISSION_INVALID_SEQUENCE, mt)
            return
        it = items[seq]
        current = 1 if mt == MISSION_TYPE_MISSION and seq == self.current_seq() else 0
        sysid, compid = msg.get_srcSystem(), msg.get_srcComponent()
        if as_int:
            x, y = frames.model_xy_to_wire(it.frame, it.x, it.y)
            out = M.MAVLink_mission_item_int_message(sysid, compid, seq, it.frame, it.command, current,
                                                     it.autocontinue, it.param1, it.param2, it.param3, it.param4,
                                                     x, y, it.z, mt)
        else:
            out = M.MAVLink_mission_item_message(sysid, compid, seq, it.frame, it.command, current,
                                                 it.autocontinue, it.param1, it.param2, it.param3, it.param4,
                                                 it.x, it.y, it.z, mt)
        self.s.send(link, out)

    def _clear(self, link, msg) -> None:
        mt = int(msg.mission_type)
        if mt == MISSION_TYPE_ALL:
            for t in TYPES:
                self._replace(t, [])
        elif mt in TYPES:
            self._replace(mt, [])
        else:
            self._ack(link, msg, M.MAV_MISSION_UNSUPPORTED, mt)
            return
        if self.upload is not None and self.upload.mission_type in (mt, MISSION_TYPE_ALL):
            self.upload = None
        self._ack(link, msg, M.MAV_MISSION_ACCEPTED, mt)

    # ------------------------------------------------------------------ periodic
    def tick(self, now: float) -> None:
        up = self.upload
        if up is not None and now - up.last_rx_wall > PROTOCOL_TIMEOUT_S:
            self.upload = None
            self.uploads_refused += 1
            self.s.send(up.link, M.MAVLink_mission_ack_message(up.sysid, up.compid, M.MAV_MISSION_OPERATION_CANCELLED,
                                                              up.mission_type))
            self.s.statustext("warning", f"{TYPE_NAMES[up.mission_type]} upload timed out at item "
                                         f"{up.next_seq}; kept the previous one")
        elif up is not None and now - up.last_request_wall >= (self.retry_s() if up.next_seq > 0 else RETRY_MAX_S):
            # item 0 (and the ACK probes below) on the slow timer: without a probe between them, re-requests that
            # pile up while the client is stalled (a loaded machine) reach it in a burst, each one an attempt
            if up.retries % 2 == 1 and up.next_seq > 0:
                # every second re-request asks for the item before: MAVSDK counts its sends of one item against
                # 5 and ignores requests beyond the one it expects; answering next_seq - 1 puts it back to
                # expecting next_seq, and the request for next_seq that follows is a fresh item to it
                up.retries += 1
                up.probed = True
                up.last_request_wall = now
                self.rerequests += 1
                self._send_request(up, up.next_seq - 1)
            else:
                self._request_next(now, first=False)
        fin = self.finished
        if fin is not None and fin.probe_due(now):  # did the sender get the final ACK? (final_ack.py)
            self.s.send(fin.link, fin.probe_msg(now))
        if self._pending_reached:
            for seq in self._pending_reached:
                self.s.send_all(M.MAVLink_mission_item_reached_message(seq))
            self._pending_reached.clear()
            self._repeat_wall = now
        elif self._last_reached >= 0 and self._reached_repeats < REACHED_REPEATS \
                and now - self._repeat_wall >= 1.0 / max(self.s.speed, 1.0):
            # PX4 repeats the last MISSION_ITEM_REACHED (up to 10 times, at its slow rate) for lossy links
            self._reached_repeats += 1
            self._repeat_wall = now
            self.s.send_all(M.MAVLink_mission_item_reached_message(self._last_reached))
        if self._current_dirty:
            self._current_dirty = False
            self.s.send_all(self.mission_current_msg())

