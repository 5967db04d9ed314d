"""`gcs fly PLAN`: upload, wait healthy, arm, start, follow the flight, finish as the plan says, summarise.

Finish: a plan whose last nav item lands (NAV_LAND) or returns (NAV_RETURN_TO_LAUNCH) is followed until the
vehicle is down and disarmed; any other plan is followed until its last item is done, then the ground station
commands a return to launch and waits for the disarm. Exit 0 only if all of that happened and the vehicle
came down within --land-tolerance of where the plan ends (the land item's point, or home).
"""

from __future__ import annotations

import asyncio
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

from autopilot.mission.model import Mission
from gcs_scripts.errors import (
    EXIT_ARM,
    EXIT_ENDED_WRONG,
    EXIT_INPUT,
    EXIT_TIMEOUT,
    EXIT_UNREACHABLE,
    GcsError,
)
from gcs_scripts.geometry import POSITION_ITEMS, PlannedPath, ending, item_enu, planned_path, to_enu
from gcs_scripts.link import Link
from gcs_scripts.telemetry import Fix, VehicleState, Watcher
from gcs_scripts.transfer import upload

LINK_LOST_S = 5.0  # no position for this long while flying = contact lost
FAR_START_M = 500.0  # warn when the plan's first point is farther than this from the vehicle's home
END_EVIDENCE_S = 3.0  # after the disarm: how long the last item's reached report may still take to arrive


@dataclass
class FlightLog:
    """What the ground station saw of the flight, for the summary."""

    path: PlannedPath
    home: tuple[float, float, float]
    started: float | None = None  # monotonic, at arming
    ended: float | None = None  # monotonic, at disarm
    boot_ms_start: int | None = None
    boot_ms_end: int | None = None
    distance_m: float = 0.0
    max_deviation_m: float = 0.0
    max_alt_m: float = 0.0
    last_enu: tuple[float, float, float] | None = None
    samples: int = 0
    events: list[str] = field(default_factory=list)

    def add(self, fix: Fix, airborne: bool) -> None:
        p = to_enu(fix.lat_deg, fix.lon_deg, fix.alt_amsl_m, self.home)
        if self.started is not None and self.ended is None:
            if self.last_enu is not None:
                self.distance_m += math.dist(p, self.last_enu)
            if airborne:
                self.max_deviation_m = max(self.max_deviation_m, self.path.deviation_m(p))
                self.max_alt_m = max(self.max_alt_m, p[2])
            self.samples += 1
        self.last_enu = p


def mission_items_summary(m: Mission) -> str:
    counts: dict[str, int] = {}
    for it in m.items:
        counts[it.name] = counts.get(it.name, 0) + 1
    return ", ".join(f"{n} {k}" for k, n in counts.items())


def _next_position_item(m: Mission, current: int | None) -> int | None:
    if current is None:
        return None
    for i in range(max(0, current), len(m.items)):
        if m.items[i].command in POSITION_ITEMS:
            return i
    return None


class Display:
    """The live progress line (rich); events are printed above it. Plain lines when not on a terminal."""

    def __init__(self, mission: Mission, quiet: bool) -> None:
        from rich.console import Console

        self.console = Console(stderr=False, highlight=False)
        self.mission = mission
        self.quiet = quiet
        self.live = None
        self.interactive = self.console.is_terminal and not quiet

    def __enter__(self) -> Display:
        if self.interactive:
            from rich.live import Live

            self.live = Live(self._render(None, None), console=self.console, refresh_per_second=4, transient=False)
            self.live.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        if self.live is not None:
            self.live.__exit__(None, None, None)

    def event(self, text: str) -> None:
        if not self.quiet:
            self.console.print(text)

    def update(self, st: VehicleState, flight: FlightLog) -> None:
        if self.live is not None:
            self.live.update(self._render(st, flight))

    def _render(self, st: VehicleState | None, flight: FlightLog | None):
        from rich.progress_bar import ProgressBar
        from rich.table import Table

        n = len(self.mission.items)
        cur = st.mission_current if st is not None and st.mission_current is not None else 0
        done = len(st.reached) if st is not None else 0
        grid = Table.grid(padding=(0, 1))
        bar = ProgressBar(total=max(n, 1), completed=min(done, n), width=20, complete_style="cyan",
                          finished_style="green")
        info = "waiting for the vehicle"
        if st is not None:
            nxt = _next_position_item(self.mission, cur)
            dist = "-"
            if nxt is not None and st.position is not None and flight is not None:
                it = self.mission.items[nxt]
                here = to_enu(st.position.lat_deg, st.position.lon_deg, st.position.alt_amsl_m, flight.home)
                target = item_enu(it, here, flight.home)
                dist = f"{math.dist(here, target):.0f} m"
            alt = f"{st.position.alt_rel_m:.1f} m" if st.position is not None else "-"
            gs = f"{st.ground_speed_mps:.1f} m/s" if st.ground_speed_mps is not None else "-"
            el = f"{time.monotonic() - flight.started:.0f} s" if flight and flight.started else "-"
            info = f"item {min(cur + 1, n)}/{n} | next {dist} | alt {alt} | gs {gs} | {st.flight_mode} | {el}"
        grid.add_row(bar, info)
        return grid


