"""How often does a scripted flight fail? N MAVSDK missions through the `sitl_vehicle` fixture, back to back,
2 at a time (pytest-xdist, `-n 2`, realistic load on 2 cores). Not part of the suite; run it niced:

    nice -n 10 .venv/bin/python benchmarks/flakiness.py --flights 500 [--workers 2] [--json OUT.json]

Each flight is benchmarks/flaky_flights/test_scripted_flight.py: a fresh `sitl run` at --speed 10 and
`gcs fly` on a short mission with a land item (exit 0 = flown to the end, landed within 1.5 m, disarmed).
Prints N, failures, the failure rate with its 95 % upper bound (zero failures in N: 3/N, the rule of three),
wall time, the load average, and the failing flights' ids with their first error line. The whole report of
every failed flight (the error, and the vehicle's and gcs fly's output: a start-up failure carries the
vehicle's last 40 output lines and what arrived on its ports) is kept in --keep DIR (default: a new
flaky-* directory in the temp dir, printed), one file per flight, beside junit.xml.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def read_junit(junit: Path, keep: Path) -> tuple[int, list[dict]]:
    """(flights, failed flights) from pytest's junit.xml; each failed one's whole report written to keep/."""
    n, failed = 0, []
    for c in ET.parse(junit).getroot().iter("testcase"):
        if len(c) == 0:
            continue  # no outcome and no captured output: a flight cut off by an interrupt (Ctrl-C), not flown
        n += 1
        bads = [*c.findall("failure"), *c.findall("error")]
        if bads:  # a flight failed, or its set-up/teardown (both count)
            first = (bads[0].get("message") or "").splitlines()[:1]
            report = keep / (str(c.get("name")).replace("/", "_").replace("[", "-").strip("]") + ".txt")
            parts = [f"{b.tag}: {b.get('message') or ''}\n{b.text or ''}" for b in bads]
            for tag in ("system-out", "system-err"):
                parts += [f"--- {tag}\n{e.text}" for e in c.findall(tag) if e.text]
            report.write_text("\n\n".join(parts))
            failed.append({"flight": c.get("name"), "error": first[0][:300] if first else "",
                           "report": str(report)})
    return n, failed


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--flights", type=int, default=20)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", metavar="OUT.json")
    ap.add_argument("--keep", metavar="DIR", help="where junit.xml and the failed flights' reports go")
    args = ap.parse_args(argv)
    keep = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="flaky-"))
    keep.mkdir(parents=True, exist_ok=True)
    junit = keep / "junit.xml"
    env = dict(os.environ, FLAKY_N=str(args.flights), FLAKY_KEEP=str(keep))  # live reports: flaky_flights/conftest
    load_start = os.getloadavg()
    t0 = time.monotonic()
    subprocess.run([sys.executable, "-m", "pytest", "-q", "-n", str(args.workers), "-p", "no:cacheprovider",
                    "--junitxml", str(junit), "-o", "addopts=", "-o", "junit_logging=all", "--timeout", "400",
                    str(ROOT / "benchmarks" / "flaky_flights")], cwd=ROOT, env=env)
    wall_s = time.monotonic() - t0
    load_end = os.getloadavg()
    if not junit.exists():  # pytest killed (SIGTERM/SIGKILL) before it could write its report
        print(f"flakiness: pytest wrote no {junit} (killed?); count the flights from its progress line above, "
              f"failed flights' reports are in {keep}", file=sys.stderr)
        return 2
    n, failed = read_junit(junit, keep)
    rate = len(failed) / n if n else float("nan")
    upper = 3.0 / n if n and not failed else None
    res = {"flights": n, "failures": len(failed), "failure_rate": rate, "upper_95_if_zero": upper,
           "workers": args.workers, "wall_s": round(wall_s, 1), "failed": failed, "kept_in": str(keep),
           "loadavg_start": [round(x, 2) for x in load_start], "loadavg_end": [round(x, 2) for x in load_end],
           "machine": f"{os.cpu_count()} CPUs, {platform.processor() or platform.machine()}, "
                      f"Python {platform.python_version()}",
           "command": f"nice -n 10 .venv/bin/python benchmarks/flakiness.py --flights {args.flights} "
                      f"--workers {args.workers}"}
    print(json.dumps(res, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1))
    return 0 if not failed else 1


if __name__ == "__main__":
    sys.exit(main())
