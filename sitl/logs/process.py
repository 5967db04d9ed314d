"""The log writer in a child process: the flight process only pickles the samples' fields and pipes them.

Encoding and writing (sitl.logs.writer) cost 20-40 us a sample; handing the fields over costs ~3 us. The
child's lifetime is tied to the pipe: if the flight process dies, even by SIGKILL, the child still finishes
the file with what it was sent (the summary then says log_incomplete). The child ignores SIGINT/SIGTERM.

The writer reports on a second pipe, one byte each: b"r" it has opened the log, b"l" its live server
listens, b"1"/b"0" a client subscribes / none does any more. Live only (`--foxglove` without a file, MCAP
or ULog), the flight process follows the last b"1"/b"0": while no client subscribes it sends no samples and
no MAVLink and keeps only a 10 Hz track point for the scene (sent when a client comes), so the flight loop
pays an attribute check per sample (:attr:`ProcessRecorder.wants_data`).

Frames on the pipe: u32 length + pickled list of (kind, payload); kinds: init, s(ample), e(vent), p(ath),
m(avlink), f(lush), l(ive server), g(eometry), k (track points), i (next sample index), c(lose), b(lock: a
compiled stretch's samples as one array, made FlightSample objects by the writer).
"""

from __future__ import annotations

import dataclasses
import operator
import os
import pickle
import struct
import subprocess
import sys
import threading
import time
from typing import Any

from logformat.schema import LIVE_TOPICS, SCENE_TRACK_MAX
from sitl.logs.encode import clean, mavlink_schema
from sitl.logs.writer import LEVELS, DirectMcapRecorder, default_epoch_ns
from sitl.sample import FlightSample

_FIELDS = tuple(f.name for f in dataclasses.fields(FlightSample))
_GET_FIELDS = operator.attrgetter(*_FIELDS)
_INTERNALS = _FIELDS.index("internals")
_TRACK_EVERY = LIVE_TOPICS[0].every  # samples per track point of the live scene
_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


class WriterProcess:
    """A writer process started ahead of its log, waiting for it: its imports (foxglove, protobuf, numpy, about
    0.3 s) overlap the caller's own set-up (the flight's compiled kernels loading) instead of delaying the end
    of a short flight. ProcessRecorder(process=...) takes it over; :meth:`discard` ends it unused. A writer
    whose flight process dies before sending it a log exits with nothing written (its stdin ends)."""

    def __init__(self) -> None:
        env = dict(os.environ)
        env["PYTHONPATH"] = _ROOT + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        self.status_r, status_w = os.pipe()  # writer -> flight process: b"r", b"l", b"1"/b"0" (module docstring)
        try:
            self.proc = subprocess.Popen(
                [sys.executable, "-c", "from sitl.logs.process import writer_main; writer_main()", str(status_w)],
                stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, env=env, cwd=_ROOT, pass_fds=(status_w,))
        except BaseException:
            os.close(self.status_r)
            raise
        finally:
            os.close(status_w)
        self.taken = False  # a ProcessRecorder owns it now
        self._discarded = False
        try:  # room for ~2000 samples in the pipe, so a briefly busy writer does not stall the flight
            import fcntl

            fcntl.fcntl(self.proc.stdin.fileno(), getattr(fcntl, "F_SETPIPE_SZ", 1031), 1 << 20)
        except (ImportError, OSError, AttributeError):
            pass

    def discard(self, timeout_s: float = 10.0) -> None:
        """End the writer before it had a log (it exits at the end of its stdin). Idempotent; not once taken."""
        if self.taken or self._discarded:
            return
        self._discarded = True
        try:
            self.proc.stdin.close()
        except OSError:
            pass
        try:
            self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=timeout_s)
        os.close(self.status_r)


