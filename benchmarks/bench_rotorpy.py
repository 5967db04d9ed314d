"""RotorPy side by side with this project's headless flight loop, in one run (issue 11).

Both simulators fly the same path at the same 1 ms step:
- ours: the paper mission (missions/paper_table1.plan) in Table IV wind, `Simulation.step` headless, for
  pid and pid-mpc, with ideal and with realistic sensing (sensor models + EKF);
- RotorPy: its `Multirotor` (AscTec Hummingbird parameters, its default aerodynamics and RK45 integration
  over each 1 ms step) under its `SE3Control`, stepped as `rotorpy.simulate` steps it (wind update, vehicle
  step, trajectory sample, controller update each step; RotorPy's IMU, mocap and estimator are left out,
  which only favours RotorPy). Its trajectory is our pid flight's own guidance reference (position, velocity,
  acceleration, yaw, sampled at 100 Hz) and its wind is the wind our flight met (same samples), so the path,
  the wind and the step are the same; only the vehicles and controllers are each simulator's own.

Our rows fly each configuration with the readable reference loop (`--core python`) and with the compiled
flight core (`--core numba`: sitl/dynamics/flight_kernel.py where it covers the configuration, today pid with
ideal sensing; elsewhere the per-period loop), interleaved; both fly the same flight.

RotorPy runs about 0.1x real time, so it flies the first `--rotorpy-s` seconds of the path (default 20 s:
take-off and the first legs); `--full` flies the whole flight. Real-time factors are sim seconds per wall
second of the stepping alone (set-up excluded on both sides); ratios are ours / RotorPy's, measured in this
one run. RotorPy is an optional extra: `pip install -e '.[bench]'`; without it this benchmark says so and
exits 0.

    python benchmarks/bench_rotorpy.py [--quick] [--full] [--rotorpy-s S]
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import numpy as np

from autopilot.mission.qgc import load_mission
from sitl.sim import SampleCollector, SimConfig, Simulation, fly_headless, wait_estimator_ready

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "missions" / "paper_table1.plan"
DT_S = 0.001


def ours(controller: str, sensors: str, repeat: int, core: str = "python") -> tuple[dict, SampleCollector]:
    """Best of `repeat` headless flights: real-time factor of the stepping, sim s per CPU-second. core: python
    (the readable reference loop) or numba (the compiled flight core, sitl/dynamics/flight_kernel.py, where it
    covers the configuration; the same flight)."""
    best, best_col = None, None
    for _ in range(repeat):
        sim = Simulation(SimConfig(mission=load_mission(PAPER), wind="table4", controller=controller,
                                   sensors=sensors, dt_s=DT_S, core=core))
        col = SampleCollector()
        sim.sinks.append(col)
        if not sim.estimator.ready:
            wait_estimator_ready(sim)  # on the pad, disarmed: not part of the flight
        t0_sim = sim.t_s
        c0 = time.process_time()
        wall = fly_headless(sim)
        cpu = time.process_time() - c0
        flown = sim.t_s - t0_sim
        row = {"sim_s": flown, "wall_s": wall, "rtf": flown / wall, "per_cpu_s": flown / max(cpu, 1e-9),
               "landed": bool(sim.autopilot.landed)}
        if best is None or row["rtf"] > best["rtf"]:
            best, best_col = row, col
    return best, best_col


class ReplayTrajectory:
    """RotorPy trajectory interface (`update(t) -> flat outputs`) over our flight's guidance reference."""

    def __init__(self, samples) -> None:
        self.t0 = samples[0].t_s
        self.rate_hz = 1.0 / (samples[1].t_s - samples[0].t_s)
        self.x = np.array([s.ref_pos_m for s in samples], float)
        self.v = np.array([s.ref_vel_mps for s in samples], float)
        self.a = np.array([s.ref_acc_mps2 for s in samples], float)
        self.yaw = np.array([s.ref_yaw_rad for s in samples], float)
        self.zero = np.zeros(3)

    def index(self, t: float) -> int:
        return min(max(int((t - self.t0) * self.rate_hz + 1e-9), 0), len(self.x) - 1)

    def update(self, t: float) -> dict:
        i = self.index(t)
        return {"x": self.x[i], "x_dot": self.v[i], "x_ddot": self.a[i], "x_dddot": self.zero,
                "x_ddddot": self.zero, "yaw": self.yaw[i], "yaw_dot": 0.0}


class ReplayWind:
    """RotorPy wind interface (`update(t, position) -> wind`) over the wind our flight met."""

    def __init__(self, samples, traj: ReplayTrajectory) -> None:
        self.w = np.array([s.wind_mps for s in samples], float)
        self.traj = traj

    def update(self, t: float, position) -> np.ndarray:
        return self.w[self.traj.index(t)]


