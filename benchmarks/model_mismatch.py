"""The model-mismatch study: the paper's "adaptive" claim, tested with a vehicle that differs from the airframe
model the flight software believes (AP_* left at Table II, the world's SIM_* changed).

  .venv/bin/python benchmarks/model_mismatch.py [--seeds 3] [--workers 2] [--out docs/results.md]

Cases: nominal; mass +30 % (SIM_MASS 1.95 kg); drag x2 (SIM_MU_X/Y/Z 0.2, 0.2, 0.4); motor 1 at 85 % thrust
(`--inject 0:motor1:0.85`, the world's motor fault). Each in Table III and Table IV wind, PID and PID-MPC,
seeds 1..N, headless flights of missions/paper_table1.plan (the `sitl fly` path). The table replaces the
section between the markers below in docs/results.md (the rest of the page is make_results.py's).
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from autopilot.mission.qgc import load_mission  # noqa: E402
from sitl.faults import parse_inject  # noqa: E402
from sitl.sim import SampleCollector, SimConfig, Simulation, fly_headless, run_metrics  # noqa: E402

PLAN = str(ROOT / "missions" / "paper_table1.plan")
CASES = {
    "nominal": {},
    "mass +30 %": {"SIM_MASS": 1.95},
    "drag x2": {"SIM_MU_X": 0.2, "SIM_MU_Y": 0.2, "SIM_MU_Z": 0.4},
    "motor 1 at 85 %": {},
}
FAULTS = {"motor 1 at 85 %": ["0:motor1:0.85"]}
WINDS = ("table3", "table4")
CONTROLLERS = ("pid", "pid-mpc")
BEGIN, END = "<!-- model-mismatch:begin -->", "<!-- model-mismatch:end -->"


def _job(args):
    case, wind, controller, seed = args
    params = dict(CASES[case])
    if controller == "pid":
        params["CTRL_TYPE"] = 0
    cfg = SimConfig(mission=load_mission(PLAN), wind=wind, controller=controller, seed=seed, params=params,
                    mission_name="paper_table1.plan", faults=[parse_inject(f) for f in FAULTS.get(case, [])])
    sim = Simulation(cfg)
    col = SampleCollector()
    sim.sinks.append(col)
    wall = fly_headless(sim, max_sim_s=200.0)  # the mission takes ~70 s: a flight that never lands stops here
    m = run_metrics(sim, col, wall, "paper_table1.plan")
    return {"case": case, "wind": wind, "controller": controller, "seed": seed, "rms_3d": m["deviation_m"]["rms_3d"],
            "max_abs": max(m["deviation_m"]["max_abs"]), "mean_z": m["deviation_m"]["mean_abs"][2],
            "landed": m["landed"], "final_m": m["final_position_error_m"]}


def table(rows: list[dict], seeds: int) -> str:
    out = ["| case | wind | PID rms 3D (m) | PID-MPC rms 3D (m) | ratio MPC/PID | PID max (m) | PID-MPC max (m) "
           "| PID mean abs z (m) | PID-MPC mean abs z (m) | all landed within 1 m of P5 |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for case in CASES:
        for wind in WINDS:
            sel = {c: [r for r in rows if r["case"] == case and r["wind"] == wind and r["controller"] == c]
                   for c in CONTROLLERS}
            rms = {c: statistics.mean(r["rms_3d"] for r in sel[c]) for c in CONTROLLERS}
            mx = {c: max(r["max_abs"] for r in sel[c]) for c in CONTROLLERS}
            mz = {c: statistics.mean(r["mean_z"] for r in sel[c]) for c in CONTROLLERS}
            ok = all(r["landed"] and r["final_m"] < 1.0 for c in CONTROLLERS for r in sel[c])
            out.append(f"| {case} | {wind} | {rms['pid']:.4f} | {rms['pid-mpc']:.4f} | "
                       f"{rms['pid-mpc'] / rms['pid']:.2f} | {mx['pid']:.3f} | {mx['pid-mpc']:.3f} | "
                       f"{mz['pid']:.4f} | {mz['pid-mpc']:.4f} | {'yes' if ok else 'NO'} |")
    return "\n".join(out)


def findings(rows: list[dict]) -> str:
    """What the table says, in words (computed from the same rows)."""
    def mean(case, wind, c, key="rms_3d"):
        return statistics.mean(r[key] for r in rows if r["case"] == case and r["wind"] == wind
                               and r["controller"] == c)

    ratios = {(case, w): mean(case, w, "pid-mpc") / mean(case, w, "pid") for case in CASES for w in WINDS}
    worst = max(ratios, key=ratios.get)
    best = min(ratios, key=ratios.get)
    lines = [
        f"- PID-MPC tracks closer than PID in {sum(r < 1.0 for r in ratios.values())} of {len(ratios)} case/wind "
        f"pairs; its rms ratio to PID runs from {ratios[best]:.2f} ({best[0]}, {best[1]}) to "
        f"{ratios[worst]:.2f} ({worst[0]}, {worst[1]}).",
        "- A heavier vehicle than believed: PID's mean |z| error grows from "
        f"{mean('nominal', 'table4', 'pid', 'mean_z'):.4f} m to {mean('mass +30 %', 'table4', 'pid', 'mean_z'):.4f} m"
        " (its integrator has to learn the missing thrust), PID-MPC's from "
        f"{mean('nominal', 'table4', 'pid-mpc', 'mean_z'):.4f} m to "
        f"{mean('mass +30 %', 'table4', 'pid-mpc', 'mean_z'):.4f} m: the disturbance observer takes the weight "
        "error as a disturbance, which is the adaptive part working.",
        "- A weak motor (motor 1 at 85 %, Table IV): PID rms "
        f"{mean('nominal', 'table4', 'pid'):.4f} -> {mean('motor 1 at 85 %', 'table4', 'pid'):.4f} m, PID-MPC "
        f"{mean('nominal', 'table4', 'pid-mpc'):.4f} -> {mean('motor 1 at 85 %', 'table4', 'pid-mpc'):.4f} m. "
        "The error is a torque, which the outer-loop observer (a force estimate) does not model; the attitude "
        "integrators (PX4's rate-loop I, docs/pid.md) hold it for both controllers, and what remains is the "
        "transient while they learn it.",
        "- Every flight landed within 1 m of P5 (ideal sensing, the paper's assumption; the mismatch is the only "
        "imperfection here)." if all(r["landed"] and r["final_m"] < 1.0 for r in rows) else
        "- Not every flight landed within 1 m of P5 (see the last column).",
    ]
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=str(ROOT / "docs" / "results.md"))
    a = ap.parse_args()
    jobs = [(case, wind, c, seed) for case in CASES for wind in WINDS for c in CONTROLLERS
            for seed in range(1, a.seeds + 1)]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=a.workers) as ex:
        rows = list(ex.map(_job, jobs))
    wall = time.perf_counter() - t0
    body = "\n".join([
        BEGIN,
        "## Model mismatch: the vehicle differs from the airframe model the autopilot believes",
        "",
        "The flight software's airframe model (AP_*: mass, inertia, k_f, k_m, drag, motor lag) stays at Table II;",
        "the world (SIM_*) changes. rms 3D = root of the summed per-axis rms deviation from the reference over the",
        f"mission; max = largest per-axis |deviation|; means over seeds 1..{a.seeds}. Regenerate with",
        f"`.venv/bin/python benchmarks/model_mismatch.py --seeds {a.seeds}` ({len(jobs)} headless flights, "
        f"{wall:.0f} s wall on {platform.machine()} {platform.python_version()}, shared machine).",
        "",
        table(rows, a.seeds),
        "",
        findings(rows),
        "",
        END,
    ])
    out = Path(a.out)
    text = out.read_text(encoding="utf-8") if out.exists() else ""
    if BEGIN in text and END in text:
        text = text[:text.index(BEGIN)] + body + text[text.index(END) + len(END):]
    else:
        text = text.rstrip("\n") + "\n\n" + body + "\n"
    out.write_text(text, encoding="utf-8")
    print(table(rows, a.seeds))
    print(findings(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
