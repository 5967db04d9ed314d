"""How often does a scripted flight fail? N MAVSDK missions through the `sitl_vehicle` fixture, back to back,
2 at a time (pytest-xdist, `-n 2`, realistic load on 2 cores). Not part of the suite; run it niced:

    nice -n 10 .venv/bin/python benchmarks/flakiness.py --flights 500 [--workers 2] [--json OUT.json]

Each flight is benchmarks/flaky_flights/test_scripted_flight.py: a fresh `sitl run` at --speed 10 and
`gcs fly` on a short mission with a land item (exit 0 = flown to the end, landed within 1.5 m, disarmed).
Prints N, failures, the failure rate with its 95 % upper bound (zero failures in N: 3/N, the rule of three),
wall time, and the failing flights' ids with their first error line.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--flights", type=int, default=20)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", metavar="OUT.json")
    args = ap.parse_args(argv)
    junit = Path(tempfile.mkdtemp(prefix="flaky-")) / "junit.xml"
    env = dict(os.environ, FLAKY_N=str(args.flights))
    t0 = time.monotonic()
    subprocess.run([sys.executable, "-m", "pytest", "-q", "-n", str(args.workers), "-p", "no:cacheprovider",
                    "--junitxml", str(junit), "-o", "addopts=", "--timeout", "400",
                    str(ROOT / "benchmarks" / "flaky_flights")], cwd=ROOT, env=env)
    wall_s = time.monotonic() - t0
    cases = ET.parse(junit).getroot().iter("testcase")
    n, failed = 0, []
    for c in cases:
        n += 1
        bad = c.find("failure") if c.find("failure") is not None else c.find("error")
        if bad is not None:
            first = (bad.get("message") or "").splitlines()[:1]
            failed.append({"flight": c.get("name"), "error": first[0][:300] if first else ""})
    rate = len(failed) / n if n else float("nan")
    upper = 3.0 / n if n and not failed else None
    res = {"flights": n, "failures": len(failed), "failure_rate": rate, "upper_95_if_zero": upper,
           "workers": args.workers, "wall_s": round(wall_s, 1), "failed": failed,
           "command": f"nice -n 10 .venv/bin/python benchmarks/flakiness.py --flights {args.flights} "
                      f"--workers {args.workers}"}
    print(json.dumps(res, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1))
    return 0 if not failed else 1


if __name__ == "__main__":
    sys.exit(main())
