"""The MAVLink FTP microservice (FILE_TRANSFER_PROTOCOL), behaving as PX4's mavlink_ftp.cpp does.

Payload: seq u16, session u8, opcode u8, size u8, req_opcode u8, burst_complete u8, padding u8, offset u32,
data[239]. Every request gets one reply (ACK 128 or NAK 129, seq + 1, req_opcode = the request's opcode),
except a burst read, whose data packets stream on the following ticks (ACKs with req_opcode BurstReadFile, seq
counting on, a NAK EOF at the end; after ~35 kB a packet says burst_complete and the client asks again).
A NAK carries the error code (size 1), FailErrno adds the errno (size 2); ENOENT is reported as FileNotFound,
as PX4 does. One session (0): opening while it is open is NoSessionsAvailable; it closes after 10 s without
requests. A request repeated with the same seq (its reply was lost) gets the last reply again when that was a
short one (<= 4 data bytes), as PX4 keeps it. The tree is `ftp_tree.VirtualTree`; listings start with PX4
SITL's two skip entries ('.' and '..'), files are "F<name>\\t<size>", directories "D<name>".
"""

from __future__ import annotations

import errno
import struct

from sitl.mavlink.ftp_tree import FsError, OpenFile, VirtualTree
from sitl.mavlink.links import mavlink
from sitl.mavlink.param_pack import crc32_part

M = mavlink
HEADER = struct.Struct("<HBBBBBBI")
MAX_DATA = 239
PAYLOAD_LEN = 251
# opcodes
NONE, TERMINATE, RESET, LIST, OPEN_RO, READ, CREATE, WRITE, REMOVE, MKDIR, RMDIR, OPEN_WO, TRUNCATE, RENAME, \
    CRC32, BURST = range(16)
ACK, NAK = 128, 129
# errors
E_NONE, E_FAIL, E_FAIL_ERRNO, E_INVALID_DATA_SIZE, E_INVALID_SESSION, E_NO_SESSIONS, E_EOF, E_UNKNOWN_COMMAND, \
    E_FILE_EXISTS, E_FILE_PROTECTED, E_FILE_NOT_FOUND = range(11)
SESSION_IDLE_S = 10.0
BURST_CHUNK_BYTES = 35000  # PX4 ends a burst after this much when the link is busy
BURST_PER_TICK = 24  # packets per tick (the "free tx buffer" of this link)


class FtpError(Exception):
    def __init__(self, code: int, err: int = 0) -> None:
        super().__init__(code)
        self.code, self.errno = code, err


def _fs(exc: FsError) -> FtpError:
    return FtpError(E_FILE_NOT_FOUND) if exc.errno == errno.ENOENT else FtpError(E_FAIL_ERRNO, exc.errno)


class Request:
    def __init__(self, payload: bytes) -> None:
        (self.seq, self.session, self.opcode, self.size, self.req_opcode, self.burst_complete, _,
         self.offset) = HEADER.unpack_from(payload, 0)
        self.data = bytes(payload[12:12 + min(self.size, MAX_DATA)])

    def path(self) -> str:
        return self.data.split(b"\0", 1)[0].decode("utf-8", errors="replace")


def pack(seq: int, session: int, opcode: int, req_opcode: int, offset: int, data: bytes = b"",
         burst_complete: int = 0) -> list[int]:
    body = HEADER.pack(seq & 0xFFFF, session, opcode, len(data), req_opcode, burst_complete, 0, offset) + data
    return list(body.ljust(PAYLOAD_LEN, b"\0"))


