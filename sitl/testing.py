"""Scripted test flights: start the MAVLink vehicle (`sitl run`) for a test, hand out its URLs, stop it after.

    from sitl.testing import vehicle

    with vehicle(plan="missions/ecuador_salinas_open.plan", speed=10) as v:
        ...  # MAVSDK: connect to v.mavsdk_url; pymavlink: mavutil.mavlink_connection(v.pymavlink_url)

The vehicle gets two MAVLink links to free loopback UDP ports (`--mavlink udpout:127.0.0.1:PORT` twice): one
for a MAVSDK client (`.mavsdk_url`, `udpin://127.0.0.1:PORT`) and one for a pymavlink client
(`.pymavlink_url`, `udpin:127.0.0.1:PORT`), because only one client can listen on a port. The ports are
picked below the kernel's ephemeral range, so no process's unbound socket (the vehicle's own udpout sockets,
a MAVSDK, another test's vehicle) can be given one of them by the kernel, and they stay bound by this module
until the vehicle's first HEARTBEAT (MAVLink 2, sysid 1, compid 1) has arrived on both; they are closed again
just before the context is entered, for your clients to bind. On exit the vehicle gets SIGINT (it finishes
its log), then SIGTERM and SIGKILL if it does not stop in time.

A bad radio between your code and the vehicle: `link_faults={"loss": 0.1, "latency_ms": 80, "jitter_ms": 30,
"duplicate": 0.02, "reorder": 0.02, "bandwidth_bps": 57600, "outage_s": 3, "outage_every_s": 60,
"radio": True}` with `link_seed=N` (the `sitl run --link-*` options; a value may be "in=0.1,out=0.2" for one
direction each), on both links or, with `link_faults_on="mavsdk"` / `"pymavlink"`, on one.

Standard library only, so it costs nothing to import (the pytest plugin loads it in every test run).
"""

from __future__ import annotations

import contextlib
import json
import os
import random
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

MAVLINK2_MAGIC = 0xFD
HEARTBEAT_ID = 0


class VehicleStartError(RuntimeError):
    """`sitl run` exited or stayed silent during start-up; the message ends with its last output lines."""


@dataclass
class SitlVehicle:
    """A running `sitl run` process and where to reach it."""

    process: subprocess.Popen
    mavsdk_port: int
    pymavlink_port: int
    log_path: Path | None
    output_path: Path
    command: list[str] = field(default_factory=list)

    @property
    def mavsdk_url(self) -> str:
        return f"udpin://127.0.0.1:{self.mavsdk_port}"

    @property
    def pymavlink_url(self) -> str:
        return f"udpin:127.0.0.1:{self.pymavlink_port}"

    @property
    def pid(self) -> int:
        return self.process.pid

    def output(self) -> str:
        """Everything the vehicle printed so far (stdout and stderr together)."""
        try:
            return self.output_path.read_text(encoding="utf-8", errors="replace")
        except OSError:
            return ""

    def alive(self) -> bool:
        return self.process.poll() is None

    def stop(self, timeout_s: float = 15.0) -> int:
        """SIGINT and wait (the log is finished), then SIGTERM, then SIGKILL. Returns the exit code."""
        return _stop(self.process, timeout_s)


