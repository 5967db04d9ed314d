"""Benchmark of the adaptive PID-based MPC (not a test): the Python + OSQP step against the compiled one.

  .venv/bin/python benchmarks/bench_mpc.py [--wind table4] [--seed 1] [--plan missions/paper_table1.plan]
                                           [--repeat 3] [--no-compile] [--loop-only] [--json OUT.json]

1. Headless flights (the same code path as `sitl fly`), one after the other in this process: pid, pid-mpc with
   MPC_QP_SOLVER 0 (Python observer/state/vectors, exact check, OSQP) and 1 (mpc_compiled.py kernels, dual
   active set). Each `controller.update` call is timed with perf_counter from outside; the steps that ran
   the QP are reported apart. Real-time factor (wall) and simulated seconds per CPU-second of each flight.
2. The QP alone (per QP the minimum of 5 replays) on problems recorded from flights where constraints bind
   (Table III with MPC_DA_MAX 0.3: the correction bound; Table IV with MPC_TILTMAX_AIR 5: the tilt rows; the
   paper plan): for each recorded
   parameter vector theta, in flight order, the reference's `vectors_theta` + `solve_exact` (OSQP
   warm-started as in the flight) against the compiled `solve_theta` (q/l/u, exact check, dual active set),
   median and p99 over the binding QPs and over all; dual iterations with and without the warm preference.
3. The flight loop of pid-mpc compiled with the numba dynamics core (`sitl fly --core numba`), flown without
   any timing wrapper: the per-period loop (every control step through AdaptivePidMpc.update) against the
   flight kernel's stretches between solves (sitl/dynamics/flight_kernel.py; the same flight bit for bit,
   tests/test_flight_kernel.py), simulated seconds per CPU-second, best of --repeat.
4. The numba compilation of the two kernels `mpc_observe` and `mpc_solve` in a fresh process with an empty
   NUMBA_CACHE_DIR (first run), then again from the cache it wrote (warm start), wall and CPU seconds; and in
   the same way the flight kernel's `fly_stretch` (FlightKernel._warm, after the MPC and dynamics kernels of a
   numba-core pid-mpc simulation are compiled: the compile cost the kernel path adds).
Repeated --repeat times; the best repeat (lowest median) is shown, as machine noise only ever adds time.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
BINDING = (("table3", {"MPC_DA_MAX": 0.3}), ("table4", {"MPC_TILTMAX_AIR": 5.0}))


def _sim(plan: str, wind: str, seed: int, controller: str, params: dict):
    from autopilot.mission.qgc import load_mission
    from sitl.sim import SimConfig, Simulation

    return Simulation(SimConfig(mission=load_mission(plan), wind=wind, controller=controller, seed=seed,
                                params=params))


def timed_flight(plan: str, wind: str, seed: int, controller: str, solver: int = 0) -> dict:
    from sitl.sim import SampleCollector, fly_headless, run_metrics

    params = {"CTRL_TYPE": 0} if controller == "pid" else {"MPC_QP_SOLVER": solver}
    sim = _sim(plan, wind, seed, controller, params)
    # (the flight kernel's stretches would run the control steps inside one compiled call: each one through
    # controller.update instead, the per-period loop, the same flight, as loop_flight's)
    sim.use_period_loop()
    ctrl = sim.autopilot.controller
    inner = ctrl.update
    step_s: list[float] = []
    solved: list[bool] = []

    def update(s, ref, dt_s, on_ground):
        n = len(getattr(ctrl, "solve_ms", ()))
        t0 = time.perf_counter()
        out = inner(s, ref, dt_s, on_ground)
        step_s.append(time.perf_counter() - t0)
        solved.append(len(getattr(ctrl, "solve_ms", ())) > n)
        return out

    ctrl.update = update
    col = SampleCollector()
    sim.sinks.append(col)
    cpu0 = time.process_time()
    wall = fly_headless(sim)
    cpu = time.process_time() - cpu0
    m = run_metrics(sim, col, wall, Path(plan).name)
    t = np.asarray(step_s) * 1e6
    sv = np.asarray(solved)
    name = controller if controller == "pid" else f"pid-mpc {'compiled' if solver else 'osqp'}"
    out = {"flight": name, "steps": len(t), "step_us": _stats(t), "wall_s": wall, "cpu_s": cpu,
           "sim_s": sim.t_s, "real_time_factor": m["real_time_factor"], "rms_3d_m": m["deviation_m"]["rms_3d"]}
    if sv.any():
        out["step_us_with_qp"] = _stats(t[sv])
        out["step_us_without_qp"] = _stats(t[~sv])
        out["qp_ms"] = _stats(np.asarray(ctrl.solve_ms))
        out["solves"] = len(ctrl.solve_ms)
        out["fallbacks"] = ctrl.fallbacks
    return out


def loop_flight(plan: str, wind: str, seed: int, kernel: bool) -> dict:
    """pid-mpc compiled on the numba core, no wrapper: the flight kernel's stretches or the per-period loop."""
    from autopilot.mission.qgc import load_mission
    from sitl.sim import SampleCollector, SimConfig, Simulation, fly_headless

    sim = Simulation(SimConfig(mission=load_mission(plan), wind=wind, controller="pid-mpc", seed=seed,
                               params={"MPC_QP_SOLVER": 1}, core="numba"))
    fk = sim.flight_kernel
    if not kernel:
        sim.use_period_loop()
    sim.sinks.append(SampleCollector())
    cpu0 = time.process_time()
    wall = fly_headless(sim)
    cpu = time.process_time() - cpu0
    return {"flight": "kernel stretches" if kernel else "per-period loop", "wall_s": wall, "cpu_s": cpu,
            "sim_s": sim.t_s, "stretches": fk.stretches if kernel else 0,
            "kernel_steps": fk.steps if kernel else 0, "steps": sim.step_index}


