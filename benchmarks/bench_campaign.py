"""Campaign throughput side by side in one run: simulated seconds per wall second of `sitl campaign` at 1 and
2 workers over batch sizes, pid and pid-mpc, Table III wind, the paper plan; the engine's per-task overhead
(empty batches through the same engine) and one process flying the same seeds with no engine (the ceiling
per core). docs/scaling.md quotes a run.

    python benchmarks/bench_campaign.py [--runs N] [--batches 1,4,16] [--controllers pid:numba,pid-mpc]

A controller may carry the workers' dynamics core (`pid:python`: the readable reference loop; `pid:numba` or
`pid-mpc` alone: the compiled flight core, sitl/dynamics/flight_kernel.py, the default unless SITL_CORE says
otherwise).

Each campaign is a whole `sitl campaign` process (start-up, LocalCluster, workers' imports included), as a
user runs it. Only ratios inside one run mean anything on a shared machine: the load average is printed.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from sitl.dynamics.compile_state import default_core

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "missions" / "paper_table1.plan"


def campaign(controller: str, runs: int, workers: int, batch: int, core: str | None) -> dict:
    with tempfile.TemporaryDirectory() as d:
        cmd = [sys.executable, "-m", "sitl.cli", "campaign", str(PAPER), "--wind", "table3", "--controller",
               controller, "--runs", str(runs), "--workers", str(workers), "--batch-size", str(batch), "--out", d]
        if core:
            cmd += ["--core", core]
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, cwd=ROOT, capture_output=True)
        wall = time.perf_counter() - t0
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)  # the command and its (waited) worker processes
        cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
        data = json.loads((Path(d) / "campaign.json").read_text())
    sim = sum(r["sim_time_s"] for r in data["runs"])
    flights = sum(r["wall_time_s"] for r in data["runs"])
    return {"wall_s": wall, "sim_s": sim, "rate": sim / wall, "flight_wall_s": flights, "cpu_s": cpu,
            "landed": data["aggregate"]["landed"], "failed": data["aggregate"]["failed"]}


def one_process(controller: str, runs: int, core: str | None) -> float:
    """Sim s per wall s of the same seeds flown by fly_batch in one fresh process (no engine)."""
    code = ("import sys, time, json; from sitl.campaign_batch import FlightSpec, fly_batch; "
            f"s = FlightSpec(plan={str(PAPER)!r}, wind='table3', controller={controller!r}, core={core!r}); "
            "t = time.perf_counter(); "
            f"r = fly_batch(s, list(range(1, {runs} + 1))); "
            "w = time.perf_counter() - t; print(json.dumps(sum(x['metrics']['sim_time_s'] for x in r) / w))")
    out = subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT, capture_output=True, text=True)
    return float(out.stdout.strip().splitlines()[-1])


def task_overhead_ms(workers: int, tasks: int) -> float:
    """Wall ms per task of the engine for empty batches (as a campaign runs them: a spare batch waiting behind
    each worker thread's flying one, sitl/campaign.py SPARE_DEPTH)."""
    from sitl.campaign import _open_client, _run_batches
    from sitl.campaign_batch import FlightSpec, fly_batch

    client, cluster, slots = _open_client(workers, None)
    try:
        spec = FlightSpec(plan=str(PAPER))
        _run_batches(client, spec, [[] for _ in range(workers * 4)], fly_batch, lambda r: None, slots)  # warm
        t0 = time.perf_counter()
        _run_batches(client, spec, [[] for _ in range(tasks)], fly_batch, lambda r: None, slots)
        return (time.perf_counter() - t0) / tasks * 1e3 * workers  # per task per worker
    finally:
        client.close()
        cluster.close()


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=16)
    ap.add_argument("--batches", default="1,4,16")
    ap.add_argument("--controllers", default="pid:numba,pid-mpc")
    args = ap.parse_args()
    batches = [int(b) for b in args.batches.split(",")]
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, python {platform.python_version()}, "
          f"load average at start {os.getloadavg()[0]:.1f}")
    print(f"command: python benchmarks/bench_campaign.py --runs {args.runs} --batches {args.batches} "
          f"--controllers {args.controllers}")
    print(f"\nengine overhead per task (empty batches, 100 tasks): 1 worker {task_overhead_ms(1, 100):.2f} ms, "
          f"2 workers {task_overhead_ms(2, 100):.2f} ms per task per worker")
    print(f"\n| paper plan, Table III wind, {args.runs} flights | workers | batch size | tasks | wall s "
          "| sim s per wall s | CPU s (all processes) | sim s per CPU-s | landed |")
    print("|---|---|---|---|---|---|---|---|---|")
    for item in args.controllers.split(","):
        ctrl, _, core = item.partition(":")
        core = core or None
        name = f"{ctrl} (core {core or default_core()})"
        one_process(ctrl, 1, core)  # numba: compile or load its cache outside the timings
        base = one_process(ctrl, min(args.runs, 4), core)
        print(f"| {name}, one process, no engine (4 flights) | - | - | - | - | {base:.1f} | - | - | - |")
        walls: dict[int, list[tuple[int, float]]] = {1: [], 2: []}
        for b in batches:
            for workers in (1, 2):  # interleaved: a drift of the machine's load hits both worker counts alike
                r = campaign(ctrl, args.runs, workers, b, core)
                tasks = -(-args.runs // b)
                if tasks >= workers:
                    walls[workers].append((b, r["wall_s"]))
                print(f"| {name} | {workers} | {b} | {tasks} | {r['wall_s']:.1f} | {r['rate']:.1f} | "
                      f"{r['cpu_s']:.1f} | {r['sim_s'] / r['cpu_s']:.1f} | {r['landed']}/{args.runs} |", flush=True)
        for workers, fit in walls.items():
            if len(fit) >= 2:  # wall = c + (runs / batch) x (cost of a task) / workers
                k = np.polyfit([1.0 / x for x, _ in fit], [y for _, y in fit], 1)[0]
                print(f"fit {name}, {workers} worker(s): wall = c + k / batch, k = {k:.2f} s, i.e. "
                      f"{k * workers / args.runs * 1e3:.0f} ms per task")
    print(f"\nload average at end {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
