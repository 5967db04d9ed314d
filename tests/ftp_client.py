"""A minimal MAVLink FTP client for the tests (the requests QGroundControl's FTPManager and MAVSDK send)."""

from __future__ import annotations

import struct

from sitl.mavlink import ftp as F


def payload(seq: int, opcode: int, data: bytes = b"", offset: int = 0, session: int = 0, size: int | None = None):
    p = F.pack(seq, session, opcode, 0, offset, data)
    if size is not None:
        p[4] = size
    return p


def reply(msg) -> F.Request:
    r = F.Request(bytes(msg.payload).ljust(F.PAYLOAD_LEN, b"\0"))
    return r


def nak_code(r: F.Request) -> int | None:
    return r.data[0] if r.opcode == F.NAK else None


def entries(r: F.Request) -> list[bytes]:
    return [e for e in r.data.split(b"\0") if e]


def u32(r: F.Request) -> int:
    return struct.unpack("<I", r.data[:4])[0]


class UdpFtp:
    """QGroundControl's FTPManager download over a PyGcs: ResetSessions, OpenFileRO, BurstReadFile (ReadFile for
    what a burst missed), TerminateSession; 1 s per reply, 3 tries, as QGC waits."""

    def __init__(self, gcs) -> None:
        self.gcs, self.seq = gcs, 0

    def request(self, opcode: int, data: bytes = b"", offset: int = 0, timeout_s: float = 1.0):
        from sitl.mavlink.links import mavlink as M

        for _ in range(3):
            self.seq = (self.seq + 1) & 0xFFFF
            want = (self.seq + 1) & 0xFFFF
            self.gcs.send(M.MAVLink_file_transfer_protocol_message(0, 1, 1, payload(self.seq, opcode, data, offset)))
            m = self.gcs.wait("FILE_TRANSFER_PROTOCOL", timeout_s, lambda x, w=want: reply(x).seq == w)
            if m is not None:
                return reply(m)
        return None

    def download(self, path: str) -> bytes:
        assert self.request(F.RESET).opcode == F.ACK
        r = self.request(F.OPEN_RO, path.encode())
        assert r is not None and r.opcode == F.ACK, (path, nak_code(r) if r else None)
        size, data = u32(r), bytearray()
        from sitl.mavlink.links import mavlink as M

        while len(data) < size:
            self.seq = (self.seq + 1) & 0xFFFF
            self.gcs.send(M.MAVLink_file_transfer_protocol_message(0, 1, 1, payload(self.seq, F.BURST,
                                                                                    offset=len(data))))
            while True:
                m = self.gcs.wait("FILE_TRANSFER_PROTOCOL", 1.0, lambda x: reply(x).req_opcode == F.BURST)
                if m is None:
                    break
                p = reply(m)
                self.seq = p.seq
                if p.opcode == F.NAK:
                    break
                if p.offset == len(data):
                    data += p.data
                if p.burst_complete:
                    break
            if len(data) < size:  # what a burst missed
                p = self.request(F.READ, offset=len(data))
                if p is not None and p.opcode == F.ACK:
                    data += p.data
        assert self.request(F.TERMINATE).opcode == F.ACK
        return bytes(data)
