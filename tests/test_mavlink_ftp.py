"""MAVLink FTP against the real server in process: PX4's replies and NAK codes, the virtual tree, param.pck."""

from __future__ import annotations

import struct
import zlib

import pytest
from ftp_client import entries, nak_code, payload, reply, u32
from mavlink_inproc import M, Vehicle

from autopilot.params import PARAM_TABLE
from sitl.mavlink import ftp as F
from sitl.mavlink.param_pack import crc32_part, pack_params, param_hash, unpack_params


class Ftp:
    def __init__(self, v: Vehicle) -> None:
        self.v, self.seq = v, 0

    def __call__(self, opcode: int, data: bytes = b"", offset: int = 0, session: int = 0, size=None,
                 seq: int | None = None):
        self.seq = self.seq + 1 if seq is None else seq
        out = self.v.request(M.MAVLink_file_transfer_protocol_message(0, 1, 1, payload(self.seq, opcode, data, offset,
                                                                                           session, size)))
        got = [reply(m) for m in out if m.get_type() == "FILE_TRANSFER_PROTOCOL"]
        return got

    def one(self, *a, **kw) -> F.Request:
        got = self(*a, **kw)
        assert len(got) == 1, got
        return got[0]

    def read_all(self, path: str, burst: bool = False) -> bytes:
        r = self.one(F.OPEN_RO, path.encode())
        assert r.opcode == F.ACK, nak_code(r)
        size, out = u32(r), bytearray()
        if burst:
            got = self(F.BURST, offset=0)
            while True:
                for p in got:
                    if p.opcode == F.NAK:
                        assert nak_code(p) == F.E_EOF
                        break
                    assert p.req_opcode == F.BURST and p.offset == len(out)
                    out += p.data
                else:
                    got = self(F.BURST, offset=len(out)) if got and got[-1].burst_complete else self.tick()
                    continue
                break
        else:
            while True:
                p = self.one(F.READ, offset=len(out))
                if p.opcode == F.NAK:
                    assert nak_code(p) == F.E_EOF
                    break
                out += p.data
        assert self.one(F.TERMINATE).opcode == F.ACK
        assert len(out) == size
        return bytes(out)

    def tick(self):
        self.v.link.sent.clear()
        self.v.server.tick(self.v.sim.t_s)
        return [reply(m) for m in self.v.link.sent if m.get_type() == "FILE_TRANSFER_PROTOCOL"]


@pytest.fixture
def ftp():
    return Ftp(Vehicle())


def test_reply_header_and_listing(ftp):
    r = ftp.one(F.LIST, b"/", seq=41)
    assert r.opcode == F.ACK and r.req_opcode == F.LIST and r.seq == 42
    names = entries(r)
    assert names[:2] == [b"S", b"S"]  # PX4 SITL's '.' and '..'
    assert {b"D@PARAM", b"Detc", b"Dfs"} <= set(names)
    r = ftp.one(F.LIST, b"@PARAM")
    assert any(e.startswith(b"Fparam.pck\t") for e in entries(r))
    assert nak_code(ftp.one(F.LIST, b"@PARAM", offset=3)) == F.E_EOF
    assert nak_code(ftp.one(F.LIST, b"/no/such/dir")) == F.E_FILE_NOT_FOUND


def test_nak_codes_as_px4(ftp):
    r = ftp.one(F.OPEN_RO, b"/no/such/file")
    assert nak_code(r) == F.E_FILE_NOT_FOUND and r.size == 1 and r.req_opcode == F.OPEN_RO
    assert nak_code(ftp.one(F.READ, offset=0)) == F.E_INVALID_SESSION
    assert nak_code(ftp.one(F.TERMINATE)) == F.E_INVALID_SESSION
    assert ftp.one(F.OPEN_RO, b"@PARAM/param.pck").opcode == F.ACK
    assert nak_code(ftp.one(F.OPEN_RO, b"@PARAM/param.pck")) == F.E_NO_SESSIONS
    assert nak_code(ftp.one(F.READ, offset=100000)) == F.E_EOF
    assert nak_code(ftp.one(F.READ, offset=0, session=3)) == F.E_INVALID_SESSION
    assert ftp.one(F.RESET).opcode == F.ACK
    assert nak_code(ftp.one(99)) == F.E_UNKNOWN_COMMAND
    assert nak_code(ftp.one(F.LIST, b"/", size=240)) == F.E_INVALID_DATA_SIZE
    r = ftp.one(F.MKDIR, b"/etc/new")
    assert nak_code(r) == F.E_FAIL_ERRNO and r.size == 2


def test_lost_reply_is_repeated(ftp):
    first = ftp.one(F.OPEN_RO, b"@PARAM/param.pck", seq=7)
    again = ftp.one(F.OPEN_RO, b"@PARAM/param.pck", seq=7)  # same seq: the ACK was lost
    assert first.opcode == again.opcode == F.ACK and u32(first) == u32(again) and again.seq == 8


