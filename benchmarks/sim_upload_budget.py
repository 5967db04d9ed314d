"""A discrete-event model of a MAVSDK mission upload's items phase against the vehicle's re-request timer.

    .venv/bin/python benchmarks/sim_upload_budget.py [--items 40] [--loss 0.3] [--latency-ms 10] [--runs 2000]

The client side follows MAVSDK's MavlinkMissionTransferClient::UploadWorkItem (C++ core, read in its source):
per item a count of attempts that the first request of the next item resets to 0 ("correct one, sending it
the first time"); every request for an item already sent sends it again and counts one, and fails the upload
once the count is 5; every 0.5 s in which no handled request arrives counts one too (the timer is refreshed
by a handled request only; a request beyond the expected item is ignored). The vehicle side follows
sitl/mavlink/missions.py: a re-request after `retry` s (checked on a loop of ~20 ms), optionally every second
one for the item before (the probe). Each datagram is lost with probability `loss`, independently; no
duplication or reordering. Prints the share of uploads whose items phase succeeds, per timer and strategy,
beside the first-order model (1 - loss^5)^items. This explains docs/links.md's measured uploads; it measures
nothing itself.
"""

from __future__ import annotations

import argparse
import heapq
import random

MAVSDK_TIMEOUT_S = 0.5
MAVSDK_RETRIES = 5


def upload(n: int, loss: float, probe: bool, retry_s: float, rng: random.Random, latency_s: float = 0.01,
           tick_s: float = 0.02) -> bool:
    events: list[tuple[float, int, str, int]] = []
    order = [0]

    def push(t: float, kind: str, seq: int = 0) -> None:
        order[0] += 1
        heapq.heappush(events, (t, order[0], kind, seq))

    st = {"next": 0, "tries": 0, "timer": MAVSDK_TIMEOUT_S, "have": 0, "rerequests": 0, "probed": False,
          "last_request": 0.0}

    def vehicle_request(t: float, seq: int) -> None:
        st["last_request"] = t
        if rng.random() >= loss:
            push(t + latency_s, "request", seq)

    vehicle_request(0.0, 0)
    push(MAVSDK_TIMEOUT_S, "timer")
    push(tick_s, "tick")
    while events:
        t, _, kind, seq = heapq.heappop(events)
        if t > 300.0:
            return False
        if kind == "timer":
            if t < st["timer"] - 1e-9:
                continue  # refreshed meanwhile
            if st["tries"] >= MAVSDK_RETRIES:
                return False
            st["tries"] += 1
            st["timer"] = t + MAVSDK_TIMEOUT_S
            push(st["timer"], "timer")
        elif kind == "request":
            if st["next"] < seq:
                continue  # "sequence incorrect": ignored, the timer not refreshed
            if st["next"] > seq:
                if st["tries"] >= MAVSDK_RETRIES:
                    return False  # "retries exceeded"
            else:
                st["tries"] = 0
            st["timer"] = t + MAVSDK_TIMEOUT_S
            push(st["timer"], "timer")
            st["next"] = seq + 1
            st["tries"] += 1
            if rng.random() >= loss:
                push(t + latency_s, "item", seq)
        elif kind == "item":
            have = st["have"]
            if seq == have:
                st["have"] = have + 1
                if have + 1 == n:
                    return True
                st["rerequests"], st["probed"] = 0, False
                vehicle_request(t, have + 1)
            elif seq == have - 1 and st["probed"]:
                st["probed"] = False
                st["rerequests"] += 1
                vehicle_request(t, have)
        elif kind == "tick":
            push(t + tick_s * rng.uniform(0.8, 1.5), "tick")
            if t - st["last_request"] >= retry_s:
                have = st["have"]
                st["rerequests"] += 1
                if probe and st["rerequests"] % 2 == 0 and have > 0:
                    st["probed"] = True
                    vehicle_request(t, have - 1)
                else:
                    vehicle_request(t, have)
    return False


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--items", type=int, default=40)
    ap.add_argument("--loss", type=float, action="append", default=None)
    ap.add_argument("--latency-ms", type=float, default=10.0)
    ap.add_argument("--runs", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    rng = random.Random(args.seed)
    for loss in args.loss or [0.2, 0.3]:
        print(f"loss {loss:.0%} each way, {args.items} items: first-order model "
              f"{(1 - loss ** MAVSDK_RETRIES) ** args.items:.3f}")
        for probe in (False, True):
            row = []
            for retry_s in (0.25, 0.2, 0.15, 0.1):
                ok = sum(upload(args.items, loss, probe, retry_s, rng, args.latency_ms / 1000.0)
                         for _ in range(args.runs))
                row.append(f"{retry_s:.2f} s: {ok / args.runs:.3f}")
            print(f"  {'with probe' if probe else 'no probe  '}  " + "  ".join(row), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
