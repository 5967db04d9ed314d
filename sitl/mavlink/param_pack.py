"""Parameters as files: the packed parameter file `@PARAM/param.pck` and PX4's `_HASH_CHECK`.

param.pck is the format QGroundControl's ParameterManager::_parseParamFile reads (ArduPilot's AP_Filesystem
@PARAM layout): a little-endian header (u16 magic 0x671B, u16 number of parameters, u16 total) and one entry
per parameter: a byte with the type in the low nibble (3 INT32, 4 FLOAT), a byte (name length - 1) << 4 |
common prefix length with the previous name, the name's remaining characters, then the 4-byte value.

_HASH_CHECK is PX4's parameter hash (param_hash_check): CRC-32 (table driven, no pre/post inversion, PX4's
crc32part and QGC::crc32) over every parameter in name order, its name's bytes and then its 4 value bytes.
QGroundControl compares it with the same CRC over its cached list; equal, it loads the cache and tells the
vehicle to stop streaming (PARAM_SET _HASH_CHECK).
"""

from __future__ import annotations

import struct
import zlib

from autopilot.params import INT32, PARAM_TABLE

PCK_MAGIC = 0x671B
AP_PARAM_INT32, AP_PARAM_FLOAT = 3, 4
HASH_PARAM = "_HASH_CHECK"


def crc32_part(data: bytes, crc: int = 0) -> int:
    """PX4's crc32part / QGC::crc32: the reflected CRC-32 table step without the usual inversions."""
    return zlib.crc32(data, crc ^ 0xFFFFFFFF) ^ 0xFFFFFFFF


def value_bytes(ptype: str, value: float | int) -> bytes:
    return struct.pack("<i", int(value)) if ptype == INT32 else struct.pack("<f", float(value))


def param_hash(store) -> int:
    """PX4's _HASH_CHECK over the current values (names sorted as PX4 keeps them and QGC's cache map does)."""
    crc = 0
    for p in sorted(PARAM_TABLE, key=lambda d: d.name):
        crc = crc32_part(p.name.encode("ascii"), crc)
        crc = crc32_part(value_bytes(p.type, store[p.name]), crc)
    return crc


def pack_params(store) -> bytes:
    """@PARAM/param.pck for the current values, in table order (the PARAM_VALUE indices)."""
    n = len(PARAM_TABLE)
    out = bytearray(struct.pack("<HHH", PCK_MAGIC, n, n))
    prev = b""
    for p in PARAM_TABLE:
        name = p.name.encode("ascii")
        common = 0
        while common < min(len(prev), len(name) - 1, 15) and prev[common] == name[common]:
            common += 1
        rest = name[common:]
        out.append(AP_PARAM_INT32 if p.type == INT32 else AP_PARAM_FLOAT)
        out.append(((len(rest) - 1) << 4) | common)
        out += rest
        out += value_bytes(p.type, store[p.name])
        prev = name
    return bytes(out)


def unpack_params(data: bytes) -> dict[str, float | int]:
    """Inverse of pack_params (as QGroundControl parses it); raises ValueError on a malformed file."""
    if len(data) < 6:
        raise ValueError("param.pck: no header")
    magic, num, total = struct.unpack_from("<HHH", data, 0)
    if magic != PCK_MAGIC or num != total:
        raise ValueError("param.pck: bad header")
    out: dict[str, float | int] = {}
    i, prev = 6, b""
    while len(out) < num:
        while i < len(data) and data[i] == 0:
            i += 1  # padding
        if i + 2 > len(data):
            raise ValueError("param.pck: truncated")
        ptype, lens = data[i] & 0x0F, data[i + 1]
        name_len, common = (lens >> 4) + 1, lens & 0x0F
        name = prev[:common] + data[i + 2:i + 2 + name_len]
        i += 2 + name_len
        if ptype == AP_PARAM_INT32:
            out[name.decode()] = struct.unpack_from("<i", data, i)[0]
        elif ptype == AP_PARAM_FLOAT:
            out[name.decode()] = struct.unpack_from("<f", data, i)[0]
        else:
            raise ValueError(f"param.pck: type {ptype}")
        i += 4
        prev = name
    return out
