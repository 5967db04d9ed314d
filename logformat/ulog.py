"""A small ULog writer (PX4's log format, https://docs.px4.io/main/en/dev_log/ulog_file_format.html).

Written from the spec (no Python library writes ULog; pyulog reads it). Layout: the 16-byte header (magic
``ULog\\x01\\x12\\x35``, version 1, start timestamp in us), the flag-bits message 'B', then the definitions
section (formats 'F', info 'I', parameters 'P'), then the data section (subscriptions 'A', data 'D', logged
strings 'L'). Every message starts with ``uint16 msg_size`` (payload bytes) and ``uint8 msg_type``; all
little-endian; formats are packed (no padding fields). Streaming: messages go to the file as they come.
"""

from __future__ import annotations

import struct
from typing import Any, BinaryIO

MAGIC = b"ULog\x01\x12\x35"
_STRUCT = {"int8_t": "b", "uint8_t": "B", "int16_t": "h", "uint16_t": "H", "int32_t": "i", "uint32_t": "I",
           "int64_t": "q", "uint64_t": "Q", "float": "f", "double": "d", "bool": "?", "char": "c"}
# logged-string levels (ASCII digits, syslog order)
LOG_LEVELS = {"emergency": b"0", "alert": b"1", "critical": b"2", "fatal": b"2", "error": b"3", "warning": b"4",
              "warn": b"4", "notice": b"5", "info": b"6", "debug": b"7"}


def parse_field(spec: str) -> tuple[str, str, int]:
    """'float[3] gyro_rad' -> ('float', 'gyro_rad', 3); count 0 for a scalar."""
    ftype, name = spec.split()
    if "[" in ftype:
        base, n = ftype[:-1].split("[")
        return base, name, int(n)
    return ftype, name, 0


class UlogWriter:
    """Streams a ULog file. Define every topic's format (:meth:`add_format`), info and parameters before the
    first :meth:`subscribe`; then :meth:`write` data in time order."""

    def __init__(self, stream: BinaryIO, start_us: int = 0) -> None:
        self._out = stream
        self._out.write(MAGIC + b"\x01" + struct.pack("<Q", int(start_us)))
        self._msg(b"B", bytes(16) + struct.pack("<3Q", 0, 0, 0))
        self._formats: dict[str, struct.Struct] = {}
        self._ids: dict[str, int] = {}
        self._data_started = False

    def _msg(self, kind: bytes, payload: bytes) -> None:
        if len(payload) > 0xFFFF:
            raise ValueError("ULog message larger than 65535 bytes")
        self._out.write(struct.pack("<HB", len(payload), kind[0]) + payload)

    def add_format(self, topic: str, fields: list[str]) -> None:
        """``fields``: 'type name' or 'type[n] name' in order; the first must be 'uint64_t timestamp'."""
        if fields[0] != "uint64_t timestamp":
            raise ValueError(f"{topic}: the first field must be 'uint64_t timestamp'")
        code = "<"
        for spec in fields:
            base, _, n = parse_field(spec)
            code += (f"{n}s" if base == "char" else f"{n}{_STRUCT[base]}") if n else _STRUCT[base]
        self._formats[topic] = struct.Struct(code)
        self._msg(b"F", f"{topic}:{';'.join(fields)};".encode())

    def info(self, key: str, value: Any) -> None:
        """An information message: str values as char[n]; ints as int32_t; floats as float."""
        self._keyed(b"I", key, value)

    def parameter(self, name: str, value: float | int) -> None:
        """A parameter: int -> int32_t, float -> float (PX4's two parameter types)."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"parameter {name}: not a number")
        self._keyed(b"P", name, value)

    def _keyed(self, kind: bytes, key: str, value: Any) -> None:
        if isinstance(value, str):
            raw = value.encode()
            k = f"char[{len(raw)}] {key}"
        elif isinstance(value, int) and not isinstance(value, bool):
            raw, k = struct.pack("<i", value), f"int32_t {key}"
        else:
            raw, k = struct.pack("<f", float(value)), f"float {key}"
        kb = k.encode()
        self._msg(kind, bytes([len(kb)]) + kb + raw)

    def subscribe(self, topic: str, multi_id: int = 0) -> int:
        msg_id = len(self._ids)
        self._ids[topic] = msg_id
        self._data_started = True
        self._msg(b"A", struct.pack("<BH", multi_id, msg_id) + topic.encode())
        return msg_id

    def write(self, topic: str, values: tuple) -> None:
        """One data message; ``values`` flattened in format order (arrays as their elements)."""
        self._msg(b"D", struct.pack("<H", self._ids[topic]) + self._formats[topic].pack(*values))

    def log(self, timestamp_us: int, level: str, text: str) -> None:
        lvl = LOG_LEVELS.get(level.lower(), b"6")
        self._msg(b"L", lvl + struct.pack("<Q", int(timestamp_us)) + text.encode()[:60000])

    def flush(self) -> None:
        self._out.flush()
