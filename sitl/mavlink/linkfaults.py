"""A bad radio between the vehicle and its ground stations: the link-fault injector.

Every link (sitl/mavlink/links.py) can carry one injector. It acts on whole UDP datagrams, on WALL time (it
is the link, outside the simulation; physics stays on sim time), in each direction on its own:
"out" = vehicle -> ground station, "in" = ground station -> vehicle.

Per datagram, in this order:
  outage   dropped while a burst of outage is on (both directions): windows [k*every, k*every + outage_s)
           of wall time since the link opened, k = 1, 2, ... (the first burst comes `every` s after start);
  loss     dropped with probability `loss`;
  bandwidth a serial-like pipe of `bandwidth_bps` (10 bits a byte with start/stop bits, plus
           `FRAME_OVERHEAD_B` bytes a datagram): a datagram waits for the pipe; when the backlog would
           exceed `BUFFER_S` of transmission it is dropped (a radio's full transmit buffer);
  latency  delivered `latency_ms` later, +- a uniform `jitter_ms`; jitter changes the delay but never the
           order (a radio is a FIFO): a datagram is never delivered before the one sent ahead of it;
  duplicate with probability `duplicate` delivered twice;
  reorder  with probability `reorder` held back and delivered right after the NEXT datagram of that
           direction (a swap of neighbours), or after REORDER_HOLD_S if no next one comes.

Seeded: each (link index, direction) draws from its own generator seeded by (seed, index, direction), and
every datagram draws exactly four numbers whatever happens to it, so the n-th datagram of a direction meets
the same fate in every run with the same seed (which datagrams fall in an outage depends on wall time).

The radio-like mode (`radio`) makes the vehicle send RADIO_STATUS at 1 Hz on that link, as PX4 forwards its
telemetry radio's status: rssi/remrssi from the loss rates (0 in an outage), txbuf = free share of the
downlink buffer, rxerrors = inbound datagrams lost so far.
"""

from __future__ import annotations

import heapq
import math
import random
from dataclasses import dataclass, field, fields, replace

FRAME_OVERHEAD_B = 8  # UDP/radio framing per datagram, counted against the bandwidth
BITS_PER_BYTE = 10  # 8N1 serial: start + 8 data + stop
BUFFER_S = 1.0  # transmit buffer of a bandwidth-limited direction, in seconds of transmission
REORDER_HOLD_S = 0.05  # a held-back datagram goes out at the latest this long after its due time
RADIO_PERIOD_S = 1.0
DIRECTIONS = ("out", "in")


class LinkFaultError(ValueError):
    """A bad --link-* value or scenario file entry (one line)."""


@dataclass(frozen=True)
class Faults:
    """The faults of one direction of one link."""

    loss: float = 0.0
    latency_ms: float = 0.0
    jitter_ms: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    bandwidth_bps: float = 0.0  # 0: unlimited

    @property
    def active(self) -> bool:
        return any(getattr(self, f.name) for f in fields(self))


@dataclass(frozen=True)
class LinkFaults:
    """Both directions of one link, plus what belongs to the radio as a whole."""

    out: Faults = field(default_factory=Faults)
    inb: Faults = field(default_factory=Faults)
    outage_s: float = 0.0
    outage_every_s: float = 0.0
    radio: bool = False
    seed: int = 0

    @property
    def active(self) -> bool:
        return self.out.active or self.inb.active or self.outage_s > 0 or self.radio

    def describe(self) -> str:
        parts = []
        for name, f in (("out", self.out), ("in", self.inb)):
            d = [f"{k.name}={getattr(f, k.name):g}" for k in fields(f) if getattr(f, k.name)]
            if d:
                parts.append(f"{name}: " + " ".join(d))
        if self.outage_s > 0:
            parts.append(f"outage {self.outage_s:g} s every {self.outage_every_s:g} s")
        if self.radio:
            parts.append("RADIO_STATUS")
        return "; ".join(parts) + f" (seed {self.seed})"


# option name -> (Faults field or link-level key, is a probability)
FAULT_KEYS = {"loss": True, "latency_ms": False, "jitter_ms": False, "duplicate": True, "reorder": True,
              "bandwidth_bps": False}
LINK_KEYS = ("outage_s", "outage_every_s", "radio", "seed")