async def fly(link: Link, mission: Mission, *, deadline: float, ready_timeout_s: float, land_tolerance_m: float,
              quiet: bool = False, summary_path: str | None = None) -> int:
    """Fly `mission` on the connected vehicle. Raises GcsError with the exit code on any failure."""
    disp_events: list[str] = []

    def remaining() -> float:
        return deadline - time.monotonic()

    counts = await upload(link, mission, timeout_s=max(1.0, min(30.0, remaining())))
    kind = ending(mission)
    n = len(mission.items)
    with Display(mission, quiet) as disp:
        disp.event(f"uploaded {counts.get('mission', 0)} mission items ({mission_items_summary(mission)}), "
                   f"{counts.get('geofence', 0)} fence items, {counts.get('rally points', 0)} rally points")
        flight: FlightLog | None = None

        def on_position(fix: Fix) -> None:
            if flight is not None:
                flight.add(fix, airborne=bool(w.state.in_air) or fix.alt_rel_m > 1.0)

        def on_event(kind_: str, text: str) -> None:
            if kind_ == "reached":
                seq = int(text)
                name = mission.items[seq].name if 0 <= seq < n else "?"
                text = f"item {seq + 1} of {n} reached ({name})"
            elif kind_ == "text":
                text = f"vehicle: {text}"
            disp_events.append(text)
            disp.event(text)

        w = Watcher(link, on_position=on_position, on_event=on_event)
        async with w:
            ok = await w.wait_for(lambda s: bool(s.health_all_ok) and s.home is not None,
                                  min(ready_timeout_s, max(0.0, remaining())))
            if not ok and remaining() <= 0:
                raise GcsError(f"--timeout reached while waiting for the vehicle to be ready ({_health_text(w.state)})",
                               EXIT_TIMEOUT)
            if not ok:
                raise GcsError(f"vehicle on {link.url} not ready to fly within {ready_timeout_s:g} s "
                               f"({_health_text(w.state)})", EXIT_ARM)
            home = w.state.home
            assert home is not None
            rtl_alt = await _rtl_altitude(link)
            path = planned_path(mission, home, rtl_alt)
            if len(path.points) > 1:
                far_m = math.hypot(path.points[1][0], path.points[1][1])
                if far_m > FAR_START_M:
                    disp.event(f"warning: the plan starts {far_m:.0f} m from the vehicle's home; it will fly there "
                               "first (start the vehicle with --home or --mission to put it at the plan's start)")
            flight = FlightLog(path, home)
            await _arm_and_start(link, w)
            flight.started = time.monotonic()
            flight.boot_ms_start = w.state.time_boot_ms
            ends = {"land": "a landing", "rtl": "a return to launch"}.get(kind, "no landing: gcs will return to launch")
            disp.event(f"armed, mission started ({n} items; plan ends with {ends})")
            rtl_sent = False
            been_airborne = False
            while True:
                st = w.state
                disp.update(st, flight)
                if st.in_air or (st.position is not None and st.position.alt_rel_m > 1.0):
                    been_airborne = True
                finished = _mission_done(mission, st)
                if st.armed is False and (been_airborne or time.monotonic() - flight.started > 3.0):
                    break
                if finished and kind not in ("land", "rtl") and not rtl_sent and been_airborne:
                    disp.event("mission done: commanding return to launch")
                    await _rtl(link)
                    rtl_sent = True
                if time.monotonic() - st.last_heard > LINK_LOST_S:
                    raise GcsError(f"lost contact with the vehicle on {link.url} (nothing heard for "
                                   f"{LINK_LOST_S:g} s) at item {_item_text(st, n)}", EXIT_UNREACHABLE)
                if remaining() <= 0:
                    raise GcsError(f"flight not finished within --timeout (at item {_item_text(st, n)}, mode "
                                   f"{st.flight_mode}, altitude {_alt_text(st)}); vehicle left as it is",
                                   EXIT_TIMEOUT)
                await asyncio.sleep(0.1)
            flight.ended = time.monotonic()
            flight.boot_ms_end = w.state.time_boot_ms
            await asyncio.sleep(0.3)  # last positions after the disarm
            # the last item's MISSION_ITEM_REACHED goes out before the auto-disarm (COM_DISARM_LAND later) but may
            # be handed to us after it (two MAVSDK streams; a loaded machine): wait for it a little, not judge early
            end_wait = time.monotonic() + END_EVIDENCE_S
            while not _mission_done(mission, w.state) and time.monotonic() < end_wait:
                await asyncio.sleep(0.1)
            st = w.state
            disp.update(st, flight)
        summary = _summary(mission, flight, st, kind, been_airborne, disp_events)
        _print_summary(disp, summary)
        if summary_path:
            try:
                Path(summary_path).write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
            except OSError as exc:
                raise GcsError(f"{summary_path}: cannot write the summary: {exc.strerror}", EXIT_INPUT) from None
        problem = _verdict(summary, land_tolerance_m)
        if problem:
            raise GcsError(problem, EXIT_ENDED_WRONG)
    return 0