def recorded_qps(plan: str, wind: str, seed: int, params: dict):
    """Fly the reference and keep every QP's theta (in flight order) and whether it bound."""
    from sitl.sim import fly_headless

    sim = _sim(plan, wind, seed, "pid-mpc", {**params, "MPC_QP_SOLVER": 0})
    qp = sim.autopilot.controller.qp
    inner = qp.solve_exact
    rec: list[tuple[np.ndarray, bool]] = []

    def solve_exact(q, lo, hi):
        res = inner(q, lo, hi)
        rec.append((qp.theta.copy(), res.iters > 0))
        return res

    qp.solve_exact = solve_exact
    fly_headless(sim)
    return qp, rec


def time_qps(qp, rec, repeat: int = 5) -> dict:
    """Per recorded QP: reference (vectors_theta + solve_exact, a fresh MpcQp warm-started along the sequence)
    and compiled (solve_theta) wall time, each the minimum over `repeat` replays of the whole sequence (a
    replay starts from a fresh solver: the same warm starts every time; the minimum drops the time slices the
    machine's other processes took); dual iterations with the warm preference and without."""
    from autopilot.control import mpc_compiled as mc
    from autopilot.control.mpc_qp import MpcQp

    t_ref = np.full(len(rec), np.inf)
    t_c = np.full(len(rec), np.inf)
    for _ in range(repeat):
        ref = MpcQp(qp.models, qp.cfg)
        qpd, ws = mc.pack_qp(qp), mc.workspace(qp)
        ws[0][:] = rec[0][0]
        mc.solve_theta(qpd, ws)  # compiled before timing
        ws[14][:] = 0
        it_warm, it_cold = [], []
        for i, (theta, _) in enumerate(rec):
            t0 = time.perf_counter()
            q, lo, hi = ref.vectors_theta(theta)
            ref.solve_exact(q, lo, hi)
            t1 = time.perf_counter()
            ws[0][:] = theta
            t2 = time.perf_counter()
            _, it = mc.solve_theta(qpd, ws)
            t3 = time.perf_counter()
            warm = ws[14].copy()
            ws[14][:] = 0
            it_cold.append(mc.solve_theta(qpd, ws)[1])
            ws[14][:] = warm
            t_ref[i] = min(t_ref[i], t1 - t0)
            t_c[i] = min(t_c[i], t3 - t2)
            it_warm.append(it)
    b = np.array([r[1] for r in rec])
    t_ref, t_c = t_ref * 1e6, t_c * 1e6
    iw, ic = np.array(it_warm, dtype=float), np.array(it_cold, dtype=float)
    return {"qps": len(rec), "binding": int(b.sum()),
            "ref_us_binding": _stats(t_ref[b]), "compiled_us_binding": _stats(t_c[b]),
            "ref_us_all": _stats(t_ref), "compiled_us_all": _stats(t_c),
            "dual_iters_warm": _stats(iw[b]), "dual_iters_cold": _stats(ic[b])}


COMPILE_PROBE = """
import time
t0, c0 = time.perf_counter(), time.process_time()
from autopilot.params import ParamStore
from autopilot.control.base import Airframe
from autopilot.control.mpc import AdaptivePidMpc
from autopilot.types import RefSample, SensorReading
p = ParamStore({"MPC_QP_SOLVER": 1})
c = AdaptivePidMpc(p, Airframe.from_params(p))
t1, c1 = time.perf_counter(), time.process_time()
s = SensorReading(0.0, (0.0, 0.0, 5.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                  (0.0, 0.0, 9.81), False)
c.update(s, RefSample((0.1, 0.0, 5.0)), 0.002, False)
t2, c2 = time.perf_counter(), time.process_time()
print(t1 - t0, c1 - c0, t2 - t1, c2 - c1)
"""


