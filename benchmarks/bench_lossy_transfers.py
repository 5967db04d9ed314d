"""MAVSDK mission round trips through a bad radio, against the ceiling MAVSDK's retry budget allows.

    .venv/bin/python benchmarks/bench_lossy_transfers.py --trips 100 --loss 0.1 [--loss 0.2 ...]
        [--duplicate 0.02] [--reorder 0.02] [--latency-ms 0] [--seed 1] [--uploads-only] [--json OUT.json]

Per loss rate (`make bench`: the default, 20 trips at 10 %): one `sitl run` (sitl.testing.vehicle) with the
faults on its MAVSDK link in both directions
(the pymavlink link stays clean), then `--trips` round trips of a seeded random 30-50-item mission:
MissionRaw upload, MissionRaw download, exact comparison, no user retry. After every trip the stored mission is
read over the clean link: it must be the one just uploaded (success) or the one before (failure), whole.
Prints successes, the ceiling (docs/links.md), mean time per round trip, and never-partial violations.
`--uploads-only`: the trips are uploads alone, against the upload ceiling.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import random
import sys
import time
from pathlib import Path

os.environ["MAVLINK20"] = "1"
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pymavlink import mavutil  # noqa: E402

from sitl.mavlink.final_ack import PROBES as FINAL_ACK_PROBES  # noqa: E402 (the questions after a final ACK)
from sitl.testing import vehicle  # noqa: E402

MAVSDK_ATTEMPTS = 5  # MavlinkMissionTransferClient::retries: attempts per step (request/send), timeout 0.5 s
HOME = (-2.2108, -80.9594, 2.0)


def step_fail(p_up: float, p_down: float) -> float:
    """One request/answer step failing all of MAVSDK's attempts: each needs both datagrams through."""
    q = (1.0 - p_up) * (1.0 - p_down)
    return (1.0 - q) ** MAVSDK_ATTEMPTS


def download_ceiling(n: int, p_up: float, p_down: float) -> float:
    """MISSION_REQUEST_LIST -> COUNT, then n x REQUEST_INT -> ITEM_INT: n + 1 steps of 5 attempts."""
    return (1.0 - step_fail(p_up, p_down)) ** (n + 1)


def final_ack_fail(p_up: float, p_down: float) -> float:
    """The final ACK lost and none of the vehicle's questions (MISSION_REQUEST out -> MAVSDK's answer in -> the
    ACK again out, three datagrams) completing; each question refreshes MAVSDK's timeout, so it spends none of
    its budget (left out, first order: an ambiguous answer after a lost frame, which costs MAVSDK one of its
    five tries for the vehicle's quiet, and runs of them, which end the upload: docs/links.md, "Quiet after an
    ambiguous answer")."""
    return p_down * (1.0 - (1.0 - p_up) * (1.0 - p_down) ** 2) ** FINAL_ACK_PROBES


def upload_ceiling(n: int, p_up: float, p_down: float) -> float:
    """COUNT -> first request (5 attempts), n items (5 sends each; the vehicle's own re-requests make a lost
    request nearly free), the final ACK (final_ack_fail): an upper bound to first order."""
    return (1.0 - step_fail(p_up, p_down)) * (1.0 - p_up ** MAVSDK_ATTEMPTS) ** n * (1.0 - final_ack_fail(p_up, p_down))


def round_trip_ceiling(n: int, p_up: float, p_down: float) -> float:
    return upload_ceiling(n, p_up, p_down) * download_ceiling(n, p_up, p_down)


def make_items(rng: random.Random, n: int):
    from mavsdk.asyncio.plugins.mission_raw import MissionItem as RawItem

    lat0, lon0 = int(HOME[0] * 1e7), int(HOME[1] * 1e7)
    items = []
    for s in range(n):
        items.append(RawItem(s, 6, 16, 1 if s == 0 else 0, 1, float(rng.choice([0.0, 1.0, 2.5])),
                             float(rng.choice([1.0, 2.0, 3.0])), 0.0, float("nan"),
                             lat0 + rng.randint(-20000, 20000), lon0 + rng.randint(-20000, 20000),
                             float(rng.randint(5, 40)), 0))
    return items


def key(seq, frame, command, p1, p2, p3, x, y, z) -> tuple:
    return (int(seq), int(frame), int(command), float(p1), float(p2), float(p3), int(x), int(y), float(z))


def raw_key(it) -> tuple:
    return key(it.seq, it.frame, it.command, it.param1, it.param2, it.param3, it.x, it.y, it.z)


class CleanLink:
    """pymavlink on the vehicle's clean link: reads the stored mission."""

    def __init__(self, url: str) -> None:
        self.conn = mavutil.mavlink_connection(url, source_system=246, source_component=190)
        self.conn.wait_heartbeat(timeout=10)

    def stored(self, timeout_s: float = 5.0) -> list[tuple] | None:
        c = self.conn
        for _ in range(3):
            c.mav.mission_request_list_send(1, 1, 0)
            m = c.recv_match(type="MISSION_COUNT", blocking=True, timeout=1.0)
            if m is None or m.get_srcSystem() != 1:
                continue
            out = []
            for s in range(m.count):
                for _ in range(5):
                    c.mav.mission_request_int_send(1, 1, s, 0)
                    it = c.recv_match(type="MISSION_ITEM_INT", blocking=True, timeout=0.5)
                    if it is not None and it.seq == s and it.target_system == 246:
                        out.append(key(it.seq, it.frame, it.command, it.param1, it.param2, it.param3, it.x, it.y,
                                       it.z))
                        break
                else:
                    return None
            c.mav.mission_ack_send(1, 1, 0, 0)
            return out
        return None

    def close(self) -> None:
        self.conn.close()


