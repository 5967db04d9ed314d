"""`sitl`: the simulated vehicle's command line (contracts.md).

  sitl fly PLAN [--wind NAME|FILE.toml] [--controller pid|pid-mpc] [--seed N] [--dt 0.001]
                [--integrator euler|rk4] [--metrics OUT.json] [--log OUT.mcap] [--param NAME=VALUE ...]
  sitl run ...            the MAVLink vehicle (sitl/vehicle.py)
  sitl wind show|fit ...  wind scenarios (sitl/wind/cli.py)
  sitl compare ...        PID vs PID-MPC
  sitl log recover ...    MCAP crash recovery
  sitl params             the parameter table

Errors are one line on stderr with a non-zero exit code, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

EXIT_USAGE = 2
EXIT_INPUT = 3  # bad plan, wind file or parameter
EXIT_FLIGHT = 4  # the flight did not end as the plan says


class CliError(Exception):
    def __init__(self, message: str, code: int = EXIT_INPUT) -> None:
        super().__init__(message)
        self.code = code


def _add_common_flight_args(p: argparse.ArgumentParser, default_controller: str = "pid-mpc") -> None:
    p.add_argument("--wind", default="none", help="built-in scenario name or scenario .toml (default none)")
    p.add_argument("--controller", default=default_controller, choices=["pid", "pid-mpc"],
                   help="controller (default pid-mpc)")
    p.add_argument("--seed", type=int, default=0, help="random seed (wind, sensors); default 0")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="set a parameter from the table (repeatable; see `sitl params`)")
    p.add_argument("--params", metavar="FILE", help="parameter file: NAME VALUE per line (or a QGC export)")
    p.add_argument("--log", metavar="OUT.mcap", help="write an MCAP flight log")
    p.add_argument("--sensors", default="realistic", choices=["realistic", "ideal"],
                   help="realistic: IMU/GPS/baro/mag models and the onboard EKF (default); ideal: the true state "
                        "(the paper's assumption)")
    p.add_argument("--inject", action="append", default=[], metavar="T:UNIT:TYPE",
                   help="inject a failure at sim time T s (repeatable): e.g. 22:gps:off, 30:motor1:0.5, "
                        "40:battery:off; units gyro accel mag baro gps motorN battery, types ok off stuck wrong "
                        "intermittent")
    p.add_argument("--ulog", nargs="?", const="", metavar="OUT.ulg",
                   help="also write a PX4 ULog (no file name: next to the --log file, suffix .ulg)")
    p.add_argument("--foxglove", nargs="?", const="127.0.0.1:8765", metavar="HOST:PORT",
                   help="serve the flight live to Foxglove (WebSocket; default 127.0.0.1:8765)")
    p.add_argument("--core", choices=["python", "numba"], default=None,
                   help="numba (compiled, the reference's results) or python (the readable reference, step by "
                        "step); default $SITL_CORE or numba")


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The whole parser; given the command line, only the plugged sub-command it names is imported (its
    module may pull in pymavlink, MCAP or dask: a headless `sitl fly` need not pay for them). The others get a
    placeholder with their one-line help, so `sitl --help` still lists every command."""
    ap = argparse.ArgumentParser(prog="sitl", description="MAVLink SITL quadcopter emulator")
    sub = ap.add_subparsers(dest="cmd", required=True)
    fly = sub.add_parser("fly", help="fly a plan headless, as fast as the CPU allows")
    fly.add_argument("plan", help="QGC .plan or .waypoints file")
    _add_common_flight_args(fly)
    fly.add_argument("--dt", type=float, default=0.001, help="physics step in s (default 0.001)")
    fly.add_argument("--integrator", default="euler", choices=["euler", "rk4"])
    fly.add_argument("--metrics", metavar="OUT.json", help="write the metrics JSON here")
    fly.add_argument("--quiet", action="store_true", help="print nothing but errors")
    prm = sub.add_parser("params", help="print the parameter table")
    prm.add_argument("--markdown", action="store_true", help="as a markdown table")
    wanted = _named_command(argv)
    for cmd, (modname, adder, runner, summary) in PLUGGED_COMMANDS.items():
        if wanted is not None and cmd != wanted:
            sub.add_parser(cmd, help=summary, add_help=False)  # never parsed: its module was not imported
            continue
        try:
            mod = importlib.import_module(modname)
        except ImportError:
            continue
        if hasattr(mod, adder) and hasattr(mod, runner):
            getattr(mod, adder)(sub)
            _RUNNERS[cmd] = getattr(mod, runner)
    return ap


