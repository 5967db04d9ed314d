"""Telemetry logs (.tlog), QGroundControl's format: per message a big-endian uint64 timestamp (microseconds
since the Unix epoch), then the raw MAVLink frame. MAVProxy, MAVExplorer and pymavlink's mavlogdump.py read it.

- :class:`TlogWriter` writes one; `gcs record OUT.mcap --tlog OUT.tlog` uses it for every message it logs.
- :func:`mcap_to_tlog` / :func:`tlog_to_mcap` convert an MCAP's /mavlink/* topics and back (`gcs tlog`).

Frames are re-encoded with pymavlink (development dialect, PX4's and the vehicle's) from the message fields:
MAVSDK hands the ground station decoded messages (system and component id, fields as JSON), not bytes, and an
MCAP log stores the fields (JSON). So a tlog frame has the original content, ids and message; its sequence
number is counted per sender, signatures are not kept, and fields newer than pymavlink's dialect (MAVSDK's
definitions may be newer, e.g. MISSION_CURRENT.fence_id) have no place in the frame and are dropped.
tlog -> MCAP keeps the header in a "_header" key (seq, sysid, compid), so tlog -> MCAP -> tlog gives the
same bytes back.
"""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path
from typing import Any, BinaryIO

from pymavlink.dialects.v20 import development as dialect

_STAMP = struct.Struct(">Q")
_BY_NAME = {cls.msgname: cls for cls in dialect.mavlink_map.values()}
VEHICLE_IDS, GCS_IDS = (1, 1), (255, 190)


class TlogError(Exception):
    """A file cannot be converted (missing, wrong kind). One line for the user."""


def _value(ftype: str, value: Any) -> Any:
    if ftype == "char":
        if isinstance(value, list):
            return bytes(int(v) & 0xFF for v in value)
        return str(value if value is not None else "").encode("latin-1", errors="replace")
    if isinstance(value, list):
        return [_value(ftype, v) for v in value]
    if ftype in ("float", "double"):
        return math.nan if value is None else float(value)
    return 0 if value is None else int(value)


class FrameEncoder:
    """MAVLink 2 frames from (name, fields, sysid, compid); sequence numbers counted per sender."""

    def __init__(self) -> None:
        self._senders: dict[tuple[int, int], Any] = {}

    def encode(self, name: str, fields: dict[str, Any], sysid: int, compid: int, seq: int | None = None) -> bytes:
        """The frame, or ValueError (unknown message, a field that does not fit)."""
        cls = _BY_NAME.get(name)
        if cls is None:
            raise ValueError(f"unknown MAVLink message {name}")
        kwargs = {}
        for fname, ftype, n in zip(cls.fieldnames, cls.fieldtypes, _lengths(cls), strict=True):
            if fname in fields:
                kwargs[fname] = _value(ftype, fields[fname])
            elif ftype == "char":
                kwargs[fname] = b""
            else:
                kwargs[fname] = [0.0 if ftype in ("float", "double") else 0] * n if n > 1 else 0
        msg = cls(**kwargs)
        mav = self._senders.get((sysid, compid))
        if mav is None:
            mav = self._senders[(sysid, compid)] = dialect.MAVLink(None, int(sysid), int(compid))
        if seq is not None:
            mav.seq = int(seq) % 256
        try:
            frame = msg.pack(mav)
        except (struct.error, TypeError, OverflowError) as exc:
            raise ValueError(f"{name}: {exc}") from None
        mav.seq = (mav.seq + 1) % 256
        return bytes(frame)


def _lengths(cls: Any) -> list[int]:
    """Array length per field, in fieldnames order (pymavlink keeps them in wire order)."""
    by_name = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    return [by_name.get(f, 0) for f in cls.fieldnames]


class TlogWriter:
    """Appends (timestamp, frame) records; flushes every ``flush_every`` frames."""

    def __init__(self, path: str, flush_every: int = 50) -> None:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._f: BinaryIO = open(path, "wb")  # noqa: SIM115 - closed in close()
        self._enc = FrameEncoder()
        self._n = 0
        self._flush_every = flush_every
        self.count = 0
        self.failed: dict[str, int] = {}

    def frame(self, t_us: int, frame: bytes) -> None:
        self._f.write(_STAMP.pack(int(t_us)) + frame)
        self.count += 1
        self._n += 1
        if self._n >= self._flush_every:
            self._n = 0
            self._f.flush()

    def message(self, t_us: int, name: str, fields: dict[str, Any], sysid: int, compid: int,
                seq: int | None = None) -> bool:
        try:
            self.frame(t_us, self._enc.encode(name, fields, sysid, compid, seq))
        except ValueError:
            self.failed[name] = self.failed.get(name, 0) + 1
            return False
        return True

    def close(self) -> None:
        self._f.close()


