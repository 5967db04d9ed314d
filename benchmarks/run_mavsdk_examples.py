"""Run MAVSDK-Python's own example scripts, unchanged, against `sitl run` (dev time only, not in CI).

    python benchmarks/run_mavsdk_examples.py EXAMPLES_DIR [--only NAME ...] [--speed 1] [--timeout 240]

EXAMPLES_DIR is MAVSDK-Python's examples/ folder (e.g. `git clone https://github.com/mavlink/MAVSDK-Python`,
or a fetched snapshot: `git -C REPO archive HEAD examples | tar -x -C /tmp/mavsdk-python`); nothing of it is
part of this tree. Each example gets a fresh vehicle at PX4 SITL's default home
(`sitl run --speed 1 --home 47.397742,8.545594,488`, MAVLink on udpout:127.0.0.1:14540, where the examples
listen with udpin://0.0.0.0:14540), runs through the gRPC wrapper (mavsdk-grpc's mavsdk_server) by putting
benchmarks/mavsdk_grpc_shim first on PYTHONPATH (it maps `mavsdk` to `mavsdk_grpc`), and is judged by its exit
status and its output (errors printed are failures). ftp_list_dir.py expects a mavsdk_server on port 50051
(it names a serial port that mavsdk_server then never opens): the runner starts mavsdk-grpc's mavsdk_server
there on udpin://0.0.0.0:14540. Examples run in EXAMPLES_DIR (mission_import.py reads example-mission.plan
from there, logfile_download.py writes its downloads there). goto.py and manual_control.py loop forever by
design: they pass if they are still running without an error when a 60 s timeout stops them. Prints a line
per example and a summary table.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHIM = ROOT / "benchmarks" / "mavsdk_grpc_shim"
HOME = "47.397742,8.545594,488"
# the examples of the must-show list, in its order; (name, runs forever)
EXAMPLES = [
    ("takeoff_and_land.py", False), ("telemetry_takeoff_and_land.py", False), ("mission.py", False),
    ("mission_raw.py", False), ("mission_import.py", False), ("geofence.py", False), ("goto.py", True),
    ("do_orbit.py", False), ("offboard_position_ned.py", False), ("offboard_velocity_ned.py", False),
    ("offboard_velocity_body.py", False), ("offboard_position_velocity_ned.py", False),
    ("offboard_attitude.py", False), ("follow_me_example.py", False), ("manual_control.py", True),
    ("failure_injection.py", False), ("logfile_download.py", False), ("ftp_list_dir.py", False),
    ("firmware_version.py", False), ("all_params.py", False),
]
ERROR_WORDS = ("Traceback", "Error:", "error code", "failed with", "FAILED")
# examples that talk to a mavsdk_server they expect to be running (System(mavsdk_server_address=..., port=N))
EXTERNAL_SERVER = {"ftp_list_dir.py": 50051}


def mavsdk_server_binary() -> Path:
    import mavsdk_grpc

    return Path(mavsdk_grpc.__file__).parent / "bin" / "mavsdk_server"


def run_one(examples: Path, name: str, forever: bool, speed: float, timeout_s: float, log_dir: Path) -> tuple:
    own = log_dir / name.removesuffix(".py")  # each vehicle its own log folder (what log download lists)
    own.mkdir(parents=True, exist_ok=True)
    vehicle = subprocess.Popen(
        [sys.executable, "-m", "sitl.cli", "run", "--speed", str(speed), "--home", HOME, "--controller", "pid",
         "--mavlink", "udpout:127.0.0.1:14540", "--log", str(own / "vehicle.mcap")],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    server = None
    if name in EXTERNAL_SERVER:
        server = subprocess.Popen([str(mavsdk_server_binary()), "-p", str(EXTERNAL_SERVER[name]),
                                   "udpin://0.0.0.0:14540"], stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL, start_new_session=True)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(SHIM), str(ROOT)]), PYTHONUNBUFFERED="1")
    t0 = time.monotonic()
    # its own process group: a timeout stops the example and the mavsdk_server it started (which would keep
    # port 14540 and starve the next example)
    ex = subprocess.Popen([sys.executable, name], cwd=examples, env=env, stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        out, _ = ex.communicate(timeout=timeout_s)
        rc = ex.returncode
    except subprocess.TimeoutExpired:
        rc = None
        os.killpg(ex.pid, signal.SIGKILL)
        out, _ = ex.communicate()
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(ex.pid, signal.SIGKILL)
        if server is not None:
            os.killpg(server.pid, signal.SIGTERM)
            server.wait(10)
        os.killpg(vehicle.pid, signal.SIGINT)
        try:
            vehicle.wait(15)
        except subprocess.TimeoutExpired:
            os.killpg(vehicle.pid, signal.SIGKILL)
    wall = time.monotonic() - t0
    errors = [line for line in out.splitlines() if any(w in line for w in ERROR_WORDS)]
    ok = (rc == 0 or (forever and rc is None)) and not errors
    (own / "example.out").write_text(out)
    return ok, rc, wall, errors[:3], out.strip().splitlines()[-1:] if out.strip() else []


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("examples", type=Path)
    ap.add_argument("--only", nargs="*", default=None)
    ap.add_argument("--speed", type=float, default=1.0)
    ap.add_argument("--timeout", type=float, default=240.0)
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / "mavsdk-examples")
    a = ap.parse_args()
    if not a.examples.is_dir():
        print(f"run_mavsdk_examples: {a.examples}: not a folder", file=sys.stderr)
        return 2
    a.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for name, forever in EXAMPLES:
        if a.only and name not in a.only and name.removesuffix(".py") not in a.only:
            continue
        if not (a.examples / name).exists():
            rows.append((name, "absent", "", ""))
            continue
        ok, rc, wall, errors, last = run_one(a.examples, name, forever, a.speed,
                                             60.0 if forever else a.timeout, a.out)
        verdict = "ok" if ok else "FAIL"
        rows.append((name, verdict, f"{wall:.0f} s", "; ".join(errors) or (last[0] if last else "")))
        print(f"{verdict:5} {name} ({wall:.0f} s, exit {rc}) {'; '.join(errors)}", flush=True)
    print("\n| example | result | wall | note |\n|---|---|---|---|")
    for r in rows:
        print("| " + " | ".join(r) + " |")
    return 0 if all(r[1] in ("ok", "absent") for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
