"""Speed of the flight core, side by side in one run (issue 11): real-time factors and simulated seconds per
CPU-second of the headless Table IV flight for pid and pid-mpc, with the dynamics core python vs numba and
the MPC QP OSQP-only vs the exact fast path; whole-process start-up (warm numba cache) and peak memory; cost
against the MPC horizon N and against flight length (least-squares slopes); campaign throughput at 1 and 2
workers. Prints markdown; docs/scaling.md quotes a run.

    python benchmarks/bench_speed.py [--quick] [--cores] [--startup]
    (--cores: only the python/numba core table; --startup: only the cold/warm start-up table)

Speed figures only mean something as ratios within one run (the machine may be shared: the load average is
printed with the figures). RotorPy side by side: benchmarks/bench_rotorpy.py.
"""

from __future__ import annotations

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

from autopilot.mission.qgc import load_mission
from sitl.sim import SampleCollector, SimConfig, Simulation, fly_headless, wait_estimator_ready

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "missions" / "paper_table1.plan"


def flight(controller: str, core: str, exact: int = 1, wind: str = "table4", plan: Path = PAPER,
           params: dict | None = None, repeat: int = 2, sensors: str = "ideal") -> dict:
    """Best of `repeat` flights: real-time factor (sim / wall) and sim seconds per CPU-second."""
    best: dict | None = None
    for _ in range(repeat):
        prm = {"MPC_QP_EXACT": exact, **(params or {})}
        sim = Simulation(SimConfig(mission=load_mission(plan), wind=wind, controller=controller, core=core,
                                   params=prm, sensors=sensors))
        sim.sinks.append(SampleCollector())
        if not sim.estimator.ready:
            wait_estimator_ready(sim)  # realistic sensing: the EKF aligns on the pad, not part of the flight
        t0 = sim.t_s
        c0 = time.process_time()
        wall = fly_headless(sim)
        cpu = time.process_time() - c0
        st = getattr(sim.autopilot.controller, "solve_stats", lambda: None)()
        flown = sim.t_s - t0
        row = {"sim_s": flown, "wall_s": wall, "rtf": flown / wall, "per_cpu_s": flown / max(cpu, 1e-9),
               "solve_ms": st["solve_time_ms"]["median"] if st and st["solves"] else None,
               "landed": sim.autopilot.landed}
        if best is None or row["rtf"] > best["rtf"]:
            best = row
    return best


def process(controller: str, core: str, numba_cache: str | None = None) -> dict:
    """The whole `sitl fly` process: wall time, the flight's own wall time, start-up = the rest; peak RSS.
    numba_cache: NUMBA_CACHE_DIR for the child (a fresh directory: a cold compile cache)."""
    env = dict(os.environ)
    if numba_cache is not None:
        env["NUMBA_CACHE_DIR"] = numba_cache
    with tempfile.TemporaryDirectory() as d:
        met = Path(d) / "m.json"
        before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "sitl.cli", "fly", str(PAPER), "--wind", "table4", "--controller",
                        controller, "--core", core, "--metrics", str(met), "--quiet"], check=True, cwd=ROOT,
                       env=env)
        total = time.perf_counter() - t0
        m = json.loads(met.read_text())
        rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return {"total_s": total, "flight_s": m["wall_time_s"], "startup_s": total - m["wall_time_s"],
            "process_rtf": m["sim_time_s"] / total, "peak_rss_mb": max(rss, before) / 1024.0}


def campaign(workers: int, runs: int) -> float:
    """Simulated seconds per wall second of `sitl campaign` (pid, table3)."""
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "sitl.cli", "campaign", str(PAPER), "--wind", "table3", "--controller",
                        "pid", "--runs", str(runs), "--workers", str(workers), "--out", d], check=True, cwd=ROOT,
                       capture_output=True)
        wall = time.perf_counter() - t0
        data = json.loads((Path(d) / "campaign.json").read_text())
    return sum(r["sim_time_s"] for r in data["runs"]) / wall


def cores_side_by_side(reps: int) -> None:
    """python vs numba core, flights interleaved (python, numba, python, ...) so that a change of the machine's
    load hits both alike; best and median sim s per CPU-second. The numba core runs whole stretches of a pid
    flight with ideal sensing per compiled call (sitl/dynamics/flight_kernel.py) and otherwise one control
    period per call (sitl/dynamics/period.py); it flies the same flight bit for bit."""
    print(f"\n| core side by side ({reps} interleaved flights each, paper plan, Table IV wind) | sim s per CPU-s "
          "best | median | numba / python (best, median) |")
    print("|---|---|---|---|")
    for ctrl in ("pid", "pid-mpc"):
        for sensors in ("ideal", "realistic"):
            got: dict[str, list[float]] = {"python": [], "numba": []}
            for _ in range(reps):
                for core in ("python", "numba"):
                    got[core].append(flight(ctrl, core, params={}, repeat=1, sensors=sensors)["per_cpu_s"])
            best = {k: max(v) for k, v in got.items()}
            med = {k: float(np.median(v)) for k, v in got.items()}
            for core in ("python", "numba"):
                ratio = (f"{best['numba'] / best['python']:.2f}, {med['numba'] / med['python']:.2f}"
                         if core == "numba" else "")
                print(f"| {ctrl}, {sensors} sensing, core {core} | {best[core]:.1f} | {med[core]:.1f} | {ratio} |")