class ProcessRecorder:
    """SampleSink that hands the flight to a writer process (see the module docstring).

    Samples go in batches of ``batch_samples`` or every ``batch_wall_s`` of wall time. ``path=None``: no file
    (a live server only). ``process``: a :class:`WriterProcess` started earlier (default: one started now).
    Options go to :class:`DirectMcapRecorder` in the child.
    """

    def __init__(self, path: str | None, metadata: dict, home_lla: tuple[float, float, float],
                 start_epoch_ns: int | None = None, *, batch_samples: int = 50, batch_wall_s: float = 0.1,
                 process: WriterProcess | None = None, **options: Any) -> None:
        self.path = None if path is None else str(path)
        self.start_epoch_ns = int(start_epoch_ns if start_epoch_ns is not None else default_epoch_ns())
        self.failed: str | None = None  # set when the writer process stopped early
        self._closed = False
        self._batch = max(1, int(batch_samples))
        self._batch_wall_s = float(batch_wall_s)
        self._pending: list[tuple[str, Any]] = []
        self._lock = threading.Lock()
        self._mav_schema_sent: set[tuple[str, str]] = set()
        self._ulog = options.get("ulog")
        self._n = 0  # samples so far
        self._gated = False  # live only: samples go to the writer only while a client subscribes
        self._wanted = False  # a client subscribes (the writer says so on the status pipe)
        self._sending = True
        self._track: list[tuple] = []  # flown-track points not yet sent (live only, nobody watching)
        self._live_requested = False
        try:
            for out in (self.path, options.get("ulog")):
                if out:
                    with open(out, "wb"):  # errors (bad folder, permissions) surface here, in the caller
                        pass
        except BaseException:
            if process is not None:
                process.discard()
            raise
        started = process if process is not None else WriterProcess()
        started.taken = True
        self._proc, self._status_r = started.proc, started.status_r
        self._ready = threading.Event()  # the writer has opened the log
        self._listening = threading.Event()  # its live server accepts connections
        self._status_thread = threading.Thread(target=self._read_status, name="log-writer-status", daemon=True)
        self._status_thread.start()
        init = {"path": self.path, "metadata": clean(dict(metadata)),
                "home_lla": tuple(float(v) for v in home_lla), "start_epoch_ns": self.start_epoch_ns,
                "options": options}
        self._last_send = time.monotonic()
        self._send_frame([("init", init)])

    def _send_frame(self, items: list[tuple[str, Any]]) -> None:
        if self.failed is not None or self._proc.stdin is None:
            return
        data = pickle.dumps(items, protocol=pickle.HIGHEST_PROTOCOL)
        try:
            self._proc.stdin.write(struct.pack("<I", len(data)) + data)
            self._proc.stdin.flush()
        except (BrokenPipeError, OSError, ValueError):
            self.failed = f"the log writer stopped (exit {self._proc.poll()}); {self.path} ends here"
            print(f"sitl: warning: {self.failed}", file=sys.stderr)

    def _queue(self, kind: str, payload: Any, now: bool = False) -> None:
        if self._closed:
            return
        with self._lock:
            self._pending.append((kind, payload))
            if now or len(self._pending) >= self._batch or time.monotonic() - self._last_send >= self._batch_wall_s:
                items, self._pending = self._pending, []
                self._last_send = time.monotonic()
                self._send_frame(items)

    # ------------------------------------------------------------------------------------------- SampleSink
    @property
    def wants_data(self) -> bool:
        """False while the samples go nowhere (live only, no client): callers may skip work that only feeds
        the log (the headless MAVLink telemetry)."""
        return self._wanted or not self._gated

    def on_sample(self, s: FlightSample) -> None:
        n = self._n
        self._n = n + 1
        if self._gated:
            if not self._wanted:  # nobody watches: keep a track point now and then, send nothing
                self._sending = False
                if n % _TRACK_EVERY == 0 and len(self._track) < SCENE_TRACK_MAX:
                    self._track.append(tuple(s.pos_m))
                return
            if not self._sending:  # a client came: the track so far, then the samples from this one on
                self._sending = True
                self._queue("k", self._track)
                self._track = []
                self._queue("i", n)
        fields = _GET_FIELDS(s)
        if fields[_INTERNALS]:  # the controller may reuse its dict: keep this sample's values
            fields = (*fields[:_INTERNALS], dict(fields[_INTERNALS]), *fields[_INTERNALS + 1:])
        self._queue("s", fields)

    def on_block(self, block) -> None:
        """A compiled stretch's samples (sitl/dynamics/sample_block.py): the block itself goes down the pipe (its
        rows are one array) and the writer makes the FlightSample objects, on its own core; the log holds the
        same messages as from on_sample. Live only, the gate keeps the per-sample path."""
        if self._gated:
            for s in block.records():
                self.on_sample(s)
            return
        self._n += len(block)
        self._queue("b", block)

    def on_event(self, t_s: float, level: str, text: str) -> None:
        urgent = LEVELS.get(str(level).lower(), 0) >= LEVELS["error"]
        self._queue("e", (float(t_s), str(level), str(text)), now=urgent)

    def reference_path(self, t_s: float, poses: list[tuple[float, float, float, float]]) -> None:
        """The planned trajectory (ENU x, y, z, yaw rad), written when it changes."""
        self._queue("p", (float(t_s), [tuple(float(v) for v in p) for p in poses]))

    def mavlink(self, t_s: float, direction: str, msg: Any) -> None:
        """A MAVLink message sent ('out') or received ('in') by the vehicle, as JSON of msg.to_dict()."""
        if direction not in ("in", "out"):
            raise ValueError(f"mavlink direction must be 'in' or 'out', not {direction!r}")
        if self._gated and not self._wanted:
            return
        name = msg.get_type()
        key = (direction, name)
        schema = None
        if key not in self._mav_schema_sent:
            schema = mavlink_schema(msg)
            self._mav_schema_sent.add(key)
        self._queue("m", (float(t_s), direction, name, msg.to_dict(), schema))

    def start_live(self, host: str, port: int, geometry: dict | None = None) -> None:
        """Serve the flight over the Foxglove WebSocket protocol from the writer process. Without a file
        (MCAP or ULog), samples go to the writer only while a client subscribes (module docstring)."""
        self._gated = self.path is None and not self._ulog
        self._live_requested = True
        self._queue("l", (str(host), int(port), geometry), now=True)

    def wait_ready(self, timeout_s: float = 30.0) -> bool:
        """Wait until the writer has opened the log and, after start_live, its server listens (start-up)."""
        ok = self._ready.wait(timeout_s)
        if ok and self._live_requested:
            ok = self._listening.wait(timeout_s)
        return ok

    def _read_status(self) -> None:
        """The status pipe until the writer ends (module docstring)."""
        fd = self._status_r
        try:
            while True:
                data = os.read(fd, 64)
                if not data:
                    break
                for b in data:
                    if b == ord("r"):
                        self._ready.set()
                    elif b == ord("l"):
                        self._listening.set()
                    elif b in b"01":
                        self._wanted = b == ord("1")
        except OSError:
            pass
        finally:
            self._wanted = False

    def plan_geometry(self, geometry: dict) -> None:
        self._queue("g", geometry)

    def flush(self) -> None:
        """Everything so far to the file's OS buffers (asynchronously, by the writer)."""
        self._queue("f", None, now=True)

    def close(self, summary: dict | None = None, timeout_s: float = 120.0) -> None:
        """Finish the log (see DirectMcapRecorder.close); waits for the writer process. Idempotent.
        If the writer failed, ``self.failed`` says so (and stderr had a warning)."""
        if self._closed:
            return
        self._queue("c", clean(dict(summary or {})), now=True)
        self._closed = True
        proc = self._proc
        try:
            proc.stdin.close()
        except OSError:
            pass
        try:
            rc = proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            rc = proc.wait(timeout=10)
        if rc != 0 and self.failed is None:
            self.failed = f"the log writer exited with status {rc}; {self.path} may be incomplete"
            print(f"sitl: warning: {self.failed}", file=sys.stderr)
        self._status_thread.join(timeout=5)
        os.close(self._status_r)

    def __enter__(self) -> ProcessRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _read_exact(stream: Any, n: int) -> bytes | None:
    data = stream.read(n)
    return data if data is not None and len(data) == n else None


