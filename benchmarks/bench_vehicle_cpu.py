"""What a linked vehicle (`sitl run`) costs in CPU: on the pad doing nothing, and while MAVSDK flies a mission.

  1. idle: the vehicle disarmed on its pad with its two links (sitl.testing.vehicle), CPU per wall second at
     --speed 1 and --speed 10, after start-up;
  2. flying: `gcs fly` (MAVSDK) flies a coastline plan at --speed 10; CPU-seconds of the vehicle and of its
     log writer for the whole run, start-up included, and per simulated second.

CPU is read from /proc (benchmarks/proc_cpu.py: the vehicle and its child processes, the log writer). Absolute
figures move with the machine: compare two trees in one run (`python benchmarks/bench_vehicle_cpu.py` in
each, one after the other) and report the ratio.

    python benchmarks/bench_vehicle_cpu.py [--plan PLAN] [--idle-s S] [--repeat N]
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from proc_cpu import tree_cpu_s  # noqa: E402 (benchmarks/proc_cpu.py)

from autopilot.mission.qgc import load_mission  # noqa: E402
from sitl.testing import vehicle  # noqa: E402


def idle(speed: float, seconds: float) -> float:
    """Percent of one core the vehicle (and its writer) use on the pad, after start-up."""
    with vehicle(speed=speed, controller="pid") as v:
        time.sleep(1.0)
        c0, w0 = tree_cpu_s(v.pid), time.perf_counter()
        time.sleep(seconds)
        c1, w1 = tree_cpu_s(v.pid), time.perf_counter()
    return 100.0 * (c1 - c0) / (w1 - w0)


def flying(plan: str, speed: float) -> tuple[float, float, float]:
    """(CPU-s of the vehicle and its writer for the whole run, sim seconds flown, wall seconds)."""
    home = load_mission(plan).home
    os.environ["SITL_KEEP_OUTPUT"] = "1"
    w0 = time.perf_counter()
    with vehicle(speed=speed, controller="pid", home=home, startup_timeout_s=60) as v:
        r = subprocess.run([sys.executable, "-m", "gcs_scripts.cli", "fly", plan, "--url", v.mavsdk_url,
                            "--timeout", "300"], capture_output=True, text=True, cwd=ROOT)
        cpu = tree_cpu_s(v.pid)
        out = v.output_path
    wall = time.perf_counter() - w0
    time.sleep(0.3)
    text = out.read_text(errors="replace")
    out.unlink(missing_ok=True)
    if r.returncode != 0:
        raise SystemExit(f"gcs fly exited {r.returncode}: {r.stderr.strip()[-300:]}")
    m = re.findall(r"at sim ([0-9.]+) s", text)
    return cpu, float(m[-1]) if m else float("nan"), wall


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plan", default=str(ROOT / "missions" / "ecuador_salinas_open.plan"))
    ap.add_argument("--idle-s", type=float, default=5.0)
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args(argv)
    print(f"machine: {platform.machine()} {os.cpu_count()} cores, Python {platform.python_version()}")
    print("\n| vehicle on the pad | % of a core |\n|---|---|")
    for speed in (1.0, 10.0):
        got = sorted(idle(speed, args.idle_s) for _ in range(args.repeat))
        print(f"| --speed {speed:g}, idle | {' / '.join(f'{g:.1f}' for g in got)} |")
    print(f"\n| MAVSDK flies {Path(args.plan).name} at --speed 10 | CPU-s (vehicle + writer) | sim s "
          "| CPU ms per sim s |\n|---|---|---|---|")
    for _ in range(args.repeat):
        cpu, sim_s, wall = flying(args.plan, 10.0)
        print(f"| run ({wall:.0f} s wall) | {cpu:.2f} | {sim_s:.1f} | {1e3 * cpu / sim_s:.1f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