def _named_command(argv: list[str] | None) -> str | None:
    """The sub-command the command line names (its first word not an option), or None: import them all."""
    if argv is None:
        return None
    for a in argv:
        if not a.startswith("-"):
            return a
        if a in ("-h", "--help"):
            return None
    return None


# sub-commands that live beside their subsystem: name -> (module, add_subparser, run, one-line help)
PLUGGED_COMMANDS = {
    "run": ("sitl.vehicle", "add_run_subparser", "run_vehicle_command",
            "the MAVLink vehicle (PX4-like SITL over UDP, for MAVSDK and QGC)"),
    "wind": ("sitl.wind.cli", "add_wind_subparser", "run_wind_command",
             "wind scenarios: plot, fit from observations, list built-ins"),
    "compare": ("sitl.compare", "add_compare_subparser", "run_compare_command",
                "PID vs PID-MPC over seeds: markdown table and Fig. 11"),
    "log": ("sitl.recorder", "add_log_subparser", "run_log_command",
            "flight-log tools (recover a truncated MCAP, show its contents)"),
    "campaign": ("sitl.campaign", "add_campaign_subparser", "run_campaign_command",
                 "Monte-Carlo flights over seeds (dask.distributed)"),
}
_RUNNERS: dict = {}


def load_params(args) -> dict:
    from autopilot.params import load_param_file, parse_assignments

    values: dict = {}
    try:
        if getattr(args, "params", None):
            if not Path(args.params).is_file():
                raise CliError(f"{args.params}: no such parameter file")
            values.update(load_param_file(args.params))
        values.update(parse_assignments(getattr(args, "param", []) or []))
    except ValueError as exc:
        raise CliError(str(exc)) from None
    return values


def load_faults(args) -> list:
    from sitl.faults import parse_inject

    try:
        return [parse_inject(text) for text in getattr(args, "inject", []) or []]
    except ValueError as exc:
        raise CliError(str(exc)) from None


def load_plan(path: str):
    from autopilot.mission.qgc import PlanError, load_mission

    try:
        return load_mission(path)
    except PlanError as exc:
        raise CliError(str(exc)) from None


def make_wind(spec: str, seed: int):
    from sitl.sim import load_wind_model

    try:
        return load_wind_model(spec, seed)
    except (ValueError, OSError, KeyError) as exc:
        raise CliError(str(exc).splitlines()[0] if str(exc) else f"--wind {spec}: cannot load") from None


def cmd_fly(args) -> int:
    from sitl.sim import SampleCollector, SimConfig, Simulation, fly_headless, run_metrics

    mission = load_plan(args.plan)
    params = load_params(args)
    if args.controller == "pid":
        params.setdefault("CTRL_TYPE", 0)
    wind = make_wind(args.wind, args.seed)
    cfg = SimConfig(mission=mission, wind=args.wind, controller=args.controller, seed=args.seed, dt_s=args.dt,
                    integrator=args.integrator, params=params, mission_name=Path(args.plan).name,
                    sensors=args.sensors, faults=load_faults(args))
    if getattr(args, "core", None):
        cfg.core = args.core
    from sitl.dynamics.compile_state import notice_if_cold

    notice_if_cold(cfg.core, "sitl fly")
    logs_wanted = bool(args.log or args.ulog is not None or args.foxglove)
    with writer_started_ahead(logs_wanted) as writer:  # its imports overlap the kernels' loading
        try:
            sim = Simulation(cfg, wind=wind)
        except ValueError as exc:
            raise CliError(str(exc)) from None
        for w in mission.warnings:
            print(f"warning: {w}", file=sys.stderr)
        recorder = None
        if logs_wanted:
            recorder = open_recorder(args.log, sim, args.plan, ulog=args.ulog, foxglove=args.foxglove,
                                     process=writer)
    collector = SampleCollector()
    sim.sinks.append(collector)
    on_chunk = None
    if recorder is not None:
        from sitl.headless_mavlink import HeadlessTelemetry

        sim.sinks.append(recorder)
        on_chunk = HeadlessTelemetry(sim, recorder).tick  # the MAVLink a vehicle would have sent, logged
    try:
        wall = fly_headless(sim, on_chunk=on_chunk)
        metrics = run_metrics(sim, collector, wall, Path(args.plan).name)
    except BaseException:
        if recorder is not None:  # a broken or interrupted flight still leaves a finished log
            recorder.close(summary=run_metrics(sim, collector, 0.0, Path(args.plan).name))
        raise
    if recorder is not None:
        recorder.close(summary=metrics)
    if args.metrics:
        Path(args.metrics).write_text(json.dumps(metrics, indent=2) + "\n", encoding="utf-8")
    if not args.quiet:
        print_summary(metrics)
    return 0 if metrics["landed"] or not mission_lands(mission) else EXIT_FLIGHT


