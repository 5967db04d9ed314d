"""Generate docs/results.md: the paper's reported figures beside this project's, PID and PID-MPC.

  .venv/bin/python benchmarks/make_results.py [--seeds 5] [--workers 2] [--out docs/results.md] [--json OUT]
                                               [--figures DIR] [--quick]

Flies missions/paper_table1.plan headless (the `sitl fly` code path, through sitl.compare) for: calm air
(seed 1: with ideal sensors and no wind the flight does not depend on the seed), Table III (`table3`) and
Table IV (`table4`) over seeds 1..N with both controllers; then ablations of the MPC (observer off; tracking
term off) and two winds beyond the paper (Dryden moderate, 1-cosine gust). Every number in the page comes
from these runs; the paper's numbers are typed in from its text (§III) and paper-model.md.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from sitl.compare import CONTROLLERS, figure, fly_one, ratios, summarize  # noqa: E402

PLAN = ROOT / "missions" / "paper_table1.plan"
PAPER = {
    "none": {"mean_abs": [0.025, 0.01, 0.043], "att_mean": [0.08, 0.08, 0.06], "u1_mean_n": 18.43,
             "rpm": [5042, 5077], "u23_mean": 0.03, "u4_max": 0.06},
    "table3": {"max_abs": [0.1, 0.28, 0.13], "att_max": [0.2, 0.45, 0.44]},
    "table4": {"max_abs": [0.056, 0.36, 0.27]},
    "recovery_s": 5.0,
}
# the lead's acceptance targets (issue 4)
RATIO_MAX = 0.75
QP_MEDIAN_MAX_MS = 1.0


def _run_all(jobs: list[tuple], workers: int) -> list[dict]:
    if workers <= 1:
        return [fly_one(*j) for j in jobs]
    with ProcessPoolExecutor(max_workers=workers) as ex:
        return list(ex.map(_call, jobs))


def _call(job: tuple) -> dict:
    return fly_one(*job)


def f(v, nd=4) -> str:
    return "-" if v is None else f"{v:.{nd}f}"


def trip(v, nd=4) -> str:
    return " / ".join(f(x, nd) for x in v)


def _model_mismatch_section(path: Path) -> str:
    """The section benchmarks/model_mismatch.py keeps between its markers in an existing page, or ''."""
    from model_mismatch import BEGIN, END

    text = path.read_text(encoding="utf-8") if path.exists() else ""
    i, j = text.find(BEGIN), text.find(END)
    return text[i:j + len(END)] if 0 <= i < j else ""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--extra-seeds", type=int, default=3, help="seeds for ablations and extra winds")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--out", default=str(ROOT / "docs" / "results.md"))
    ap.add_argument("--json", default=None, help="also write every run's metrics here")
    ap.add_argument("--figures", default=None, help="write Fig. 11 per wind into this directory")
    ap.add_argument("--quick", action="store_true", help="2 seeds, 1 extra seed (for trying the script)")
    a = ap.parse_args(argv)
    if a.quick:
        a.seeds, a.extra_seeds = 2, 1
    plan = str(PLAN)
    main_winds = {"none": [1], "table3": list(range(1, a.seeds + 1)), "table4": list(range(1, a.seeds + 1))}
    ablations = {"observer off (MPC_DOB_ENABLE=0)": {"MPC_DOB_ENABLE": 0},
                 "tracking term off (MPC_W_POS=0)": {"MPC_W_POS": 0.0},
                 "tracking weight x10 (MPC_W_POS=10)": {"MPC_W_POS": 10.0},
                 "tracking weight x100 (MPC_W_POS=100)": {"MPC_W_POS": 100.0}}
    extra_winds = ("dryden-moderate", "gust-1cos")
    ex_seeds = list(range(1, a.extra_seeds + 1))
    jobs: list[tuple] = []
    keys: list[tuple] = []
    for w, seeds in main_winds.items():
        for s in seeds:
            for c in CONTROLLERS:
                jobs.append((plan, w, c, s, {}))
                keys.append(("main", w, c, s))
    for name, prm in ablations.items():
        for w in ("table3", "table4"):
            for s in ex_seeds:
                jobs.append((plan, w, "pid-mpc", s, prm))
                keys.append(("ablation", w, name, s))
    for w in extra_winds:
        for s in ex_seeds:
            for c in CONTROLLERS:
                jobs.append((plan, w, c, s, {}))
                keys.append(("extra", w, c, s))
    results = _run_all(jobs, a.workers)
    main_res: dict[str, dict[str, list[dict]]] = {}
    abl: dict[tuple, list[dict]] = {}
    extra: dict[str, dict[str, list[dict]]] = {}
    for k, r in zip(keys, results, strict=True):
        kind, w, c, _ = k
        if kind == "main":
            main_res.setdefault(w, {x: [] for x in CONTROLLERS})[c].append(r)
        elif kind == "ablation":
            abl.setdefault((w, c), []).append(r)
        else:
            extra.setdefault(w, {x: [] for x in CONTROLLERS})[c].append(r)
    if a.figures:
        for w, res in main_res.items():
            figure(res, Path(a.figures) / f"fig11_{w}.png", f"Fig. 11: paper mission, wind {w}")
    text = render(main_res, abl, extra, a)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    kept = _model_mismatch_section(out)
    out.write_text(text, encoding="utf-8")
    from results_sensing import run as sensing_run
    from results_sensing import section as sensing_section
    from results_sensing import write as sensing_write

    n_sensing = min(a.seeds, 3)  # the realistic-sensing tables (benchmarks/results_sensing.py)
    sensing_write(sensing_section(sensing_run(n_sensing, a.workers), n_sensing, a.workers), a.out)
    if kept:  # benchmarks/model_mismatch.py owns that section; a rerun of this script keeps it
        out.write_text(out.read_text(encoding="utf-8").rstrip("\n") + "\n\n" + kept + "\n", encoding="utf-8")
    if a.json:
        dump = {"main": {w: {c: [r["metrics"] for r in v[c]] for c in CONTROLLERS} for w, v in main_res.items()},
                "ablation": {f"{w} | {n}": [r["metrics"] for r in v] for (w, n), v in abl.items()},
                "extra": {w: {c: [r["metrics"] for r in v[c]] for c in CONTROLLERS} for w, v in extra.items()}}
        Path(a.json).write_text(json.dumps(dump, indent=1) + "\n", encoding="utf-8")
    print(f"wrote {a.out}")
    return 0


def render(main_res, abl, extra, a) -> str:
    S = {w: {c: summarize(v[c]) for c in CONTROLLERS} for w, v in main_res.items()}
    R = {w: ratios(v) for w, v in main_res.items()}
    L: list[str] = []
    L += ["# Results: the paper's figures beside this project's", "",
          "Generated by `benchmarks/make_results.py` (do not edit by hand; rerun it). Mission "
          "`missions/paper_table1.plan` (Table I), headless `sitl fly` code path, explicit Euler at 1 ms, ideal "
          f"sensors, controllers `pid` (eq. 13) and `pid-mpc` (eq. 13-17, docs/control.md). Seeds: calm air 1; "
          f"Table III/IV 1..{a.seeds}; ablations and extra winds 1..{a.extra_seeds}. Machine: {platform.machine()}, "
          f"{os.cpu_count()} cores, Python {platform.python_version()}; flights ran {a.workers} at a time, so QP "
          "wall times include whatever else the machine was doing.", ""]
    # ---------------- calm
    c0 = S["none"]
    p = PAPER["none"]
    L += ["## Calm air (paper: Fig. 9-12)", "",
          "| quantity | paper (PID-MPC, MATLAB) | this project PID | this project PID-MPC |", "|---|---|---|---|"]
    L.append(f"| mean abs deviation x / y / z (m) | {trip(p['mean_abs'], 3)} | {trip(c0['pid']['mean_abs'])} | "
             f"{trip(c0['pid-mpc']['mean_abs'])} |")
    L.append(f"| max abs deviation x / y / z (m) | - | {trip(c0['pid']['max_abs'])} | "
             f"{trip(c0['pid-mpc']['max_abs'])} |")
    L.append(f"| rms_3d (m) | - | {f(c0['pid']['rms_3d']['median'])} | {f(c0['pid-mpc']['rms_3d']['median'])} |")
    L.append(f"| mean attitude deviation roll / pitch / yaw (rad) | {trip(p['att_mean'], 2)} | "
             f"{trip(c0['pid']['att_mean'])} | {trip(c0['pid-mpc']['att_mean'])} |")
    u1 = {c: statistics.fmean(r["metrics"]["u1_mean_n"] for r in main_res["none"][c]) for c in CONTROLLERS}
    L.append(f"| mean U1 (N) | {p['u1_mean_n']} | {u1['pid']:.2f} | {u1['pid-mpc']:.2f} |")
    L.append(f"| rotor speed range (rpm, airborne) | {p['rpm'][0]} - {p['rpm'][1]} | "
             f"{c0['pid']['rpm'][0]:.0f} - {c0['pid']['rpm'][1]:.0f} | "
             f"{c0['pid-mpc']['rpm'][0]:.0f} - {c0['pid-mpc']['rpm'][1]:.0f} |")
    L.append(f"| mean abs U2 / U3 / U4 (N m) | {p['u23_mean']} / {p['u23_mean']} / up to {p['u4_max']} | "
             f"{trip(c0['pid']['u_mean_abs'][1:])} | {trip(c0['pid-mpc']['u_mean_abs'][1:])} |")
    L.append("")
    # ---------------- winds
    for w, title in (("table3", "Table III random wind (eq. 6-7; paper Fig. 13-15)"),
                     ("table4", "Table IV deterministic wind (eq. 8-10; paper Fig. 16-18)")):
        s = S[w]
        p = PAPER[w]
        L += [f"## {title}", "", "| quantity | paper (PID-MPC) | PID | PID-MPC |", "|---|---|---|---|"]
        L.append(f"| max abs deviation x / y / z (m), worst seed | {trip(p['max_abs'], 3)} | "
                 f"{trip(s['pid']['max_abs'])} | {trip(s['pid-mpc']['max_abs'])} |")
        L.append(f"| mean abs deviation x / y / z (m) | - | {trip(s['pid']['mean_abs'])} | "
                 f"{trip(s['pid-mpc']['mean_abs'])} |")
        L.append(f"| rms_3d median / max over seeds (m) | - | {f(s['pid']['rms_3d']['median'])} / "
                 f"{f(s['pid']['rms_3d']['max'])} | {f(s['pid-mpc']['rms_3d']['median'])} / "
                 f"{f(s['pid-mpc']['rms_3d']['max'])} |")
        att = trip(p["att_max"], 2) if "att_max" in p else "-"
        L.append(f"| max attitude deviation roll / pitch / yaw (rad) | {att} | {trip(s['pid']['att_max'])} | "
                 f"{trip(s['pid-mpc']['att_max'])} |")
        L.append(f"| recovery time median / max (s) | up to {PAPER['recovery_s']:.0f} (\"response delay\") | "
                 f"{f(s['pid']['recovery_s']['median'], 2)} / {f(s['pid']['recovery_s']['max'], 2)} | "
                 f"{f(s['pid-mpc']['recovery_s']['median'], 2)} / {f(s['pid-mpc']['recovery_s']['max'], 2)} |")
        L.append(f"| rotor speed range (rpm) | - | {s['pid']['rpm'][0]:.0f} - {s['pid']['rpm'][1]:.0f} | "
                 f"{s['pid-mpc']['rpm'][0]:.0f} - {s['pid-mpc']['rpm'][1]:.0f} |")
        q = s["pid-mpc"]
        L.append(f"| QP solve median / p99 (ms); fallbacks / solves | - | - | {f(q['qp_ms']['median'], 3)} / "
                 f"{f(q['qp_ms']['p99'], 3)}; {q['fallbacks']} / {q['solves']} |")
        L += ["", f"rms_3d ratio PID-MPC / PID per seed: {', '.join(f'{x:.3f}' for x in R[w])}; median "
              f"**{statistics.median(R[w]):.3f}**.", ""]
        L += ["| seed | rms_3d PID | rms_3d PID-MPC | max x/y/z PID | max x/y/z PID-MPC | recovery PID / MPC (s) |"
              " QP median / p99 (ms) | fallbacks |", "|---|---|---|---|---|---|---|---|"]
        for rp, rm in zip(main_res[w]["pid"], main_res[w]["pid-mpc"], strict=True):
            mp, mm = rp["metrics"], rm["metrics"]
            st = mm["mpc"]["solve_time_ms"]
            L.append(f"| {mp['seed']} | {f(mp['deviation_m']['rms_3d'])} | {f(mm['deviation_m']['rms_3d'])} | "
                     f"{trip(mp['deviation_m']['max_abs'], 3)} | {trip(mm['deviation_m']['max_abs'], 3)} | "
                     f"{f(mp['recovery_time_s'], 2)} / {f(mm['recovery_time_s'], 2)} | {f(st['median'], 3)} / "
                     f"{f(st['p99'], 3)} | {mm['mpc']['fallbacks']} |")
        L.append("")
    # ---------------- targets
    L += ["## Acceptance checks (issue 4)", "", "| check | target | measured | |", "|---|---|---|---|"]

    def chk(name, target, measured, ok):
        L.append(f"| {name} | {target} | {measured} | {'pass' if ok else '**FAIL**'} |")

    for w in ("table3", "table4"):
        med = statistics.median(R[w])
        chk(f"{w}: median rms_3d ratio PID-MPC / PID", f"<= {RATIO_MAX}", f"{med:.3f}", med <= RATIO_MAX)
        mx = S[w]["pid-mpc"]["max_abs"]
        lim = PAPER[w]["max_abs"]
        chk(f"{w}: PID-MPC worst max_abs x / y / z (m)", f"<= {trip(lim, 3)}", trip(mx),
            all(m <= t for m, t in zip(mx, lim, strict=True)))
    half = [x / 2 for x in PAPER["none"]["mean_abs"]]
    got = S["none"]["pid-mpc"]["mean_abs"]
    chk("calm: PID-MPC mean abs deviation x / y / z (m)", f"<= {trip(half, 4)} (half the paper's)", trip(got),
        all(m <= t for m, t in zip(got, half, strict=True)))
    qmed = statistics.median(r["metrics"]["mpc"]["solve_time_ms"]["median"] for w in main_res
                             for r in main_res[w]["pid-mpc"])
    chk("median QP solve (median over runs of metrics' mpc.solve_time_ms.median)", f"<= {QP_MEDIAN_MAX_MS} ms",
        f"{qmed:.3f} ms", qmed <= QP_MEDIAN_MAX_MS)
    L.append("")
    # ---------------- ablations and extra winds
    L += ["## What earns the improvement (ablations and weights, PID-MPC only)", "",
          "The defaults of the MPC weights are the parameter table's; the rows below change one parameter each.", "",
          "| wind | variant | rms_3d median (m) | max x / y / z (m) | max roll / pitch (rad) | mean abs U2 / U3 (N m) "
          "| QP median (ms) | median ratio to PID (same seeds) |",
          "|---|---|---|---|---|---|---|---|"]
    for w in ("table3", "table4"):
        pid_by_seed = {r["metrics"]["seed"]: r["metrics"]["deviation_m"]["rms_3d"] for r in main_res[w]["pid"]}
        full = [r for r in main_res[w]["pid-mpc"] if r["metrics"]["seed"] <= a.extra_seeds]
        rows = [("full (default parameters)", full)] + [(n, v) for (ww, n), v in abl.items() if ww == w]
        for name, runs in rows:
            s = summarize(runs)
            rr = [r["metrics"]["deviation_m"]["rms_3d"] / pid_by_seed[r["metrics"]["seed"]] for r in runs
                  if r["metrics"]["seed"] in pid_by_seed]
            L.append(f"| {w} | {name} | {f(s['rms_3d']['median'])} | {trip(s['max_abs'])} | "
                     f"{trip(s['att_max'][:2])} | {trip(s['u_mean_abs'][1:3])} | {f(s['qp_ms']['median'], 3)} | "
                     f"{f(statistics.median(rr), 3) if rr else '-'} |")
    def med_ratio(w, runs):
        pid_by_seed = {r["metrics"]["seed"]: r["metrics"]["deviation_m"]["rms_3d"] for r in main_res[w]["pid"]}
        return statistics.median(r["metrics"]["deviation_m"]["rms_3d"] / pid_by_seed[r["metrics"]["seed"]]
                                 for r in runs)

    off = {w: med_ratio(w, abl[(w, "observer off (MPC_DOB_ENABLE=0)")]) for w in ("table3", "table4")}
    hi = {w: med_ratio(w, abl[(w, "tracking weight x100 (MPC_W_POS=100)")]) for w in ("table3", "table4")}
    L += ["", "Reading: without the observer the upper level only previews the reference and the inner-loop lag, "
          f"and keeps {off['table3']:.2f} (table3) and {off['table4']:.2f} (table4) of the PID's rms_3d. The "
          "observer's estimate in the prediction earns most of the improvement. At the table's default weights "
          "(MPC_W_POS 1 per m^2 against MPC_W_U 0.01) millimetre errors cost little, so the tracking term adds "
          "little; with MPC_W_POS = 100 the prediction removes much of the rest "
          f"(ratio {hi['table3']:.2f} and {hi['table4']:.2f}), with more attitude activity.", ""]
    L += ["## Beyond the paper: Dryden (MIL-F-8785C) moderate turbulence and a 1-cosine gust", "",
          "| wind | controller | rms_3d median (m) | max x / y / z (m) | recovery median (s) | median ratio |",
          "|---|---|---|---|---|---|"]
    for w, res in extra.items():
        rr = ratios(res)
        for c in CONTROLLERS:
            s = summarize(res[c])
            L.append(f"| {w} | {c} | {f(s['rms_3d']['median'])} | {trip(s['max_abs'])} | "
                     f"{f(s['recovery_s']['median'], 2)} | {f(statistics.median(rr), 3) if c == 'pid-mpc' else ''} |")
    if "dryden-moderate" in extra:
        dm = extra["dryden-moderate"]
        worst = max(dm["pid-mpc"], key=lambda r: r["metrics"]["deviation_m"]["rms_3d"])["metrics"]
        fb = sum(r["metrics"]["mpc"]["fallbacks"] for r in dm["pid-mpc"])
        sv = sum(r["metrics"]["mpc"]["solves"] for r in dm["pid-mpc"])
        L += ["", f"Dryden moderate at 5 m has gusts of several m/s for seconds; in its worst seed ({worst['seed']}) "
              "the load asks for more horizontal acceleration than the 35 degree tilt limit allows and both "
              f"controllers are carried off the track (PID-MPC max deviation {trip(worst['deviation_m']['max_abs'], 2)}"
              f" m). There the QP's hard rows are infeasible and the step falls back to the PID: {fb} of {sv} "
              "solves over these seeds."]
    L.append("")
    L += inconsistencies(S, u1)
    return "\n".join(L) + "\n"


def inconsistencies(S, u1) -> list[str]:
    m, g, kf = 1.5, 9.81, 8.048e-6
    w_paper = 5060.0 * 2.0 * math.pi / 60.0
    lift = 4.0 * kf * w_paper ** 2
    w_hover = math.sqrt(m * g / (4.0 * kf))
    kf_needed = 18.43 / (4.0 * w_paper ** 2)
    return [
        "## Where the paper's numbers cannot be matched, and why", "",
        f"1. **Rotor speed vs thrust.** With Table II's k_f = 8.048e-6 N s^2, four rotors at the paper's ~5060 rpm "
        f"({w_paper:.0f} rad/s) lift 4 k_f w^2 = {lift:.2f} N, but the 1.5 kg vehicle weighs m g = {m * g:.2f} N. "
        f"Hover needs w = sqrt(m g / 4 k_f) = {w_hover:.0f} rad/s = {w_hover * 60 / (2 * math.pi):.0f} rpm, which is "
        f"what this project flies at ({S['none']['pid-mpc']['rpm'][0]:.0f} - {S['none']['pid-mpc']['rpm'][1]:.0f} "
        "rpm airborne, including the climb, the descent and the touchdown transient).",
        f"2. **Mean U1.** The paper's mean lift 18.43 N is not m g = {m * g:.2f} N. The mission starts and ends at "
        "rest on the ground, so the mean vertical acceleration over it is zero and the mean U1 is m g plus the "
        "small share the tilt and the vertical drag take; a mean of 18.43 N would be a net 2.5 m/s^2 upward for "
        f"50 s. This project measures {u1['pid']:.2f} N (PID) and {u1['pid-mpc']:.2f} N (PID-MPC). 18.43 N at "
        f"5060 rpm would need k_f = {kf_needed:.3e} N s^2, about twice Table II's: the three figures (k_f, rpm, "
        "U1) cannot all hold with Table II, and this project keeps Table II (the model is never tuned to a number).",
        "3. **Calm-air accuracy.** The paper's mean deviations (2.5 / 1 / 4.3 cm) and mean attitude deviations "
        "(0.08 / 0.06 rad) are those of a loosely tuned MATLAB loop whose gains the paper does not give. The "
        "reference never asks for more than a few degrees of tilt, so 0.08 rad of mean attitude deviation is larger "
        "than the whole attitude excursion the trajectory needs. This project's PID (docs/pid.md) is tuned against "
        "the same plant to millimetres; the comparison that means something is PID against PID-MPC on the same "
        "plant, not either against the paper's absolute numbers.",
        "4. **Eq. 17 alone is not a well-posed QP.** J = sum ||y_d - y||^2 has no term in the decision variable's "
        "size, so its minimiser is unbounded or arbitrary wherever the constraints are inactive. docs/control.md "
        "adds effort and rate terms (MPC_W_U, MPC_W_DU) as the paper's Fig. 12 discussion (\"suppresses jumps in "
        "U^PID\") implies.",
        "5. **Table II's unit for k_f** is printed N m s^2; a lift coefficient is N s^2 (F = k_f w^2). Eq. 7's "
        "Gaussian lacks the square in its exponent, and Table IV's Phi columns are misprinted (docs/wind.md).",
        "6. **Wind load units.** The paper writes Phi in newtons but subtracts it from accelerations in eq. 2; the "
        "project applies Phi / m (paper-model.md), so its disturbance accelerations are those of a 1.5 kg vehicle "
        "with mu = diag(0.1, 0.1, 0.2) N s^2/m^2 (the paper gives no mu).",
        "7. **Recovery time.** The paper reports a response delay of up to 5 s without defining it. This project's "
        "`recovery_time_s` runs from the peak wind speed until the 3-D deviation is back within twice its calm "
        "level (at least 2 mm) for 1 s (autopilot/mission/metrics.py); with millimetre calm levels that threshold "
        "is strict, and a wind that stays on after its peak keeps the clock running.",
        "",
    ]


if __name__ == "__main__":
    sys.exit(main())
