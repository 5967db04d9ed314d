"""A `sitl run` vehicle killed with SIGKILL (the whole process group, log writer included) after 8 s leaves a
log that a streaming reader recovers to within about a second of the kill.

"The kill" is the vehicle's own sim time at that moment, read from the time_boot_ms of the last MAVLink
message it sent before it (pymavlink on its udpout port): on a loaded machine sim time falls behind the wall
clock, so the wall time since the log appeared would over-state what there was to save."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.stream_reader import StreamReader
from pymavlink.dialects.v20 import common as mavlink2

from sitl.log_tools import recover_log

ROOT = Path(__file__).resolve().parent.parent


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _last_boot_time_s(sock: socket.socket, parser: mavlink2.MAVLink, last_s: float) -> float:
    """Drain the socket; the largest time_boot_ms seen (s), or last_s."""
    while True:
        try:
            data = sock.recv(65536)
        except BlockingIOError:
            return last_s
        try:
            msgs = parser.parse_buffer(data) or []
        except mavlink2.MAVError:
            continue
        for m in msgs:
            t_ms = getattr(m, "time_boot_ms", None)
            if isinstance(t_ms, int):
                last_s = max(last_s, t_ms * 1e-3)


@pytest.mark.slow
def test_sigkill_after_8_s_leaves_a_recoverable_log(tmp_path):
    log = tmp_path / "killed.mcap"
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs.setblocking(False)
    parser = mavlink2.MAVLink(None)
    parser.robust_parsing = True
    cmd = [sys.executable, "-m", "sitl.cli", "run", "--controller", "pid", "--speed", "1", "--quiet",
           "--mavlink", f"udpout:127.0.0.1:{gcs.getsockname()[1]}", "--log", str(log)]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    sim_at_kill_s = 0.0
    try:
        deadline = time.monotonic() + 30
        while not log.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert log.exists(), "the vehicle did not start its log"
        end = time.monotonic() + 8.0
        while time.monotonic() < end:
            sim_at_kill_s = _last_boot_time_s(gcs, parser, sim_at_kill_s)
            time.sleep(0.05)
        sim_at_kill_s = _last_boot_time_s(gcs, parser, sim_at_kill_s)
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        gcs.close()
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        proc.wait(timeout=10)
    assert sim_at_kill_s > 2.0, sim_at_kill_s  # the vehicle was flying its clock and talking
    # a plain streaming reader, no summary section needed: stop at the first record that is cut off
    times = []
    with open(log, "rb") as fh:
        try:
            for rec in StreamReader(fh, skip_magic=False).records:
                if hasattr(rec, "log_time") and hasattr(rec, "channel_id"):
                    times.append(rec.log_time)
        except Exception:  # noqa: BLE001 - the tail of a killed file is cut: everything before it counts
            pass
    assert times, "no messages recovered"
    span_s = (max(times) - min(times)) * 1e-9  # log times run on sim time from the vehicle's boot (its epoch)
    assert span_s > sim_at_kill_s - 1.5, (span_s, sim_at_kill_s)
    stats = recover_log(str(log), str(tmp_path / "fixed.mcap"))
    assert stats["messages"] > 0 and stats["topics"].get("/truth/pose", 0) > 50 * (span_s - 1.0)