def _port_range() -> tuple[int, int]:
    """Ports to pick from: below Linux's ephemeral range (ip_local_port_range), where the kernel never puts an
    unbound socket; the ephemeral range itself where that cannot be read."""
    try:
        low = int(Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return 0, 0
    return (max(1024, low - 12000), low - 1) if low > 3072 else (0, 0)


def reserve_udp_ports(n: int) -> list[socket.socket]:
    """n loopback UDP sockets bound to distinct free ports (see _port_range), held until closed."""
    lo, hi = _port_range()
    rng = random.Random()
    socks: list[socket.socket] = []
    try:
        tries = 0
        while len(socks) < n:
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            tries += 1
            try:
                s.bind(("127.0.0.1", rng.randint(lo, hi) if hi and tries < 200 else 0))
            except OSError:
                s.close()  # taken: another one
                continue
            socks.append(s)
        return socks
    except BaseException:
        for s in socks:
            s.close()
        raise


def free_udp_ports(n: int) -> list[int]:
    """n distinct loopback UDP ports that were free a moment ago (below the ephemeral range where possible)."""
    socks = reserve_udp_ports(n)
    try:
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def is_heartbeat(datagram: bytes, sysid: int = 1, compid: int = 1) -> bool:
    """Whether a UDP datagram holds a MAVLink 2 HEARTBEAT from sysid/compid (frames are scanned in order)."""
    i = 0
    while i + 10 <= len(datagram):
        if datagram[i] != MAVLINK2_MAGIC:
            i += 1
            continue
        length, incompat = datagram[i + 1], datagram[i + 2]
        msgid = datagram[i + 7] | datagram[i + 8] << 8 | datagram[i + 9] << 16
        if msgid == HEARTBEAT_ID and datagram[i + 5] == sysid and datagram[i + 6] == compid:
            return True
        i += 10 + length + 2 + (13 if incompat & 1 else 0)
    return False


def _wait_heartbeats(socks: Sequence[socket.socket], proc: subprocess.Popen, timeout_s: float) -> str | None:
    """Read the bound sockets until each has had a vehicle HEARTBEAT; None when they have, else what was seen
    (for the start-up error: whether the vehicle sent anything at all, on which port)."""
    t0 = time.monotonic()
    seen = {s.getsockname()[1]: [0, 0.0] for s in socks}  # port -> datagrams, time of its first heartbeat
    for s in socks:
        s.settimeout(0.1)
    while time.monotonic() - t0 < timeout_s:
        if proc.poll() is not None:
            break
        for s in socks:
            port = s.getsockname()[1]
            try:
                data, _ = s.recvfrom(65535)
            except TimeoutError:
                continue
            except OSError:
                time.sleep(0.05)
                continue
            seen[port][0] += 1
            if not seen[port][1] and is_heartbeat(data):
                seen[port][1] = time.monotonic() - t0
        if all(v[1] for v in seen.values()):
            return None
    return "; ".join(f"port {p}: {n} datagrams, " + (f"first heartbeat after {t:.1f} s" if t else "no heartbeat")
                     for p, (n, t) in seen.items()) + f"; waited {time.monotonic() - t0:.1f} s"


def _stop(proc: subprocess.Popen, timeout_s: float) -> int:
    for sig, wait_s in ((signal.SIGINT, timeout_s), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
        if proc.poll() is not None:
            break
        with contextlib.suppress(ProcessLookupError):
            proc.send_signal(sig)
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(wait_s)
    return proc.poll() if proc.poll() is not None else -9


def stop_process_group(proc: subprocess.Popen, timeout_s: float = 20.0) -> None:
    """SIGTERM the whole process group of `proc` (started with start_new_session=True), SIGKILL it if `proc` has
    not exited after timeout_s; waits for it either way (at most timeout_s after the SIGKILL)."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        if proc.poll() is not None:
            return
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, sig)
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=timeout_s)


@contextlib.contextmanager
def dask_cluster(work: Path, workers: int = 2) -> Iterator[str]:
    """An existing Dask cluster for `sitl campaign --scheduler`: `dask scheduler` and `dask worker` (`workers`
    processes, 1 thread each) as processes of their own, on loopback, run in `work` (a folder apart: the
    campaign must not rely on their cwd). Yields the scheduler's address once every worker has joined; stops
    them all on exit. RuntimeError if the scheduler does not start within 60 s."""
    sched_file = work / "scheduler.json"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "start_new_session": True, "cwd": work}
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                               "--port", "0", "--no-dashboard", "--dashboard-address", "127.0.0.1:0",
                               "--scheduler-file", str(sched_file)], **quiet)]
    try:
        deadline, address = time.monotonic() + 60, None
        while address is None and time.monotonic() < deadline and procs[0].poll() is None:
            try:  # the scheduler writes its file in more than one step: wait until it parses
                address = json.loads(sched_file.read_text())["address"]
            except (OSError, ValueError, KeyError):
                time.sleep(0.05)
        if address is None:
            raise RuntimeError("the dask scheduler did not start")
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nworkers",
                                       str(workers), "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard",
                                       "--local-directory", str(work)], **quiet))
        from dask.distributed import Client

        with Client(address, timeout="30s") as c:
            c.wait_for_workers(workers, timeout=90)
        yield address
    finally:
        for p in reversed(procs):
            stop_process_group(p)


def _tail(path: Path, lines: int = 15) -> str:
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError:
        return ""
    return "\n".join(text.strip().splitlines()[-lines:])


def link_fault_args(link_faults: dict | None, link_seed: int | None, ports: Sequence[int] = ()) -> list[str]:
    """`sitl run --link-*` arguments for a faults dict (keys: the option names without `--link-`, with `_`)."""
    args: list[str] = []
    scope = "" if not ports else None
    for key, value in (link_faults or {}).items():
        flag = "--link-" + str(key).replace("_", "-")
        targets = [""] if scope == "" else [f"{p}:" for p in ports]
        if key == "radio":
            if value:
                args += [flag] if scope == "" else [a for p in ports for a in (flag, str(p))]
            continue
        if key == "seed":
            args += ["--link-seed", str(int(value))]
            continue
        for t in targets:
            args += [flag, f"{t}{value}"]
    if link_seed is not None:
        args += ["--link-seed", str(int(link_seed))]
    return args


def sitl_run_command(plan: str | os.PathLike | None, wind: str, speed: float, controller: str | None, seed: int,
                     home: tuple[float, float, float] | str | None, log_path: str | os.PathLike | None,
                     links: Sequence[str], extra_args: Sequence[str] = (), core: str | None = None) -> list[str]:
    """The `sitl run` command line (run with this interpreter, so the test's venv is the vehicle's)."""
    cmd = [sys.executable, "-m", "sitl.cli", "run", "--wind", str(wind), "--speed", f"{speed:g}",
           "--seed", str(int(seed))]
    for url in links:
        cmd += ["--mavlink", url]
    if plan is not None:
        cmd += ["--mission", os.fspath(plan)]
    if controller is not None:
        cmd += ["--controller", controller]
    if home is not None:
        text = home if isinstance(home, str) else ",".join(f"{float(v)!r}" for v in home)
        cmd.append(f"--home={text}")  # '=' form: argparse would take '-2.2,...' for an option
    if log_path is not None:
        cmd += ["--log", os.fspath(log_path)]
    if core is not None:
        cmd += ["--core", core]
    return cmd + [str(a) for a in extra_args]


@contextlib.contextmanager
def vehicle(plan: str | os.PathLike | None = None, wind: str = "none", speed: float = 10, controller: str | None = None,
            seed: int = 0, home: tuple[float, float, float] | str | None = None,
            log_path: str | os.PathLike | None = None, extra_args: Sequence[str] = (),
            startup_timeout_s: float = 30, stop_timeout_s: float = 15, cwd: str | os.PathLike | None = None,
            link_faults: dict | None = None, link_seed: int | None = None, link_faults_on: str = "both",
            core: str | None = None) -> Iterator[SitlVehicle]:
    """Run `sitl run` for the duration of a `with` block (see the module docstring).

    plan: QGC plan loaded at start (also sets home, unless `home` is given); wind: scenario name or .toml;
    speed: wall-clock factor (10 = ten times real time); controller: "pid" | "pid-mpc" (None: the vehicle's
    default); home: (lat, lon, alt AMSL) or "LAT,LON,ALT"; log_path: MCAP log to write; extra_args: more
    `sitl run` arguments (log_path None: the log goes to a temporary file, deleted on exit, unless the
    environment has SITL_KEEP_OUTPUT set); link_faults / link_seed / link_faults_on: a bad radio (see the
    module docstring); core: "numba" | "python" (None: the vehicle's default, numba: a process that only
    answers protocol questions starts about 0.5 CPU-s cheaper on "python"). Raises VehicleStartError (with
    the vehicle's last output) if no heartbeat arrives within startup_timeout_s.
    """
    tmp_log_dir = None
    if log_path is None:  # the vehicle always logs: keep its log out of the caller's folder, and delete it after
        tmp_log_dir = tempfile.mkdtemp(prefix="sitl-run-log-")
        log_path = Path(tmp_log_dir) / "flight.mcap"
    held = reserve_udp_ports(2)  # bound until the vehicle's heartbeats arrive on them
    mavsdk_port, pymavlink_port = (h.getsockname()[1] for h in held)
    links = [f"udpout:127.0.0.1:{mavsdk_port}", f"udpout:127.0.0.1:{pymavlink_port}"]
    on = {"both": (), "mavsdk": (mavsdk_port,), "pymavlink": (pymavlink_port,)}.get(link_faults_on)
    if on is None:
        raise ValueError(f"link_faults_on={link_faults_on!r}: expected 'both', 'mavsdk' or 'pymavlink'")
    faults = link_fault_args(link_faults, link_seed, on)
    cmd = sitl_run_command(plan, wind, speed, controller, seed, home, log_path, links, [*faults, *extra_args],
                           core)
    if log_path is not None:
        Path(log_path).parent.mkdir(parents=True, exist_ok=True)
    out_fd, out_name = tempfile.mkstemp(prefix="sitl-run-", suffix=".out")
    out_path = Path(out_name)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    try:
        with os.fdopen(out_fd, "wb") as out:
            proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT, env=env,
                                    cwd=cwd, start_new_session=True)
    except BaseException:
        for h in held:
            h.close()
        raise
    v = SitlVehicle(proc, mavsdk_port, pymavlink_port, Path(log_path) if log_path is not None else None,
                    out_path, cmd)
    try:
        try:
            missing = _wait_heartbeats(held, proc, startup_timeout_s)
        finally:
            for h in held:
                h.close()
        if missing is not None:
            code = proc.poll()
            what = f"exited with code {code}" if code is not None else \
                f"sent no heartbeat on both links within {startup_timeout_s:g} s"
            raise VehicleStartError(f"sitl run {what} ({missing}): {' '.join(cmd)}\n{_tail(out_path, 40)}")
        yield v
    finally:
        _stop(proc, stop_timeout_s)
        if os.environ.get("SITL_KEEP_OUTPUT") is None:
            with contextlib.suppress(OSError):
                out_path.unlink()
            if tmp_log_dir is not None:
                shutil.rmtree(tmp_log_dir, ignore_errors=True)
