"""The MAVLink vehicle (`sitl run`) under load: what a ground station feels.

  1. command round trip: COMMAND_LONG -> COMMAND_ACK and PARAM_REQUEST_READ -> PARAM_VALUE (pymavlink), and
     MAVSDK's get_param_float, wall time;
  2. a 500-item mission upload (and download) through MAVSDK (mission_raw), wall time;
  3. telemetry at --speed 1: each stream's rate against its nominal rate, and the jitter of its intervals;
  4. the highest --speed the vehicle holds while flying a mission with MAVSDK connected (pid and pid-mpc);
  5. the vehicle process' peak memory (VmHWM).

Run: `python benchmarks/bench_mavlink.py [--quick]`. Prints markdown tables.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from vehicle_fixtures import PyGcs, mavlink, start_vehicle  # noqa: E402

from sitl.mavlink.telemetry import DEFAULT_INTERVALS_S  # noqa: E402

M = mavlink
TMP = Path("/tmp") / "bench_mavlink"


def peak_memory_mb(pid: int) -> float:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return math.nan


def pct(xs: list[float], q: float) -> float:
    s = sorted(xs)
    return s[min(len(s) - 1, int(q * (len(s) - 1) + 0.5))]


# ---------------------------------------------------------------------------------------------- 1 + 3
def latency_and_rates(n: int, window_s: float) -> tuple[list, list, float]:
    v = start_vehicle(TMP, speed=1.0)
    gcs = PyGcs(v.port)
    rows, rate_rows = [], []
    try:
        assert gcs.connect(15.0), v.output()
        gcs.pump(1.5)
        rtt = []
        for _ in range(n):
            t0 = time.perf_counter()
            ack = gcs.command_long(M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE)
            if ack is not None:
                rtt.append((time.perf_counter() - t0) * 1000)
        rows.append(("COMMAND_LONG -> COMMAND_ACK", rtt))
        rtt = []
        for _ in range(n):
            t0 = time.perf_counter()
            gcs.send(M.MAVLink_param_request_read_message(1, 1, b"MPC_XY_CRUISE", -1))
            if gcs.wait("PARAM_VALUE", 1.0, lambda m: m.param_id == "MPC_XY_CRUISE") is not None:
                rtt.append((time.perf_counter() - t0) * 1000)
        rows.append(("PARAM_REQUEST_READ -> PARAM_VALUE", rtt))
        # telemetry
        gcs.received.clear()
        gcs.rx_times.clear()
        gcs.pump(window_s)
        for msg_id, nominal in DEFAULT_INTERVALS_S.items():
            name = M.mavlink_map[msg_id].msgname
            times = [t for m, t in zip(gcs.received, gcs.rx_times, strict=True)
                     if m.get_msgId() == msg_id and m.get_srcComponent() == 1]
            if len(times) < 3:
                rate_rows.append((name, 1 / nominal, len(times) / window_s, math.nan, math.nan))
                continue
            iv = [(b - a) * 1000 for a, b in zip(times, times[1:], strict=False)]
            rate = (len(times) - 1) / (times[-1] - times[0])
            dev = [abs(x - nominal * 1000) for x in iv]
            rate_rows.append((name, 1 / nominal, rate, statistics.pstdev(iv), pct(dev, 0.99)))
        mem = peak_memory_mb(v.proc.pid)
    finally:
        gcs.close()
        v.stop()
    return rows, rate_rows, mem


# ---------------------------------------------------------------------------------------------- MAVSDK
async def _connect(url: str):
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk

    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    await m.add_any_connection(url)
    system = await m.first_autopilot(timeout_s=15.0)
    return m, system


async def _destroy(m) -> None:
    r = m.destroy()
    if asyncio.iscoroutine(r):
        await r


async def _mavsdk_upload(url: str, n_items: int, n_params: int) -> dict:
    from mavsdk.asyncio.plugins.mission_raw import MissionItem, MissionRawAsync
    from mavsdk.asyncio.plugins.param import ParamAsync

    m, system = await _connect(url)
    try:
        raw = MissionRawAsync(system)
        param = ParamAsync(system)
        items = []
        for i in range(n_items):
            lat = int((-2.2128 + 1e-5 * (i % 50)) * 1e7)
            lon = int((-80.9563 + 1e-5 * (i // 50)) * 1e7)
            items.append(MissionItem(i, 6, 16, 1 if i == 0 else 0, 1, 0.0, 2.0, 0.0, math.nan, lat, lon,
                                     10.0 + i % 7, 0))
        t0 = time.perf_counter()
        await raw.upload_mission(items)
        up = time.perf_counter() - t0
        t0 = time.perf_counter()
        back = await raw.download_mission()
        down = time.perf_counter() - t0
        exact = len(back) == n_items and all((a.x, a.y, a.z, a.command) == (b.x, b.y, b.z, b.command)
                                             for a, b in zip(items, back, strict=True))
        rtt = []
        for _ in range(n_params):
            t0 = time.perf_counter()
            await param.get_param_float("MPC_XY_CRUISE")
            rtt.append((time.perf_counter() - t0) * 1000)
        return {"upload_s": up, "download_s": down, "exact": exact, "param_rtt": rtt}
    finally:
        await _destroy(m)


def mavsdk_upload(n_items: int, n_params: int) -> tuple[dict, float]:
    v = start_vehicle(TMP, speed=1.0)
    try:
        res = asyncio.run(asyncio.wait_for(_mavsdk_upload(v.mavsdk_url, n_items, n_params), 120))
        mem = peak_memory_mb(v.proc.pid)
    finally:
        v.stop()
    return res, mem


def _loop_mission():
    """A square at 15 m flown over and over (DO_JUMP x 1000): the vehicle is in the air all along."""
    from mavsdk.asyncio.plugins.mission_raw import MissionItem

    lat0, lon0 = -2.2128, -80.9563
    corners = [(4e-4, 0.0), (4e-4, 4e-4), (0.0, 4e-4), (0.0, 0.0)]
    items = [MissionItem(i, 6, 16, 1 if i == 0 else 0, 1, 0.0, 2.0, 0.0, math.nan, int((lat0 + a) * 1e7),
                         int((lon0 + b) * 1e7), 15.0, 0) for i, (a, b) in enumerate(corners)]
    items.append(MissionItem(4, 2, 177, 0, 1, 0.0, 1000.0, 0.0, 0.0, 0, 0, 0.0, 0))
    return items


async def _fly_and_measure(url: str, measure_s: float) -> float:
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    m, system = await _connect(url)
    try:
        tel, action, raw = TelemetryAsync(system), ActionAsync(system), MissionRawAsync(system)

        async def drain(gen):
            async for _ in gen:
                pass

        tasks = [asyncio.ensure_future(drain(tel.subscribe_position())),
                 asyncio.ensure_future(drain(tel.subscribe_attitude_euler()))]
        async for ok in tel.subscribe_health_all_ok():
            if ok:
                break
        await raw.upload_mission(_loop_mission())
        await action.arm()
        await raw.start_mission()
        async for in_air in tel.subscribe_in_air():
            if in_air:
                break
        t0 = time.monotonic()
        us0 = (await tel.raw_gps()).timestamp_us
        await asyncio.sleep(measure_s)
        us1 = (await tel.raw_gps()).timestamp_us
        wall = time.monotonic() - t0
        assert await tel.in_air(), "landed during the measurement"
        for t in tasks:
            t.cancel()
        return (us1 - us0) / 1e6 / wall
    finally:
        await _destroy(m)


def highest_speed(controller: str, ladder: list[float], measure_s: float, core: str, *args: str
                  ) -> tuple[float, list, float]:
    held, rows, mem = 0.0, [], 0.0
    for speed in ladder:
        v = start_vehicle(TMP, *args, speed=speed, controller=controller, core=core)
        try:
            got = asyncio.run(asyncio.wait_for(_fly_and_measure(v.mavsdk_url, measure_s), 60))
            mem = max(mem, peak_memory_mb(v.proc.pid))
        finally:
            v.stop()
        rows.append((speed, got))
        if got >= 0.97 * speed:
            held = speed
        else:
            break
    return held, rows, mem


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer samples and a shorter speed ladder")
    args = ap.parse_args()
    TMP.mkdir(parents=True, exist_ok=True)
    n = 50 if args.quick else 300
    lat_rows, rate_rows, mem1 = latency_and_rates(n, 5.0 if args.quick else 10.0)
    up, mem2 = mavsdk_upload(500, 20 if args.quick else 100)
    lat_rows.append(("MAVSDK get_param_float", up["param_rtt"]))
    print("## Command round trip (wall ms, --speed 1)\n")
    print("| exchange | n | median | p95 | max |")
    print("|---|---|---|---|---|")
    for name, xs in lat_rows:
        print(f"| {name} | {len(xs)} | {statistics.median(xs):.2f} | {pct(xs, 0.95):.2f} | {max(xs):.2f} |")
    print("\n## Mission transfer through MAVSDK (500 items, --speed 1)\n")
    print(f"upload {up['upload_s']:.2f} s, download {up['download_s']:.2f} s, round trip exact: {up['exact']}")
    print("\n## Telemetry at --speed 1 (pymavlink, 10 s)\n")
    print("| message | nominal Hz | measured Hz | interval std ms | p99 |interval - nominal| ms |")
    print("|---|---|---|---|---|")
    for name, nom, rate, std, p99 in rate_rows:
        print(f"| {name} | {nom:.2f} | {rate:.2f} | {std:.1f} | {p99:.1f} |")
    ladder = [10, 20, 30] if args.quick else [10, 15, 20, 25, 30, 40, 50, 60, 80, 100]
    print("\n## Highest sustained --speed, flying a mission with MAVSDK connected\n")
    print("| controller | core | sensing | requested | achieved |")
    print("|---|---|---|---|---|")
    mems = [mem1, mem2]
    held = {}
    for ctrl in ("pid", "pid-mpc"):
        for core in ("numba", "python"):
            for sensing in ("realistic", "ideal"):
                h, rows, mem = highest_speed(ctrl, ladder, 3.0 if args.quick else 5.0, core, "--sensors", sensing)
                mems.append(mem)
                held[f"{ctrl} {core} {sensing}"] = h
                for speed, got in rows:
                    print(f"| {ctrl} | {core} | {sensing} | {speed:g}x | {got:.2f}x |")
    print("\n" + ", ".join(f"{c}: holds {h:g}x" for c, h in held.items()))
    print(f"\n## Vehicle peak memory\n\nVmHWM: idle/latency run {mems[0]:.0f} MB, 500-item mission {mems[1]:.0f} MB, "
          f"flights up to {max(mems[2:]):.0f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
