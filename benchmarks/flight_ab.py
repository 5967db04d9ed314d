"""Whole campaign flights, this tree against a git revision, interleaved in one process.

What a campaign worker does for one seed (`sitl.campaign_batch._Prepared.fly`: `Simulation()`, the pad, the
flight, the metrics), on the Table III paper mission, with both trees' packages loaded side by side (the
revision's copied under other names by `kernel_ab.load_revision`). The two fly alternately, the same seeds, so
a change of 5-15 % shows through a host whose speed moves by 2x within minutes. Reports the minimum and median
time a flight of each, their ratios and the median of the per-seed ratios. Not part of `make bench`:

    .venv/bin/python benchmarks/flight_ab.py REV [--controller pid|pid-mpc] [--sensors ideal|realistic]
                                             [--runs N]
"""

from __future__ import annotations

import importlib
import platform
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from kernel_ab import PLAN, ab_arguments, load_revision  # noqa: E402


def prepared(pkg: str, controller: str, sensors: str):
    batch = importlib.import_module(f"{pkg}.campaign_batch")
    return batch._Prepared(batch.FlightSpec(plan=str(PLAN), wind="table3", controller=controller, sensors=sensors))


def main() -> int:
    args = ab_arguments(__doc__, "realistic", 40)
    load_revision(args.rev)
    trees = {"rev": prepared("sitl_rev", args.controller, args.sensors),
             "tree": prepared("sitl", args.controller, args.sensors)}
    for p in trees.values():  # (imports, the kernels loaded or compiled, the first flights' set-up)
        for seed in range(3):
            p.fly(seed)
    times: dict[str, list[float]] = {"rev": [], "tree": []}
    for i in range(args.runs):
        order = ("rev", "tree") if i % 2 == 0 else ("tree", "rev")
        for name in order:
            t0 = time.perf_counter()
            trees[name].fly(100 + i)
            times[name].append(time.perf_counter() - t0)
    a, b = times["rev"], times["tree"]
    pair = statistics.median(y / x for x, y in zip(a, b, strict=True))
    print(f"machine: {platform.machine()}, python {platform.python_version()}; {args.controller}, "
          f"{args.sensors} sensing, {args.runs} flights each, interleaved")
    print(f"{args.rev}: min {1e3 * min(a):.2f} / median {1e3 * statistics.median(a):.2f} ms a flight; this tree: "
          f"min {1e3 * min(b):.2f} / median {1e3 * statistics.median(b):.2f} ms; tree / {args.rev}: mins "
          f"{min(b) / min(a):.3f}, medians {statistics.median(b) / statistics.median(a):.3f}, "
          f"per-seed median {pair:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
