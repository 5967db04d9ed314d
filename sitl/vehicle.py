"""`sitl run`: the MAVLink vehicle. MAVLink 2 over UDP like PX4 SITL, for MAVSDK and QGroundControl.

    sitl run [--mission PLAN] [--wind ...] [--controller pid|pid-mpc] [--seed N] [--speed X]
             [--mavlink URL ...] [--home LAT,LON,ALT] [--log OUT.mcap] [--signing-key HEX]
             [--param NAME=VALUE ...] [--params FILE]

One thread. The physics is the headless runner's Simulation, stepped on sim time in chunks so that
sim time = speed x wall time since start; between chunks the links are read (select() wakes the loop as
soon as a datagram arrives, so commands are answered at once) and the telemetry, transfers and failsafes
run on the wall clock. When the CPU cannot hold the speed, the loop steps at most MAX_CHUNK_WALL_S worth of
sim time per pass (so the links stay served) and lets the debt go after MAX_DEBT_S, counting the slips; it
then says so on STATUSTEXT and stderr (sitl/pace.py), and prints the factor it held on stop (`held NNx`).
Stalls (the process did not run for STALL_WALL_S or more: SIGSTOP, a suspended laptop, swapping): the lost
wall time is dropped, not flown: sim time resumes where it stopped (resynchronise), so a 3 s stop at --speed 10
is never 30 s of unobserved flight nor one huge physics step. Each stall is reported on STATUSTEXT (warning)
and stderr, and counted in the log summary (stalls, stall_lost_s). See docs/links.md.
SIGINT and SIGTERM end it cleanly: the MCAP log is finished with a summary.
"""

from __future__ import annotations

import argparse
import math
import select
import signal
import sys
import time
from pathlib import Path

from sitl.cli import (
    CliError,
    _add_common_flight_args,
    load_faults,
    load_params,
    load_plan,
    make_wind,
    open_recorder,
    writer_started_ahead,
)
from sitl.pace import LOW_FRACTION, PaceMonitor

DEFAULT_LINKS = ("udpout:127.0.0.1:14540", "udpout:127.0.0.1:14550")
LINK_LABELS = {14540: "MAVSDK", 14550: "QGC"}
# wall period of the loop when nothing arrives and no stream falls due (a datagram wakes it at once; the streams'
# deadlines, at most telemetry.WALL_RATE_CAP_HZ each, wake it as they fall due). Each pass steps the physics and
# costs a compiled stretch's hand-over: 4 ms kept an idle vehicle at 15 % of a core at --speed 1 (6 % at 20 ms)
TICK_S = 0.02
MAX_CHUNK_WALL_S = 0.02  # at most this much wall time of physics between two polls of the links
MAX_DEBT_S = 0.5  # sim seconds of lag forgiven (re-based) when the CPU cannot keep up
STALL_WALL_S = 1.0  # a pass of the loop this late means the process was stopped: resynchronise and report


