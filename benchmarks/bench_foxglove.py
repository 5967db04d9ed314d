"""Flight-loop cost of `--foxglove` (the live Foxglove WebSocket server), side by side in one run.

A headless PID flight of the paper's Table I mission (sitl.sim, the one flight loop), interleaved rounds of:
no log; `--foxglove` and no client; `--foxglove` with one client subscribed to every channel (a
websockets client in its own process, as the Foxglove app would be, counting messages); and the same three
with `--log`.
Wall time includes closing the writer (a writer still draining counts against the flight). Best of --repeat.
Budget (issue 14): <= 10 % with one client; nothing measurable without a client.

Usage: .venv/bin/python benchmarks/bench_foxglove.py [--repeat K]   (--client URL: the client process)
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import socket
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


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
            ws = await websockets.connect(url, subprotocols=["foxglove.sdk.v1"], max_size=None, ping_interval=None)
            break
        except OSError:
            if time.monotonic() > end:
                return
            await asyncio.sleep(0.05)
    loop = asyncio.get_running_loop()
    stop = loop.run_in_executor(None, sys.stdin.read)
    count = sub_id = 0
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
                    sub_id += 1
                    subs.append({"id": sub_id, "channelId": ch["id"]})
                await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                if sub_id >= 10:
                    print("subscribed", flush=True)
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
        out, _ = self.proc.communicate("", timeout=30)
        return int(out.split()[-1]) if out.split() else 0


def flight_once(log: bool, fox: str | None, tmp: str) -> tuple[float, int]:
    """(wall s of the flight including the writer's close, messages the client received)."""
    from autopilot.mission.qgc import load_mission
    from sitl.recorder import McapRecorder
    from sitl.sim import SampleCollector, SimConfig, Simulation, fly_headless

    plan = os.path.join(ROOT, "missions", "paper_table1.plan")
    sim = Simulation(SimConfig(mission=load_mission(plan), controller="pid", params={"CTRL_TYPE": 0},
                               mission_name="paper_table1.plan"))
    sim.sinks.append(SampleCollector())
    rec = client = None
    if log or fox:
        rec = McapRecorder(os.path.join(tmp, "f.mcap") if log else None, {"mission": "bench"}, sim.home)
        sim.sinks.append(rec)
    if fox:
        port = _free_port()
        rec.start_live("127.0.0.1", port)
        if fox == "client":
            client = Client(f"ws://127.0.0.1:{port}")
            client.wait_subscribed()
    wall = fly_headless(sim)
    t0 = time.perf_counter()
    if rec is not None:
        rec.close()
    wall += time.perf_counter() - t0
    n = 0
    if client is not None:
        time.sleep(0.2)
        n = client.stop()
    return wall, n


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--client", metavar="URL", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.client:
        asyncio.run(_client(args.client))
        return 0
    variants = [(False, None), (False, "no-client"), (False, "client"), (True, None), (True, "no-client"),
                (True, "client")]
    best: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeat):
            for v in variants:
                wall, n = flight_once(v[0], v[1], tmp)
                w0, n0 = best.get(v, (float("inf"), 0))
                best[v] = (min(w0, wall), max(n0, n))
    print(f"headless flight (PID, paper Table I), best of {args.repeat} interleaved rounds, {os.cpu_count()} CPUs:")
    for log in (False, True):
        base = best[(log, None)][0]
        for fox in (None, "no-client", "client"):
            wall, n = best[(log, fox)]
            name = ("--log " if log else "") + ("" if fox is None else f"--foxglove ({fox.replace('-', ' ')})")
            extra = f", client got {n} messages" if fox == "client" else ""
            print(f"  {name or 'nothing':<36} wall {wall:6.3f} s  x{wall / base:5.3f}{extra}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
