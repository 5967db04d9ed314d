"""Issue 11's must-shows, one after the other in one run on this machine, as one table (target, measured, met).

1. The headless Table IV flight loop against RotorPy's on the same waypoints and step (bench_rotorpy.py's own
   functions): pid-mpc >= 1,000x, pid >= 3,000x, each on ideal and on realistic sensing, the compiled core;
   ours flown before and after RotorPy's whole flight, their geometric mean against it.
2. The whole `sitl fly` process (start-up and the warm compile cache included), Table IV, pid-mpc, the
   command's defaults: >= 30x real time (sim seconds over the process's wall time; best and median of 3).
3. `sitl run --speed 50 --controller pid-mpc` while MAVSDK (`gcs fly`) flies a coastline plan: the factor the
   vehicle says it held on stop (`held NNx`), >= 47.
4. `sitl campaign` on the embedded local engine, Table III wind, realistic sensing: 400 pid-mpc flights
   >= 500 sim-s/s and 1,000 pid flights >= 5,000 sim-s/s (the command's own figure, counted from when its
   workers are up; the whole process's figure beside it); every flight landed; three seeds of each flown
   again one at a time in this process, their metrics equal to the campaign's records (less the wall-clock
   fields).
5. The same campaign code on an existing Dask cluster (a `dask scheduler` and a `dask worker` with two
   processes, each its own process): `--scheduler`, its records equal to the local engine's for the same seeds.
6. With `--suite`: `make test` on a fresh clone (`make venv` first, timed apart), <= 240 s.

Absolute figures move with the machine (a shared VM here changes speed by up to 2x within minutes): the load
average is printed after each item. Exit 1 when a target is missed. Not part of `make bench` (about 3 minutes
here, 10 with --suite):

    .venv/bin/python benchmarks/must_show.py [--suite] [--rotorpy-s S] [--skip rotorpy,fly,run,campaign,cluster]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))

PAPER = ROOT / "missions" / "paper_table1.plan"
COAST = ROOT / "missions" / "ecuador_manta_closed.plan"
ROWS: list[tuple[str, str, str, bool | None, str]] = []  # (must show, target, measured, met, how)


def load() -> str:
    return f"{os.getloadavg()[0]:.1f}"


def row(what: str, target: str, measured: str, met: bool | None, how: str) -> None:
    ROWS.append((what, target, measured, met, how))
    flag = "-" if met is None else ("yes" if met else "NO")
    print(f"  {what}: {measured} (target {target}; met: {flag}) [load {load()}]", flush=True)


def rotorpy(seconds: float | None) -> None:
    try:
        import rotorpy as _  # noqa: F401
    except ImportError:
        row("flight loop / RotorPy's", ">= 1,000x / 3,000x", "RotorPy not installed (pip install -e '.[bench]')",
            None, "bench_rotorpy.py")
        return
    from bench_rotorpy import ours, rotorpy_flight

    ours("pid", "ideal", 1, "numba")  # (the kernels loaded outside the timings)

    def fly_ours() -> dict:
        got = {}
        for ctrl in ("pid", "pid-mpc"):
            for sensors in ("ideal", "realistic"):
                got[(ctrl, sensors)], col = ours(ctrl, sensors, 2, "numba")
                if (ctrl, sensors) == ("pid", "ideal"):
                    got["samples"] = col.samples
        return got

    # ours before and after RotorPy's flight (a minute or more), their geometric mean against it: the host's
    # speed drifts within a run, and RotorPy's figure is a mean over its whole flight
    before = fly_ours()
    ref = before["samples"]
    flight_s = ref[-1].t_s
    rp = rotorpy_flight(ref, min(seconds, flight_s) if seconds else flight_s)
    after = fly_ours()
    how = f"bench_rotorpy: ours() (numba, best of 2, before and after), rotorpy_flight() over {rp['sim_s']:.1f} s"
    for ctrl, target in (("pid-mpc", 1000), ("pid", 3000)):
        for sensors in ("ideal", "realistic"):
            a, b = before[(ctrl, sensors)], after[(ctrl, sensors)]
            rtf = (a["rtf"] * b["rtf"]) ** 0.5
            ratio = rtf / rp["rtf"]
            row(f"{ctrl} flight loop, {sensors} sensing / RotorPy's", f">= {target:,}x",
                f"{ratio:,.0f}x ({a['rtf']:,.0f}x before, {b['rtf']:,.0f}x after, against {rp['rtf']:.3f}x real "
                "time)", ratio >= target and a["landed"] and b["landed"], how)


def whole_fly() -> None:
    from bench_speed import process  # (the whole `sitl fly` process: sim s over its wall time)

    factors = [process("pid-mpc", "numba")["process_rtf"] for _ in range(3)]
    best, med = max(factors), statistics.median(factors)
    row("whole `sitl fly` process, Table IV pid-mpc", ">= 30x", f"{best:.1f}x best, {med:.1f}x median of 3",
        med >= 30, "bench_speed.process: sitl fly missions/paper_table1.plan --wind table4 --controller pid-mpc")


def held_speed() -> None:
    from autopilot.mission.qgc import load_mission
    from sitl.testing import vehicle

    before = os.environ.get("SITL_KEEP_OUTPUT")
    os.environ["SITL_KEEP_OUTPUT"] = "1"  # (the vehicle's output file: its `held NNx` line)
    try:
        with vehicle(speed=50, controller="pid-mpc", home=load_mission(COAST).home, startup_timeout_s=60) as v:
            r = subprocess.run([sys.executable, "-m", "gcs_scripts.cli", "fly", str(COAST), "--url", v.mavsdk_url,
                                "--timeout", "300", "--quiet"], capture_output=True, text=True, cwd=ROOT,
                               timeout=360)
            out = v.output_path
    finally:
        if before is None:
            del os.environ["SITL_KEEP_OUTPUT"]
        else:
            os.environ["SITL_KEEP_OUTPUT"] = before
    time.sleep(0.3)
    text = out.read_text(errors="replace")
    out.unlink(missing_ok=True)
    m = re.findall(r"at sim ([0-9.]+) s, held ([0-9.]+)x", text)
    if r.returncode != 0 or not m:
        row("sitl run --speed 50 pid-mpc, MAVSDK flies", ">= 47", f"gcs fly exited {r.returncode}", False, "")
        return
    sim_s, held = float(m[-1][0]), float(m[-1][1])
    row("`sitl run --speed 50 --controller pid-mpc`, MAVSDK `gcs fly`", "held >= 47",
        f"{held:.2f}x over {sim_s:.0f} sim-s", held >= 47, f"sitl.testing.vehicle + gcs fly {COAST.name}")


def campaign(controller: str, runs: int, target: float, out: Path, extra: list[str] | None = None) -> None:
    from sitl.campaign import fly_one
    from sitl.campaign_batch import deterministic_view

    cmd = [sys.executable, "-m", "sitl.cli", "campaign", str(PAPER), "--wind", "table3", "--controller", controller,
           "--sensors", "realistic", "--runs", str(runs), "--workers", "2", "--out", str(out), *(extra or [])]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    rates = re.findall(r"([0-9.]+) sim-s/s", r.stderr)
    if not (out / "campaign.json").is_file():
        row(f"{runs:,}-flight {controller} campaign", f">= {target:,.0f} sim-s/s",
            f"exited {r.returncode}: {r.stderr.strip()[-200:]}", False, " ".join(cmd[3:]))
        return
    data = json.loads((out / "campaign.json").read_text())
    sim_s = sum(m["sim_time_s"] for m in data["runs"])
    rate = float(rates[-1]) if rates else float("nan")
    landed = data["aggregate"]["landed"]
    records = {m["seed"]: m for m in data["runs"]}
    sample = [1, runs // 2, runs]
    equal = all(json.loads(json.dumps(deterministic_view(fly_one(str(PAPER), "table3", controller, s, {},
                                                                  "realistic"))))
                == deterministic_view(records[s]) for s in sample)
    row(f"{runs:,}-flight Table III {controller} campaign, realistic sensing", f">= {target:,.0f} sim-s/s",
        f"{rate:,.0f} sim-s/s ({sim_s / wall:,.0f} over the whole process, {wall:.1f} s); {landed}/{runs} landed; "
        f"seeds {sample} {'equal' if equal else 'NOT equal'} to single flights",
        r.returncode == 0 and rate >= target and landed == runs and equal,
        " ".join(cmd[3:]).replace(str(ROOT) + "/", "").replace(str(out), "DIR"))


def cluster(local_out: Path, runs: int = 40) -> None:
    """A scheduler and a two-process worker as separate processes; the campaign's records equal the local one's."""
    from sitl.campaign_batch import deterministic_view
    from sitl.testing import dask_cluster

    work = Path(tempfile.mkdtemp(prefix="must-show-cluster-"))
    try:
        with dask_cluster(work) as address:
            out = work / "out"
            t0 = time.perf_counter()
            r = subprocess.run([sys.executable, "-m", "sitl.cli", "campaign", str(PAPER), "--wind", "table3",
                                "--controller", "pid", "--sensors", "realistic", "--runs", str(runs), "--scheduler",
                                address, "--out", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=600)
            wall = time.perf_counter() - t0
            remote = json.loads((out / "campaign.json").read_text()) if r.returncode == 0 else {"runs": []}
    except RuntimeError as exc:  # (the scheduler did not start)
        row("the same campaign on an existing Dask cluster", "equal results", str(exc), False, "")
        return
    finally:
        shutil.rmtree(work, ignore_errors=True)
    local = {m["seed"]: m for m in json.loads((local_out / "campaign.json").read_text())["runs"]}
    equal = len(remote["runs"]) == runs and all(deterministic_view(m) == deterministic_view(local[m["seed"]])
                                                for m in remote["runs"])
    row("the same campaign on an existing Dask cluster", "equal results",
        f"{len(remote['runs'])} flights in {wall:.1f} s, {'equal' if equal else 'NOT equal'} to the local "
        f"engine's seeds 1-{runs}", equal, "dask scheduler + dask worker --nworkers 2; sitl campaign --scheduler")


def suite() -> None:
    with tempfile.TemporaryDirectory(prefix="must-show-clone-") as d:
        clone = Path(d) / "clone"
        subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
        t0 = time.perf_counter()
        subprocess.run(["make", "venv"], cwd=clone, check=True, capture_output=True)
        venv = time.perf_counter() - t0
        t0 = time.perf_counter()
        r = subprocess.run(["make", "test"], cwd=clone, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        tail = (r.stdout.strip().splitlines() or ["?"])[-1]
    row("`make test` on a fresh clone", "<= 240 s", f"{wall:.0f} s ({tail.strip('= ')}); make venv {venv:.0f} s apart",
        r.returncode == 0 and wall <= 240, "git clone . && make venv && make test")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suite", action="store_true", help="also time make test on a fresh clone (about 6 minutes)")
    ap.add_argument("--rotorpy-s", type=float, default=None, help="seconds of the path RotorPy flies (default all)")
    ap.add_argument("--skip", default="", help="comma-separated: rotorpy, fly, run, campaign, cluster")
    a = ap.parse_args(argv)
    skip = set(a.skip.split(","))
    subprocess.run(["make", "-s", "pyc"], cwd=ROOT, check=True)  # (the project's byte code, as `make test` has it)
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
          f"tree {head.strip()}; load {load()}; {time.strftime('%Y-%m-%d %H:%M:%S')}", flush=True)
    if "rotorpy" not in skip:
        rotorpy(a.rotorpy_s)
    if "fly" not in skip:
        whole_fly()
    if "run" not in skip:
        held_speed()
    tmp = Path(tempfile.mkdtemp(prefix="must-show-"))
    try:
        if "campaign" not in skip:
            campaign("pid-mpc", 400, 500, tmp / "mpc")
            campaign("pid", 1000, 5000, tmp / "pid")
        if "cluster" not in skip:
            if not (tmp / "pid" / "campaign.json").exists():
                campaign("pid", 40, 0, tmp / "pid")
            cluster(tmp / "pid")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    if a.suite:
        suite()
    print("\n| must show | target | measured | met | how |\n|---|---|---|---|---|")
    for what, target, measured, met, how in ROWS:
        print(f"| {what} | {target} | {measured} | {'-' if met is None else ('yes' if met else 'no')} | `{how}` |")
    print(f"\nload at end {load()}; {time.strftime('%H:%M:%S')}")
    return 0 if all(m is not False for *_, m, _ in ROWS) else 1


if __name__ == "__main__":
    raise SystemExit(main())
