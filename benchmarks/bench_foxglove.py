"""Flight-loop cost of `--foxglove` (the live Foxglove WebSocket server), side by side in one run.

A headless PID flight of the paper's Table I mission (sitl.sim, the one flight loop), interleaved rounds of:
no log; `--foxglove` and no client; `--foxglove` with one client subscribed to every channel (a
websockets client in a thread of this process, decoding nothing); and the same three with `--log`.
Wall time includes closing the writer (a writer still draining counts against the flight). Best of --repeat.
Budget (issue 14): <= 10 % with one client; nothing measurable without a client.

Usage: .venv/bin/python benchmarks/bench_foxglove.py [--repeat K]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import socket
import sys
import tempfile
import threading
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Client(threading.Thread):
    """Subscribes to every advertised channel and counts the binary messages."""

    def __init__(self, url: str) -> None:
        super().__init__(daemon=True)
        self.url, self.count, self.subscribed = url, 0, threading.Event()
        self._halt = threading.Event()

    def run(self) -> None:
        asyncio.run(self._main())

    async def _main(self) -> None:
        import websockets

        end = time.monotonic() + 30
        while True:
            try:
                ws = await websockets.connect(self.url, subprotocols=["foxglove.sdk.v1"], max_size=None,
                                              ping_interval=None)
                break
            except OSError:
                if time.monotonic() > end:
                    return
                await asyncio.sleep(0.05)
        sub_id = 0
        async with ws:
            while not self._halt.is_set():
                try:
                    msg = await asyncio.wait_for(ws.recv(), 0.2)
                except (asyncio.TimeoutError, TimeoutError):
                    continue
                except Exception:
                    return
                if isinstance(msg, bytes):
                    self.count += 1
                    continue
                doc = json.loads(msg)
                if doc.get("op") == "advertise":
                    subs = []
                    for ch in doc["channels"]:
                        sub_id += 1
                        subs.append({"id": sub_id, "channelId": ch["id"]})
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                    if sub_id >= 10:
                        self.subscribed.set()

    def stop(self) -> None:
        self._halt.set()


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
            client.start()
            client.subscribed.wait(30)
    wall = fly_headless(sim)
    t0 = time.perf_counter()
    if rec is not None:
        rec.close()
    wall += time.perf_counter() - t0
    n = 0
    if client is not None:
        time.sleep(0.2)
        client.stop()
        client.join(5)
        n = client.count
    return wall, n


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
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