def mission_lands(mission) -> bool:
    from autopilot.mission.model import NAV_LAND, NAV_RETURN_TO_LAUNCH

    return any(it.command in (NAV_LAND, NAV_RETURN_TO_LAUNCH) for it in mission.items)


@contextmanager
def writer_started_ahead(wanted: bool = True) -> Iterator[Any]:
    """A log writer process started now (None if not wanted or none can start here: the log then starts its
    own), to hand to open_recorder inside the block; ended at the block's end unless a log took it over."""
    writer = None
    if wanted:
        try:
            from sitl.logs.process import WriterProcess

            writer = WriterProcess()
        except (ImportError, OSError):
            pass
    try:
        yield writer
    finally:
        if writer is not None:
            writer.discard()  # (nothing once a log took it over)


def open_recorder(path: str | None, sim, plan_path: str, ulog: str | None = None, foxglove: str | None = None,
                  process=None):
    """The flight's log writer: MCAP at ``path`` (None: none), ULog at ``ulog`` ("": next to ``path``), live
    Foxglove server at ``foxglove`` (HOST:PORT). ``process``: a writer process from writer_started_ahead(),
    taken over."""
    try:
        from sitl.recorder import McapRecorder
    except ImportError:
        raise CliError("--log: the MCAP recorder is not available in this build") from None
    from autopilot.mission.path import planned_path_enu
    from sitl.logs.ulog_sink import default_ulog_path
    from sitl.run_config import run_metadata

    if ulog == "":
        if not path:
            raise CliError("--ulog without a file name needs --log (the ULog goes next to the MCAP log)")
        ulog = default_ulog_path(path)
    for out in (path, ulog):
        if out:
            try:
                Path(out).parent.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                why = exc.strerror or str(exc)
                if isinstance(exc, (FileExistsError, NotADirectoryError)):
                    why = "a part of its folder is a file"
                raise CliError(f"{out}: cannot write: {why}") from None
    try:
        rec = McapRecorder(path, run_metadata(sim, plan_path), sim.home, ulog=ulog or None, process=process)
    except OSError as exc:
        raise CliError(f"{path}: cannot write: {exc.strerror}") from None
    if foxglove:
        from sitl.logs.live import parse_address

        try:
            host, port = parse_address(foxglove)
        except ValueError as exc:
            rec.close()
            raise CliError(str(exc)) from None
        rec.start_live(host, port)
    if sim.cfg.mission is not None:
        from sitl.logs.scene import plan_geometry

        rec.reference_path(0.0, planned_path_enu(sim.cfg.mission, sim.home))
        rec.plan_geometry(plan_geometry(sim.cfg.mission, sim.home))
    return rec


