"""`gcs`: ground-station scripts on MAVSDK 4.x (docs/gcs.md).

  gcs fly PLAN [--url URL] [--timeout S]    upload, arm, start, follow, finish as the plan says, summarise
  gcs upload PLAN                           mission, geofence and rally points to the vehicle
  gcs download OUT.plan                     the vehicle's mission, fence and rally points as a QGC plan
  gcs watch [--once | --duration S]         live state table
  gcs params list | get NAME | set NAME VALUE
  gcs record OUT.mcap [--duration S] [--tlog OUT.tlog]   log what the ground station receives
  gcs tlog SRC DST                          MCAP /mavlink/* topics <-> QGC telemetry log (gcs_scripts/tlog.py)
  gcs analyze LOG.mcap --out DIR            figures, metrics and CSV from a log (gcs_scripts/analyze.py)

Errors are one line on stderr with a distinct exit code (gcs_scripts/errors.py), never a traceback.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import sys
import time
from collections.abc import Awaitable, Callable

from gcs_scripts.errors import (
    EXIT_CODES,
    EXIT_INPUT,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_TRANSFER,
    EXIT_USAGE,
    GcsError,
)
from gcs_scripts.link import DEFAULT_URL, Link, connect, hook_mavsdk_log

FLY_TIMEOUT_S = 1800.0
CONNECT_TIMEOUT_S = 15.0
COMMAND_TIMEOUT_S = 15.0


def _exit_code_epilog() -> str:
    return "exit codes:\n" + "\n".join(f"  {k:>3}  {v}" for k, v in EXIT_CODES.items())


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not v > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return v


def _add_link_args(p: argparse.ArgumentParser, timeout_default: float, timeout_help: str,
                   suppress: bool = False) -> None:
    """--url, --timeout, --verbose; with suppress=True they keep the parent parser's values unless given."""

    def d(v):
        return argparse.SUPPRESS if suppress else v

    p.add_argument("--url", default=d(DEFAULT_URL), help=f"MAVSDK connection URL (default {DEFAULT_URL})")
    p.add_argument("--timeout", type=_positive, default=d(timeout_default), metavar="S", help=timeout_help)
    p.add_argument("-v", "--verbose", action="store_true", default=d(False),
                   help="show MAVSDK's log lines on stderr")


