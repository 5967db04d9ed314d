"""Soak: a long mission at --speed 10 flown by `gcs fly` (MAVSDK) while a second ground station sends a
million hostile datagrams. Not part of the suite (minutes of CPU); run it niced:

    nice -n 10 .venv/bin/python benchmarks/soak.py [--datagrams 1000000] [--rate 4000] [--seed 1] [--json OUT]

The hostile ground station (on the vehicle's second link) keeps a 1 Hz GCS heartbeat and sends, from a seeded
pool: random bytes, frames with a broken CRC, truncated frames, frames with a bad length, MAVLink 1 frames,
unknown message ids, valid commands addressed to another system (arm, disarm, mode, mission clear), and valid
but pointless requests to the vehicle (unknown parameters, out-of-range mission items, TIMESYNC, PING). None of
them may change the flight. Reports datagrams sent, duration, the vehicle's memory (VmRSS) at start and end, the
landing error, whether the stored mission and every parameter are unchanged, and whether the MCAP log reads
whole (every message, its summary record).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import socket
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ["MAVLINK20"] = "1"
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import pymap3d  # noqa: E402
from pymavlink.dialects.v20 import development as mavlink  # noqa: E402

from autopilot.mission.model import (  # noqa: E402
    FRAME_GLOBAL_RELATIVE_ALT,
    NAV_LAND,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
    Mission,
    MissionItem,
)
from autopilot.mission.qgc import save_plan  # noqa: E402
from sitl.testing import vehicle  # noqa: E402

M = mavlink
HOME = (-0.9385, -80.7389, 3.0)  # Manta


class _Buf:
    def __init__(self) -> None:
        self.data = b""

    def write(self, b: bytes) -> None:
        self.data = bytes(b)


def packer(sysid: int = 250, compid: int = 190):
    buf = _Buf()
    mav = M.MAVLink(buf, srcSystem=sysid, srcComponent=compid)

    def pack(msg) -> bytes:
        mav.send(msg)
        return buf.data
    return pack


def hostile_pool(rng: random.Random, n: int = 6000) -> list[bytes]:
    pack = packer()
    other = 42  # another system: a correct vehicle ignores these
    dangerous = [
        lambda: M.MAVLink_command_long_message(other, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0),  # force disarm
        lambda: M.MAVLink_command_long_message(other, 1, 21, 0, 0, 0, 0, 0, 0, 0, 0),  # land
        lambda: M.MAVLink_command_long_message(other, 0, 176, 0, 1, 4, 6, 0, 0, 0, 0),  # mode LAND
        lambda: M.MAVLink_mission_clear_all_message(other, 1, 0),
        lambda: M.MAVLink_set_mode_message(other, 1, 100925440),
        lambda: M.MAVLink_param_set_message(other, 1, b"MPC_XY_CRUISE", 1.0, 9),
    ]
    harmless = [
        lambda: M.MAVLink_param_request_read_message(1, 1, b"NO_SUCH_%04d" % rng.randint(0, 9999), -1),
        lambda: M.MAVLink_mission_request_int_message(1, 1, 60000 + rng.randint(0, 999), 0),
        lambda: M.MAVLink_timesync_message(0, rng.randint(1, 1 << 40)),
        lambda: M.MAVLink_ping_message(rng.randint(0, 1 << 40), rng.randint(0, 1 << 31), 0, 0),
        lambda: M.MAVLink_heartbeat_message(rng.randint(0, 40), rng.randint(0, 20), 0, 0, 0, 3),
    ]
    pool = []
    for _ in range(n):
        kind = rng.randrange(8)
        if kind == 0:
            pool.append(bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 300))))
        elif kind in (1, 2, 3):
            frame = bytearray(pack(rng.choice(dangerous)()))
            if kind == 1:
                frame[-1] ^= 0x5A  # CRC broken
            elif kind == 2:
                frame = frame[: rng.randint(1, len(frame) - 1)]  # truncated
            else:
                frame[1] = rng.randint(0, 255)  # length field lies
            pool.append(bytes(frame))
        elif kind == 4:  # MAVLink 1 framing of a command: not spoken here
            payload = bytes(rng.getrandbits(8) for _ in range(33))
            pool.append(bytes([0xFE, 33, rng.randint(0, 255), 250, 190, 76]) + payload + b"\x00\x00")
        elif kind == 5:  # an unknown message id, well framed
            body = bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 40)))
            hdr = bytes([0xFD, len(body), 0, 0, rng.randint(0, 255), 250, 190]) + struct.pack("<I", 60001)[:3]
            pool.append(hdr + body + b"\x12\x34")
        elif kind == 6:
            pool.append(pack(rng.choice(dangerous)()))  # valid, for someone else
        else:
            pool.append(pack(rng.choice(harmless)()))
    return pool


def long_plan(path: Path, legs: int, leg_m: float, spacing_m: float, alt_m: float) -> Mission:
    lat0, lon0, _ = HOME

    def at(e, n):
        la, lo, _ = pymap3d.enu2geodetic(e, n, 0.0, lat0, lon0, 0.0)
        return round(float(la), 7), round(float(lo), 7)

    R = FRAME_GLOBAL_RELATIVE_ALT
    items = [MissionItem(NAV_TAKEOFF, R, 0, 0, 0, math.nan, lat0, lon0, alt_m)]
    for k in range(legs):
        y = k * spacing_m
        xs = (0.0, leg_m) if k % 2 == 0 else (leg_m, 0.0)
        for x in xs:
            items.append(MissionItem(NAV_WAYPOINT, R, 0, 0, 0, math.nan, *at(x, y), alt_m))
    items.append(MissionItem(NAV_LAND, R, 0, 0, 0, math.nan, *at(20.0, 20.0), 0.0))
    m = Mission(items, home=HOME)
    save_plan(m, path)
    return m


def rss_kib(pid: int) -> int:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        pass
    return -1


class Station:
    """The second ground station: heartbeats, hostile datagrams, and the clean reads before and after."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
        self.sock.settimeout(0.05)
        self.peer = None
        self.parser = M.MAVLink(None, srcSystem=251, srcComponent=190)
        self.parser.robust_parsing = True
        self.pack = packer(251, 190)
        self.sent = 0
        self._hb = 0.0

    def drain(self, timeout_s: float = 0.0) -> list:
        out = []
        self.sock.settimeout(max(timeout_s, 1e-4))
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (TimeoutError, BlockingIOError, OSError):
                return out
            self.peer = addr
            self.sock.settimeout(1e-4)
            for m in self.parser.parse_buffer(data) or []:
                if m.get_msgId() >= 0 and m.get_srcSystem() == 1:
                    out.append(m)
            self.parser.buf = bytearray()
            self.parser.buf_index = 0

    def send(self, data: bytes) -> None:
        if self.peer is not None:
            try:
                self.sock.sendto(data, self.peer)
            except OSError:
                pass

    def heartbeat(self) -> None:
        now = time.monotonic()
        if now >= self._hb:
            self._hb = now + 1.0
            self.send(self.pack(M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)))

    def wait(self, mtype: str, timeout_s: float, cond=None):
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            self.heartbeat()
            for m in self.drain(0.05):
                if m.get_type() == mtype and (cond is None or cond(m)):
                    return m
        return None

    def params(self) -> dict | None:
        self.send(self.pack(M.MAVLink_param_request_list_message(1, 1)))
        got, count = {}, None
        end = time.monotonic() + 20
        while time.monotonic() < end and (count is None or len(got) < count):
            self.heartbeat()
            for m in self.drain(0.05):
                if m.get_type() == "PARAM_VALUE":
                    count = m.param_count
                    got[m.param_id] = m.param_value
        return got if count is not None and len(got) >= count else None  # (+ PX4's _HASH_CHECK)

    def mission(self) -> list | None:
        self.send(self.pack(M.MAVLink_mission_request_list_message(1, 1, 0)))
        c = self.wait("MISSION_COUNT", 3.0)
        if c is None:
            return None
        out = []
        for s in range(c.count):
            for _ in range(5):
                self.send(self.pack(M.MAVLink_mission_request_int_message(1, 1, s, 0)))
                it = self.wait("MISSION_ITEM_INT", 0.5, lambda m, s=s: m.seq == s)
                if it is not None:
                    out.append((it.command, it.x, it.y, round(it.z, 3)))
                    break
            else:
                return None
        self.send(self.pack(M.MAVLink_mission_ack_message(1, 1, 0, 0)))
        return out


