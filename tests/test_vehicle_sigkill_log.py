"""A `sitl run` vehicle killed with SIGKILL (the whole process group, log writer included) after 8 s leaves a
log that a streaming reader recovers to within about a second of the kill."""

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

from sitl.log_tools import recover_log

ROOT = Path(__file__).resolve().parent.parent


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_sigkill_after_8_s_leaves_a_recoverable_log(tmp_path):
    log = tmp_path / "killed.mcap"
    cmd = [sys.executable, "-m", "sitl.cli", "run", "--controller", "pid", "--speed", "1", "--quiet",
           "--mavlink", f"udpout:127.0.0.1:{_free_port()}", "--log", str(log)]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 30
        while not log.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert log.exists(), "the vehicle did not start its log"
        t_start = time.monotonic()
        time.sleep(8.0)
        os.killpg(proc.pid, signal.SIGKILL)
        killed_after = time.monotonic() - t_start
    finally:
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        proc.wait(timeout=10)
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
    span_s = (max(times) - min(times)) * 1e-9
    assert span_s > killed_after - 1.5, (span_s, killed_after)  # sim time == wall time at --speed 1
    stats = recover_log(str(log), str(tmp_path / "fixed.mcap"))
    assert stats["messages"] > 0 and stats["topics"].get("/truth/pose", 0) > 50 * (killed_after - 1.5)