def add_run_subparser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("run", help="the MAVLink vehicle (PX4-like SITL over UDP, for MAVSDK and QGC)",
                              description="MAVLink 2 vehicle: sysid 1, compid 1, PX4, quadrotor.")
    p.add_argument("--mission", metavar="PLAN", help="preload a QGC .plan / .waypoints mission")
    _add_common_flight_args(p)
    p.add_argument("--speed", type=float, default=1.0, help="sim time runs X times faster than the wall clock")
    p.add_argument("--mavlink", action="append", default=None, metavar="URL",
                   help="pymavlink connection string, udpout:HOST:PORT or udpin:HOST:PORT (repeatable; default "
                        "udpout:127.0.0.1:14540 and udpout:127.0.0.1:14550)")
    p.add_argument("--home", metavar="LAT,LON,ALT", help="home position (default: the plan's, else a coastal one)")
    p.add_argument("--signing-key", metavar="HEX", help="MAVLink 2 signing key, 32 bytes as 64 hex digits")
    p.add_argument("--dt", type=float, default=0.001, help="physics step in s (default 0.001)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="stop after S seconds of sim time (default: run until interrupted)")
    p.add_argument("--quiet", action="store_true", help="print only the connection lines and errors")
    p.add_argument("--require-signing", action="store_true",
                   help="insist on MAVLink 2 signing (needs --signing-key): unsigned traffic is ignored on every link")
    from sitl.mavlink.linkfaults import add_link_fault_args

    add_link_fault_args(p)
    return p


def parse_home(text: str | None) -> tuple[float, float, float] | None:
    if text is None:
        return None
    parts = text.replace(" ", "").split(",")
    if len(parts) != 3:
        raise CliError(f"--home {text!r}: expected LAT,LON,ALT")
    try:
        lat, lon, alt = (float(v) for v in parts)
    except ValueError:
        raise CliError(f"--home {text!r}: not numbers") from None
    if not (-90.0 <= lat <= 90.0) or not (-180.0 <= lon <= 180.0) or not math.isfinite(alt):
        raise CliError(f"--home {text!r}: latitude/longitude out of range")
    return (lat, lon, alt)


def _forward_solver_interrupts(stop) -> None:
    """OSQP installs its own SIGINT handler around each solve (its Ctrl-C support) and so swallows a SIGINT
    that lands there; the solve then reports itself interrupted. Treat that report as the SIGINT it was.
    Only when the MPC has loaded OSQP (a PID vehicle starts without importing it)."""
    osqp = sys.modules.get("osqp")
    if osqp is None:
        return
    cls = getattr(osqp, "OSQP", None)
    original = getattr(cls, "solve", None)
    if original is None or getattr(original, "_sitl_forwards_sigint", False):
        return

    def solve(self, *args, **kwargs):
        res = original(self, *args, **kwargs)
        status = str(getattr(getattr(res, "info", None), "status", "")).lower()
        if "interrupt" in status:
            stop(signal.SIGINT, None)
        return res

    solve._sitl_forwards_sigint = True
    cls.solve = solve


class _Stop:
    def __init__(self) -> None:
        self.requested = False
        self.signal_name = ""

    def __call__(self, signum, _frame) -> None:
        self.requested = True
        self.signal_name = signal.Signals(signum).name


def build_simulation(args, params: dict):
    from autopilot.autopilot import make_controller
    from autopilot.control.base import Airframe
    from autopilot.params import ParamStore
    from sitl.sim import SimConfig, Simulation

    mission = load_plan(args.mission) if args.mission else None
    controller = args.controller
    store = ParamStore(params) if params else None
    if controller == "pid-mpc":
        try:
            make_controller("pid-mpc", store or ParamStore(), Airframe())
        except ValueError as exc:
            print(f"sitl run: warning: {exc}; flying with the PID controller", file=sys.stderr)
            controller = "pid"
    if controller == "pid":
        params.setdefault("CTRL_TYPE", 0)
    wind = make_wind(args.wind, args.seed)
    cfg = SimConfig(mission=mission, wind=args.wind, controller=controller, seed=args.seed, dt_s=args.dt,
                    home=parse_home(args.home), params=params,
                    mission_name=Path(args.mission).name if args.mission else "",
                    sensors=args.sensors, faults=load_faults(args))
    if getattr(args, "core", None):
        cfg.core = args.core
    from sitl.dynamics.compile_state import notice_if_cold

    notice_if_cold(cfg.core, "sitl run")
    try:
        sim = Simulation(cfg, wind=wind)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    realtime = getattr(sim.autopilot.controller, "set_realtime", None)
    if realtime is not None:
        realtime(True)  # the MPC's wall-time budget applies to the real-time vehicle only
    if mission is not None:
        for w in mission.warnings:
            print(f"sitl run: warning: {w}", file=sys.stderr)
    return sim


def run_vehicle_command(args) -> int:
    from sitl.mavlink.links import Link, LinkError, parse_url
    from sitl.mavlink.server import MavlinkServer
    from sitl.mavlink.signing import parse_key

    if not (args.speed > 0 and math.isfinite(args.speed)):
        raise CliError(f"--speed {args.speed}: must be a positive number")
    key = None
    if args.signing_key:
        try:
            key = parse_key(args.signing_key)
        except ValueError as exc:
            raise CliError(str(exc)) from None
    try:
        specs = [parse_url(u) for u in (args.mavlink or DEFAULT_LINKS)]
    except LinkError as exc:
        raise CliError(str(exc)) from None
    fault_plan = link_fault_plan(args)
    exposed = exposure_warnings(specs, key is not None, args.require_signing)
    params = load_params(args)
    with writer_started_ahead() as writer:  # the log writer's imports overlap the kernels' loading
        sim = build_simulation(args, params)
        battery = sim.battery
        links: list = []
        try:
            for i, spec in enumerate(specs):
                links.append(Link(spec, i, key, fault_plan.for_port(spec.port)))
        except LinkError as exc:
            for link in links:
                link.close()
            raise CliError(str(exc)) from None
        log_path = args.log or str(Path("runs") / time.strftime("%Y%m%d-%H%M%S.mcap"))
        recorder = open_recorder(log_path, sim, args.mission or "", ulog=args.ulog, foxglove=args.foxglove,
                                 process=writer)
    sim.sinks.append(recorder)
    server = MavlinkServer(sim, links, battery, recorder, args.speed)

    stop = _Stop()
    old = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    _forward_solver_interrupts(stop)
    _announce(sim, specs, args, log_path, key is not None)
    _announce_links(links, exposed)
    stats = {}
    try:
        stats = run_loop(sim, server, args.speed, stop, args.duration)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        summary = {"sim_time_s": sim.t_s, "speed": args.speed, **stats,
                   "bad_input": server.bad_input_count(), "handler_errors": server.handler_errors,
                   "mission_uploads": server.missions.uploads_accepted, "armed_at_exit": sim.autopilot.armed}
        try:
            recorder.close(summary=summary)
        finally:
            server.close()
    held = stats.get("achieved_speed", 0.0)
    if not args.quiet:
        print(f"sitl run: stopped ({stop.signal_name or 'done'}) at sim {sim.t_s:.1f} s, "
              f"held {held:.2f}x, log {log_path}", flush=True)
    if held < LOW_FRACTION * args.speed and stats.get("wall_time_s", 0.0) >= 1.0:
        print(f"sitl run: asked for --speed {args.speed:g}, held {held:.2f}x", file=sys.stderr, flush=True)
    return 0


def _announce(sim, specs, args, log_path: str, signed: bool) -> None:
    lat, lon, alt = sim.home
    print(f"sitl run: MAVLink 2 vehicle sysid 1 compid 1 (PX4, quadrotor), controller {sim.cfg.controller}, "
          f"speed {args.speed:g}x, home {lat:.7f},{lon:.7f},{alt:.1f}"
          f"{', signed' if signed else ''}", flush=True)
    for spec in specs:
        label = LINK_LABELS.get(spec.port, "GCS") if spec.mode == "udpout" else "GCS"
        how = f"{label}: {spec.client_hint}"
        if label == "QGC":
            how += f" (QGroundControl: UDP port {spec.port})"
        print(f"  {how}   [vehicle {spec.mode}:{spec.host}:{spec.port}]", flush=True)
    print(f"  log: {log_path}", flush=True)
    if getattr(args, "foxglove", None):
        print(f"  foxglove: ws://{args.foxglove} (Foxglove: Open connection > Foxglove WebSocket)", flush=True)
    if getattr(args, "ulog", None) is not None:
        print(f"  ulog: {args.ulog or str(Path(log_path).with_suffix('.ulg'))}", flush=True)


def link_fault_plan(args):
    from sitl.mavlink.linkfaults import LinkFaultError, plan_from_args

    try:
        return plan_from_args(args)
    except LinkFaultError as exc:
        raise CliError(str(exc)) from None


def _announce_links(links, exposed: list[str]) -> None:
    for link in links:
        if link.injector is not None:
            print(f"  link faults on {link.spec.mode}:{link.spec.host}:{link.spec.port}: "
                  f"{link.injector.faults.describe()}", flush=True)
    for line in exposed:
        print(line, file=sys.stderr, flush=True)


def exposure_warnings(specs, signed: bool, require_signing: bool) -> list[str]:
    """One line per link reachable from the network (not loopback). --require-signing needs a key."""
    from sitl.mavlink.exposure import exposure_lines

    try:
        return exposure_lines(specs, signed, require_signing)
    except ValueError as exc:
        raise CliError(str(exc)) from None


def run_loop(sim, server, speed: float, stop: _Stop, duration_s: float | None = None,
             clock=time.monotonic) -> dict:
    """Step the physics to keep sim time = speed x wall time; serve the links in between."""
    dt = sim.dt_s
    fds = [link.fileno() for link in server.links]
    wall0 = start_wall = clock()
    sim0 = start_sim = sim.t_s
    slips = 0
    busy_s = 0.0
    chunk_cap = max(1, int(speed * MAX_CHUNK_WALL_S / dt))  # steps worth MAX_CHUNK_WALL_S of sim time
    step_rate = 20000.0  # measured physics steps per CPU second (EWMA), to keep a chunk within the budget
    stalls, stall_lost_s = 0, 0.0
    last = wall0
    pace = PaceMonitor(speed, start_wall, start_sim)
    while not stop.requested:
        max_chunk = max(10, min(chunk_cap, int(step_rate * MAX_CHUNK_WALL_S)))
        now = clock()
        if now - last >= STALL_WALL_S:  # the process did not run: drop the lost wall time (resynchronise)
            stalls += 1
            stall_lost_s += now - last
            wall0, sim0 = now, sim.t_s
            report_stall(server, now - last, speed, sim.t_s)
            pace.restart(now, sim.t_s)  # a stall is reported as one; the held-speed window starts again
        last = now
        target = sim0 + speed * (now - wall0)
        n = int((target - sim.t_s) / dt + 1e-9)
        t_busy = time.perf_counter()
        if n > 0:
            if n > max_chunk:
                if target - sim.t_s > MAX_DEBT_S * max(speed, 1.0):
                    slips += 1  # cannot keep up: forgive the debt rather than sprint forever
                    wall0, sim0 = now, sim.t_s + max_chunk * dt
                n = max_chunk
            t_step = time.perf_counter()
            sim.step(n)
            took = time.perf_counter() - t_step
            if took > 0 and n >= 10:
                step_rate = 0.8 * step_rate + 0.2 * (n / took)
        server.poll()
        server.tick(clock())
        _report_pace(pace, server, clock(), sim.t_s)
        busy_s += time.perf_counter() - t_busy
        if duration_s is not None and sim.t_s >= duration_s:
            break
        elapsed = clock() - start_wall
        server.load_fraction = busy_s / elapsed if elapsed > 0 else 0.0
        t = clock()
        wait = min(TICK_S - (t - now), server.telemetry.next_deadline() - t,
                   min(link.next_due() for link in server.links) - t)
        if wait > 0:
            try:
                select.select(fds, [], [], wait)
            except (InterruptedError, ValueError, OSError):
                pass
    total_wall = max(clock() - start_wall, 1e-9)
    return {"wall_time_s": total_wall, "achieved_speed": (sim.t_s - start_sim) / total_wall, "slips": slips,
            "cpu_busy_s": busy_s, "stalls": stalls, "stall_lost_s": stall_lost_s,
            "lowest_window_speed": pace.lowest if pace.lowest != float("inf") else None}


def report_stall(server, lost_wall_s: float, speed: float, sim_t_s: float) -> None:
    text = (f"stall: {lost_wall_s:.1f} s wall time lost ({lost_wall_s * speed:.1f} s sim at {speed:g}x) dropped, "
            f"resynchronised at sim {sim_t_s:.1f} s")
    print(f"sitl run: {text}", file=sys.stderr, flush=True)
    server.statustext("warning", text)


def _report_pace(pace: PaceMonitor, server, wall: float, sim_t: float) -> None:
    """When the held speed factor drops below (or is back at) --speed: STATUSTEXT and stderr."""
    msg = pace.update(wall, sim_t)
    if msg is not None:
        server.statustext("warning" if "cannot" in msg else "info", msg)
        print(f"sitl run: {msg}", file=sys.stderr, flush=True)
