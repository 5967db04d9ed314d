"""`sitl run` as a command: bad arguments, start-up lines, several links, sim time = speed x wall time, and a
clean stop on SIGTERM with a finished log."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest
from mcap.reader import make_reader
from vehicle_fixtures import ROOT, PyGcs, free_udp_port, mavlink, vehicle_starter, wait_until

M = mavlink


@pytest.fixture
def vehicles(tmp_path):
    yield from vehicle_starter(tmp_path)


@pytest.mark.parametrize("args, word", [
    (["--mavlink", "serial:/dev/ttyS0"], "--mavlink"),
    (["--mavlink", "udpout:127.0.0.1:notaport"], "port"),
    (["--signing-key", "abcd"], "--signing-key"),
    (["--home", "95,0,0"], "--home"),
    (["--mission", "no/such.plan"], "no such file"),
    (["--speed", "-2"], "--speed"),
    (["--param", "NOPE=1"], "NOPE"),
])
def test_bad_arguments_are_one_line_errors(tmp_path, args, word):
    cmd = [sys.executable, "-m", "sitl.cli", "run", "--controller", "pid", "--log", str(tmp_path / "x.mcap"),
           "--mavlink", f"udpout:127.0.0.1:{free_udp_port()}", *args]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=30)
    assert r.returncode not in (0, 1), r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and word in lines[0] and "Traceback" not in r.stderr, r.stderr


def test_default_links_are_announced(tmp_path):
    cmd = [sys.executable, "-m", "sitl.cli", "run", "--controller", "pid", "--log", str(tmp_path / "d.mcap"),
           "--duration", "0.5"]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=30)
    assert r.returncode == 0, r.stderr
    assert "MAVSDK: udpin://0.0.0.0:14540" in r.stdout
    assert "QGC: udpin://0.0.0.0:14550" in r.stdout


def test_two_links_and_per_link_intervals(vehicles):
    v = vehicles(speed=2.0, links=2)
    a, b = PyGcs(v.port), PyGcs(v.extra_ports[0])
    try:
        assert a.connect(15.0) and b.connect(15.0)
        ack = a.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, -1)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        ack = b.command_long(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, 100_000)  # 10 Hz nominal
        assert ack.result == M.MAV_RESULT_ACCEPTED
        a.pump(0.3)
        b.pump(0.3)
        a.received.clear()
        b.received.clear()
        t0 = time.monotonic()
        while time.monotonic() - t0 < 2.0:
            a.pump(0.02)
            b.pump(0.02)
        n_a = sum(1 for m in a.received if m.get_type() == "ATTITUDE")
        n_b = sum(1 for m in b.received if m.get_type() == "ATTITUDE")
        assert n_a == 0
        assert 2.0 * 10 * 2.0 * 0.8 <= n_b <= 2.0 * 10 * 2.0 * 1.2  # 10 Hz nominal at 2x for 2 s
        assert sum(1 for m in a.received if m.get_type() == "GLOBAL_POSITION_INT") > 0
        ack = a.command_long(M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        iv = a.wait("MESSAGE_INTERVAL", 1.0, lambda m: m.message_id == M.MAVLINK_MSG_ID_ATTITUDE)
        assert iv is not None and iv.interval_us == -1
    finally:
        a.close()
        b.close()


def test_sim_time_follows_speed_times_wall_time(vehicles):
    speed = 5.0
    # pacing, not sensing: the true state keeps the vehicle's own CPU need low on a shared machine
    v = vehicles("--sensors", "ideal", speed=speed)
    gcs = PyGcs(v.port)
    try:
        assert gcs.connect(15.0)
        first = gcs.wait("ATTITUDE", 2.0)
        t_first = time.monotonic()
        gcs.pump(3.0)
        last = [m for m in gcs.received if m.get_type() == "ATTITUDE"][-1]
        t_last = gcs.rx_times[gcs.received.index(last)]
        ratio = (last.time_boot_ms - first.time_boot_ms) / 1000.0 / (t_last - t_first)
        assert ratio == pytest.approx(speed, rel=0.1)
    finally:
        gcs.close()


def test_sigterm_finishes_the_log(vehicles):
    v = vehicles(speed=5.0)
    gcs = PyGcs(v.port)
    try:
        assert gcs.connect(15.0)
        gcs.pump(1.0)
    finally:
        gcs.close()
    v.proc.send_signal(signal.SIGTERM)
    assert v.proc.wait(10.0) == 0
    assert wait_until(lambda: v.log_path.exists(), 2.0)
    with open(v.log_path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        topics = {c.topic for c in summary.channels.values()}
        names = {m.name for m in reader.iter_metadata()}
    assert "/mavlink/out/HEARTBEAT" in topics and "/mavlink/in/HEARTBEAT" in topics
    assert "/truth/pose" in topics
    assert {"run_config", "summary"} <= names
    assert "stopped (SIGTERM)" in v.output()