def _number(key: str, value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise LinkFaultError(f"{where}: {key} = {value!r} is not a number")
    try:
        v = float(value)
    except ValueError:
        raise LinkFaultError(f"{where}: {key} = {value!r} is not a number") from None
    if not math.isfinite(v) or v < 0:
        raise LinkFaultError(f"{where}: {key} = {value!r} must be a finite number >= 0")
    if FAULT_KEYS.get(key) and v > 1:
        raise LinkFaultError(f"{where}: {key} = {value!r} is a probability (0..1)")
    return v


class LinkFaultPlan:
    """Faults for all links, overridden per link (by port); built from the CLI and/or a scenario file."""

    def __init__(self) -> None:
        self.default: dict = {}  # key -> value, or ("out"|"in", key) -> value
        self.per_port: dict[int, dict] = {}

    def set(self, key: str, value, port: int | None = None, direction: str | None = None,
            where: str = "") -> None:
        where = where or f"--link-{key.replace('_', '-')}"
        scope = self.default if port is None else self.per_port.setdefault(port, {})
        if key in FAULT_KEYS:
            v = _number(key, value, where)
            for d in ((direction,) if direction else DIRECTIONS):
                scope[(d, key)] = v
        elif key == "radio":
            if not isinstance(value, bool):
                raise LinkFaultError(f"{where}: radio = {value!r} must be true or false")
            scope[key] = value
        elif key == "seed":
            if isinstance(value, bool) or not isinstance(value, int) and not str(value).lstrip("-").isdigit():
                raise LinkFaultError(f"{where}: seed = {value!r} is not an integer")
            scope[key] = int(value)
        elif key in ("outage_s", "outage_every_s"):
            if direction:
                raise LinkFaultError(f"{where}: an outage takes both directions (no in=/out=)")
            scope[key] = _number(key, value, where)
        else:
            raise LinkFaultError(f"{where}: unknown link fault {key!r} (known: "
                                 f"{', '.join(list(FAULT_KEYS) + list(LINK_KEYS))})")

    def for_port(self, port: int) -> LinkFaults | None:
        merged = dict(self.default)
        merged.update(self.per_port.get(port, {}))
        dirs = {d: Faults(**{k: merged[(d, k)] for k in FAULT_KEYS if (d, k) in merged}) for d in DIRECTIONS}
        lf = LinkFaults(dirs["out"], dirs["in"], merged.get("outage_s", 0.0), merged.get("outage_every_s", 0.0),
                        merged.get("radio", False), merged.get("seed", 0))
        return lf if lf.active else None

    def check(self) -> None:
        for port, scope in [(None, self.default)] + list(self.per_port.items()):
            merged = dict(self.default)
            merged.update(scope)
            s, every = merged.get("outage_s", 0.0), merged.get("outage_every_s", 0.0)
            where = "link faults" + (f" for port {port}" if port is not None else "")
            if (s > 0) != (every > 0):
                raise LinkFaultError(f"{where}: --link-outage-s and --link-outage-every-s go together")
            if s > 0 and s >= every:
                raise LinkFaultError(f"{where}: outage {s:g} s must be shorter than its period {every:g} s")

    @property
    def empty(self) -> bool:
        return not self.default and not self.per_port


def parse_option(plan: LinkFaultPlan, key: str, text: str) -> None:
    """One `--link-KEY [PORT:][in=|out=]VALUE[,...]` value into the plan."""
    flag = f"--link-{key.replace('_', '-')}"
    raw = str(text).strip()
    port = None
    head, sep, rest = raw.partition(":")
    if sep:
        if not head.isdigit() or not 0 < int(head) < 65536:
            raise LinkFaultError(f"{flag} {text!r}: expected [PORT:][in=|out=]VALUE")
        port, raw = int(head), rest
    for part in raw.split(","):
        d, eq, v = part.partition("=")
        if eq:
            d = d.strip().lower()
            if d not in DIRECTIONS:
                raise LinkFaultError(f"{flag} {text!r}: direction {d!r} is not in or out")
            plan.set(key, v.strip(), port, d, where=f"{flag} {text!r}")
        else:
            plan.set(key, part.strip(), port, None, where=f"{flag} {text!r}")


def load_scenario(plan: LinkFaultPlan, path: str) -> None:
    """A TOML scenario: top-level keys for every link, [in]/[out] tables per direction, [port.N] per link.

        seed = 7
        loss = 0.1            # both directions, every link
        latency_ms = 80
        [out]
        jitter_ms = 30        # vehicle -> ground only
        [port.14550]          # the QGC link only; may hold in/out tables too
        radio = true
        outage_s = 3
        outage_every_s = 60
    """
    try:
        import tomllib
    except ModuleNotFoundError:  # Python < 3.11
        import tomli as tomllib
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except OSError as exc:
        raise LinkFaultError(f"--link-scenario {path}: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise LinkFaultError(f"--link-scenario {path}: not TOML: {exc}") from None

    def scope(table: dict, port: int | None, where: str) -> None:
        for k, v in table.items():
            if k in DIRECTIONS:
                if not isinstance(v, dict):
                    raise LinkFaultError(f"{where}: [{k}] must be a table")
                for kk, vv in v.items():
                    if kk not in FAULT_KEYS:
                        raise LinkFaultError(f"{where}: [{k}] {kk!r} is not a per-direction fault")
                    plan.set(kk, vv, port, k, where=f"{where} [{k}]")
            elif k == "port" and port is None:
                if not isinstance(v, dict):
                    raise LinkFaultError(f"{where}: [port.N] tables expected")
                for p, t in v.items():
                    if not str(p).isdigit() or not 0 < int(p) < 65536 or not isinstance(t, dict):
                        raise LinkFaultError(f"{where}: [port.{p}] is not a port table")
                    scope(t, int(p), f"{where} [port.{p}]")
            else:
                plan.set(k, v, port, None, where=where)

    scope(data, None, f"--link-scenario {path}")


def add_link_fault_args(p) -> None:
    """The `sitl run` options (contracts.md, 2026-12-16)."""
    g = p.add_argument_group("link faults (per direction: in=/out=; per link: PORT:VALUE; repeatable)")
    helps = {"loss": "drop probability", "latency_ms": "added delay, ms", "jitter_ms": "+- uniform delay, ms",
             "duplicate": "probability a datagram arrives twice", "reorder": "probability it swaps with the next",
             "bandwidth_bps": "pipe rate, bit/s (10 bits a byte)"}
    for key, h in helps.items():
        g.add_argument(f"--link-{key.replace('_', '-')}", action="append", default=[], metavar="[PORT:]V", help=h)
    g.add_argument("--link-outage-s", action="append", default=[], metavar="[PORT:]S",
                   help="outage bursts of S s (with --link-outage-every-s)")
    g.add_argument("--link-outage-every-s", action="append", default=[], metavar="[PORT:]S",
                   help="one outage burst every S s of wall time")
    g.add_argument("--link-seed", type=int, default=None, metavar="N", help="seed of the link faults (default 0)")
    g.add_argument("--link-radio", action="append", nargs="?", const="all", default=[], metavar="PORT",
                   help="radio-like: RADIO_STATUS at 1 Hz (on every link, or on PORT)")
    g.add_argument("--link-scenario", metavar="FILE.toml", help="link faults from a TOML file (flags override)")


def plan_from_args(args) -> LinkFaultPlan:
    plan = LinkFaultPlan()
    if getattr(args, "link_scenario", None):
        load_scenario(plan, args.link_scenario)
    for key in list(FAULT_KEYS) + ["outage_s", "outage_every_s"]:
        for text in getattr(args, f"link_{key}", []) or []:
            parse_option(plan, key, text)
    for text in getattr(args, "link_radio", []) or []:
        if text == "all":
            plan.set("radio", True)
        elif str(text).isdigit():
            plan.set("radio", True, int(text))
        else:
            raise LinkFaultError(f"--link-radio {text!r}: expected a port number or nothing")
    if getattr(args, "link_seed", None) is not None:
        plan.set("seed", args.link_seed)
    plan.check()
    return plan


# ---------------------------------------------------------------------------------------------- the pipes
@dataclass
class PipeStats:
    offered: int = 0
    delivered: int = 0
    lost: int = 0
    outage: int = 0
    overflow: int = 0
    duplicated: int = 0
    reordered: int = 0


class Pipe:
    """One direction: datagrams in (push), datagrams out when due (pop_due)."""

    def __init__(self, faults: Faults, rng: random.Random, in_outage) -> None:
        self.f = faults
        self.rng = rng
        self.in_outage = in_outage
        self.stats = PipeStats()
        self._heap: list = []
        self._order = 0
        self._last_due = -math.inf
        self._free_at = -math.inf
        self._held: tuple | None = None  # (payload, due)

    def _queue(self, due: float, payload) -> None:
        self._order += 1
        heapq.heappush(self._heap, (due, self._order, payload))

    def push(self, payload, size_b: int, now: float) -> None:
        f, st = self.f, self.stats
        st.offered += 1
        u_loss, u_jit, u_dup, u_reo = (self.rng.random() for _ in range(4))  # always four draws
        if self.in_outage(now):
            st.outage += 1
            return
        if u_loss < f.loss:
            st.lost += 1
            return
        t = now
        if f.bandwidth_bps > 0:
            start = max(now, self._free_at)
            if start - now > BUFFER_S:
                st.overflow += 1
                return
            self._free_at = start + (size_b + FRAME_OVERHEAD_B) * BITS_PER_BYTE / f.bandwidth_bps
            t = self._free_at
        t += max(0.0, (f.latency_ms + f.jitter_ms * (2.0 * u_jit - 1.0)) * 1e-3)
        t = max(t, self._last_due)  # FIFO: jitter never overtakes
        self._last_due = t
        copies = 2 if u_dup < f.duplicate else 1
        st.duplicated += copies - 1
        if u_reo < f.reorder:
            if self._held is not None:  # two held in a row: the older one goes first
                self._queue(self._held[1], self._held[0])
            st.reordered += 1
            self._held = (payload, t)
            if copies == 2:
                self._queue(t, payload)
            return
        for _ in range(copies):
            self._queue(t, payload)
        if self._held is not None:  # the held one goes right after this one
            self._queue(t, self._held[0])
            self._held = None

    def pop_due(self, now: float) -> list:
        if self._held is not None and now >= self._held[1] + REORDER_HOLD_S:
            self._queue(now, self._held[0])
            self._held = None
        out = []
        heap = self._heap
        while heap and heap[0][0] <= now:
            out.append(heapq.heappop(heap)[2])
        self.stats.delivered += len(out)
        return out

    def next_due(self) -> float:
        t = self._heap[0][0] if self._heap else math.inf
        if self._held is not None:
            t = min(t, self._held[1] + REORDER_HOLD_S)
        return t

    def backlog_s(self, now: float) -> float:
        return max(0.0, self._free_at - now)

    @property
    def pending(self) -> int:
        return len(self._heap) + (self._held is not None)


class Injector:
    """Both pipes of one link, its outage schedule and its radio status."""

    def __init__(self, faults: LinkFaults, index: int, now: float) -> None:
        self.faults = faults
        self.t0 = now
        seed = int(faults.seed)
        self.out = Pipe(faults.out, random.Random(f"link:{seed}:{index}:out"), self.in_outage)
        self.inb = Pipe(faults.inb, random.Random(f"link:{seed}:{index}:in"), self.in_outage)
        self._radio_next = now + RADIO_PERIOD_S if faults.radio else math.inf

    def in_outage(self, now: float) -> bool:
        s, every = self.faults.outage_s, self.faults.outage_every_s
        if s <= 0 or every <= 0:
            return False
        t = now - self.t0
        return t >= every and (t % every) < s

    def next_due(self) -> float:
        return min(self.out.next_due(), self.inb.next_due(), self._radio_next)

    def radio_status_due(self, now: float) -> tuple | None:
        """(rssi, remrssi, txbuf, noise, remnoise, rxerrors, fixed) once a second in radio mode, else None."""
        if now < self._radio_next:
            return None
        self._radio_next = max(self._radio_next + RADIO_PERIOD_S, now)
        dark = self.in_outage(now)
        rssi = 0 if dark else int(round(254 * (1.0 - self.faults.inb.loss)))
        remrssi = 0 if dark else int(round(254 * (1.0 - self.faults.out.loss)))
        txbuf = 100
        if self.faults.out.bandwidth_bps > 0:
            txbuf = int(max(0.0, 100.0 * (1.0 - self.out.backlog_s(now) / BUFFER_S)))
        st = self.inb.stats
        rxerrors = min(st.lost + st.outage + st.overflow, 0xFFFF)
        return (rssi, remrssi, txbuf, 0, 0, rxerrors, 0)


def with_seed(faults: LinkFaults, seed: int) -> LinkFaults:
    return replace(faults, seed=seed)
