"""Cost of realistic sensing: the paper mission headless with `--sensors ideal` (the true state handed over)
and `--sensors realistic` (IMU/GPS/baro/mag models + the onboard EKF), side by side in one run.

The ratio is wall time per simulated second, realistic over ideal, per controller (the issue's target: within
2x). Realistic flights include the ~1 s of alignment on the pad, so time per simulated second is compared.
Run: `python benchmarks/bench_sensing.py` (or `make bench`).
"""

from __future__ import annotations

import platform
import time
from pathlib import Path

from autopilot.mission.qgc import load_mission
from sitl.sim import SampleCollector, SimConfig, Simulation, fly_headless

PLAN = Path(__file__).resolve().parent.parent / "missions" / "paper_table1.plan"


def wall_per_sim_s(controller: str, sensors: str, repeat: int = 2) -> float:
    best = None
    for _ in range(repeat):
        sim = Simulation(SimConfig(mission=load_mission(PLAN), controller=controller, sensors=sensors,
                                   params={"CTRL_TYPE": 0} if controller == "pid" else {}))
        sim.sinks.append(SampleCollector())
        t0 = time.perf_counter()
        fly_headless(sim)
        per = (time.perf_counter() - t0) / sim.t_s
        best = per if best is None else min(best, per)
    return best


def main() -> None:
    print(f"machine: {platform.machine()}, {platform.processor() or '?'}, Python {platform.python_version()}")
    print(f"{'controller':<12}{'ideal ms/sim s':>16}{'realistic ms/sim s':>20}{'ratio':>8}")
    for c in ("pid", "pid-mpc"):
        ideal, real = wall_per_sim_s(c, "ideal"), wall_per_sim_s(c, "realistic")
        print(f"{c:<12}{ideal * 1e3:>16.2f}{real * 1e3:>20.2f}{real / ideal:>8.2f}")


if __name__ == "__main__":
    main()