def writer_main() -> None:
    """The writer process: frames on stdin until the pipe ends; then the file is finished."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    import sitl.dynamics.sample_block  # noqa: F401 - the blocks' module (numpy), loaded before the first block

    inp = sys.stdin.buffer
    rec: Any = None
    path = "?"
    status_fd = int(sys.argv[1]) if len(sys.argv) > 1 else None

    def report(code: bytes) -> None:
        if status_fd is not None:
            try:
                os.write(status_fd, code)
            except OSError:
                pass

    def status(wanted: bool) -> None:  # on a server thread: a client subscribes (b"1") or none does (b"0")
        report(b"1" if wanted else b"0")
    try:
        while True:
            head = _read_exact(inp, 4)
            data = None if head is None else _read_exact(inp, struct.unpack("<I", head)[0])
            if data is None:
                break
            for kind, payload in pickle.loads(data):
                if kind == "s":
                    rec.on_sample(FlightSample(*payload))
                elif kind == "b":
                    for s in payload.records():
                        rec.on_sample(s)
                elif kind == "e":
                    rec.on_event(*payload)
                elif kind == "m":
                    rec.mavlink_dict(*payload)
                elif kind == "p":
                    rec.reference_path(*payload)
                elif kind == "f":
                    rec.flush()
                elif kind == "k":
                    for pos in payload:
                        rec.track_point(pos)
                elif kind == "i":
                    rec.set_sample_index(payload)
                elif kind == "l":
                    rec.start_live(*payload, on_wanted=status)
                    report(b"l")
                elif kind == "g":
                    rec.plan_geometry(payload)
                elif kind == "c":
                    rec.close(payload)
                    return
                elif kind == "init":
                    path = str(payload["path"])
                    rec = DirectMcapRecorder(payload["path"], payload["metadata"], payload["home_lla"],
                                             payload["start_epoch_ns"], **payload["options"])
                    report(b"r")
        if rec is not None:  # the flight process went away without closing: finish what we have
            rec.close({"log_incomplete": "the flight process ended without closing the log"})
    except Exception as exc:  # keep what was written readable, say why in one line
        print(f"sitl log writer: error: {path}: {type(exc).__name__}: {exc}", file=sys.stderr)
        if rec is not None:
            try:
                rec.flush()
            except Exception:
                pass
        sys.exit(1)
