"""MAVLink 2 links over UDP: pymavlink framing (development dialect, the one PX4 builds with), our own sockets.

A link is given as a pymavlink connection string: `udpout:HOST:PORT` (the vehicle sends first, to a ground
station listening there, and reads replies on the same socket: PX4 SITL's convention for 14540/14550) or
`udpin:HOST:PORT` (the vehicle listens and answers whoever spoke last; `udp:` means the same). MAVSDK-style
`udpout://` / `udpin://` spellings are accepted too.

Every frame goes out as MAVLink 2 from sysid 1, compid 1. Each datagram is parsed on its own, so a truncated
or hostile datagram can never poison the next one; whatever fails to parse is counted, never raised.
A link may carry a fault injector (sitl/mavlink/linkfaults.py): datagrams then pass through its two pipes,
which `receive()` drains on every poll of the loop.
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"  # before pymavlink is imported anywhere: MAVLink 2 framing only

import socket  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass  # noqa: E402

from pymavlink.dialects.v20 import development as mavlink  # noqa: E402

UDP_MAX = 65535
CLIENT_TIMEOUT_S = 10.0
MAV_SYS_ID = 1
MAV_COMP_ID = 1


class LinkError(ValueError):
    """A connection string that cannot be used (one line)."""


@dataclass(frozen=True)
class LinkSpec:
    mode: str  # "udpout" | "udpin"
    host: str
    port: int
    url: str

    @property
    def client_hint(self) -> str:
        """How a ground station reaches this link (MAVSDK URL spelling)."""
        if self.mode == "udpout":
            return f"udpin://0.0.0.0:{self.port}"
        host = "127.0.0.1" if self.host in ("0.0.0.0", "") else self.host
        return f"udpout://{host}:{self.port}"


def parse_url(url: str) -> LinkSpec:
    text = url.strip()
    if "://" in text:
        scheme, rest = text.split("://", 1)
    elif ":" in text:
        scheme, rest = text.split(":", 1)
    else:
        raise LinkError(f"--mavlink {url!r}: expected udpout:HOST:PORT or udpin:HOST:PORT")
    scheme = scheme.lower()
    modes = {"udpout": "udpout", "udpin": "udpin", "udp": "udpin"}
    if scheme not in modes:
        raise LinkError(f"--mavlink {url!r}: unsupported link type {scheme!r} (udpout: or udpin:)")
    host, sep, port_s = rest.rpartition(":")
    if not sep:
        raise LinkError(f"--mavlink {url!r}: missing :PORT")
    try:
        port = int(port_s)
    except ValueError:
        raise LinkError(f"--mavlink {url!r}: port {port_s!r} is not a number") from None
    if not 0 < port < 65536:
        raise LinkError(f"--mavlink {url!r}: port {port} out of range")
    host = host or ("0.0.0.0" if modes[scheme] == "udpin" else "127.0.0.1")
    return LinkSpec(modes[scheme], host, port, url)


class _Sink:
    """The 'file' pymavlink's MAVLink object writes packed frames to: the link's socket."""

    __slots__ = ("link",)

    def __init__(self, link: Link) -> None:
        self.link = link

    def write(self, buf: bytes) -> None:
        self.link._write(buf)


class Link:
    """One UDP MAVLink link with its own sequence numbers, signing state, message intervals and peers."""

    def __init__(self, spec: LinkSpec, index: int = 0, signing_key: bytes | None = None, faults=None) -> None:
        self.spec = spec
        self.index = index
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        except OSError:
            pass
        try:
            if spec.mode == "udpin":
                self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                self.sock.bind((spec.host, spec.port))
                self.dest = None
            else:
                self.dest = (socket.gethostbyname(spec.host), spec.port)
        except OSError as exc:
            self.sock.close()
            raise LinkError(f"--mavlink {spec.url}: {exc.strerror or exc}") from None
        self.clients: dict[tuple[str, int], float] = {}
        self.mav = mavlink.MAVLink(_Sink(self), srcSystem=MAV_SYS_ID, srcComponent=MAV_COMP_ID)
        self.mav.robust_parsing = True
        self.signed = signing_key is not None
        if signing_key is not None:
            from sitl.mavlink.signing import enable_signing

            enable_signing(self.mav, signing_key, link_id=index)
        self.intervals: dict[int, float] = {}  # msg id -> interval (s) set by SET_MESSAGE_INTERVAL; <0 off
        self.rx_frames = 0
        self.tx_frames = 0
        self.bad_frames = 0
        self.unknown_frames = 0
        self.last_rx_wall: float | None = None
        # per sender (sysid, compid): the last MAVLink packet sequence number and how often one did not follow the
        # one before (a frame lost or reordered on the way); every received message carries the count as of its
        # own arrival (msg.rx_gaps): equal on two messages = nothing of that sender's was lost between them
        self._rx_seq: dict[tuple[int, int], int] = {}
        self._rx_gaps: dict[tuple[int, int], int] = {}
        self.send_errors = 0
        self.injector = None
        if faults is not None:
            from sitl.mavlink.linkfaults import Injector

            self.injector = Injector(faults, index, time.monotonic())

    # ------------------------------------------------------------------ io
    def fileno(self) -> int:
        return self.sock.fileno()

    def _write(self, buf: bytes) -> None:
        inj = self.injector
        if inj is not None:
            now = time.monotonic()
            inj.out.push(bytes(buf), len(buf), now)
            for b in inj.out.pop_due(now):
                self._sendto(b)
            return
        self._sendto(buf)

    def _sendto(self, buf: bytes) -> None:
        try:
            if self.dest is not None:
                self.sock.sendto(buf, self.dest)
            else:
                now = time.monotonic()
                for addr, seen in list(self.clients.items()):
                    if now - seen <= CLIENT_TIMEOUT_S or len(self.clients) == 1:
                        self.sock.sendto(buf, addr)
                    else:
                        del self.clients[addr]
            self.tx_frames += 1
        except OSError:
            self.send_errors += 1

    def send(self, msg) -> None:
        """Pack (sequence number, signature) and send one message."""
        self.mav.send(msg)

    def receive(self, max_datagrams: int = 256) -> list:
        """Read every waiting datagram; return the messages that parsed (bad ones are counted)."""
        out: list = []
        inj = self.injector
        if inj is None:
            for _ in range(max_datagrams):
                got = self._recv()
                if got is None:
                    break
                if got:
                    self._parse(got[0], got[1], time.monotonic(), out)
            return out
        now = time.monotonic()
        for b in inj.out.pop_due(now):  # the downlink's delayed datagrams
            self._sendto(b)
        for _ in range(max_datagrams):
            got = self._recv()
            if got is None:
                break
            if got:
                inj.inb.push(got, len(got[0]), now)
        for data, addr in inj.inb.pop_due(now):
            self._parse(data, addr, now, out)
        return out

    def _recv(self):
        """(data, addr), () for a datagram-level error, None when nothing waits."""
        try:
            return self.sock.recvfrom(UDP_MAX)
        except (BlockingIOError, InterruptedError):
            return None
        except OSError:  # e.g. ICMP port unreachable reported on the socket
            return ()

    def next_due(self) -> float:
        """Wall time (time.monotonic) at which the injector has something to deliver; inf without one."""
        return self.injector.next_due() if self.injector is not None else float("inf")

    def _parse(self, data: bytes, addr, now: float, out: list) -> None:
        mav = self.mav
        if self.dest is None:
            self.clients[addr] = now
        self.last_rx_wall = now
        try:
            msgs = mav.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - hostile input must never escape
            msgs = []
            self.bad_frames += 1
        # one datagram, one parse: drop any partial frame left behind
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        mav.have_prefix_error = False
        for m in msgs:
            if m is None:
                continue
            mid = m.get_msgId()
            if mid == mavlink.MAVLINK_MSG_ID_UNKNOWN:  # a message id we do not know: ignored quietly
                self.unknown_frames += 1
                self._count_seq(m)  # but it was not lost
                continue
            if mid < 0:  # MAVLink_bad_data (bad CRC, bad signature, bad prefix)
                self.bad_frames += 1
                continue
            if self.signed and not getattr(m, "_signed", False):  # belt and braces: pymavlink rejects these
                self.bad_frames += 1
                continue
            self.rx_frames += 1
            self._count_seq(m)
            out.append(m)

    def _count_seq(self, m) -> None:
        """Stamp the message with its sender's gap count (rx_gaps) as of its own arrival."""
        key = (m.get_srcSystem(), m.get_srcComponent())
        seq = m.get_seq()
        last = self._rx_seq.get(key)
        if last is not None and seq != last and seq != (last + 1) & 0xFF:  # the same number again: a duplicate
            self._rx_gaps[key] = self._rx_gaps.get(key, 0) + 1
        self._rx_seq[key] = seq
        m.rx_gaps = self._rx_gaps.get(key, 0)

    def close(self) -> None:
        try:
            self.sock.close()
        except OSError:
            pass
