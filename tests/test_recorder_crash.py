"""Crash safety of the flight log: truncated files recover up to their last whole chunk, and a writer killed
with SIGKILL leaves a file a streaming reader reads up to about a second before the kill."""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time

import pytest
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import StreamReader, breakup_chunk

from gcs_scripts.mcap_read import read_log, sample_records
from sitl.log_tools import add_log_subparser, recover_log, run_log_command, synthetic_samples
from sitl.recorder import McapRecorder

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HOME = (-2.2, -80.9, 10.0)


def _messages(path: str) -> list[tuple[str, int, bytes]]:
    with open(path, "rb") as f:
        return [(ch.topic, m.log_time, m.data) for _, ch, m in make_reader(f).iter_messages(log_time_order=False)]


def _chunk_ends_and_counts(path: str) -> list[tuple[int, int]]:
    """(end offset, message count) of each chunk of a complete file, from its chunk index."""
    out = []
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
        for ci in summary.chunk_indexes:
            f.seek(ci.chunk_start_offset)
            chunk = next(StreamReader(f, skip_magic=True, emit_chunks=True).records)
            n = sum(isinstance(r, Message) for r in breakup_chunk(chunk))
            out.append((ci.chunk_start_offset + ci.chunk_length, n))
    return out


@pytest.fixture(scope="module")
def full_log(tmp_path_factory):
    path = str(tmp_path_factory.mktemp("crash") / "full.mcap")
    rec = McapRecorder(path, {"mission": "m", "seed": 1}, HOME, 0, chunk_size=16 * 1024, writer="direct")
    for s in synthetic_samples(10.0, seed=2):
        rec.on_sample(s)
    rec.close({"wall_time_s": 1.0})
    return path


