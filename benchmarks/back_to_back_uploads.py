"""Back-to-back MAVSDK uploads through a lossy link, over many link seeds (docs/links.md, "The final ACK").

Per seed: a fresh `sitl run` with faults on its MAVSDK link (loss each way, 2 % duplication and 2 % reordering
unless --duplicate/--reorder say otherwise; `--duplicate in=0.02` duplicates only what the vehicle receives),
then fence -> rally -> mission -> mission uploads with no pause between them (the vehicle's questions about
each final ACK meet the next upload, sometimes one whose MISSION_COUNT was lost), each without user retry; the
stored sets read over the clean link afterwards. Prints one line per seed and a JSON summary.

  nice -n 10 .venv/bin/python benchmarks/back_to_back_uploads.py --seeds 30 --loss 0.1
"""

from __future__ import annotations

import argparse
import asyncio
import json
import random
import signal
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import bench_lossy_transfers as blt  # noqa: E402

from sitl.testing import vehicle  # noqa: E402


def plans(seed: int):
    from mavsdk.asyncio.plugins.mission_raw import MissionItem as RawItem

    rng = random.Random(seed)
    lat0, lon0 = int(blt.HOME[0] * 1e7), int(blt.HOME[1] * 1e7)
    fence = [RawItem(s, 5, 5001, 0, 1, 4.0, 0.0, 0.0, 0.0, lat0 + dx, lon0 + dy, 0.0, 1)
             for s, (dx, dy) in enumerate([(-5000, -5000), (-5000, 5000), (5000, 5000), (5000, -5000)])]
    rally = [RawItem(s, 6, 5100, 0, 1, 0.0, 0.0, 0.0, 0.0, lat0 + 1000 * s, lon0, 20.0, 2)
             for s in range(rng.randint(1, 4))]
    return fence, rally, blt.make_items(rng, rng.randint(2, 12)), blt.make_items(rng, rng.randint(2, 12))


async def uploads(url: str, seed: int) -> list[str]:
    """The four uploads; returns the failures (empty: all succeeded)."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync, MissionRawError

    fence, rally, first, second = plans(seed)
    failed = []
    async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as m:
        await m.add_any_connection(url)
        system = await m.first_autopilot(timeout_s=20.0)
        raw = MissionRawAsync(system)
        for name, call, items in (("fence", raw.upload_geofence, fence), ("rally", raw.upload_rally_points, rally),
                                  ("mission 1", raw.upload_mission, first), ("mission 2", raw.upload_mission, second)):
            try:
                await call(items)
            except MissionRawError as exc:
                failed.append(f"{name}: {str(exc).split(';')[0]}")  # the result, without the items
    return failed


class Hung(Exception):
    pass


def _alarm(_signum, _frame):
    raise Hung


def run_seed(seed: int, loss: float, duplicate: float | str = 0.02, reorder: float = 0.02) -> dict:
    t0 = time.monotonic()
    with vehicle(speed=10, controller="pid", home=blt.HOME, link_faults={"loss": loss, "duplicate": duplicate,
                                                                         "reorder": reorder},
                 link_seed=seed, link_faults_on="mavsdk", startup_timeout_s=60) as v:
        # a MAVSDK call that never returns (seen once on a loaded machine) must not hang the run: SIGALRM
        signal.signal(signal.SIGALRM, _alarm)
        signal.alarm(240)
        try:
            failed = asyncio.run(asyncio.wait_for(uploads(v.mavsdk_url, seed), 180))
        except (Hung, asyncio.TimeoutError):
            return {"seed": seed, "failed": ["hung: the MAVSDK uploads did not return within 180-240 s"],
                    "wall_s": round(time.monotonic() - t0, 1)}
        finally:
            signal.alarm(0)
        clean = blt.CleanLink(v.pymavlink_url)
        try:
            stored = clean.stored()
        finally:
            clean.close()
        want = [blt.raw_key(it) for it in plans(seed)[3]]
        if stored != want and not any(f.startswith("mission 2") for f in failed):
            failed.append("stored mission differs from the last upload")
    return {"seed": seed, "failed": failed, "wall_s": round(time.monotonic() - t0, 1)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=30)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--loss", type=float, default=0.1)
    ap.add_argument("--duplicate", default="0.02",
                    help="probability, or in=P / out=P for one direction (in: the frames the vehicle receives)")
    ap.add_argument("--reorder", type=float, default=0.02)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    rows = []
    for seed in range(a.first_seed, a.first_seed + a.seeds):
        row = run_seed(seed, a.loss, a.duplicate, a.reorder)
        rows.append(row)
        print(f"seed {seed}: {'ok' if not row['failed'] else '; '.join(row['failed'])} ({row['wall_s']} s)",
              flush=True)
    bad = [r for r in rows if r["failed"]]
    summary = {"loss": a.loss, "duplicate": a.duplicate, "reorder": a.reorder, "seeds": len(rows),
               "uploads": 4 * len(rows), "seeds_failed": len(bad),
               "uploads_failed": sum(len(r["failed"]) for r in bad), "rows": rows}
    print(json.dumps({k: v for k, v in summary.items() if k != "rows"}))
    if a.json:
        a.json.write_text(json.dumps(summary, indent=1))
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