def test_param_pck_read_and_burst_are_bit_exact(ftp):
    want = pack_params(ftp.v.sim.params)
    assert ftp.read_all("@PARAM/param.pck") == want
    assert ftp.read_all("/@PARAM/param.pck", burst=True) == want
    values = unpack_params(want)
    assert list(values) == [p.name for p in PARAM_TABLE]
    r = ftp.one(F.CRC32, b"@PARAM/param.pck")
    assert u32(r) == crc32_part(want)


def test_param_hash_is_px4s():
    v = Vehicle()
    crc = 0
    for p in sorted(PARAM_TABLE, key=lambda d: d.name):
        val = v.sim.params[p.name]
        crc = zlib.crc32(p.name.encode(), crc ^ 0xFFFFFFFF) ^ 0xFFFFFFFF
        packed = struct.pack("<i", val) if p.type == "INT32" else struct.pack("<f", val)
        crc = zlib.crc32(packed, crc ^ 0xFFFFFFFF) ^ 0xFFFFFFFF
    assert param_hash(v.sim.params) == crc
    before = param_hash(v.sim.params)
    v.sim.params.set("RTL_RETURN_ALT", 23.0)
    assert param_hash(v.sim.params) != before


def test_create_write_read_remove(ftp):
    r = ftp.one(F.CREATE, b"/fs/microsd/hello.txt")
    assert r.opcode == F.ACK
    assert ftp.one(F.WRITE, b"hello ftp", offset=0).opcode == F.ACK
    assert ftp.one(F.TERMINATE).opcode == F.ACK
    assert ftp.read_all("/fs/microsd/hello.txt") == b"hello ftp"
    assert ftp.one(F.REMOVE, b"/fs/microsd/hello.txt").opcode == F.ACK
    assert nak_code(ftp.one(F.REMOVE, b"/fs/microsd/hello.txt")) == F.E_FILE_NOT_FOUND
    assert nak_code(ftp.one(F.CREATE, b"/etc/extras/x.json")) == F.E_FAIL_ERRNO  # read-only part of the tree


def test_metadata_files_match_their_crcs(ftp):
    import json

    out = ftp.v.request(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 397, 0, 0, 0, 0, 0, 0))
    meta = next(m for m in out if m.get_type() == "COMPONENT_METADATA")
    assert meta.uri.startswith("mftp://")
    general = ftp.read_all(meta.uri[len("mftp://"):], burst=True)
    assert zlib.crc32(general) == meta.file_crc
    doc = json.loads(general)
    assert doc["version"] == 1
    for t in doc["metadataTypes"]:
        data = ftp.read_all(t["uri"][len("mftp://"):])
        assert zlib.crc32(data) == t["fileCrc"]
        if t["type"] == 1:
            params = {p["name"]: p for p in json.loads(data)["parameters"]}
            assert set(params) == {p.name for p in PARAM_TABLE}
            for p in PARAM_TABLE:
                assert params[p.name]["min"] == p.min and params[p.name]["max"] == p.max
    out = ftp.v.request(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 395, 0, 0, 0, 0, 0, 0))
    info = next(m for m in out if m.get_type() == "COMPONENT_INFORMATION")
    assert info.general_metadata_uri == meta.uri and info.general_metadata_file_crc == meta.file_crc


def test_hash_check_stops_the_list():
    v = Vehicle()
    out = v.request(M.MAVLink_param_request_list_message(1, 1))
    vals = [m for m in out if m.get_type() == "PARAM_VALUE"]
    assert vals[0].param_id == "_HASH_CHECK" and vals[0].param_type == M.MAV_PARAM_TYPE_UINT32
    out = v.request(M.MAVLink_param_set_message(1, 1, b"_HASH_CHECK", vals[0].param_value, M.MAV_PARAM_TYPE_UINT32))
    assert not [m for m in out if m.get_type() in ("PARAM_VALUE", "PARAM_ERROR")]
    assert not v.server.params_service.busy
    # a list request during a list restarts it without the hash (PX4)
    v.request(M.MAVLink_param_request_list_message(1, 1))
    out = v.request(M.MAVLink_param_request_list_message(1, 1))
    assert [m.param_index for m in out if m.get_type() == "PARAM_VALUE"][:2] == [0, 1]


def test_no_logs_is_num_logs_zero():
    v = Vehicle()  # no recorder, so no log directory
    out = v.request(M.MAVLink_log_request_list_message(1, 1, 0, 0xFFFF))
    entries = [m for m in out if m.get_type() == "LOG_ENTRY"]
    assert len(entries) == 1 and entries[0].num_logs == 0
    out = v.request(M.MAVLink_log_request_data_message(1, 1, 0, 0, 90))
    data = [m for m in out if m.get_type() == "LOG_DATA"]
    assert len(data) == 1 and data[0].count == 0
