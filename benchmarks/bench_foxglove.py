"""Flight-loop cost of `--foxglove` (the live Foxglove WebSocket server), side by side in one run.

Budget (issue 14): with one client the flight loop does at most 10 % more work; without a client nothing
measurable. Start-up (writer process, server) is once per run and reported apart from the loop.

Headless (`sitl fly --controller pid`, sitl.sim.fly_headless, the one flight loop, realistic sensors and,
when logging or serving, the log's MAVLink telemetry, as the CLI): the paper's Table I mission (its first
--sim-s seconds, or all 51 s), interleaved rounds of six variants: nothing; `--foxglove` without a client;
with one client subscribed to every channel (a websockets client in its own process, as the Foxglove app
would be); and the same three with `--log`. Per variant:
- start-up: recorder, writer process, server listening (and the client subscribed), until the flight starts;
- loop CPU: CPU time of the flight loop's thread per simulated second (the loop's own work, the budget);
- in log: of that, the CPU inside the recorder and the log's telemetry (direct, less noisy than a difference);
- loop wall: wall time per simulated second (on a busy 2-core machine also other processes' doing);
- close: finishing the log (a writer still behind the flight finishes here).
The flight waits for its writer before it starts (start-up), so the loop figures are the steady state.

Linked (`sitl run --speed S`, paced by the wall clock): the vehicle process flies the same mission (armed
and started over pymavlink); after take-off, a window of W wall seconds: CPU of the vehicle process (its
writer process apart) per simulated second, and the held speed. Variants: no `--foxglove`, `--foxglove`
without a client, with one client. (`sitl run` always logs.)

Median and spread (min-max) over --repeat rounds.

Usage: .venv/bin/python benchmarks/bench_foxglove.py [--repeat K] [--sim-s S] [--linked-repeat K] [--speed S]
       [--window W]      (defaults, for `make bench`: 3 rounds of 20 s sim headless, 3 linked rounds at --speed 3)
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import platform
import socket
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from proc_cpu import children, cpu_s  # noqa: E402 (benchmarks/proc_cpu.py)

PLAN = os.path.join(ROOT, "missions", "paper_table1.plan")
HEADLESS = [(False, None), (False, "no client"), (False, "one client"),
            (True, None), (True, "no client"), (True, "one client")]
LINKED = [None, "no client", "one client"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def _client(url: str) -> None:
    """Subscribe to every advertised channel; print "subscribed" once, the message count on stdin's end."""
    import websockets

    end = time.monotonic() + 30
    while True:
        try:
            ws = await websockets.connect(url, subprotocols=["foxglove.sdk.v1"], max_size=None, ping_interval=None,
                                          close_timeout=1.0)  # (not 10 s behind the queued data)
            break
        except OSError:
            if time.monotonic() > end:
                return
            await asyncio.sleep(0.05)
    loop = asyncio.get_running_loop()
    stop = loop.run_in_executor(None, sys.stdin.read)
    count = sub_id = 0
    subscribed: set[int] = set()
    try:
        async with ws:
            while not stop.done():
                try:
                    msg = await asyncio.wait_for(ws.recv(), 0.2)
                except (asyncio.TimeoutError, TimeoutError):
                    continue
                if isinstance(msg, bytes):
                    count += 1
                    continue
                doc = json.loads(msg)
                if doc.get("op") == "advertise":
                    subs = []
                    for ch in doc["channels"]:
                        if ch["id"] not in subscribed:
                            sub_id += 1
                            subscribed.add(ch["id"])
                            subs.append({"id": sub_id, "channelId": ch["id"]})
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                    if sub_id >= 10 and len(subscribed) == len(subs):
                        print("subscribed", flush=True)
    except Exception:  # noqa: BLE001 - the server went away first: still report the count
        pass
    print(count, flush=True)