async def trips(url: str, clean: CleanLink, n_trips: int, seed: int, timeout_s: float = 120.0,
                uploads_only: bool = False) -> list[dict]:
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync, MissionRawError

    rng = random.Random(seed)
    results = []
    async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as m:
        await m.add_any_connection(url)
        system = await m.first_autopilot(timeout_s=30.0)
        if system is None:
            raise RuntimeError("no autopilot")
        raw = MissionRawAsync(system)
        before = clean.stored()
        for k in range(n_trips):
            n = rng.randint(30, 50)
            items = make_items(rng, n)
            want = [raw_key(it) for it in items]
            t0 = time.monotonic()
            stage, err = "upload", ""
            try:
                await asyncio.wait_for(raw.upload_mission(items), timeout_s)
                stage = "download"
                if uploads_only:
                    ok = True
                else:
                    got = await asyncio.wait_for(raw.download_mission(), timeout_s)
                    stage = "compare"
                    ok = [raw_key(it) for it in got] == want
                    err = "" if ok else "download differs"
            except (MissionRawError, asyncio.TimeoutError) as exc:
                ok, err = False, f"{stage}: {str(exc).split(';')[0]}"
            dt = time.monotonic() - t0
            stored = clean.stored()
            uploaded = ok or stage != "upload"
            whole = stored == want if uploaded else stored in (before, want)
            results.append({"trip": k, "items": n, "ok": ok, "error": err, "time_s": dt, "stored_whole": whole})
            if stored is not None:
                before = stored
            await asyncio.sleep(0.3)  # let a failed transfer's last datagrams go by
    return results


def run_loss(loss: float, n_trips: int, seed: int, duplicate: float, reorder: float, latency_ms: float,
             uploads_only: bool = False) -> dict:
    faults = {"loss": loss, "duplicate": duplicate, "reorder": reorder}
    if latency_ms:
        faults["latency_ms"] = latency_ms
    with vehicle(speed=10, controller="pid", home=HOME, link_faults=faults, link_seed=seed,
                 link_faults_on="mavsdk", startup_timeout_s=60) as v:
        clean = CleanLink(v.pymavlink_url)
        try:
            res = asyncio.run(trips(v.mavsdk_url, clean, n_trips, seed, uploads_only=uploads_only))
        finally:
            clean.close()
    model = upload_ceiling if uploads_only else round_trip_ceiling
    ceil = sum(model(r["items"], loss, loss) for r in res) / len(res)
    dl = sum(download_ceiling(r["items"], loss, loss) for r in res) / len(res)
    ok = sum(r["ok"] for r in res)
    times = [r["time_s"] for r in res if r["ok"]]
    return {"loss": loss, "duplicate": duplicate, "reorder": reorder, "latency_ms": latency_ms, "seed": seed,
            "uploads_only": uploads_only, "upload_failures": sum(r["error"].startswith("upload") for r in res),
            "trips": len(res), "succeeded": ok, "success_rate": ok / len(res), "ceiling": ceil,
            "download_ceiling": dl, "never_partial": all(r["stored_whole"] for r in res),
            "mean_time_s": sum(times) / len(times) if times else math.nan,
            "errors": sorted({r["error"] for r in res if r["error"]}), "results": res}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trips", type=int, default=20, help="round trips per loss rate (the must-show: 100)")
    ap.add_argument("--loss", type=float, action="append", default=None)
    ap.add_argument("--duplicate", type=float, default=0.02)
    ap.add_argument("--reorder", type=float, default=0.02)
    ap.add_argument("--latency-ms", type=float, default=0.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--uploads-only", action="store_true",
                    help="upload only (the stored mission is still read over the clean link); ceiling: upload's")
    ap.add_argument("--json", metavar="OUT.json")
    args = ap.parse_args(argv)
    rows = []
    for loss in args.loss or [0.1]:
        r = run_loss(loss, args.trips, args.seed, args.duplicate, args.reorder, args.latency_ms, args.uploads_only)
        rows.append(r)
        what = "uploads" if args.uploads_only else "round trips"
        print(f"loss {loss:.0%} each way, dup {args.duplicate:.0%}, reorder {args.reorder:.0%}: "
              f"{r['succeeded']}/{r['trips']} {what} ({r['success_rate']:.1%}; {r['upload_failures']} uploads "
              f"failed), ceiling {r['ceiling']:.1%} "
              f"(download alone {r['download_ceiling']:.1%}), mean {r['mean_time_s']:.2f} s per successful trip, "
              f"stored mission never partial: {r['never_partial']}; errors: {r['errors']}", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