def _health_text(st: VehicleState) -> str:
    h = st.health
    if h is None:
        return "no health report received"
    checks = (("gyro", "is_gyrometer_calibration_ok"), ("accel", "is_accelerometer_calibration_ok"),
              ("mag", "is_magnetometer_calibration_ok"), ("local position", "is_local_position_ok"),
              ("global position", "is_global_position_ok"), ("home", "is_home_position_ok"), ("armable", "is_armable"))
    bad = [name for name, attr in checks if not getattr(h, attr, True)]
    if st.home is None and "home" not in bad:
        bad.append("home")
    return "not ok: " + ", ".join(bad) if bad else "health ok but no home position"


def _item_text(st: VehicleState, n: int) -> str:
    cur = st.mission_current
    return f"{min(cur + 1, n)} of {n}" if cur is not None else f"? of {n}"


def _alt_text(st: VehicleState) -> str:
    return f"{st.position.alt_rel_m:.1f} m" if st.position is not None else "unknown"


def _mission_done(m: Mission, st: VehicleState) -> bool:
    n = len(m.items)
    if st.mission_total and st.mission_current is not None and st.mission_current >= st.mission_total:
        return True
    last_nav = max((i for i, it in enumerate(m.items) if it.command in POSITION_ITEMS), default=n - 1)
    return last_nav in st.reached or (n - 1) in st.reached


async def _rtl_altitude(link: Link) -> float:
    try:
        return float(await asyncio.wait_for(link.action.get_return_to_launch_altitude(), 5.0))
    except Exception:
        return 10.0


async def _arm_and_start(link: Link, w: Watcher) -> None:
    from mavsdk.asyncio.plugins.action import ActionError
    from mavsdk.asyncio.plugins.mission_raw import MissionRawError

    try:
        await asyncio.wait_for(link.action.arm(), 15.0)
    except ActionError as exc:
        texts = "; ".join(list(w.state.status_texts)[-2:])
        raise GcsError(f"vehicle refused to arm: {exc.result.name}" + (f" ({texts})" if texts else ""),
                       EXIT_ARM) from None
    except asyncio.TimeoutError:
        raise GcsError("no answer to the arm command within 15 s", EXIT_ARM) from None
    try:
        await asyncio.wait_for(link.mission_raw.start_mission(), 15.0)
    except MissionRawError as exc:
        raise GcsError(f"vehicle refused to start the mission: {exc.result.name}", EXIT_ARM) from None
    except asyncio.TimeoutError:
        raise GcsError("no answer to the mission start within 15 s", EXIT_ARM) from None