@pytest.mark.parametrize("fraction", [0.02, 0.13, 0.37, 0.5, 0.81, 0.97, 0.9999])
def test_truncated_log_recovers_every_whole_chunk(full_log, tmp_path, fraction):
    data = open(full_log, "rb").read()
    cut = int(len(data) * fraction)
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(data[:cut])
    fixed = str(tmp_path / "fixed.mcap")
    stats = recover_log(str(broken), fixed)
    expected = sum(n for end, n in _chunk_ends_and_counts(full_log) if end <= cut)
    assert stats["messages"] == expected
    got = _messages(fixed)
    assert got == _messages(full_log)[:expected]  # a prefix, byte for byte
    with open(fixed, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        assert reader.get_summary().statistics.message_count == expected
        assert "run_config" in {m.name for m in reader.iter_metadata()}
    if stats["messages"]:
        assert stats["end_s"] == max(t for _, t, _ in got) / 1e9
    # the streaming ground-side reader reads the broken file just as far
    assert len(sample_records(read_log(str(broken)))) == len(sample_records(read_log(fixed)))


def test_recovering_a_complete_log_keeps_everything(full_log, tmp_path):
    stats = recover_log(full_log, str(tmp_path / "copy.mcap"))
    assert stats["complete"] and stats["messages"] == len(_messages(full_log))
    assert set(stats["metadata"]) == {"run_config", "summary"} and stats["attachments"] == ["summary.json"]


CHILD = r"""
import sys, time
from sitl.recorder import McapRecorder
from sitl.log_tools import synthetic_samples
paced = sys.argv[2] == "paced"
rec = McapRecorder(sys.argv[1], {"mission": "kill-test"}, (-2.2, -80.9, 10.0), 0, writer=sys.argv[3])
t0 = time.monotonic()
print("start", t0, flush=True)
for i, s in enumerate(synthetic_samples(100000.0)):
    if paced:
        delay = t0 + s.t_s - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    rec.on_sample(s)
    if i % 20 == 0:
        print("at", s.t_s, time.monotonic(), flush=True)
"""


@pytest.fixture
def child_proc():
    procs: list[subprocess.Popen] = []

    def start(*args: str) -> subprocess.Popen:
        p = subprocess.Popen([sys.executable, "-c", CHILD, *args], cwd=REPO, stdout=subprocess.PIPE, text=True,
                             env={**os.environ, "PYTHONPATH": REPO}, start_new_session=True)
        procs.append(p)
        return p

    yield start
    for p in procs:
        try:
            os.killpg(p.pid, signal.SIGKILL)  # the child and its log writer, if still there
        except ProcessLookupError:
            pass
        p.wait(timeout=10)
        if p.stdout:
            p.stdout.close()


def _wait_complete(path: str, timeout_s: float = 20.0):
    deadline = time.monotonic() + timeout_s
    while True:
        log = read_log(path, topics={"/truth/state"})
        if log.complete or time.monotonic() > deadline:
            return log
        time.sleep(0.1)


@pytest.mark.slow
@pytest.mark.parametrize("pace,writer,target", [("paced", "process", "process"), ("fast", "process", "group"),
                                                ("paced", "direct", "process"), ("fast", "direct", "process")])
def test_sigkilled_writer_leaves_a_readable_log(child_proc, tmp_path, pace, writer, target):
    """SIGKILL of the flight process (and, for "group", of its log writer too): the log keeps everything
    written up to one second (wall) before the kill; a writer process that survives finishes the file."""
    path = str(tmp_path / "killed.mcap")
    proc = child_proc(path, pace, writer)
    line = proc.stdout.readline()
    assert line.startswith("start"), line
    first = proc.stdout.readline()  # the first sample is written (on a loaded machine this may take a while)
    assert first.startswith("at"), first
    time.sleep(1.8)
    kill_mono = time.monotonic()
    if target == "group":
        os.killpg(proc.pid, signal.SIGKILL)
    else:
        proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    # the kill may cut the child's last progress line short: only whole "at SIM MONO" lines count
    fields = (ln.split() for ln in [first, *proc.stdout] if ln.startswith("at"))
    progress = [(float(f[1]), float(f[2])) for f in fields if len(f) == 3]
    # sim time the child had written one second (wall) before it was killed
    written_1s_before = max(t for t, mono in progress if mono <= kill_mono - 1.0)

    if writer == "process" and target == "process":
        log = _wait_complete(path)  # the orphaned writer finishes the file on its own
        assert log.complete
        assert "log_incomplete" in log.metadata["summary"]
    else:
        time.sleep(0.2)
        log = read_log(path, topics={"/truth/state"})  # streaming read of the file as the kill left it
        assert not log.complete
    states = log.messages("/truth/state")
    assert states and states[-1].data["t_s"] >= written_1s_before
    stats = recover_log(path, str(tmp_path / "fixed.mcap"))
    assert stats["end_s"] >= written_1s_before
    assert stats["topics"]["/truth/state"] == len(states)


def _cli(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="sitl")
    add_log_subparser(parser.add_subparsers(dest="command"))
    return parser.parse_args(argv)


def test_cli_recover_and_info(full_log, tmp_path, capsys):
    broken = tmp_path / "b.mcap"
    broken.write_bytes(open(full_log, "rb").read()[: os.path.getsize(full_log) // 2])
    args = _cli(["log", "recover", str(broken), str(tmp_path / "f.mcap")])
    assert args.func(args) == 0
    assert "recovered" in capsys.readouterr().out
    assert run_log_command(_cli(["log", "info", str(tmp_path / "f.mcap")])) == 0
    assert "/truth/pose [foxglove.PoseInFrame]" in capsys.readouterr().out


@pytest.mark.parametrize("content", [None, b"not an mcap file at all"])
def test_cli_recover_bad_input_is_one_line_and_non_zero(tmp_path, capsys, content):
    src = tmp_path / "missing.mcap"
    if content is not None:
        src.write_bytes(content)
    code = run_log_command(_cli(["log", "recover", str(src), str(tmp_path / "out.mcap")]))
    err = capsys.readouterr().err
    assert code != 0
    assert len(err.strip().splitlines()) == 1 and "missing.mcap" in err
    assert not (tmp_path / "out.mcap").exists()