def build_parser() -> argparse.ArgumentParser:
    fmt = argparse.RawDescriptionHelpFormatter
    ap = argparse.ArgumentParser(prog="gcs", description="Ground-station scripts (MAVSDK) for the SITL vehicle",
                                 epilog=_exit_code_epilog(), formatter_class=fmt)
    sub = ap.add_subparsers(dest="cmd", required=True, metavar="COMMAND")

    fly = sub.add_parser("fly", help="fly a QGC plan: upload, arm, start, follow, land or return, summary",
                         epilog=_exit_code_epilog(), formatter_class=fmt)
    fly.add_argument("plan", metavar="PLAN", help="QGC .plan (or .waypoints) file")
    _add_link_args(fly, FLY_TIMEOUT_S, f"give up (exit 7) if the flight has not ended after S seconds of wall time "
                   f"from the start; the wait for the vehicle's first heartbeat is part of it and at most "
                   f"--connect-timeout (default {FLY_TIMEOUT_S:g})")
    fly.add_argument("--connect-timeout", type=_positive, default=CONNECT_TIMEOUT_S, metavar="S",
                     help=f"wait at most S seconds for the vehicle (default {CONNECT_TIMEOUT_S:g})")
    fly.add_argument("--ready-timeout", type=_positive, default=60.0, metavar="S",
                     help="wait at most S seconds for the vehicle's health to be all ok (default 60)")
    fly.add_argument("--land-tolerance", type=_positive, default=5.0, metavar="M",
                     help="the vehicle must come down within M metres of where the plan ends (default 5)")
    fly.add_argument("--summary-json", metavar="OUT.json", help="also write the flight summary as JSON")
    fly.add_argument("-q", "--quiet", action="store_true", help="no progress display, only the summary")

    up = sub.add_parser("upload", help="upload a plan's mission, geofence and rally points")
    up.add_argument("plan", metavar="PLAN")
    _add_link_args(up, COMMAND_TIMEOUT_S, "seconds to wait for the vehicle, then for each transfer (default 15)")

    down = sub.add_parser("download", help="download mission, geofence and rally points into a QGC plan")
    down.add_argument("out", metavar="OUT.plan")
    _add_link_args(down, COMMAND_TIMEOUT_S, "seconds to wait for the vehicle, then for each transfer (default 15)")

    watch = sub.add_parser("watch", help="live table of mode, armed, position, speeds, battery, GPS, health")
    _add_link_args(watch, COMMAND_TIMEOUT_S, "seconds to wait for the vehicle (default 15)")
    g = watch.add_mutually_exclusive_group()
    g.add_argument("--once", action="store_true", help="print the table once and exit")
    g.add_argument("--duration", type=_positive, metavar="S", help="refresh for S seconds, then exit")

    prm = sub.add_parser("params", help="list, get or set vehicle parameters")
    _add_link_args(prm, COMMAND_TIMEOUT_S, "seconds to wait for the vehicle (default 15)")
    psub = prm.add_subparsers(dest="action", required=True, metavar="ACTION")
    pl = psub.add_parser("list", help="all parameters")
    pg = psub.add_parser("get", help="one parameter")
    pg.add_argument("name", metavar="NAME")
    ps = psub.add_parser("set", help="set one parameter (read back and printed)")
    ps.add_argument("name", metavar="NAME")
    ps.add_argument("value", metavar="VALUE")
    for leaf in (pl, pg, ps):
        _add_link_args(leaf, COMMAND_TIMEOUT_S, "seconds to wait for the vehicle (default 15)", suppress=True)

    rec = sub.add_parser("record", help="log what the ground station receives (MCAP)")
    rec.add_argument("out", metavar="OUT.mcap")
    _add_link_args(rec, COMMAND_TIMEOUT_S, "seconds to wait for the vehicle (default 15)")
    rec.add_argument("--duration", type=_positive, metavar="S", help="stop after S seconds (default: Ctrl-C)")
    rec.add_argument("--tlog", metavar="OUT.tlog", help="also write a QGroundControl telemetry log")
    tl = sub.add_parser("tlog", help="convert an MCAP log's /mavlink/* topics to a .tlog, or a .tlog to MCAP")
    tl.add_argument("src", metavar="SRC", help="LOG.mcap or IN.tlog")
    tl.add_argument("dst", metavar="DST", help="OUT.tlog or OUT.mcap")

    try:
        from gcs_scripts.analyze import add_analyze_subparser
    except ImportError:  # the analyser's dependencies are missing: everything else still works
        pass
    else:
        add_analyze_subparser(sub)
    return ap


def _load_plan(path: str):
    from autopilot.mission.qgc import PlanError, load_mission

    try:
        m = load_mission(path)
    except PlanError as exc:
        raise GcsError(str(exc), EXIT_INPUT) from None
    for w in m.warnings:
        print(f"warning: {w}", file=sys.stderr)
    return m


async def _with_link(args: argparse.Namespace, connect_timeout_s: float,
                     body: Callable[[Link], Awaitable[int]]) -> int:
    link = await connect(args.url, connect_timeout_s)
    try:
        return await body(link)
    finally:
        link.close()


async def cmd_fly(args: argparse.Namespace) -> int:
    from gcs_scripts.fly import fly

    mission = _load_plan(args.plan)
    t0 = time.monotonic()
    deadline = t0 + args.timeout
    return await _with_link(args, min(args.connect_timeout, args.timeout), lambda link: fly(
        link, mission, deadline=deadline, ready_timeout_s=args.ready_timeout, land_tolerance_m=args.land_tolerance,
        quiet=args.quiet, summary_path=args.summary_json))


async def cmd_upload(args: argparse.Namespace) -> int:
    from gcs_scripts.transfer import upload

    mission = _load_plan(args.plan)

    async def body(link: Link) -> int:
        counts = await upload(link, mission, timeout_s=args.timeout)
        print(f"uploaded {args.plan} to {link.url}: {counts['mission']} mission items, {counts.get('geofence', 0)} "
              f"fence items, {counts.get('rally points', 0)} rally points")
        return 0

    return await _with_link(args, args.timeout, body)