async def _rtl(link: Link) -> None:
    from mavsdk.asyncio.plugins.action import ActionError

    try:
        await asyncio.wait_for(link.action.return_to_launch(), 10.0)
    except (ActionError, asyncio.TimeoutError) as exc:
        name = getattr(getattr(exc, "result", None), "name", "no answer")
        raise GcsError(f"vehicle refused the return to launch: {name}", EXIT_ENDED_WRONG) from None


def _summary(m: Mission, flight: FlightLog, st: VehicleState, kind: str, airborne: bool,
             events: list[str]) -> dict:
    dur = (flight.ended or time.monotonic()) - (flight.started or time.monotonic())
    vehicle_s = None
    if flight.boot_ms_start is not None and flight.boot_ms_end is not None:
        vehicle_s = (flight.boot_ms_end - flight.boot_ms_start) / 1000.0
    end = flight.path.end
    final = flight.last_enu
    err_h = math.hypot(final[0] - end[0], final[1] - end[1]) if final else None
    pos = st.position
    reached = sorted(st.reached)
    return {
        "mission": m.source, "ending": kind, "items": len(m.items), "items_reached": len(reached),
        "reached": reached, "mission_done": _mission_done(m, st), "airborne": airborne,
        "duration_s": round(dur, 3), "vehicle_duration_s": vehicle_s, "distance_m": round(flight.distance_m, 2),
        "planned_length_m": round(sum(math.dist(a, b) for a, b in zip(flight.path.points, flight.path.points[1:],
                                                                          strict=False)), 2),
        "max_deviation_m": round(flight.max_deviation_m, 3), "max_altitude_m": round(flight.max_alt_m, 2),
        "armed": st.armed, "landed_state": st.landed_state,
        "final_position": None if pos is None else {"lat_deg": pos.lat_deg, "lon_deg": pos.lon_deg,
                                                    "alt_rel_m": pos.alt_rel_m},
        "end_point_enu_m": list(end), "final_enu_m": None if final is None else [round(v, 3) for v in final],
        "landing_error_m": None if err_h is None else round(err_h, 3),
        "home": list(flight.home), "events": events[-50:],
    }


def _print_summary(disp: Display, s: dict) -> None:
    veh = f" ({s['vehicle_duration_s']:.1f} s vehicle time)" if s["vehicle_duration_s"] is not None else ""
    where = "landing point" if s["ending"] == "land" else "home"
    err = "unknown" if s["landing_error_m"] is None else f"{s['landing_error_m']:.2f} m"
    lines = [
        f"flight: {s['duration_s']:.1f} s wall{veh}, {s['distance_m']:.1f} m flown "
        f"(planned legs {s['planned_length_m']:.1f} m), max altitude {s['max_altitude_m']:.1f} m",
        f"items reached: {s['items_reached']} of {s['items']}; max deviation from the planned legs "
        f"{s['max_deviation_m']:.2f} m",
        f"ended {s['landed_state'].lower().replace('_', ' ')}, {'armed' if s['armed'] else 'disarmed'}, "
        f"{err} from the {where}",
    ]
    for ln in lines:
        disp.console.print(ln)


def _verdict(s: dict, tol_m: float) -> str | None:
    where = "landing point" if s["ending"] == "land" else "home"
    if not s["airborne"]:
        return "vehicle disarmed without taking off"
    if not s["mission_done"]:
        return f"vehicle disarmed before the mission ended ({s['items_reached']} of {s['items']} items reached)"
    if s["armed"]:
        return "vehicle still armed at the end"
    if s["landing_error_m"] is None or s["landing_error_m"] > tol_m:
        return f"vehicle came down {s['landing_error_m']} m from the {where} (tolerance {tol_m:g} m)"
    return None