KERNEL_PROBE = """
import time
from pathlib import Path
from autopilot.mission.qgc import load_mission
from sitl.dynamics.flight_kernel import FlightKernel
from sitl.sim import SimConfig, Simulation, fly_headless
warm = FlightKernel._warm
FlightKernel._warm = lambda self: None
sim = Simulation(SimConfig(mission=load_mission(Path("missions") / "paper_table1.plan"), wind="table4",
                           controller="pid-mpc", params={"MPC_QP_SOLVER": 1}, core="numba"))
fk = sim.flight_kernel
sim.use_period_loop()
fly_headless(sim, max_sim_s=3.0)  # the per-period loop: dynamics and MPC kernels compiled (or loaded)
assert sim.autopilot.controller.solve_ms
t0, c0 = time.perf_counter(), time.process_time()
warm(fk)
print(time.perf_counter() - t0, time.process_time() - c0)
"""


def compile_times() -> dict:
    """First run (empty numba cache) and warm start of the compiled MPC step, in fresh processes; then, with a
    new empty cache, of the flight kernel fly_stretch."""
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache, "PYTHONPATH": str(ROOT)}
        for run in ("cold", "warm"):
            r = subprocess.run([sys.executable, "-c", COMPILE_PROBE], env=env, cwd=ROOT, capture_output=True,
                               text=True, check=True, timeout=600)
            setup_wall, setup_cpu, first_wall, first_cpu = map(float, r.stdout.split())
            out[run] = {"setup_wall_s": setup_wall, "setup_cpu_s": setup_cpu, "first_step_wall_s": first_wall,
                        "first_step_cpu_s": first_cpu}
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache, "PYTHONPATH": str(ROOT)}
        for run in ("cold", "warm"):
            r = subprocess.run([sys.executable, "-c", KERNEL_PROBE], env=env, cwd=ROOT, capture_output=True,
                               text=True, check=True, timeout=600)
            wall, cpu = map(float, r.stdout.split()[-2:])
            out[f"fly_stretch {run}"] = {"wall_s": wall, "cpu_s": cpu}
    return out


def _stats(x: np.ndarray) -> dict:
    if x.size == 0:
        return {"mean": float("nan"), "median": float("nan"), "p99": float("nan"), "max": float("nan")}
    return {"mean": float(x.mean()), "median": float(np.median(x)), "p99": float(np.percentile(x, 99)),
            "max": float(x.max())}


def _row(name: str, s: dict, unit: str, nd: int = 1) -> None:
    print(f"| {name} ({unit}) | " + " | ".join(f"{s[q]:.{nd}f}" for q in ("mean", "median", "p99", "max")) + " |")