class Client:
    """The client process."""

    def __init__(self, url: str) -> None:
        self.proc = subprocess.Popen([sys.executable, os.path.abspath(__file__), "--client", url],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)

    def wait_subscribed(self) -> None:
        line = self.proc.stdout.readline()
        if "subscribed" not in line:
            raise RuntimeError(f"the client did not subscribe: {line!r}")

    def stop(self) -> int:
        try:
            out, _ = self.proc.communicate("", timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, _ = self.proc.communicate()
        words = out.split()
        return int(words[-1]) if words and words[-1].isdigit() else 0


def _wait(cond, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > end:
            return False
        time.sleep(0.01)
    return True


# --------------------------------------------------------------------------------------------- headless
class Timed:
    """A sink forwarding to the recorder (None: to nothing) that adds up the flight thread's CPU time in it."""

    def __init__(self, rec) -> None:
        self.rec, self.cpu_s = rec, 0.0

    def on_sample(self, s) -> None:
        t0 = time.thread_time()
        if self.rec is not None:
            self.rec.on_sample(s)
        self.cpu_s += time.thread_time() - t0

    def on_event(self, t_s: float, level: str, text: str) -> None:
        if self.rec is not None:
            self.rec.on_event(t_s, level, text)

    def timed(self, fn):
        def call() -> None:
            t0 = time.thread_time()
            fn()
            self.cpu_s += time.thread_time() - t0
        return call


def headless_once(log: bool, fox: str | None, tmp: str, sim_s: float = 0.0) -> dict:
    """One `sitl fly` flight as the CLI flies it (a recorder and the log's MAVLink telemetry when logging or
    serving), with the flight waiting for its writer (start-up) before it starts. ``sim_s``: only the first
    that many seconds of sim time (0: the whole mission)."""
    from autopilot.mission.qgc import load_mission
    from sitl.headless_mavlink import HeadlessTelemetry
    from sitl.recorder import McapRecorder
    from sitl.sim import SampleCollector, SimConfig, Simulation, fly_headless

    sim = Simulation(SimConfig(mission=load_mission(PLAN), controller="pid", params={"CTRL_TYPE": 0},
                               mission_name="paper_table1.plan", sensors="realistic"))  # as `sitl fly` does
    sim.sinks.append(SampleCollector())
    rec = client = on_chunk = None
    t0 = time.perf_counter()
    if log or fox:
        rec = McapRecorder(os.path.join(tmp, "f.mcap") if log else None, {"mission": "bench"}, sim.home)
        if fox:
            port = _free_port()
            rec.start_live("127.0.0.1", port)
            if fox == "one client":
                client = Client(f"ws://127.0.0.1:{port}")
                client.wait_subscribed()
                if not _wait(lambda: rec.wants_data, 10):
                    raise RuntimeError("the client's subscription did not reach the flight process")
        if not rec.wait_ready(30):
            raise RuntimeError("the log writer did not start")
    timed = Timed(rec)
    sim.sinks.append(timed)
    if rec is not None:
        on_chunk = timed.timed(HeadlessTelemetry(sim, rec).tick)
    start = time.perf_counter() - t0
    c0, w0 = time.thread_time(), time.perf_counter()
    fly_headless(sim, max_sim_s=sim_s or None, on_chunk=on_chunk)
    cpu, wall = time.thread_time() - c0, time.perf_counter() - w0
    t1 = time.perf_counter()
    if rec is not None:
        rec.close()
    close = time.perf_counter() - t1
    n = 0
    if client is not None:
        time.sleep(0.2)
        n = client.stop()
    return {"start": start, "cpu": cpu / sim.t_s, "wall": wall / sim.t_s, "close": close, "msgs": n,
            "sim_s": sim.t_s, "in_rec": timed.cpu_s / sim.t_s}


# ----------------------------------------------------------------------------------------------- linked
def linked_once(fox: str | None, speed: float, window_s: float) -> dict:
    from pymavlink import mavutil

    from sitl.testing import vehicle

    port = _free_port()
    extra = ["--foxglove", f"127.0.0.1:{port}", "--quiet"] if fox else ["--quiet"]
    t0 = time.perf_counter()
    with vehicle(plan=PLAN, speed=speed, controller="pid", extra_args=extra, startup_timeout_s=60) as v:
        client = None
        if fox == "one client":
            client = Client(f"ws://127.0.0.1:{port}")
            client.wait_subscribed()
        start = time.perf_counter() - t0
        mav = mavutil.mavlink_connection(v.pymavlink_url, source_system=255, source_component=190)
        M = mavutil.mavlink
        sim_ms = [0]
        armed = [False]

        def pump(until: float) -> None:
            while time.monotonic() < until:
                m = mav.recv_match(blocking=True, timeout=0.05)
                if m is None:
                    continue
                if hasattr(m, "time_boot_ms"):
                    sim_ms[0] = max(sim_ms[0], m.time_boot_ms)
                if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1:
                    armed[0] = bool(m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)

        end = time.monotonic() + 60
        while not armed[0]:
            if time.monotonic() > end:
                raise RuntimeError("the vehicle did not arm")
            mav.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            mav.mav.command_long_send(1, 1, M.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0)
            mav.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
            pump(time.monotonic() + 0.5)
        pump(time.monotonic() + 0.5)  # take-off under way
        writer = children(v.pid)
        c0, s0, w0 = cpu_s(v.pid), sim_ms[0], time.monotonic()
        wc0 = sum(cpu_s(p) for p in writer)
        pump(w0 + window_s)
        c1, s1, w1 = cpu_s(v.pid), sim_ms[0], time.monotonic()
        wc1 = sum(cpu_s(p) for p in writer)
        mav.close()
        sim_s = (s1 - s0) / 1000
        n = client.stop() if client is not None else 0
    return {"start": start, "cpu": (c1 - c0) / sim_s, "held": sim_s / (w1 - w0), "writer_cpu": (wc1 - wc0) / sim_s,
            "msgs": n}


# ------------------------------------------------------------------------------------------------ report
def _stat(values: list[float], fmt: str) -> str:
    return f"{fmt.format(statistics.median(values))} [{fmt.format(min(values))}-{fmt.format(max(values))}]"


def _ratio(values: list[float], base: list[float]) -> str:
    """Median of the per-round ratios [min-max]: the rounds are interleaved, so each round's pair shares load."""
    r = [a / b for a, b in zip(values, base, strict=True)]
    return f"x{statistics.median(r):.3f} [{min(r):.2f}-{max(r):.2f}]"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="headless rounds (default 3)")
    ap.add_argument("--sim-s", type=float, default=20.0,
                    help="headless: fly the first S s of sim time of the mission (default 20; 0: all of it)")
    ap.add_argument("--linked-repeat", type=int, default=3, help="linked rounds (default 3; 0: none)")
    ap.add_argument("--speed", type=float, default=3.0, help="linked --speed (default 3)")
    ap.add_argument("--window", type=float, default=5.0, help="linked measurement window, wall s (default 5)")
    ap.add_argument("--client", metavar="URL", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.client:
        asyncio.run(_client(args.client))
        return 0
    print(f"machine: {platform.machine()}, {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} at start; "
          f"{time.strftime('%Y-%m-%d %H:%M')}", flush=True)
    runs: dict = {v: [] for v in HEADLESS}
    with tempfile.TemporaryDirectory() as tmp:
        headless_once(False, None, tmp, 2.0)  # warm-up (imports, numba caches)
        for _ in range(args.repeat):
            for v in HEADLESS:
                runs[v].append(headless_once(v[0], v[1], tmp, args.sim_s))
    print(f"headless `sitl fly` (PID, paper Table I, {runs[HEADLESS[0]][0]['sim_s']:.1f} s sim), {args.repeat} "
          "interleaved rounds, median [min-max]; ratios per round against the same round's base. 'in log' = the "
          "flight thread's CPU inside the recorder and the log's MAVLink telemetry, % of the base's loop CPU:")
    print(f"  {'variant':<28} {'start-up s':>18} {'loop CPU ms/sim s':>20} {'ratio':>19} {'in log %':>17} "
          f"{'loop wall ms/sim s':>21} {'ratio':>19} {'close s':>18}")
    for log in (False, True):
        base = runs[(log, None)]
        base_cpu = [x["cpu"] * 1e3 for x in base]
        for fox in (None, "no client", "one client"):
            r = runs[(log, fox)]
            name = ("--log " if log else "") + ("" if fox is None else f"--foxglove, {fox}")
            cpu, wall = [x["cpu"] * 1e3 for x in r], [x["wall"] * 1e3 for x in r]
            in_log = [100 * x["in_rec"] * 1e3 / b for x, b in zip(r, base_cpu, strict=True)]
            extra = f"  client got {statistics.median([x['msgs'] for x in r]):.0f} msgs" if fox == "one client" else ""
            print(f"  {name or 'nothing':<28} {_stat([x['start'] for x in r], '{:.3f}'):>18} "
                  f"{_stat(cpu, '{:.1f}'):>20} {_ratio(cpu, base_cpu):>19} {_stat(in_log, '{:.1f}'):>17} "
                  f"{_stat(wall, '{:.1f}'):>21} {_ratio(wall, [x['wall'] * 1e3 for x in base]):>19} "
                  f"{_stat([x['close'] for x in r], '{:.3f}'):>18}{extra}", flush=True)
    if args.linked_repeat <= 0:
        return 0
    lruns: dict = {v: [] for v in LINKED}
    for _ in range(args.linked_repeat):
        for v in LINKED:
            lruns[v].append(linked_once(v, args.speed, args.window))
    print(f"linked `sitl run --speed {args.speed:g}` (PID, paper Table I, window {args.window:g} s wall after "
          f"take-off), {args.linked_repeat} interleaved rounds, median [min-max]:")
    print(f"  {'variant':<28} {'start-up s':>18} {'vehicle CPU ms/sim s':>24} {'ratio':>20} {'held speed':>20} "
          f"{'writer CPU ms/sim s':>22}")
    base = [x["cpu"] * 1e3 for x in lruns[None]]
    for fox in LINKED:
        r = lruns[fox]
        cpu = [x["cpu"] * 1e3 for x in r]
        extra = f"  client got {statistics.median([x['msgs'] for x in r]):.0f} msgs" if fox == "one client" else ""
        name = "--foxglove, " + fox if fox else "no --foxglove"
        print(f"  {name:<28} {_stat([x['start'] for x in r], '{:.2f}'):>18} "
              f"{_stat(cpu, '{:.1f}'):>24} {_ratio(cpu, base):>20} {_stat([x['held'] for x in r], '{:.2f}'):>20} "
              f"{_stat([x['writer_cpu'] * 1e3 for x in r], '{:.1f}'):>22}{extra}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