def print_summary(m: dict) -> None:
    d = m["deviation_m"]

    def f3(v):
        return "/".join("-" if x is None else f"{x:.4f}" for x in v)

    segs = ", ".join(f"{s['name']} {s['t_start']:.2f}-{s['t_end']:.2f} s" for s in m["segments"])
    print(f"{m['mission']}: wind {m['wind']}, controller {m['controller']}, seed {m['seed']}")
    print(f"  sim {m['sim_time_s']:.2f} s in {m['wall_time_s']:.2f} s wall "
          f"(real-time factor {m['real_time_factor'] or 0:.1f}x)")
    print(f"  segments: {segs}")
    print(f"  deviation x/y/z m: mean {f3(d['mean_abs'])}  max {f3(d['max_abs'])}  rms_3d {d['rms_3d'] or 0:.4f}")
    a = m["attitude_deviation_rad"]
    print(f"  attitude deviation rad: mean {f3(a['mean_abs'])}  max {f3(a['max_abs'])}")
    rpm = m["rotor_rpm"]
    if rpm["min"] is not None:
        print(f"  rotor speed {rpm['min']:.0f}-{rpm['max']:.0f} rpm, mean U1 {m['u1_mean_n'] or 0:.2f} N")
    if m.get("recovery_time_s") is not None:
        print(f"  recovery time {m['recovery_time_s']:.2f} s")
    if m.get("mpc"):
        st = m["mpc"]["solve_time_ms"]
        print(f"  MPC: {m['mpc']['solves']} solves, median {st['median']:.3f} ms, p99 {st['p99']:.3f} ms, "
              f"fallbacks {m['mpc'].get('fallbacks', 0)}")
    fe = m["final_position_error_m"]
    print(f"  {'landed' if m['landed'] else 'NOT landed'}, final position error {fe if fe is None else round(fe, 4)} m")


def cmd_params(args) -> int:
    from autopilot.params import PARAM_TABLE

    if args.markdown:
        print("| name | type | default | min | max | unit | description |")
        print("|---|---|---|---|---|---|---|")
    for p in PARAM_TABLE:
        if args.markdown:
            print(f"| {p.name} | {p.type} | {p.default:g} | {p.min:g} | {p.max:g} | {p.unit} | {p.description} |")
        else:
            print(f"{p.name:<17}{p.type:<7}{p.default:<12g}[{p.min:g}, {p.max:g}] {p.unit:<10}{p.description}")
    return 0


def _join_negative_values(argv: list[str]) -> list[str]:
    """`--home -2.2,-80.9,2`: argparse takes a value starting with '-' for an option; every Ecuadorian home
    starts with '-'. Join such a value to its option (`--home=-2.2,-80.9,2`)."""
    out: list[str] = []
    it = iter(range(len(argv)))
    for i in it:
        a = argv[i]
        if a in ("--home",) and i + 1 < len(argv) and argv[i + 1][:2].lstrip("-")[:1].isdigit():
            out.append(f"{a}={argv[i + 1]}")
            next(it, None)
        else:
            out.append(a)
    return out


def main(argv: list[str] | None = None) -> int:
    argv = _join_negative_values(list(sys.argv[1:] if argv is None else argv))
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    handlers = {"fly": cmd_fly, "params": cmd_params}
    try:
        if args.cmd in handlers:
            return handlers[args.cmd](args)
        return int(_RUNNERS[args.cmd](args) or 0)
    except CliError as exc:
        print(f"sitl {args.cmd}: {exc}", file=sys.stderr)
        return exc.code
    except KeyboardInterrupt:
        return 130


def console_main() -> int:
    """The `sitl` command (and `python -m sitl.cli`): main(), then an exit that skips the interpreter's last
    garbage collections. Everything is finished by then (logs closed, output written; stdout and stderr are
    flushed at exit as always, atexit handlers still run), and numba's and LLVM's object graphs took ~0.45 s
    of CPU to collect at every exit, a quarter of a whole `sitl fly` (docs/scaling.md, fifth session). main()
    itself, called in-process (tests), does not do this."""
    import gc

    code = main()
    gc.freeze()  # (what is alive now is left to the process's end: no collection walks it again)
    return code


if __name__ == "__main__":
    # run through the package module so that sub-commands raising sitl.cli.CliError are caught here
    from sitl.cli import console_main as _console_main

    sys.exit(_console_main())