async def cmd_download(args: argparse.Namespace) -> int:
    from autopilot.mission.qgc import save_plan
    from gcs_scripts.transfer import download

    async def body(link: Link) -> int:
        m = await download(link, timeout_s=args.timeout)
        if not m.items:
            raise GcsError(f"the vehicle on {link.url} has no mission to download ({len(m.fence)} fence items, "
                           f"{len(m.rally)} rally points); nothing written", EXIT_TRANSFER)
        try:
            save_plan(m, args.out)
        except OSError as exc:
            raise GcsError(f"{args.out}: cannot write: {exc.strerror}", EXIT_INPUT) from None
        print(f"downloaded from {link.url} to {args.out}: {len(m.items)} mission items, {len(m.fence)} fence items, "
              f"{len(m.rally)} rally points" + ("" if m.home else " (no home position received)"))
        return 0

    return await _with_link(args, args.timeout, body)


async def cmd_watch(args: argparse.Namespace) -> int:
    from gcs_scripts.watch import watch

    return await _with_link(args, args.timeout, lambda link: watch(link, args.once, args.duration))


async def cmd_params(args: argparse.Namespace) -> int:
    from gcs_scripts import params

    async def body(link: Link) -> int:
        if args.action == "list":
            return await params.list_params(link)
        if args.action == "get":
            return await params.get_param(link, args.name)
        return await params.set_param(link, args.name, args.value)

    return await _with_link(args, args.timeout, body)


async def cmd_record(args: argparse.Namespace) -> int:
    from gcs_scripts.record import record

    return await _with_link(args, args.timeout,
                            lambda link: record(link, args.out, args.duration, tlog=args.tlog))


def cmd_tlog(args: argparse.Namespace) -> int:
    from gcs_scripts.tlog import TlogError, mcap_to_tlog, tlog_to_mcap

    try:
        if args.src.endswith(".tlog"):
            n = tlog_to_mcap(args.src, args.dst)
            print(f"{args.src} -> {args.dst}: {n} messages")
        else:
            res = mcap_to_tlog(args.src, args.dst)
            lost = f", {sum(res['failed'].values())} not encodable" if res["failed"] else ""
            print(f"{args.src} -> {args.dst}: {res['messages']} frames{lost}")
    except TlogError as exc:
        print(f"gcs tlog: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:
        print(f"gcs tlog: error: {exc.filename}: {exc.strerror}", file=sys.stderr)
        return EXIT_USAGE
    return 0


HANDLERS = {"fly": cmd_fly, "upload": cmd_upload, "download": cmd_download, "watch": cmd_watch,
            "params": cmd_params, "record": cmd_record}


def _run(coro: Awaitable[int]) -> int:
    """Run the command's coroutine; on the way out cancel what is left and do not wait for MAVSDK's worker
    threads (a blocking MAVSDK call ends by its own timeout)."""
    loop = asyncio.new_event_loop()
    asyncio.set_event_loop(loop)
    try:
        return int(loop.run_until_complete(coro) or 0)
    finally:
        pending = [t for t in asyncio.all_tasks(loop) if not t.done()]
        for t in pending:
            t.cancel()
        if pending:
            with contextlib.suppress(BaseException):
                loop.run_until_complete(asyncio.gather(*pending, return_exceptions=True))
        with contextlib.suppress(BaseException):
            loop.run_until_complete(loop.shutdown_asyncgens())
        asyncio.set_event_loop(None)
        loop.close()


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.cmd == "analyze":
        return int(args.func(args) or 0)
    if args.cmd == "tlog":
        return cmd_tlog(args)
    hook_mavsdk_log(getattr(args, "verbose", False))
    try:
        return _run(HANDLERS[args.cmd](args))
    except GcsError as exc:
        print(f"gcs {args.cmd}: {exc}", file=sys.stderr)
        return exc.code
    except KeyboardInterrupt:
        if args.cmd == "watch":  # Ctrl-C is how a watch ends
            return 0
        print(f"gcs {args.cmd}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:  # a bug: still one line
        print(f"gcs {args.cmd}: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["main", "build_parser", "EXIT_USAGE"]