def startup() -> None:
    """First run with a cold numba cache (a fresh NUMBA_CACHE_DIR: every kernel compiled) against warm runs of
    the same cache, and the python core, for the whole `sitl fly` process (pid, Table IV)."""
    print("\n| whole `sitl fly` process, pid, Table IV | total s | start-up s | flight s | process real-time factor |")
    print("|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as cache:
        runs = (("python core", "python", None), ("numba, cold cache (first run)", "numba", cache),
                ("numba, warm cache (second run)", "numba", cache), ("numba, warm cache (third run)", "numba", cache),
                ("python core again", "python", None))
        for label, core, c in runs:
            p = process("pid", core, c)
            print(f"| {label} | {p['total_s']:.2f} | {p['startup_s']:.2f} | {p['flight_s']:.2f} | "
                  f"{p['process_rtf']:.1f}x |")


def slope(x, y) -> float:
    return float(np.polyfit(np.asarray(x, float), np.asarray(y, float), 1)[0])


def main() -> int:
    quick = "--quick" in sys.argv
    rep = 1 if quick else 2
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load average at start {os.getloadavg()[0]:.1f}; python {platform.python_version()}")
    if "--startup" in sys.argv:
        startup()
        return 0
    flight("pid", "numba", repeat=1)  # compile / load the numba cache outside the timings
    cores_side_by_side(3 if quick else 4)
    if "--cores" in sys.argv:
        return 0
    startup()
    print("\n| flight (paper plan, Table IV wind, 1 ms Euler) | real-time factor | sim s per CPU-s | QP median ms |")
    print("|---|---|---|---|")
    rows = {}
    for ctrl in ("pid", "pid-mpc"):
        for core in ("python", "numba"):
            for exact in ((0, 1) if ctrl == "pid-mpc" else (1,)):
                r = flight(ctrl, core, exact, repeat=rep)
                rows[(ctrl, core, exact)] = r
                qp = "" if ctrl == "pid" else (" QP exact+OSQP" if exact else " QP OSQP only")
                ms = f"{r['solve_ms']:.3f}" if r["solve_ms"] is not None else "-"
                print(f"| {ctrl} core {core}{qp} | {r['rtf']:.1f}x | {r['per_cpu_s']:.1f} | {ms} |")
    base = rows[("pid-mpc", "python", 0)]["rtf"]
    best = rows[("pid-mpc", "numba", 1)]["rtf"]
    print(f"\npid-mpc: fast QP + numba core / OSQP-only + python core = {best / base:.2f}x")
    print("RotorPy side by side: benchmarks/bench_rotorpy.py (optional extra: pip install -e '.[bench]')")

    print("\n| whole `sitl fly` process (warm numba cache) | total s | start-up s | process real-time factor "
          "| peak RSS MB (max so far) |")
    print("|---|---|---|---|---|")
    for ctrl in ("pid", "pid-mpc"):
        for core in ("python", "numba"):
            p = process(ctrl, core)
            print(f"| {ctrl} {core} | {p['total_s']:.2f} | {p['startup_s']:.2f} | {p['process_rtf']:.1f}x | "
                  f"{p['peak_rss_mb']:.0f} |")

    print("\n| MPC horizon N | QP median ms | real-time factor |")
    print("|---|---|---|")
    hs, ms, rt = [], [], []
    for n in (10, 20, 40):
        r = flight("pid-mpc", "python", 1, params={"MPC_HORIZON": n}, repeat=1)
        hs.append(n)
        ms.append(r["solve_ms"])
        rt.append(1.0 / r["rtf"])
        print(f"| {n} | {r['solve_ms']:.3f} | {r['rtf']:.1f}x |")
    print(f"slope: {slope(hs, ms) * 1e3:.2f} us of QP per horizon step; {slope(hs, rt) * 1e3:.3f} ms of wall "
          f"per sim-second per horizon step")

    print("\n| flight | sim s | wall s |")
    print("|---|---|---|")
    sims, walls = [], []
    plans = (PAPER, ROOT / "missions" / "ecuador_salinas_open.plan", ROOT / "missions" / "ecuador_manta_closed.plan")
    for plan in plans:
        r = flight("pid", "python", plan=plan, wind="none", repeat=1)
        sims.append(r["sim_s"])
        walls.append(r["wall_s"])
        print(f"| {plan.name} pid | {r['sim_s']:.1f} | {r['wall_s']:.2f} |")
    print(f"slope: {slope(sims, walls) * 1e3:.2f} ms of wall per sim-second (pid, no wind, python core)")

    if not quick:
        print("\n| campaign (pid, table3, paper plan, 4 flights) | sim s per wall s |")
        print("|---|---|")
        for w in (1, 2):
            print(f"| {w} worker(s) | {campaign(w, 4):.1f} |")
    print(f"\nload average at end {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