def _print_compile(out: dict) -> None:
    ct = out["compile"] = compile_times()
    print("\n| compiled MPC step in a fresh process | set-up wall s | set-up CPU s | first step wall s | "
          "first step CPU s |")
    print("|---|---|---|---|---|")
    for k in ("cold", "warm"):
        v = ct[k]
        print(f"| {k} numba cache | {v['setup_wall_s']:.2f} | {v['setup_cpu_s']:.2f} | "
              f"{v['first_step_wall_s']:.2f} | {v['first_step_cpu_s']:.2f} |")
    print("\n| flight kernel fly_stretch (FlightKernel._warm) in a fresh process | wall s | CPU s |")
    print("|---|---|---|")
    for k in ("cold", "warm"):
        v = ct[f"fly_stretch {k}"]
        print(f"| {k} numba cache | {v['wall_s']:.2f} | {v['cpu_s']:.2f} |")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plan", default=str(ROOT / "missions" / "paper_table1.plan"))
    ap.add_argument("--wind", default="table4")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-compile", action="store_true", help="skip the cold-cache compilation probe")
    ap.add_argument("--json", metavar="OUT.json")
    ap.add_argument("--loop-only", action="store_true", help="only the numba-core flight loop table (3) and the "
                    "compile probes (4)")
    a = ap.parse_args(argv)
    load0 = os.getloadavg()[0]
    print(f"# bench_mpc on {platform.machine()}, {os.cpu_count()} CPUs, load average at the start "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}\n")
    loop_flight(a.plan, a.wind, a.seed, True)  # the flight kernel compiled / loaded before any timing
    loops: dict[str, dict] = {}
    for _ in range(max(1, a.repeat)):
        for kernel in (False, True):
            r = loop_flight(a.plan, a.wind, a.seed, kernel)
            if r["flight"] not in loops or r["cpu_s"] < loops[r["flight"]]["cpu_s"]:
                loops[r["flight"]] = r
    print(f"## pid-mpc compiled, numba core, {Path(a.plan).name}, wind {a.wind}, seed {a.seed} "
          f"(best of {a.repeat})\n")
    print("| flight loop | wall s | CPU s | sim s | sim s per CPU-s | stretches | steps in stretches |")
    print("|---|---|---|---|---|---|---|")
    for r in loops.values():
        print(f"| {r['flight']} | {r['wall_s']:.2f} | {r['cpu_s']:.2f} | {r['sim_s']:.1f} | "
              f"{r['sim_s'] / r['cpu_s']:.1f} | {r['stretches']} | {r['kernel_steps']} of {r['steps']} |")
    lp, lk = loops["per-period loop"], loops["kernel stretches"]
    print(f"\nkernel stretches / per-period loop: {(lk['sim_s'] / lk['cpu_s']) / (lp['sim_s'] / lp['cpu_s']):.2f}x "
          f"sim s per CPU-s, load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}\n")
    out: dict = {"loop": loops, "load_average_start": load0}
    if a.loop_only:
        if not a.no_compile:
            _print_compile(out)
        if a.json:
            Path(a.json).write_text(json.dumps(out, indent=1) + "\n", encoding="utf-8")
        return 0
    timed_flight(a.plan, a.wind, a.seed, "pid-mpc", 1)  # the kernels compiled / loaded before any timing
    best: dict[str, dict] = {}
    for _ in range(max(1, a.repeat)):
        for c, solver in (("pid", 0), ("pid-mpc", 0), ("pid-mpc", 1)):
            r = timed_flight(a.plan, a.wind, a.seed, c, solver)
            if r["flight"] not in best or r["step_us"]["median"] < best[r["flight"]]["step_us"]["median"]:
                best[r["flight"]] = r
    print(f"# bench_mpc: {Path(a.plan).name}, wind {a.wind}, seed {a.seed} (best of {a.repeat}), "
          f"load average {load0:.1f}\n")
    print("| quantity | mean | median | p99 | max |")
    print("|---|---|---|---|---|")
    _row("pid: control step", best["pid"]["step_us"], "us")
    for k in ("pid-mpc osqp", "pid-mpc compiled"):
        m = best[k]
        _row(f"{k}: control step, all", m["step_us"], "us")
        _row(f"{k}: control step with a QP solve", m["step_us_with_qp"], "us")
        _row(f"{k}: control step without a solve", m["step_us_without_qp"], "us")
        _row(f"{k}: MPC step (state, vectors, solve)", m["qp_ms"], "ms", nd=4)
    print()
    print("| flight | wall s | CPU s | real-time factor | sim s per CPU-s | rms_3d m | solves | fallbacks |")
    print("|---|---|---|---|---|---|---|---|")
    for r in best.values():
        print(f"| {r['flight']} | {r['wall_s']:.2f} | {r['cpu_s']:.2f} | {r['real_time_factor']:.1f}x | "
              f"{r['sim_s'] / r['cpu_s']:.1f} | {r['rms_3d_m']:.6f} | {r.get('solves', '-')} | "
              f"{r.get('fallbacks', '-')} |")
    o, c = best["pid-mpc osqp"], best["pid-mpc compiled"]
    print(f"\ncompiled / osqp: control step mean {o['step_us']['mean'] / c['step_us']['mean']:.2f}x cheaper, "
          f"MPC step median {o['qp_ms']['median'] / c['qp_ms']['median']:.2f}x, flight sim s per CPU-s "
          f"{(c['sim_s'] / c['cpu_s']) / (o['sim_s'] / o['cpu_s']):.2f}x")
    qps = {}
    for wind, params in BINDING:
        qp, rec = recorded_qps(a.plan, wind, a.seed, params)
        qps[f"{wind} {params}"] = r = time_qps(qp, rec)
        print(f"\n## recorded QPs, {wind} wind, {params}: {r['qps']} QPs, {r['binding']} with binding rows\n")
        print("| QP (us) | mean | median | p99 | max |")
        print("|---|---|---|---|---|")
        _row("binding: OSQP reference (vectors + exact check + OSQP)", r["ref_us_binding"], "us")
        _row("binding: compiled (vectors + exact check + dual active set)", r["compiled_us_binding"], "us")
        _row("all: OSQP reference", r["ref_us_all"], "us")
        _row("all: compiled", r["compiled_us_all"], "us")
        _row("binding: dual iterations, warm preference", r["dual_iters_warm"], "", nd=2)
        _row("binding: dual iterations, no warm preference", r["dual_iters_cold"], "", nd=2)
        rb, cb = r["ref_us_binding"], r["compiled_us_binding"]
        print(f"\nbinding QPs, reference / compiled: median {rb['median'] / cb['median']:.1f}x, "
              f"p99 {rb['p99'] / cb['p99']:.1f}x")
    out.update({"flights": best, "qps": qps})
    if not a.no_compile:
        _print_compile(out)
    print(f"\nload average at the end {os.getloadavg()[0]:.1f}")
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