def read_tlog(path: str) -> list[tuple[int, Any]]:
    """(timestamp us, pymavlink message) for every frame of a tlog; stops at a cut-off tail."""
    if not Path(path).is_file():
        raise TlogError(f"{path}: no such file")
    data = Path(path).read_bytes()
    mav = dialect.MAVLink(None)
    mav.robust_parsing = True
    out: list[tuple[int, Any]] = []
    i = 0
    while i + 9 <= len(data):
        (t_us,) = _STAMP.unpack_from(data, i)
        magic = data[i + 8]
        if magic == 0xFD and i + 10 <= len(data):
            n = 12 + data[i + 9] + (13 if data[i + 10] & 1 else 0)
        elif magic == 0xFE and i + 10 <= len(data):
            n = 8 + data[i + 9]
        else:
            raise TlogError(f"{path}: byte {i + 8}: not a MAVLink frame (is it a tlog?)")
        frame = data[i + 8:i + 8 + n]
        if len(frame) < n:
            break
        for msg in mav.parse_buffer(frame) or []:
            if msg.get_type() != "BAD_DATA":
                out.append((t_us, msg))
        i += 8 + n
    return out


def tlog_to_mcap(src: str, dst: str) -> int:
    """Every message of a tlog to /mavlink/in/NAME (JSON of to_dict() plus "_header"); returns the count."""
    from mcap.writer import CompressionType, Writer

    messages = read_tlog(src)
    channels: dict[str, int] = {}
    with open(dst, "wb") as f:
        w = Writer(f, chunk_size=256 * 1024, compression=CompressionType.ZSTD)
        w.start(profile="", library="coastal-sitl gcs tlog")
        w.add_metadata("tlog_import", {"source": Path(src).name})
        for seq, (t_us, msg) in enumerate(messages):
            name = msg.get_type()
            ch = channels.get(name)
            if ch is None:
                schema = json.dumps({"title": f"mavlink.{name}", "type": "object"}).encode()
                sid = w.register_schema(f"mavlink.{name}", "jsonschema", schema)
                ch = channels[name] = w.register_channel(f"/mavlink/in/{name}", "json", sid)
            doc = msg.to_dict()
            doc["_header"] = {"seq": msg.get_seq(), "sysid": msg.get_srcSystem(), "compid": msg.get_srcComponent()}
            data = json.dumps(_nan_to_null(doc), allow_nan=False).encode()
            w.add_message(ch, log_time=t_us * 1000, data=data, publish_time=t_us * 1000, sequence=seq)
        w.finish()
    return len(messages)


def _nan_to_null(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _nan_to_null(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_nan_to_null(x) for x in v]
    return v


def mcap_to_tlog(src: str, dst: str) -> dict[str, Any]:
    """The /mavlink/in|out/* messages of an MCAP log, in log order, to a tlog. Ids: from "_header" when the
    message has one, else the vehicle's (1, 1) for /mavlink/out and the ground's (255, 190) for /mavlink/in.
    Returns {"messages": written, "failed": {name: count}}."""
    from gcs_scripts.mcap_read import LogReadError, read_log

    try:
        log = read_log(src)
    except LogReadError as exc:
        raise TlogError(str(exc)) from None
    items = []
    for topic, msgs in log.topics.items():
        parts = topic.split("/")
        if len(parts) == 4 and parts[1] == "mavlink" and parts[2] in ("in", "out"):
            for m in msgs:
                if isinstance(m.data, dict):
                    items.append((m.log_time_ns, m.order, parts[2], parts[3], m.data))
    items.sort(key=lambda x: (x[0], x[1]))
    w = TlogWriter(dst)
    try:
        for t_ns, _, direction, name, fields in items:
            head = fields.get("_header") or {}
            sysid, compid = VEHICLE_IDS if direction == "out" else GCS_IDS
            w.message(t_ns // 1000, name, fields, int(head.get("sysid", sysid)), int(head.get("compid", compid)),
                      head.get("seq"))
    finally:
        w.close()
    return {"messages": w.count, "failed": w.failed}