def log_whole(path: Path) -> dict:
    from mcap.reader import make_reader

    n, last_ns, summary = 0, 0, None
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        for _schema, _channel, msg in reader.iter_messages():
            n += 1
            last_ns = max(last_ns, msg.log_time)
        fh.seek(0)
        for md in make_reader(fh).iter_metadata():
            if md.name == "summary":
                summary = dict(md.metadata)
    return {"messages": n, "last_log_time_s": last_ns / 1e9, "summary": summary}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--datagrams", type=int, default=1_000_000)
    ap.add_argument("--rate", type=float, default=4000.0, help="hostile datagrams per wall second")
    ap.add_argument("--speed", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", metavar="OUT.json")
    args = ap.parse_args(argv)
    rng = random.Random(args.seed)
    pool = hostile_pool(rng)
    tmp = Path(tempfile.mkdtemp(prefix="soak-"))
    # flight long enough to outlast the hostile stream at the requested speed (x1.3), 5 m/s legs
    sim_s = 1.3 * args.datagrams / args.rate * args.speed
    leg_m, spacing_m = 400.0, 20.0
    legs = max(2, int(sim_s * 5.0 / (leg_m + spacing_m)))
    plan = tmp / "long.plan"
    mission = long_plan(plan, legs, leg_m, spacing_m, 15.0)
    log = tmp / "soak.mcap"
    summary_json = tmp / "summary.json"
    t0 = time.monotonic()
    with vehicle(speed=args.speed, controller="pid", home=HOME, log_path=log, startup_timeout_s=60,
                 extra_args=["--param", "BAT1_CAPACITY=100000"]) as v:
        st = Station(v.pymavlink_port)
        st.wait("HEARTBEAT", 10.0)
        params_before = st.params()
        gcs = subprocess.Popen([sys.executable, "-m", "gcs_scripts.cli", "fly", str(plan), "--url", v.mavsdk_url,
                                "--timeout", str(sim_s / args.speed * 6 + 300), "-q", "--summary-json",
                                str(summary_json)], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True)
        st.wait("HEARTBEAT", 10.0)
        time.sleep(10.0)
        rss = [(time.monotonic() - t0, rss_kib(v.pid))]
        t_start = time.monotonic()
        next_rss = t_start + 10.0
        while st.sent < args.datagrams and gcs.poll() is None:
            due = int((time.monotonic() - t_start) * args.rate)
            burst = min(due - st.sent, 200, args.datagrams - st.sent)
            for _ in range(max(burst, 0)):
                st.send(pool[rng.randrange(len(pool))])
                st.sent += 1
            st.heartbeat()
            st.drain(0.002)
            if time.monotonic() >= next_rss:
                next_rss += 10.0
                rss.append((time.monotonic() - t0, rss_kib(v.pid)))
        hostile_s = time.monotonic() - t_start
        while gcs.poll() is None:
            st.heartbeat()
            st.drain(0.1)
        out, err = gcs.communicate(timeout=30)
        rss.append((time.monotonic() - t0, rss_kib(v.pid)))
        stored = st.mission()
        params_after = st.params()
        vehicle_alive = v.alive()
    whole = log_whole(log)
    fly = json.loads(summary_json.read_text()) if summary_json.exists() else {}
    want = [(it.command, int(round(it.x * 1e7)), int(round(it.y * 1e7)), round(it.z, 3)) for it in mission.items]
    result = {
        "datagrams_sent": st.sent, "hostile_wall_s": round(hostile_s, 1), "rate_per_s": round(st.sent / hostile_s),
        "total_wall_s": round(time.monotonic() - t0, 1), "speed_requested": args.speed,
        "gcs_fly_exit": gcs.returncode, "landing_error_m": fly.get("landing_error_m"),
        "mission_intact": stored is not None and [s[:3] for s in stored] == [w[:3] for w in want],
        "params_intact": params_before is not None and params_before == params_after,
        "params": len(params_before or {}),
        "rss_kib_start": rss[0][1], "rss_kib_end": rss[-1][1], "rss_kib_max": max(r for _, r in rss),
        "rss_samples": rss, "vehicle_alive_at_end": vehicle_alive, "log": whole,
        "gcs_fly_stderr": err[-500:],
    }
    print(json.dumps({k: v for k, v in result.items() if k != "rss_samples"}, indent=1, default=str))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1, default=str))
    ok = result["gcs_fly_exit"] == 0 and result["mission_intact"] and result["params_intact"]
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
