"""The parameter microservice over the one parameter table (autopilot.params).

PARAM_REQUEST_LIST streams every PARAM_VALUE (constant param_count, each index 0..count-1 once, in table
order), paced a few per loop tick. PARAM_REQUEST_READ works by name (index -1) and by index. PARAM_SET is
checked (known name, the parameter's own type, range) and answered with a PARAM_VALUE echo of the value now
held: the new value when accepted, the unchanged one (plus PARAM_ERROR) when refused. INT32 values travel
bytewise in the float field (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE), as PX4 does.

PX4's cache check: a list request starts with `_HASH_CHECK` (index -1, UINT32, the hash of all values; see
param_pack.py), a list request while one is under way restarts it without the hash, PARAM_SET `_HASH_CHECK`
(the ground station's cache matched) stops the list, and PARAM_REQUEST_READ `_HASH_CHECK` answers the hash.
"""

from __future__ import annotations

import math
import struct
from collections import deque

from autopilot.params import INT32, PARAM_TABLE, PARAMS_BY_NAME
from sitl.mavlink.links import mavlink
from sitl.mavlink.param_pack import HASH_PARAM, param_hash

M = mavlink
TYPE_OF = {INT32: M.MAV_PARAM_TYPE_INT32}
INDEX_OF = {p.name: i for i, p in enumerate(PARAM_TABLE)}
LIST_PER_TICK = 25
HASH_INDEX = -1  # the queue's marker for the _HASH_CHECK value that opens a list


def encode_value(ptype: str, value: float | int) -> float:
    """The float carried in PARAM_VALUE.param_value."""
    if ptype == INT32:
        return struct.unpack("<f", struct.pack("<i", int(value)))[0]
    return float(value)


def decode_value(ptype: str, wire: float) -> float | int:
    """Inverse of encode_value for PARAM_SET."""
    if ptype == INT32:
        return struct.unpack("<i", struct.pack("<f", wire))[0]
    return float(wire)


def mav_type(ptype: str) -> int:
    return TYPE_OF.get(ptype, M.MAV_PARAM_TYPE_REAL32)


def _name(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.split(b"\x00", 1)[0].decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0].strip()


class ParamService:
    def __init__(self, server) -> None:
        self.s = server
        self.store = server.params
        self._queue: deque = deque()  # (link, index) waiting to be sent by a list request
        self.sets_accepted = 0
        self.sets_refused = 0
        for t in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
            server.register(t, self.handle)

    def value_msg(self, index: int):
        p = PARAM_TABLE[index]
        return M.MAVLink_param_value_message(p.name.encode(), encode_value(p.type, self.store[p.name]),
                                             mav_type(p.type), len(PARAM_TABLE), index)

    def hash_msg(self):
        wire = struct.unpack("<f", struct.pack("<I", param_hash(self.store)))[0]
        return M.MAVLink_param_value_message(HASH_PARAM.encode(), wire, M.MAV_PARAM_TYPE_UINT32, len(PARAM_TABLE),
                                             65535)  # index -1 as uint16

    def handle(self, link, msg) -> None:
        t = msg.get_type()
        if t == "PARAM_REQUEST_LIST":
            if not self.s.for_me(msg):
                return
            # a fresh list request supersedes one in progress on the same link; PX4 then skips the hash
            busy = any(item[0] is link for item in self._queue)
            self._queue = deque(item for item in self._queue if item[0] is not link)
            if not busy:
                self._queue.append((link, HASH_INDEX))
            self._queue.extend((link, i) for i in range(len(PARAM_TABLE)))
        elif t == "PARAM_REQUEST_READ":
            if not self.s.for_me(msg):
                return
            idx = int(msg.param_index)
            if idx < 0 and _name(msg.param_id) == HASH_PARAM:
                self.s.send(link, self.hash_msg())
                return
            if idx < 0:
                idx = INDEX_OF.get(_name(msg.param_id), -1)
            if 0 <= idx < len(PARAM_TABLE):
                self.s.send(link, self.value_msg(idx))
            else:
                self._error(link, _name(msg.param_id), int(msg.param_index), M.MAV_PARAM_ERROR_DOES_NOT_EXIST)
        elif t == "PARAM_SET":
            if self.s.for_me(msg):
                self._set(link, msg)

    def _set(self, link, msg) -> None:
        name = _name(msg.param_id)
        if name == HASH_PARAM:  # the ground station's cache matched: stop the list, no answer (PX4)
            self._queue = deque(item for item in self._queue if item[0] is not link)
            return
        idx = INDEX_OF.get(name)
        if idx is None:
            self.sets_refused += 1
            self._error(link, name, -1, M.MAV_PARAM_ERROR_DOES_NOT_EXIST)
            self.s.statustext("warning", f"param {name}: unknown")
            return
        p = PARAMS_BY_NAME[name]
        ok = True
        reason = ""
        err = M.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE
        if int(msg.param_type) != mav_type(p.type):
            ok, reason = False, f"type {int(msg.param_type)} is not {p.type}"
        else:
            value = decode_value(p.type, float(msg.param_value))
            if isinstance(value, float) and not math.isfinite(value):
                ok, reason = False, "not a finite number"
            else:
                try:
                    self.store.set(name, value)
                except (KeyError, ValueError) as exc:
                    ok, reason = False, str(exc)
        if ok:
            self.sets_accepted += 1
        else:
            self.sets_refused += 1
            self._error(link, name, idx, err)
            self.s.statustext("warning", f"param {name} refused: {reason}"[:150])
        # the echo: the value now held (new if accepted, unchanged if refused), to every link
        self.s.send_all(self.value_msg(idx))

    def _error(self, link, name: str, index: int, code: int) -> None:
        msg = M.MAVLink_param_error_message(self.s.gcs_target(link)[0], self.s.gcs_target(link)[1],
                                            name.encode()[:16], max(min(index, 32767), -32768), code)
        self.s.send(link, msg)

    def tick(self) -> None:
        for _ in range(min(LIST_PER_TICK, len(self._queue))):
            link, idx = self._queue.popleft()
            self.s.send(link, self.hash_msg() if idx == HASH_INDEX else self.value_msg(idx))

    @property
    def busy(self) -> bool:
        return bool(self._queue)
