"""The realistic-sensing part of docs/results.md: the paper mission flown on the sensor models and the onboard
EKF (`--sensors realistic`) beside the same flights on the true state (`--sensors ideal`), with estimation
error beside tracking error, and wind-plus-fault cases (GPS off at 22 s, motor 1 at 50 % thrust at 30 s).

  .venv/bin/python benchmarks/results_sensing.py [--seeds 3] [--workers 2] [--out docs/results.md]

Rewrites only the section between the SENSING markers of the page (appends it when absent), so it can be
regenerated without the slower full `benchmarks/make_results.py`, which calls `section()` too.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from sitl.compare import CONTROLLERS  # noqa: E402

PLAN = str(ROOT / "missions" / "paper_table1.plan")
BEGIN, END = "<!-- SENSING:BEGIN -->", "<!-- SENSING:END -->"
WINDS = ("none", "table3", "table4")
FAULTS = {"GPS off at 22 s": ("22:gps:off",), "motor 1 at 50 % thrust at 30 s": ("30:motor1:0.5",)}


def _call(job: tuple) -> dict:
    """One headless flight: the run's metrics plus what the tables add (touchdown speed, landing error to P5,
    the largest roll/pitch after a fault, the failure detector and Descend)."""
    import math

    from autopilot.mission.qgc import load_mission
    from sitl.faults import parse_inject
    from sitl.sim import SampleCollector, SimConfig, Simulation, fly_headless, run_metrics

    plan, wind, controller, seed, sensors, faults = job
    mission = load_mission(plan)
    sim = Simulation(SimConfig(mission=mission, wind=wind, controller=controller, seed=seed, sensors=sensors,
                               params={"CTRL_TYPE": 0} if controller == "pid" else {}, mission_name=Path(plan).name,
                               faults=[parse_inject(f) for f in faults]))
    col = SampleCollector()
    sim.sinks.append(col)
    wall = fly_headless(sim)
    m = run_metrics(sim, col, wall, Path(plan).name)
    t_fault = min((float(f.split(":")[0]) for f in faults), default=0.0)
    after = [x for x in col.samples if x.t_s >= t_fault]
    m["rp_max_deg"] = math.degrees(max(max(abs(x.euler_rad[0]), abs(x.euler_rad[1])) for x in after))
    vz, touch, ground = [], None, None
    airborne = False
    for x in col.samples:  # the first contact after flight: the fastest sink over the 0.1 s before it
        airborne = airborne or x.pos_m[2] > 0.05
        if airborne and x.pos_m[2] <= 1e-9:
            touch, ground = -min(v[2] for v in vz[-10:]), max(math.hypot(v[0], v[1]) for v in vz[-10:])
            break
        vz.append(x.vel_mps)
    m["touchdown_mps"], m["touchdown_ground_mps"] = touch, ground
    p5 = [i for i in mission.items if i.x != 0.0][-1]
    ex, ey = sim.autopilot.frame.horizontal_enu(p5.x, p5.y)
    last = col.samples[-1].pos_m
    m["p5_error_m"] = math.hypot(last[0] - ex, last[1] - ey)
    texts = [text for _, _, text in col.events]
    m["fd_tripped"] = any(t.startswith("Critical failure detected") for t in texts)
    m["descend"] = "mode: DESCEND" in texts
    return m


def run(seeds: int, workers: int) -> dict:
    jobs, keys = [], []
    for w in WINDS:
        for s in range(1, seeds + 1):
            for c in CONTROLLERS:
                for sensors in ("ideal", "realistic"):
                    if sensors == "ideal" and w == "none" and s > 1:
                        continue  # ideal sensing in calm air does not depend on the seed
                    jobs.append((PLAN, w, c, s, sensors, ()))
                    keys.append(("main", w, c, sensors))
    for name, faults in FAULTS.items():
        for s in range(1, seeds + 1):
            for c in CONTROLLERS:
                jobs.append((PLAN, "table4", c, s, "realistic", faults))
                keys.append(("fault", name, c, "realistic"))
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers) as ex:
            results = list(ex.map(_call, jobs))
    else:
        results = [_call(j) for j in jobs]
    out: dict = {}
    for k, m in zip(keys, results, strict=True):
        out.setdefault(k, []).append(m)
    return out


def _f(v: float | None, nd: int = 3) -> str:
    return "-" if v is None or v != v else f"{v:.{nd}f}"


def _ms(xs: list, nd: int = 3) -> str:
    """mean +- sample standard deviation over the seeds (the mean alone for one seed)."""
    xs = [x for x in xs if x is not None]
    if not xs:
        return "-"
    if len(xs) == 1:
        return _f(xs[0], nd)
    return f"{_f(statistics.fmean(xs), nd)} ± {_f(statistics.stdev(xs), nd)}"


def _row(label: str, ms: list[dict]) -> str:
    mx = [max(m["deviation_m"]["max_abs"][i] for m in ms) for i in range(3)]
    rms = _ms([m["deviation_m"]["rms_3d"] for m in ms])
    landed = sum(1 for m in ms if m["landed"])
    ee = [m.get("estimation_error") for m in ms if m.get("estimation_error")]
    if ee:
        ep = f"{_ms([e['position_m']['mean'] for e in ee])} / {_f(max(e['position_m']['max'] for e in ee))}"
        ea = f"{_ms([e['attitude_rad']['mean'] for e in ee], 4)} / " \
             f"{_f(max(e['attitude_rad']['max'] for e in ee), 4)}"
    else:
        ep = ea = "0 (truth)"
    td = f"{_ms([m['touchdown_mps'] for m in ms], 2)} / {_ms([m['touchdown_ground_mps'] for m in ms], 2)}"
    p5 = f"{_ms([m['p5_error_m'] for m in ms], 2)} / {_f(max(m['p5_error_m'] for m in ms), 2)}"
    return (f"| {label} | {rms} | {' / '.join(_f(v) for v in mx)} | {ep} | {ea} | {landed}/{len(ms)} | {p5} | "
            f"{td} |")


def _fault_row(label: str, ms: list[dict]) -> str:
    base = _row(label, ms)
    rp = _f(max(m["rp_max_deg"] for m in ms), 1)
    fd = sum(1 for m in ms if m["fd_tripped"])
    de = sum(1 for m in ms if m["descend"])
    return f"{base} {rp} | {fd}/{len(ms)} | {de}/{len(ms)} |"


HDR = ("| case | rms 3-D m | max abs dev x/y/z m | est. pos err mean / max m | est. att err mean / max rad | "
       "landed | landing error to P5 mean / max m | touchdown sink / ground speed m/s |")
SEP = "|---|---|---|---|---|---|---|---|"


def section(res: dict, seeds: int, workers: int) -> str:
    L = [BEGIN, "## Realistic sensing: the same mission on sensors and an onboard estimator", "",
         "Generated by `benchmarks/results_sensing.py` (also called by `make_results.py`). Everything above this "
         "section flies on the true state, the paper's assumption (`--sensors ideal`). Here the flight software "
         "sees only the simulated IMU (500 Hz), GPS (8 Hz, 110 ms late, 0.3 m wandering error), barometer and "
         "magnetometer and flies on its own error-state EKF (`--sensors realistic`, the CLI default; models, "
         "figures and sources: docs/sensing.md). Deviation is the true position against the reference, as above; "
         "estimation error is the EKF's estimate against the truth over the same window; the landing error is "
         "the true horizontal distance from P5 at the end; the touchdown sink and ground speed are the fastest "
         "vertical and horizontal speeds over the 0.1 s before the first ground contact. Values a ± b are the "
         "mean and the standard deviation over seeds "
         f"1..{seeds} (ideal calm air: seed 1 only); maxima are over all seeds.", "",
         f"Command: `.venv/bin/python benchmarks/results_sensing.py --seeds {seeds}`. Machine: "
         f"{platform.machine()}, {os.cpu_count()} cores shared with other work, Python {platform.python_version()}, "
         f"{workers} flights at a time.", "",
         "The ideal rows below are the same flights as the tables above (same code, same seeds), repeated here "
         "beside their realistic-sensing twins.", "", HDR, SEP]
    for w in WINDS:
        for c in CONTROLLERS:
            for sensors in ("ideal", "realistic"):
                ms = res.get(("main", w, c, sensors))
                if ms:
                    L.append(_row(f"{w}, {c}, {sensors}", ms))
    L += ["", "### Wind plus a fault (Table IV wind, realistic sensing)", "",
          HDR + " max abs roll / pitch after the fault deg | failure detector tripped | Descend |",
          SEP + "---|---|---|"]
    for name in FAULTS:
        for c in CONTROLLERS:
            ms = res.get(("fault", name, c, "realistic"))
            if ms:
                L.append(_fault_row(f"{name}, {c}", ms))
    L += ["", READING, "", END]
    return "\n".join(L) + "\n"


READING = (
    "What changes against ideal sensing: the tracking error is now set by what the vehicle knows, not by the "
    "controller. The GPS's slowly wandering error (a first-order Gauss-Markov process, 0.3 m per axis, 30 s) "
    "moves the estimate, and the vehicle follows its estimate: horizontal deviations grow from millimetres to "
    "decimetres, the landing point is off P5 by about the GPS error, and the PID-MPC's advantage over the PID "
    "(rms ratio 0.12-0.30 on the true state) all but disappears, because the error it could remove is now "
    "smaller than the error in what it is told. Height comes from the barometer (EKF2's height reference), so "
    "the vertical error stays at centimetres. The observer reads a noisy, biased accelerometer through the "
    "estimator; it still absorbs steady loads. "
    "GPS off at 22 s: the EKF dead-reckons on the IMU and says so (`EKF2: GPS data stopped`, 0.9 s after the "
    "last fix), flags the horizontal position invalid after EKF2_NOAID_TOUT (5 s), and the commander descends "
    "after COM_POS_FS_DELAY (1 s) as PX4's COM_POS_FS chain does (Descend: level, no position correction, "
    "vertical speed from the land speed profile on the baro height: MPC_LAND_SPEED, then MPC_LAND_CRWL below "
    "MPC_LAND_ALT3). It touches down at the crawl speed or slower, no harder than the normal landings above "
    "(their first contact comes at 0.1-0.5 m/s, depending on which way the baro error lies: the landing "
    "quintic arrives at the baro zero at rest, then creeps at 0.35 m/s). Where it lands is where its coasting "
    "and the wind carried it, metres to tens of metres from P5, and it arrives with that drift as ground "
    "speed (up to a few m/s), since nothing measures the horizontal position or velocity any more. "
    "Motor 1 at 50 % thrust at 30 s: the attitude integrators learn the missing torque and PX4's mixer gives "
    "yaw up first, so the vehicle flies on and lands like an undamaged one, after a transient of tens of "
    "degrees of roll and pitch below the failure detector's 60 deg.")


def write(text_section: str, out: str) -> None:
    p = Path(out)
    page = p.read_text(encoding="utf-8") if p.exists() else ""
    if BEGIN in page and END in page:
        head, rest = page.split(BEGIN, 1)
        _, tail = rest.split(END, 1)
        page = head + text_section.rstrip("\n") + tail
    else:
        page = page.rstrip("\n") + "\n\n" + text_section
    p.write_text(page, encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--out", default=str(ROOT / "docs" / "results.md"))
    a = ap.parse_args(argv)
    write(section(run(a.seeds, a.workers), a.seeds, a.workers), a.out)
    print(f"wrote the sensing section of {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