def rotorpy_flight(samples, duration_s: float) -> dict:
    """RotorPy's multirotor + SE3 controller over our reference for duration_s at 1 ms."""
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.vehicles.hummingbird_params import quad_params
    from rotorpy.vehicles.multirotor import Multirotor

    traj = ReplayTrajectory(samples)
    wind = ReplayWind(samples, traj)
    hover = float(np.sqrt(quad_params["mass"] * 9.81 / (4 * quad_params["k_eta"])))
    x0 = traj.update(0.0)["x"].copy()
    state = {"x": x0, "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]), "w": np.zeros(3),
             "wind": np.zeros(3), "rotor_speeds": np.full(4, hover)}
    vehicle = Multirotor(quad_params, initial_state=state)
    ctrl = SE3Control(quad_params)
    n = int(round(duration_s / DT_S))
    t = 0.0
    err = 0.0
    control = ctrl.update(t, state, traj.update(t))
    c0 = time.process_time()
    w0 = time.perf_counter()
    for k in range(n):  # rotorpy.simulate's loop, less its sensors and records
        t = (k + 1) * DT_S
        state["wind"] = wind.update(t, state["x"])
        state = vehicle.step(state, control, DT_S)
        flat = traj.update(t)
        control = ctrl.update(t, state, flat)
        if k % 100 == 0:
            err = max(err, float(np.linalg.norm(state["x"] - flat["x"])))
    wall = time.perf_counter() - w0
    cpu = time.process_time() - c0
    return {"sim_s": n * DT_S, "wall_s": wall, "rtf": n * DT_S / wall, "per_cpu_s": n * DT_S / max(cpu, 1e-9),
            "max_err_m": err}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one flight per row, RotorPy over 5 s")
    ap.add_argument("--full", action="store_true", help="RotorPy over the whole flight (about 10x its length)")
    ap.add_argument("--rotorpy-s", type=float, default=20.0, help="seconds of the path RotorPy flies")
    ap.add_argument("--cores", default="python,numba", help="our cores to fly, comma-separated (python,numba)")
    ap.add_argument("--repeat", type=int, default=None, help="flights per row (best is kept; default 2, quick 1)")
    a = ap.parse_args(argv)
    try:
        import importlib.metadata as md

        import rotorpy  # noqa: F401

        rp_version = md.version("rotorpy")
    except ImportError:
        print("RotorPy is not installed: no side-by-side figure (optional extra: pip install -e '.[bench]'); "
              "skipped")
        return 0
    repeat = a.repeat or (1 if a.quick else 2)
    cores = [c for c in a.cores.split(",") if c]
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load average at start {os.getloadavg()[0]:.1f}; python {platform.python_version()}; rotorpy "
          f"{rp_version}")
    rows = {}
    ref_samples = None
    ours("pid", "ideal", 1, "numba") if "numba" in cores else None  # numba's cache loaded outside the timings
    for ctrl in ("pid", "pid-mpc"):
        for sensors in ("ideal", "realistic"):
            for core in cores:  # interleaved: a change of the machine's load hits both cores alike
                rows[(ctrl, sensors, core)], col = ours(ctrl, sensors, repeat, core)
                if (ctrl, sensors) == ("pid", "ideal"):
                    ref_samples = col.samples
    flight_s = ref_samples[-1].t_s
    dur = flight_s if a.full else min(5.0 if a.quick else a.rotorpy_s, flight_s)
    rp = rotorpy_flight(ref_samples, dur)
    print(f"\nSame path (paper mission, Table IV wind, our pid flight's reference, {flight_s:.1f} s), 1 ms step; "
          f"RotorPy over the first {dur:.1f} s (max position error {rp['max_err_m']:.2f} m)\n")
    print("| flight loop | sim s | real-time factor | sim s per CPU-s | ratio to RotorPy: real time | per CPU-s |")
    print("|---|---|---|---|---|---|")
    print(f"| RotorPy Multirotor + SE3Control (RK45 per step) | {rp['sim_s']:.1f} | {rp['rtf']:.3f}x | "
          f"{rp['per_cpu_s']:.3f} | 1 | 1 |")
    for (ctrl, sensors, core), r in rows.items():
        print(f"| ours {ctrl}, {sensors} sensing, core {core}{'' if r['landed'] else ' (NOT landed)'} | "
              f"{r['sim_s']:.1f} | "
              f"{r['rtf']:.1f}x | {r['per_cpu_s']:.1f} | {r['rtf'] / rp['rtf']:.0f}x | "
              f"{r['per_cpu_s'] / rp['per_cpu_s']:.0f}x |")
    print(f"\nload average at end {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