class FtpService:
    def __init__(self, server, tree: VirtualTree) -> None:
        self.s = server
        self.tree = tree
        self.file: OpenFile | None = None
        self.write_path: str | None = None
        self.last_activity = 0.0
        self.last_reply: tuple[object, int, list[int], tuple[int, int]] | None = None  # link, seq, payload, target
        self.stream: dict | None = None
        server.register("FILE_TRANSFER_PROTOCOL", self.handle)
        server.register_tick(self.tick)

    # ------------------------------------------------------------------ plumbing
    def _send(self, link, target: tuple[int, int], payload: list[int]) -> None:
        self.s.send(link, M.MAVLink_file_transfer_protocol_message(0, target[0], target[1], payload))

    def handle(self, link, msg) -> None:
        if int(msg.target_system) not in (0, 1) or int(msg.target_component) not in (0, 1):
            return
        raw = bytes(msg.payload).ljust(PAYLOAD_LEN, b"\0")
        req = Request(raw)
        target = (msg.get_srcSystem(), msg.get_srcComponent())
        self.last_activity = self.s.wall()
        last = self.last_reply
        if last is not None and last[0] is link and (req.seq + 1) & 0xFFFF == last[1]:
            self._send(link, last[3], last[2])  # our reply was lost and the request came again
            return
        stream_send = req.opcode == BURST
        try:
            if req.size > MAX_DATA:
                raise FtpError(E_INVALID_DATA_SIZE)
            session, offset, data = self._work(req, link, target)
            payload = pack(req.seq + 1, session, ACK, req.opcode, offset, data)
            if stream_send:
                self.last_reply = None
                return
        except FtpError as exc:
            data = bytes([exc.code]) if exc.code != E_FAIL_ERRNO else bytes([exc.code, exc.errno & 0xFF])
            payload = pack(req.seq + 1, req.session, NAK, req.opcode, req.offset, data)
        self.last_reply = (link, (req.seq + 1) & 0xFFFF, payload, target) if payload[4] <= 4 else None
        self._send(link, target, payload)

    def _close(self) -> None:
        if self.file is not None:
            self.file.close()
        self.file = None
        self.write_path = None
        self.stream = None

    def _has_session(self) -> bool:
        return self.file is not None or self.write_path is not None

    # ------------------------------------------------------------------ the operations
    def _work(self, req: Request, link, target) -> tuple[int, int, bytes]:
        op = req.opcode
        if op == NONE:
            return req.session, req.offset, b""
        if op == TERMINATE:
            if req.session != 0 or not self._has_session():
                raise FtpError(E_INVALID_SESSION)
            self._close()
            return req.session, req.offset, b""
        if op == RESET:
            self._close()
            return req.session, req.offset, b""
        if op == LIST:
            return req.session, req.offset, self._list(req)
        if op in (OPEN_RO, OPEN_WO, CREATE):
            if self._has_session():
                raise FtpError(E_NO_SESSIONS)
            try:
                if op == OPEN_RO:
                    self.file = self.tree.open_read(req.path())
                    size = self.file.size
                else:
                    self.write_path = self.tree.open_write(req.path(), truncate=op == CREATE)
                    size = len(self.tree.memory[self.write_path])
            except FsError as exc:
                raise _fs(exc) from None
            return 0, req.offset, struct.pack("<I", size)
        if op == READ:
            if req.session != 0 or self.file is None:
                raise FtpError(E_INVALID_SESSION)
            if req.offset >= self.file.size:
                raise FtpError(E_EOF)
            return req.session, req.offset, self.file.read(req.offset, MAX_DATA)
        if op == BURST:
            if req.session != 0 and self.file is None:
                raise FtpError(E_INVALID_SESSION)
            self.stream = {"offset": req.offset, "seq": req.seq + 1, "sent": 0, "link": link, "target": target}
            return req.session, req.offset, b""
        if op == WRITE:
            if self.write_path is None:
                raise FtpError(E_INVALID_SESSION)
            self.tree.write(self.write_path, req.offset, req.data)
            return req.session, req.offset, struct.pack("<i", len(req.data))
        if op == REMOVE:
            try:
                self.tree.remove(req.path())
            except FsError as exc:
                raise _fs(exc) from None
            return req.session, req.offset, b""
        if op == CRC32:
            try:
                f = self.tree.open_read(req.path())
            except FsError as exc:
                raise _fs(exc) from None
            crc, pos = 0, 0
            while pos < f.size:
                chunk = f.read(pos, 65536)
                crc, pos = crc32_part(chunk, crc), pos + len(chunk)
            f.close()
            return req.session, req.offset, struct.pack("<I", crc)
        if op in (MKDIR, RMDIR, TRUNCATE, RENAME):
            raise FtpError(E_FAIL_ERRNO, errno.EROFS)  # the tree's directories are fixed
        raise FtpError(E_UNKNOWN_COMMAND)

    def _list(self, req: Request) -> bytes:
        try:
            entries = self.tree.listdir(req.path())
        except FsError:
            raise FtpError(E_FILE_NOT_FOUND) from None  # PX4: a directory it cannot open
        items = [b"S", b"S"]  # '.' and '..', which PX4 SITL's readdir returns and skips
        for kind, name, size in entries:
            items.append(f"F{name}\t{size}".encode() if kind == "F" else f"D{name}".encode())
        out = bytearray()
        for item in items[req.offset:]:
            if len(out) + len(item) + 1 > MAX_DATA:
                break
            out += item + b"\0"
        if req.offset != 0 and not out:
            raise FtpError(E_EOF)
        return bytes(out)

    # ------------------------------------------------------------------ periodic: bursts, idle sessions
    def tick(self, now: float) -> None:
        if self._has_session() and now - self.last_activity > SESSION_IDLE_S:
            self._close()
            self.last_reply = None
        st = self.stream
        if st is None:
            return
        size = self.file.size if self.file is not None else 0
        for k in range(BURST_PER_TICK):
            off = st["offset"]
            seq = st["seq"]
            st["seq"] = (seq + 1) & 0xFFFF
            if off >= size:
                self._send(st["link"], st["target"], pack(seq, 0, NAK, BURST, off, bytes([E_EOF])))
                self.stream = None
                return
            data = self.file.read(off, MAX_DATA)
            st["offset"] += len(data)
            st["sent"] += len(data)
            done = k == BURST_PER_TICK - 1 and st["sent"] > BURST_CHUNK_BYTES
            self._send(st["link"], st["target"], pack(seq, 0, ACK, BURST, off, data, 1 if done else 0))
            if done:
                self.stream = None
                return
